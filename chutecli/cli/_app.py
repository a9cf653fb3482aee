"""The one Typer app of ``chute``, its error handling and the console streams.

Exit codes: 0 success; 1 the solver did not converge (no result files are
written); 2 bad input (case file, ``--set``, options, data files, an unusable
or busy output folder), always as one line and before any work; 74 the
results could not be written (disk full); 130 interrupted; 70 an internal error (a defect: one line, and the traceback with
``CHUTECLI_DEBUG=1``).
"""

from __future__ import annotations

import os
import sys
import warnings
from concurrent.futures.process import BrokenProcessPool
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from .._version import __version__
from ..errors import OutputError, one_line

try:  # Typer ≥ 0.20 carries its own copy of click
    from typer._click.exceptions import ClickException, UsageError
except ImportError:  # pragma: no cover
    from click.exceptions import ClickException, UsageError
try:
    from typer._click.exceptions import NoArgsIsHelpError
except ImportError:  # pragma: no cover
    NoArgsIsHelpError = ()

EXIT_NOT_CONVERGED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
#: sysexits.h's EX_SOFTWARE: an exception the code did not expect, i.e. a defect.
EXIT_INTERNAL = 70
#: sysexits.h's EX_IOERR: the results could not be written (disk full, ...).
EXIT_IO = 74
#: sysexits.h's EX_TEMPFAIL: a worker process died; what is finished is kept for --resume.
EXIT_WORKER = 75


class _OneLineErrors(TyperGroup):
    """Every error the user can cause is one line on stderr; none is a traceback.

    Click's usage errors (a float that is not one, an unknown option, a value
    out of range) are written as ``error: <what>`` instead of Typer's boxed
    panel.  An exception that nothing expected is a defect: it is reported in
    one line with exit code 70, and ``CHUTECLI_DEBUG=1`` re-raises it so that
    the traceback can be read (the test suite sets it).
    """

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        # numpy's overflow and invalid-value warnings come from trajectories the scan discards on
        # purpose; they tell a user of the command line nothing.
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            rv = super().main(args=args, prog_name=prog_name or "chute", complete_var=complete_var,
                              standalone_mode=False, **extra)
        except NoArgsIsHelpError as exc:  # `chute` alone, `chute sweep` with no arguments: the help
            exc.show()
            sys.exit(exc.exit_code)
        except UsageError as exc:
            where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            _err_line(f"{one_line(exc.format_message())}{where}")
            sys.exit(exc.exit_code)
        except ClickException as exc:
            _err_line(one_line(exc.format_message()))
            sys.exit(exc.exit_code)
        except OutputError as exc:  # e.g. a subfolder that links out of the output folder, found when writing
            _err_line(str(exc))
            sys.exit(EXIT_BAD_INPUT)
        except BrokenProcessPool:
            _err_line("a worker process died (killed, or out of memory); finished inclinations are kept: rerun "
                      "with --resume")
            sys.exit(EXIT_WORKER)
        except OSError as exc:  # the disk filled, a folder vanished, a device failed: not a defect, not bad input
            if os.environ.get("CHUTECLI_DEBUG") and not getattr(exc, "filename", None):
                raise
            where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
            _err_line(f"cannot write the results ({exc.strerror or exc}){where}; what this run wrote is removed")
            sys.exit(EXIT_IO)
        except typer.Abort:
            _err_line("interrupted")
            sys.exit(EXIT_INTERRUPTED)
        except (Exception, MemoryError) as exc:  # noqa: BLE001  (the last line of defence)
            if os.environ.get("CHUTECLI_DEBUG"):
                raise
            what = "out of memory" if isinstance(exc, MemoryError) else f"{type(exc).__name__}: {exc}"
            _err_line(f"internal error ({one_line(what)[:300]}); this is a defect of chutecli, please report it "
                      f"with the command line (CHUTECLI_DEBUG=1 shows the traceback)")
            sys.exit(EXIT_INTERNAL)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_OneLineErrors,
    no_args_is_help=True,
    add_completion=False,
    help="Steady frictional–collisional granular chute flow (Johnson, Nott & Jackson, JFM 210, 1990).",
)
out = Console()
err = Console(stderr=True)


def _err_line(message: str):
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)


def _version_callback(value: bool):
    if value:
        out.print(f"chutecli {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option("--version", callback=_version_callback, is_eager=True,
                                          help="Print the version and exit.")] = False,
):
    """Steady frictional–collisional granular chute flow (Johnson, Nott & Jackson, JFM 210, 1990)."""


def main(argv: Optional[list[str]] = None):
    """Console-script entry point."""
    from ..numerics.compiled import compile_in_background_when_cold

    compile_in_background_when_cold()  # a first run answers on the numpy path while the kernels compile
    app(args=argv)
