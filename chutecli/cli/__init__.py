"""The ``chute`` command line.  Commands parse, call the API, print and exit.

Exit codes: 0 success; 1 the solver did not converge (no result files are
written); 2 bad input (case file, ``--set``, options, data files, an unusable
or busy output folder), always as one line and before any work; 74 the
results could not be written (disk full); 130 interrupted; 70 an internal error (a defect: one line, and the traceback with
``CHUTECLI_DEBUG=1``); 75 a worker process died.

Layout: :mod:`._app` holds the one Typer ``app``, the mapping of errors to
exit codes and the console streams; :mod:`.options` the options shared by
several commands; :mod:`._common` loading a case, the output folder, one-line
failures and progress lines; one module per command (``solve``, ``sweep``,
``profiles``, ``compare``, ``fit``, ``study``, ``transient``, ``map``).

Adding a command ``chute NAME``:

1. Write the computation as a function in :mod:`chutecli.workflows` returning a
   frozen result with ``to_files(folder)`` (the command must not compute,
   apply model rules or write files itself).
2. Add ``chutecli/cli/NAME.py`` with ``@app.command()`` on a function ``NAME``
   (``from ._app import app``), its options taken from :mod:`.options`
   (``CaseArg``, ``SetOpt``, ``GridPointsOpt``, ``jobs_opt(help)``, ``out_opt("<case-name>-NAME")``,
   ``plot_opt(help)``, ...), a new one declared there if a second command may use it.
   Use ``_common._load``, ``_target`` and ``_writing`` for the case and the output folder, ``_fail``
   for a one-line error with its exit code.
3. Import the module below (the order is the order of ``chute --help``).
4. Add a test in tests/test_cli*.py through :data:`app` (tests/cli_support.py).

Tests that stub a computation patch it where the command module uses it,
e.g. ``monkeypatch.setattr("chutecli.cli.solve.solve_case", ...)``.
"""

from __future__ import annotations

# Each module registers its command on app; this order is the order of `chute --help`.
from . import solve  # noqa: F401  isort: skip
from . import sweep  # noqa: F401  isort: skip
from . import profiles  # noqa: F401  isort: skip
from . import compare  # noqa: F401  isort: skip
from . import fit  # noqa: F401  isort: skip
from . import study  # noqa: F401  isort: skip
from . import transient  # noqa: F401  isort: skip
from . import map  # noqa: F401  isort: skip
from ._app import (EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_IO, EXIT_NOT_CONVERGED, EXIT_WORKER, app,
                   main)
from ._common import GRID_ERROR_WARN, _first_run_hint  # noqa: F401  (tests call chutecli.cli._first_run_hint)

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_IO", "EXIT_NOT_CONVERGED", "EXIT_WORKER",
           "GRID_ERROR_WARN", "app", "main"]
