"""The ``chute`` command line.  Commands parse, call the API, print and exit.

Exit codes: 0 success; 1 the solver did not converge (no result files are
written); 2 bad input (case file, ``--set``, options, data files, an unusable
or busy output folder), always as one line and before any work; 74 the
results could not be written (disk full); 130 interrupted; 70 an internal error (a defect: one line, and the traceback with
``CHUTECLI_DEBUG=1``).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from concurrent.futures.process import BrokenProcessPool
from typer.core import TyperGroup

from ._version import __version__
from .analysis.accuracy import NOT_FOR_PICARD, discretisation_error
from .api import solve as solve_case
from .case import (GRID_POINTS_RANGE, H_OVER_D_RANGE, SOLVER_METHODS, START_STRATEGIES, CaseError, apply_overrides,
                   default_case, load_case)
from .errors import ChuteError, OutputError, SolverError, one_line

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

CaseArg = Annotated[
    Optional[Path],
    typer.Argument(
        help="Case file (TOML). Default: the bundled case jnj1990-smooth "
             "(glass beads on smooth aluminium, 16°, H/d = 20).",
        show_default=False,
    ),
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set", metavar="SECTION.KEY=VALUE",
        help="Override any case key, validated like the file, e.g. --set model.kinetic_pressure=false. "
             "Repeatable.",
        show_default=False,
    ),
]
ThetaOpt = Annotated[Optional[float], typer.Option("--theta", help="Inclination θ in degrees; overrides flow.theta_deg.",
                                                   show_default=False)]
DepthOpt = Annotated[Optional[float], typer.Option("--hd", help="Depth H/d in particle diameters; overrides flow.H_over_d.",
                                                   show_default=False)]
SchedulerOpt = Annotated[Optional[str], typer.Option(
    "--scheduler", metavar="ADDRESS",
    help="Run the work on a dask.distributed cluster (e.g. tcp://127.0.0.1:8786; start one with `dask scheduler` "
         "and `dask worker ADDRESS`). Default: [parallel] scheduler of the case, then $CHUTECLI_SCHEDULER, else "
         "local processes (--jobs).", show_default=False)]
OutOpt = Annotated[Optional[Path], typer.Option("--out", help="Output folder. Default: ./chute-out/<case-name>/.",
                                                show_default=False)]


def _first_run_hint(progress: bool = False) -> str:
    """A note for status lines: numba compiles the kernels on a machine's first
    run (then loads them from its disk cache), up to a minute with nothing to
    show, which should not look like a hang.  Every update of the status
    carries it (the first update comes before the compiling starts); a
    progress bar's one-line description (``progress``) has it until the first
    item is done.  Empty when the kernels are off or already in the cache."""
    from .numerics import compiled

    if not compiled.wanted() or compiled.cached():
        return ""
    return " (first run: compiling, ≤ 1 min)" if progress else \
        "\n  (a first run on a machine compiles the kernels: up to a minute)"


def _fail(message: str, code: int = EXIT_BAD_INPUT):
    _err_line(one_line(message))
    raise typer.Exit(code)


def _stage(message: str):
    """A progress line for a log: when stderr is not a terminal, rich draws no live bar or spinner."""
    if not err.is_terminal:
        err.print(message, highlight=False, soft_wrap=True)


def _bad(option: str, message: str):
    """A bad option value: one line naming the option, exit 2."""
    _fail(f"{option}: {message}")


def _load(case_path: Optional[Path], assignments: Optional[list[str]]):
    try:
        case = load_case(case_path) if case_path is not None else default_case()
        if assignments:
            case = apply_overrides(case, list(assignments))
    except CaseError as exc:
        _fail(str(exc))
    return case


def _target(out_dir: Optional[Path], case, suffix: str = "") -> tuple[Path, str]:
    """The output folder and how to name it in a message.

    The default ./<output.directory>/<name><suffix>/ cannot leave
    output.directory: a case name has no path separators and no leading dot.
    """
    if out_dir is not None:
        return out_dir, f"--out {out_dir}"
    return Path(case.output.directory) / f"{case.name}{suffix}", \
        f"output folder {Path(case.output.directory) / (case.name + suffix)} (output.directory of the case)"


@contextmanager
def _writing(target: Path, where: str):
    """Open the run's output folder (checked, locked; see output/files.py) around the work."""
    from .output.files import OutputFolder

    folder = OutputFolder(target, where)
    try:
        folder.__enter__()
    except OutputError as exc:
        _fail(str(exc))
    try:
        yield folder
    except BaseException as exc:
        folder.__exit__(type(exc), exc, exc.__traceback__)
        raise
    folder.__exit__(None, None, None)


def _grid_points(value: Optional[int], option: str = "--grid-points") -> Optional[int]:
    lo, hi = GRID_POINTS_RANGE
    if value is not None and not lo <= value <= hi:
        _bad(option, f"must be in [{lo}, {hi}] (beyond {hi} points round-off exceeds the default tolerance); "
                     f"got {value}")
    return value


def _with_flow(case, theta, hd):
    try:
        return case.with_flow(theta_deg=theta, H_over_d=hd)
    except CaseError as exc:
        _fail(str(exc))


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


@app.command()
def solve(
    case_path: CaseArg = None,
    theta: ThetaOpt = None,
    hd: DepthOpt = None,
    set_: SetOpt = None,
    start: Annotated[Optional[str], typer.Option(
        "--start", help="Which solution to converge to when several exist at this H/d: 'loose' (lowest mean "
                        "volume fraction found) or 'dense' (highest). Default: numerics.start of the case.",
        show_default=False)] = None,
    grid_points: Annotated[Optional[int], typer.Option(
        "--grid-points", "-n", min=3, help="Grid points across the layer; overrides numerics.grid_points.",
        show_default=False)] = None,
    out_dir: OutOpt = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Write profile.png.")] = True,
    method: Annotated[Optional[str], typer.Option(
        "--method", help="'newton' (banded Newton, the default) or 'picard' (the paper's under-relaxed "
                         "iteration, the baseline); overrides numerics.method.  --all and --mdot trace with "
                         "Newton continuation either way.", show_default=False)] = None,
    all_: Annotated[bool, typer.Option(
        "--all", help="Every solution at this H/d (traced curves at this θ plus the surface-temperature scan): "
                      "solutions.csv and a profile per solution.")] = False,
    mdot: Annotated[Optional[float], typer.Option(
        "--mdot", help="Every state carrying this feed rate ṁ*, with its H/d (the H/d option is not used).",
        show_default=False)] = None,
):
    """Solve one steady flow: profiles, hold-up m_T*, flow rate ṁ*.

    Writes profile.csv, summary.json and profile.png to the output folder and
    prints the headline numbers.  Several solutions can exist at one H/d; the
    one reached is reported with how it was started.  --all finds every
    solution at this H/d, --mdot every state with a given feed rate.  Each
    solution comes with an estimate of its grid error (Richardson against
    half the points), with a warning above 1 %.
    """
    from .output.solve_files import write_solution

    if method is not None and method not in SOLVER_METHODS:
        _bad("--method", f"must be one of {', '.join(SOLVER_METHODS)}; got {method!r}")
    if start is not None and start not in START_STRATEGIES:
        _bad("--start", f"must be one of {', '.join(START_STRATEGIES)}; got {start!r}")
    if mdot is not None and not (np.isfinite(mdot) and mdot > 0):
        _bad("--mdot", f"must be a positive number; got {mdot!r}")
    if mdot is not None and all_:
        _bad("--all", "give --all (every state at the H/d) or --mdot (every state with a feed), not both")
    _grid_points(grid_points)
    case = _with_flow(_load(case_path, set_), theta, hd)
    if method is not None:
        case = _override(case, "--method", f"numerics.method={method}")
    target, where = _target(out_dir, case)
    with _writing(target, where):
        if all_ or mdot is not None:
            _solve_many(case, target, grid_points, plot and case.output.plot, mdot)
            return
        with err.status(f"solving {case.name} at θ = {case.flow.theta_deg:g}°, H/d = {case.flow.H_over_d:g} …"
                        f"{_first_run_hint()}"):
            try:
                sol = solve_case(case, start=start, grid_points=grid_points)
            except SolverError as exc:
                _fail(str(exc), EXIT_NOT_CONVERGED)
            except CaseError as exc:
                _fail(str(exc))

        accuracy = discretisation_error(case, sol, grid_points)
        write_solution(target, sol, case, accuracy, plot=plot and case.output.plot)

    _print_solution(case, sol, target, wrote_plot=plot and case.output.plot, accuracy=accuracy)


def _override(case, option: str, assignment: str):
    """One ``section.key=value`` from a command-line option, its errors naming that option."""
    try:
        return apply_overrides(case, [assignment], source=option)
    except CaseError as exc:
        _fail(str(exc).replace(f"{option} {assignment.partition('=')[0]}", option, 1))


def _solve_many(case, target: Path, grid_points, plot, mdot):
    """chute solve --all / --mdot: every state at this H/d, or with this feed."""
    from .workflows import states as every_state

    what = f"ṁ* = {mdot:g}" if mdot is not None else f"H/d = {case.flow.H_over_d:g}"
    hint = _first_run_hint()
    with err.status(f"tracing {case.name} at θ = {case.flow.theta_deg:g}° to find every state with {what} …"
                    f"{hint}") as st:
        try:
            def note(msg):
                st.update(msg + hint)
                _stage(msg)
            result = every_state(case, flow_rate=mdot, grid_points=grid_points, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
    states, accuracy, frame = result.states, result.accuracy, result.table
    result.to_files(target, plot=plot)
    # The quantity that selects the states is the same in every row: it is in the title, not a
    # column, so that the table fits 80 columns without rich cutting its numbers.
    fixed = "ṁ*" if mdot is not None else "H/d"
    table = Table(title=f"{case.name}: every state with {what} at θ = {case.flow.theta_deg:g}°", title_justify="left",
                  caption="br.: branch number (branch in solutions.csv); stable: dṁ*/dm_T* > 0",
                  caption_justify="left")
    cols = [c for c in ("#", "br.", "H/d", "m_T*", "ṁ*", "u*_slip", "mean ν", "locked", "regime", "stable")
            if c != fixed]
    for col in cols:
        table.add_column(col, justify="left" if col in ("regime",) else "right")
    for k, row in enumerate(frame.itertuples(), start=1):
        cells = {"#": str(k), "br.": str(row.branch), "H/d": f"{row.H_over_d:.5g}", "m_T*": f"{row.m_T_star:.5g}",
                 "ṁ*": f"{row.mdot_star:.5g}", "u*_slip": f"{row.u_slip_star:.4g}", "mean ν": f"{row.nu_mean:.4f}",
                 "locked": f"{row.locked_fraction:.3f}", "regime": row.regime, "stable": "yes" if row.stable else "no"}
        table.add_row(*(cells[c] for c in cols))
    out.print(table)
    _print_grid_errors([f"#{k}" for k in range(1, len(states) + 1)], accuracy)
    for k, a in enumerate(accuracy, start=1):
        _warn_grid_error(a, f"state #{k}")
    out.print(f"wrote {target}/ (solutions.csv, summary.json, profile-1..{len(states)}.csv"
              f"{', .png' if plot else ''})", highlight=False)


#: Estimated relative grid error (of ṁ*, m_T*, u*_slip or T*(1)) above which `chute solve` and
#: `chute profiles` say to refine.
GRID_ERROR_WARN = 0.01


def _percent(x) -> str:
    """A relative error as a signed percentage, without exponents."""
    p = 100.0 * x
    if not np.isfinite(p):
        return "n/a"
    return f"{p:+.0f} %" if abs(p) >= 10 else f"{p:+#.2g} %"


#: How the table and the warnings name the quantities of a grid-error estimate.
ERROR_LABELS = {"mdot_star": "ṁ*", "m_T_star": "m_T*", "u_slip_star": "u*_slip", "T_star_top": "T*(1)"}


def _worst_grid_error(accuracy) -> str:
    """The largest estimated grid error, e.g. "T*(1) +0.33 %", or "n/a"."""
    worst = accuracy.worst()
    return "n/a" if worst is None else f"{ERROR_LABELS[worst[0]]} {_percent(worst[1])}"


def _print_grid_errors(names, accuracy) -> None:
    """One line under a table of several solutions: the largest estimated grid error of each.

    Under the table, not in it: one more column squeezes the numbers of an
    80-column terminal."""
    if all(a.reason == NOT_FOR_PICARD for a in accuracy):  # nothing to report, and that is documented
        return
    against = {a.coarse_grid_points for a in accuracy if a.available}
    richardson = f"Richardson against {against.pop()} points" if len(against) == 1 else "Richardson"
    out.print(f"grid error (est., the largest of m_T*, ṁ*, u*_slip and T*(1); {richardson}) "
              + "; ".join(f"{name}: {_worst_grid_error(a)}" for name, a in zip(names, accuracy)), highlight=False)


def _warn_grid_error(accuracy, which: str = "") -> None:
    """Warn when a grid-error estimate is above GRID_ERROR_WARN, or could not be made."""
    warning = f"[yellow]warning[/] ({which}):" if which else "[yellow]warning:[/]"
    worst = accuracy.worst()
    if worst is not None and abs(worst[1]) > GRID_ERROR_WARN:
        err.print(f"{warning} the estimated discretisation error of {ERROR_LABELS[worst[0]]} is "
                  f"{_percent(worst[1])} with -n {accuracy.grid_points}; refine the grid "
                  f"(-n {2 * accuracy.grid_points - 1} should give about a quarter of it).", highlight=False)
    elif not accuracy.available and accuracy.reason != NOT_FOR_PICARD:
        err.print(f"{warning} could not estimate the discretisation error: {accuracy.reason}; "
                  f"compare with -n {2 * accuracy.grid_points - 1}.", highlight=False)


def _print_solution(case, sol, target: Path, wrote_plot: bool, accuracy=None):
    table = Table(title=f"{case.name}: θ = {sol.theta_deg:g}°, H/d = {sol.H_over_d:g}", title_justify="left")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("meaning", style="dim")
    rows = [
        ("m_T*", f"{sol.holdup:.6g}", "hold-up m_T/(ρp d)"),
        ("ṁ*", f"{sol.flow_rate:.6g}", "flow rate ṁ/(ρp d √(g d))"),
        ("u*_slip", f"{sol.slip_velocity:.6g}", "slip velocity u(0)/√(g H sinθ)"),
        ("ν(0), ν(1)", f"{sol.nu_base:.4f}, {sol.nu_top:.4f}", "volume fraction at base and surface"),
        ("mean ν", f"{sol.nu_mean:.4f}", "depth-averaged volume fraction"),
        ("locked fraction", f"{sol.locked_fraction:.4f}", "share of the depth moving as a rigid block"),
        ("regime", sol.regime, ""),
        ("converged", f"yes, last relative change {sol.residual_norm:.1e} after {sol.iterations} Picard iterations"
         if case.numerics.method == "picard" else
         f"yes, residual {sol.residual_norm:.1e} in {sol.iterations} Newton steps",
         f"N = {sol.grid_points}" + (" (the paper's rule: every change below 0.01 %)"
                                     if case.numerics.method == "picard" else "")),
    ]
    if accuracy is not None:
        if accuracy.available:
            value = ", ".join(f"{label} {_percent(accuracy.errors[q])}" for q, label in ERROR_LABELS.items())
            meaning = f"Richardson, -n {accuracy.grid_points} against {accuracy.coarse_grid_points}"
        else:
            value, meaning = "not available", accuracy.reason
        rows.append(("grid error (est.)", value, meaning))
    for row in rows:
        table.add_row(*row)
    out.print(table)
    if accuracy is not None:
        _warn_grid_error(accuracy)
    others = sol.n_solutions_found - 1
    if sol.start in ("loose", "dense"):
        lowest = "lowest" if sol.start == "loose" else "highest"
        note = (f"start = {sol.start}: the scan over the surface temperature found {sol.n_solutions_found} "
                f"solution{'s' if sol.n_solutions_found != 1 else ''} at this H/d; this is the one with the "
                f"{lowest} mean ν.")
        if others > 0:
            other = "dense" if sol.start == "loose" else "loose"
            note += f" {others} other{'s' if others > 1 else ''} exist here (try --start {other})."
        else:
            note += " Other solutions may still exist here (ones the scan can miss lie close to a fold)."
        out.print(note, highlight=False)
    out.print(f"wrote {target}/ (profile.csv, summary.json{', profile.png' if wrote_plot else ''})",
              highlight=False)


def _parse_hd_range(text: Optional[str], case):
    if text is None:
        return case.sweep.H_over_d_min, case.sweep.H_over_d_max
    parts = text.split(":")
    try:
        lo, hi = (float(v) for v in parts)
    except ValueError:
        raise typer.BadParameter(f"expected MIN:MAX, e.g. 1:60; got {text!r}", param_hint="--hd")
    if not (0 < lo < hi) or not np.isfinite(hi):
        raise typer.BadParameter(f"need 0 < MIN < MAX; got {text!r}", param_hint="--hd")
    if hi > H_OVER_D_RANGE[1]:
        raise typer.BadParameter(f"H/d must be at most {H_OVER_D_RANGE[1]:g}; got {text!r}", param_hint="--hd")
    return lo, hi


def _parse_thetas(text: Optional[str], case):
    from .case import parse_theta_values

    if text is None:
        if not case.sweep.theta_deg:
            raise typer.BadParameter("no inclinations: give --theta or [sweep] theta_deg in the case file",
                                     param_hint="--theta")
        return list(dict.fromkeys(case.sweep.theta_deg))
    try:
        thetas = list(parse_theta_values(text))
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--theta")
    for th in thetas:
        if not 0.0 < th < 90.0:
            raise typer.BadParameter(f"every inclination must lie in (0, 90) degrees; got {th:g}",
                                     param_hint="--theta")
    thetas = list(dict.fromkeys(thetas))  # a repeated inclination is computed once
    if len(thetas) > MAX_SWEEP_INCLINATIONS:
        raise typer.BadParameter(f"at most {MAX_SWEEP_INCLINATIONS} inclinations in one sweep (each is a whole "
                                 f"trace); got {len(thetas)}", param_hint="--theta")
    return thetas


#: A sweep of more inclinations is a study (chute study), with rows written as they arrive.
MAX_SWEEP_INCLINATIONS = 200


@app.command()
def sweep(
    case_path: CaseArg = None,
    theta: Annotated[Optional[str], typer.Option(
        "--theta", help="Inclinations in degrees: START:STOP:STEP (STOP included when on the grid), a comma "
                        "list, or one value. Default: [sweep] theta_deg of the case.", show_default=False)] = None,
    hd: Annotated[Optional[str], typer.Option(
        "--hd", help="H/d range MIN:MAX in particle diameters. Default: the case's [sweep] range (1:60).",
        show_default=False)] = None,
    set_: SetOpt = None,
    grid_points: Annotated[Optional[int], typer.Option(
        "--grid-points", "-n", min=3, help="Grid points across the layer; overrides numerics.grid_points.",
        show_default=False)] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Inclinations computed in parallel processes.")] = 1,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Reuse inclinations already finished in the output folder (same case and options).")] = False,
    overshoot: Annotated[float, typer.Option(
        "--overshoot", min=1e-6, max=0.5,
        help="Relative feed overshoot past a threshold used for the jump front speed.")] = 0.01,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<case-name>-sweep/.", show_default=False)] = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Write curves.png.")] = True,
    compare_free_surface: Annotated[bool, typer.Option(
        "--compare-free-surface",
        help="Also sweep with the other free-surface condition (force-balance <-> asymptotic) and draw both "
             "in curves-compare.png; its files go to compare-<condition>/.")] = False,
    scheduler: SchedulerOpt = None,
):
    """Trace the ṁ*–m_T* curve at each inclination through its folds and report the jumps.

    Writes curves.csv, jumps.csv, sweep.json and curves.png; each inclination is
    also kept in inclinations/theta-<θ>/ as soon as it finishes, so an
    interrupted sweep can be continued with --resume.
    """
    from .output.sweep_files import write_combined

    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    thetas = _parse_thetas(theta, case)
    hd_range = _parse_hd_range(hd, case)
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    target, where = _target(out_dir, case, "-sweep")
    for th in thetas:
        _with_flow(case, th, hd_range[0])  # validates each θ like the file does
    other = _other_free_surface(case) if compare_free_surface else None

    with _writing(target, where) as folder:
        results = _sweep_into(folder, case, thetas, hd_range, n, overshoot, jobs, target, resume)
        write_combined(case, list(results.inclinations), target, hd_range, n, plot=plot and case.output.plot)
        _print_sweep(case, results.inclinations, target, plot and case.output.plot)
        if other is not None:
            _compare_free_surface(folder, case, other, results, thetas, hd_range, n, overshoot, jobs, target,
                                  resume, plot)


def _sweep_into(folder, case, thetas, hd_range, n, overshoot, jobs, target, resume):
    """Every inclination of a sweep, written to inclinations/ as each finishes (for --resume)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .output.sweep_files import inclination_folder
    from .workflows import sweep as sweep_cases

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    first_run = _first_run_hint(progress=True)
    try:
        with Progress(*columns, console=err, transient=False) as bar:
            task = bar.add_task(f"sweep {case.name}: starting{first_run}", total=len(thetas))

            def note(msg):
                done = getattr(msg, "done", None)
                if done is not None:
                    bar.update(task, total=msg.total, completed=done)
                    _stage(str(msg))
                bar.update(task, description=str(msg) + ("" if bar.tasks[0].completed else first_run))
                if msg.startswith("resuming"):
                    err.print(str(msg), highlight=False, soft_wrap=True)
            result = sweep_cases(case, thetas, hd_range, n, jobs=jobs, overshoot=overshoot, progress=note,
                                 checkpoint=target, resume=resume)
    except SolverError as exc:  # no curve at any inclination
        _fail(str(exc), EXIT_NOT_CONVERGED)
    except ChuteError as exc:  # a scheduler that cannot be reached
        _fail(str(exc))
    except KeyboardInterrupt:
        err.print(f"interrupted: finished inclinations are kept in {target}/inclinations; rerun with --resume",
                  highlight=False, soft_wrap=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    except BrokenProcessPool:
        _fail("a worker process died (killed, or out of memory); finished inclinations are kept: rerun with "
              "--resume", EXIT_WORKER)
    for th in result.theta_deg:
        folder.keep(inclination_folder(target, th))  # those reused by --resume are this run's too
    return result


def _other_free_surface(case):
    """The case with the other free-surface condition (for --compare-free-surface)."""
    other_name = "asymptotic" if case.model.free_surface == "force-balance" else "force-balance"
    sets = [f"model.free_surface={other_name}"]
    if other_name == "asymptotic":
        sets += ["model.kinetic_pressure=true", "model.f4=false"]  # the asymptote needs the full theory
    try:
        return apply_overrides(case, sets, source="--compare-free-surface")
    except CaseError as exc:
        _fail(str(exc))


def _compare_free_surface(folder, case, other, first, thetas, hd_range, n, overshoot, jobs, target, resume, plot):
    from .output.figures import compare_curves_figure, save_figure
    from .output.files import staged_directory
    from .output.sweep_files import write_combined

    sub = target / f"compare-{other.model.free_surface}"
    done = _sweep_into(folder, other, thetas, hd_range, n, overshoot, jobs, sub, resume).inclinations
    write_combined(other, list(done), sub, hd_range, n, plot=False)
    if plot and case.output.plot:
        fig = compare_curves_figure(list(first.inclinations), list(done),
                                    (f"free surface: {case.model.free_surface}",
                                     f"free surface: {other.model.free_surface}"),
                                    title=f"{case.name}: free-surface conditions compared")
        with staged_directory(target) as stage:
            save_figure(fig, stage / "curves-compare.png")
    out.print(f"wrote {sub}/ and {target}/curves-compare.png", highlight=False)


def _print_sweep(case, results, target, wrote_plot):
    table = Table(title=f"{case.name}: jumps between branches", title_justify="left")
    for col, just in (("θ", "right"), ("jump", "left"), ("ṁ*", "right"), ("m_T* from → to", "right"),
                      ("H/d from → to", "right"), ("depth ratio", "right"), ("front speed c", "right")):
        table.add_column(col, justify=just)
    for res in sorted(results, key=lambda r: r.theta_deg):
        for j in res.jumps:
            to_m = f"{j['m_T_star_to']:.4g}" if np.isfinite(j["m_T_star_to"]) else "none found"
            to_h = f"{j['H_over_d_to']:.4g}" if np.isfinite(j["H_over_d_to"]) else "—"
            ratio = f"{j['depth_ratio']:.3f}" if np.isfinite(j["depth_ratio"]) else "—"
            speed = f"{j['front_speed']:.3g}" if np.isfinite(j["front_speed"]) else "—"
            table.add_row(f"{res.theta_deg:g}°", j["kind"], f"{j['mdot_star']:.5g}",
                          f"{j['m_T_star_from']:.4g} → {to_m}", f"{j['H_over_d_from']:.4g} → {to_h}", ratio, speed)
    out.print(table)
    for res in sorted(results, key=lambda r: r.theta_deg):
        n_stable = sum(b["stable"] for b in res.branches)
        line = (f"θ = {res.theta_deg:g}°: {len(res.curves)} curve(s), {len(res.branches)} branch(es) "
                f"({n_stable} stable), {len(res.jumps)} jump(s)")
        if res.intervals:
            lo = min(a for a, _, _ in res.intervals)
            hi = max(b for _, b, _ in res.intervals)
            line += f"; several stable states for ṁ* in [{lo:.4g}, {hi:.4g}]"
        if res.gaps:
            line += "; no solution found for H/d in " + ", ".join(f"[{a:.3g}, {b:.3g}]" for a, b in res.gaps)
        ends = sorted({c["low_end"] for c in res.curves} | {c["high_end"] for c in res.curves})
        line += f"; tracer stops: {', '.join(ends)}"
        out.print(line, highlight=False)
    out.print("front speed c = Δṁ*/Δm_T* in units of √(g d) for a feed 1 % beyond the threshold (→ 0 at it); "
              "positive = down the chute.", highlight=False)
    out.print(f"wrote {target}/ (curves.csv, jumps.csv, sweep.json{', curves.png' if wrote_plot else ''}, "
              f"inclinations/)", highlight=False)


@app.command()
def profiles(
    case_path: CaseArg = None,
    theta: ThetaOpt = None,
    hd: Annotated[str, typer.Option("--hd", help="Depths H/d, comma separated, e.g. 5,12,30.")] = "5,12,30",
    set_: SetOpt = None,
    start: Annotated[Optional[str], typer.Option("--start", help="'loose' or 'dense' at each depth.",
                                                 show_default=False)] = None,
    grid_points: Annotated[Optional[int], typer.Option("--grid-points", "-n", min=3, show_default=False,
                                                       help="Grid points; overrides numerics.grid_points.")] = None,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<case-name>-profiles/.", show_default=False)] = None,
):
    """Profiles at several depths on one plot (like the paper's figure 19).

    Writes profiles.png, profiles.csv (all depths, a column H_over_d) and
    summary.json, with each depth's estimated grid error (as chute solve).
    """
    case = _with_flow(_load(case_path, set_), theta, None)
    try:
        depths = [float(v) for v in hd.split(",") if v.strip()]
    except ValueError:
        raise typer.BadParameter(f"expected comma-separated numbers, got {hd!r}", param_hint="--hd")
    if not depths or any(not (np.isfinite(a) and a > 0) for a in depths):
        raise typer.BadParameter(f"every H/d must be a positive number; got {hd!r}", param_hint="--hd")
    depths = list(dict.fromkeys(depths))  # a repeated depth is solved once
    for a in depths:
        _with_flow(case, None, a)  # the bounds of a file's H/d
    from .workflows import MAX_PROFILE_DEPTHS

    if len(depths) > MAX_PROFILE_DEPTHS:
        _bad("--hd", f"at most {MAX_PROFILE_DEPTHS} depths on one figure; got {len(depths)}")
    if start is not None and start not in START_STRATEGIES:
        raise typer.BadParameter(f"must be one of {', '.join(START_STRATEGIES)}; got {start!r}", param_hint="--start")
    _grid_points(grid_points)
    target, where = _target(out_dir, case, "-profiles")
    with _writing(target, where):
        _profiles_into(case, depths, start, grid_points, target)


def _profiles_into(case, depths, start, grid_points, target):
    from .workflows import profiles as profiles_of

    with err.status(f"solving {case.name} at {len(depths)} depths …{_first_run_hint()}") as st:
        def note(msg):
            st.update(msg)
            _stage(msg)
        try:
            result = profiles_of(case, hd=depths, start=start, grid_points=grid_points, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
    sols, accuracy = result.solutions, result.accuracy
    result.to_files(target, plot=case.output.plot)
    table = Table(title=f"{case.name}: profiles at θ = {case.flow.theta_deg:g}°", title_justify="left")
    for col in ("H/d", "m_T*", "ṁ*", "ν max", "dense part [d]", "90→10 % fall of ν [d]", "regime"):
        table.add_column(col, justify="left" if col == "regime" else "right")
    for sol in sols:
        table.add_row(f"{sol.H_over_d:g}", f"{sol.holdup:.4g}", f"{sol.flow_rate:.4g}", f"{sol.nu.max():.3f}",
                      f"{sol.dense_thickness_d:.2f}", f"{sol.surface_sharpness_d:.2f}", sol.regime)
    out.print(table)
    _print_grid_errors([f"H/d {sol.H_over_d:g}" for sol in sols], accuracy)
    for sol, a in zip(sols, accuracy):
        _warn_grid_error(a, f"H/d = {sol.H_over_d:g}")
    out.print(f"wrote {target}/ (profiles.csv, summary.json{', profiles.png' if case.output.plot else ''})",
              highlight=False)


# ---------------------------------------------------------------------------
# compare and fit: computed curves against measurements
# ---------------------------------------------------------------------------

DataOpt = Annotated[Path, typer.Option(
    "--data", help="Measurements, CSV with a header: theta_deg, m_T_star (or holdup_kg_m2), mdot_star (or "
                   "flow_rate_kg_m_s); optional m_T_star_err, mdot_star_err (default ±5 %), entry (dense/loose), "
                   "base, depth_over_d, source.", show_default=False)]
HdRangeOpt = Annotated[Optional[str], typer.Option(
    "--hd", help="H/d range MIN:MAX to trace. Default: from the data, [0.5 min m_T*, 2.5 max m_T*/0.3] clipped "
                 "to the case's sweep H/d range.", show_default=False)]


def _read_data(path: Path, case, profiles: bool = False):
    from .data import DataError, read_curve_data, read_profile_data

    try:
        return read_profile_data(path) if profiles else read_curve_data(path, case)
    except DataError as exc:
        _fail(str(exc))


def _data_hd_range(text, case, holdups):
    from .analysis.curves import hd_range_for

    return _parse_hd_range(text, case) if text is not None else hd_range_for(holdups, case)


def _warn_bases(data, case):
    bases = sorted(set(data.frame["base"].fillna("").astype(str)) - {""})
    if len(bases) > 1:
        err.print(f"note: {data.path} labels {len(bases)} bases ({', '.join(bases)}) but the case has one "
                  f"({case.base.name}); every point is compared with it (metrics are still given per label)",
                  highlight=False, soft_wrap=True)


def _synthetic_note(data):
    from .output.compare_files import SYNTHETIC_LABEL, data_label

    label = data_label(data.frame)
    if label == "synthetic":
        out.print(f"[bold]{SYNTHETIC_LABEL}[/]", highlight=False)
    elif label:
        out.print("[bold]data partly SYNTHETIC[/] (rows with source = synthetic)", highlight=False)


def _metrics_table(title, metric):
    table = Table(title=title, title_justify="left")
    for col in ("group", "pts", "pred", "none", "hyst", "rms ṁ*", "max ṁ*", "bias", "in err"):
        if col == "group":
            table.add_column(col, max_width=24, overflow="fold")
        else:
            table.add_column(col, justify="right", no_wrap=True)

    def fmt(v, spec=".3g"):
        return "—" if v is None or not np.isfinite(v) else format(v, spec)

    def row(name, m):
        table.add_row(name, str(m["n_points"]), str(m["n_predicted"]), str(m["n_no_prediction"] + m["n_no_curve"]),
                      str(m["n_in_multiplicity"]), fmt(m["rms_rel_error_mdot"]), fmt(m["max_rel_error_mdot"]),
                      fmt(m["bias_rel_mdot"], "+.3g"), fmt(m["fraction_within_error"], ".0%"))
    for th, m in metric["by_theta"].items():
        row(f"θ {th}°", m)
    for key, what in (("by_base", "base"), ("by_entry", "entry")):
        for label, m in metric[key].items():
            row(f"{what} {label}", m)
    row("all", metric["overall"])
    table.caption = ("pts: points; pred: with a computed ṁ* at their hold-up; none: no stable state there; hyst: in "
                     "a hysteresis interval; rms/max/bias: relative error of ṁ*; in err: scaled distance ≤ 1")
    return table


@app.command()
def compare(
    case_path: CaseArg = None,
    data: DataOpt = ...,
    profiles: Annotated[Optional[Path], typer.Option(
        "--profiles", help="Velocity profiles, CSV: theta_deg, m_T_star or mdot_star (which flow), y_over_d, "
                           "u_over_sqrt_gd, optional u_err (default ±10 %).", show_default=False)] = None,
    set_: SetOpt = None,
    grid_points: Annotated[Optional[int], typer.Option(
        "--grid-points", "-n", min=3, help="Grid points across the layer; overrides numerics.grid_points.",
        show_default=False)] = None,
    hd: HdRangeOpt = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Inclinations traced in parallel processes.")] = 1,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<case-name>-compare/.", show_default=False)] = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Write compare.png (and profiles.png).")] = True,
    scheduler: SchedulerOpt = None,
):
    """Compare measured (m_T*, ṁ*) points with the computed curves at their inclinations.

    For each point: ṁ* computed at its hold-up on the nearest stable branch,
    the scaled distance to that branch, ṁ* on every branch at that hold-up,
    and whether it lies in a hysteresis interval.  Metrics per θ, base and
    entry condition.  Writes comparison.csv, metrics.json and compare.png
    (profiles.csv and profiles.png with --profiles).
    """
    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    target, where = _target(out_dir, case, "-compare")
    ds = _read_data(data, case)
    prof = _read_data(profiles, case, profiles=True) if profiles is not None else None
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    holdups = list(ds.frame["m_T_star"])
    if prof is not None and (prof.frame["key"] == "m_T_star").any():
        holdups += list(prof.frame["key_value"])
    hd_range = _data_hd_range(hd, case, holdups)
    with _writing(target, where):
        _warn_bases(ds, case)
        err.print(ds.describe(), highlight=False, soft_wrap=True)
        _compare_into(case, ds, prof, n, hd_range, jobs, target, plot)


def _compare_into(case, ds, prof, n, hd_range, jobs, target, plot):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .workflows import compare as compare_with

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(f"tracing {case.name} at {len(ds.thetas)} inclination(s){_first_run_hint(progress=True)}",
                            total=len(ds.thetas))

        def note(msg):
            if getattr(msg, "done", None) is not None:
                bar.update(task, completed=msg.done, description=str(msg))
            _stage(str(msg))
        try:
            result = compare_with(case, ds, prof, hd_range=hd_range, grid_points=n, jobs=jobs, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:
            _fail(str(exc))
    rows, metric, results = result.points, result.metrics, result.curves
    profile_results = list(result.profile_results) if prof is not None else None
    written = result.to_files(target, plot=plot and case.output.plot)
    _synthetic_note(ds)
    out.print(_metrics_table(f"{case.name}: data against computed curves (N = {n}, H/d {hd_range[0]:.3g}–"
                             f"{hd_range[1]:.3g})", metric))
    missing = [t for t, r in results.items() if r is None]
    if missing:
        out.print(f"no computed curve at θ = {', '.join(f'{t:g}°' for t in missing)}: those points have no "
                  f"prediction and are not within error", highlight=False)
    below = rows["flag"].str.contains("theta<=delta").sum()
    if below:
        out.print(f"{below} point(s) at θ ≤ δ = {case.base.wall_friction_angle_deg:g}° (the base's wall friction "
                  f"angle): kept, flagged theta<=delta", highlight=False)
    if profile_results:
        for pr in profile_results:
            best = [s for s in pr["summary"] if s["best"]]
            if not pr["states"]:
                text = "no stable state found"
            elif best:
                text = (f"best branch {best[0]['branch']}: rms relative error of u "
                        f"{best[0]['rms_rel_error_u']:.3g}, {best[0]['fraction_within_error_u']:.0%} within error")
            else:
                text = "none could be compared with the measured velocities"
            out.print(f"profile θ = {pr['theta_deg']:g}°, {pr['key']} = {pr['key_value']:.4g}: "
                      f"{len(pr['states'])} stable state(s); {text}", highlight=False)
    out.print(f"wrote {target}/ ({', '.join(written)})", highlight=False)


@app.command()
def fit(
    case_path: CaseArg = None,
    data: DataOpt = ...,
    vary: Annotated[str, typer.Option(
        "--vary", help="Parameters to fit, comma separated: specularity (φ′), e_w (wall restitution), Fr (friction "
                       "multiplier of (2.18), log scale), alpha (anisotropy in f2).")] = "specularity,e_w",
    bounds: Annotated[Optional[list[str]], typer.Option(
        "--bounds", metavar="NAME=LO:HI", help="Narrower bounds than the physical limits (specularity 0.01:1, e_w "
                                               "0.05:1, Fr 0.001:100, alpha 0:10). Repeatable.",
        show_default=False)] = None,
    grid: Annotated[int, typer.Option("--grid", min=0, max=9, help="Coarse-grid points per parameter (stage 1; "
                                                                   "0: start from the case's values only).")] = 3,
    design: Annotated[int, typer.Option("--design", min=0, max=256, help="Space-filling (scrambled Sobol) points "
                                                                         "over the bounds added to stage 1.")] = 8,
    starts: Annotated[int, typer.Option("--starts", min=1, max=10, help="Local least-squares runs from the best "
                                                                        "points of stage 1.")] = 2,
    max_evals: Annotated[int, typer.Option("--max-evals", min=1, help="Misfit evaluations per local run "
                                                                      "(scipy's max_nfev).")] = 25,
    residual: Annotated[str, typer.Option(
        "--residual", help="Misfit of a point: 'distance' (signed distance to the nearest stable branch in units "
                           "of the error bars) or 'mdot' (ṁ* error at the measured hold-up over its effective "
                           "uncertainty).")] = "distance",
    set_: SetOpt = None,
    grid_points: Annotated[int, typer.Option("--grid-points", "-n", min=3, help="Grid points across the layer "
                                                                                "for every traced curve.")] = 41,
    hd: HdRangeOpt = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Parallel processes (inclinations and "
                                                                  "parameter sets).")] = 1,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<case-name>-fit/.", show_default=False)] = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Write fit.png.")] = True,
    scheduler: SchedulerOpt = None,
    strict: Annotated[bool, typer.Option("--strict", help="Exit 1 when the fit is flagged (p < 1e-3, no minimum, "
                                                          "an inconsistent Jacobian, a search failure); the files "
                                                          "are written either way.")] = False,
):
    """Fit uncertain parameters (φ′, e_w, Fr, α) to measured points by weighted least squares.

    Stage 1 evaluates the misfit on a coarse grid and a space-filling design
    in the bounds (it has jumps where branches appear); stage 2 runs bounded
    least squares (scipy.optimize.least_squares) from the best points in
    distinct basins.  Reports the best values, profile-likelihood and
    Jacobian 95 % intervals, the misfit before and after with its p-value,
    and warnings for a poor fit (p < 1e-3), no minimum or a search failure.
    Writes fit.json, fit-points.csv, fitted-case.toml and fit.png.
    """
    from .analysis.fit import RESIDUALS, parse_vary

    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    if residual not in RESIDUALS:
        raise typer.BadParameter(f"must be one of {', '.join(RESIDUALS)}; got {residual!r}", param_hint="--residual")
    try:
        params = parse_vary(vary, bounds or ())
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--vary/--bounds")
    _grid_points(grid_points)
    target, where = _target(out_dir, case, "-fit")
    ds = _read_data(data, case)
    if len(ds.frame) <= len(params):
        _fail(f"{ds.path}: {len(ds.frame)} point(s) cannot determine {len(params)} parameter(s)")
    hd_range = _data_hd_range(hd, case, ds.frame["m_T_star"])
    with _writing(target, where):
        _warn_bases(ds, case)
        err.print(ds.describe(), highlight=False, soft_wrap=True)
        flagged = _fit_into(case, ds, params, (vary, list(bounds or ())), hd_range, grid_points, jobs, residual, grid,
                            starts, max_evals, target, plot, design)
    if strict and flagged:
        raise typer.Exit(EXIT_NOT_CONVERGED)


def _fit_into(case, ds, params, vary_bounds, hd_range, grid_points, jobs, residual, grid, starts, max_evals, target,
              plot, design=8):
    from .workflows import fit as fit_to

    with err.status(f"fitting {', '.join(p.name for p in params)} to {len(ds.frame)} points …"
                    f"{_first_run_hint()}") as st:
        def note(msg):
            st.update(str(msg))
            _stage(str(msg))
        try:
            fitted = fit_to(case, ds, vary=vary_bounds[0], bounds=vary_bounds[1], grid=grid, starts=starts, max_evals=max_evals, residual=residual,
                            grid_points=grid_points, hd_range=hd_range, jobs=jobs, progress=note, design=design)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:
            _fail(str(exc))
    result = fitted.estimate
    written = fitted.to_files(target, plot=plot and case.output.plot)
    _synthetic_note(ds)
    table = Table(title=f"{case.name}: fit to {len(ds.frame)} points (N = {grid_points}, H/d "
                        f"{hd_range[0]:.3g}–{hd_range[1]:.3g})", title_justify="left")
    for col in ("parameter", "start", "fitted", "± std. error", "95 % interval", "Jacobian 95 %", "bounds"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    for p in result.parameters:
        lo, hi = p["ci95"]
        jl, jh = p.get("ci95_jacobian", p["ci95"])
        table.add_row(f"{p['name']} ({p['symbol']})", f"{p['start']:.4g}", f"{p['best']:.4g}"
                      + (" (at bound)" if p["at_bound"] else ""),
                      f"{p['stderr_scaled']:.2g}", f"[{lo:.4g}, {hi:.4g}]" + (" (profile)" if "ci95_profile" in p else ""),
                      f"[{jl:.4g}, {jh:.4g}]" + (" (differs)" if p.get("intervals_differ") else ""),
                      f"[{p['lo']:g}, {p['hi']:g}]")
    out.print(table)
    ms, mb = result.metrics_start["overall"], result.metrics_best["overall"]
    out.print(f"misfit χ²: {result.chi2_start:.4g} at the start → {result.chi2_best:.4g} fitted "
              f"({result.n_points} points, χ²/dof = {result.reduced_chi2:.3g}, p = {result.p_value:.3g}); rms "
              f"relative error of ṁ* "
              f"{ms['rms_rel_error_mdot']:.3g} → {mb['rms_rel_error_mdot']:.3g}; within error "
              f"{ms['fraction_within_error']:.0%} → {mb['fraction_within_error']:.0%}", highlight=False)
    corr = np.array(result.correlation, float)
    extra = ""
    if len(params) > 1 and np.all(np.isfinite(corr)):
        extra = "; correlations " + ", ".join(f"{params[i].name}–{params[j].name} {corr[i, j]:+.2f}"
                                              for i in range(len(params)) for j in range(i + 1, len(params)))
    out.print(f"intervals: {result.ci_scaling}; condition number of J (unit columns) "
              f"{result.condition_number:.3g}{extra}; {result.evaluations} parameter sets traced in "
              f"{result.seconds:.0f} s", highlight=False)
    for w in result.warnings:
        err.print(f"[bold red]warning:[/] {w}", soft_wrap=True)
    out.print(f"wrote {target}/ ({', '.join(written)})", highlight=False)
    return bool(result.warnings)


@app.command()
def study(
    study_path: Annotated[Path, typer.Argument(help="Study file (TOML): a case, inclinations, and [vary] values or "
                                                    "[[sets]] of parameters (see chutecli/studies.py).",
                                               show_default=False)],
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Tasks run in parallel local processes.")] = 1,
    scheduler: SchedulerOpt = None,
    resume: Annotated[bool, typer.Option("--resume", help="Keep the rows already written for the same study.")] = False,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<study-name>-study/.", show_default=False)] = None,
):
    """Trace every inclination of every parameter set; one row each in a Parquet dataset (rows/).

    Rows are written as they arrive, partitioned by inclination
    (rows/theta_deg=<θ>/set-<k>.parquet; pandas.read_parquet(out/'rows') reads
    them), with study.json beside them; --resume continues an interrupted study.
    """
    from .studies import load_study, run_study

    try:
        spec = load_study(study_path)
    except CaseError as exc:
        _fail(str(exc))
    if scheduler is not None:
        spec = dataclasses.replace(spec, case=_override(spec.case, "--scheduler", f"parallel.scheduler={scheduler}"))
    from .case import safe_name

    target = out_dir if out_dir is not None else Path(spec.case.output.directory) / f"{safe_name(study_path.stem)}-study"
    where = f"--out {out_dir}" if out_dir is not None else f"output folder {target}"
    total = len(spec.sets) * len(spec.theta_deg)
    with _writing(target, where) as folder:
        if resume and (target / "rows").exists():
            for part in (target / "rows").rglob("set-*.parquet"):  # the rows a resumed study reuses
                folder.keep(part.parent, names=(part.name,))
        with err.status(f"study {study_path.name}: {len(spec.sets)} parameter sets × {len(spec.theta_deg)} "
                        f"inclinations …{_first_run_hint()}") as st:
            def note(msg):
                st.update(msg)
                _stage(msg)
            try:
                counts = run_study(spec, target, jobs=jobs, resume=resume, progress=note)
            except ChuteError as exc:
                _fail(str(exc))
            except KeyboardInterrupt:
                err.print(f"interrupted: finished rows are kept in {target}/rows; rerun with --resume", highlight=False)
                raise typer.Exit(EXIT_INTERRUPTED)
    out.print(f"study {study_path.name}: {counts['computed']} rows computed, {counts['kept']} kept, of {total}; "
              f"wrote {target}/ (study.json, rows/ — pandas.read_parquet('{target}/rows'))", highlight=False)


# ---------------------------------------------------------------------------
# transient: feed changes, entry conditions and fronts along a chute
# ---------------------------------------------------------------------------

#: Most cell values (snapshots × cells) a transient run keeps for xt.csv: 5e7 doubles are 400 MB.
MAX_XT_VALUES = 5e7


@app.command()
def transient(
    case_path: CaseArg = None,
    theta: ThetaOpt = None,
    length: Annotated[Optional[float], typer.Option(
        "--length", help="Chute length in particle diameters d. Default: the case's transient.length "
                         "(or transient.length_m), else 2000.", show_default=False)] = None,
    feed: Annotated[Optional[str], typer.Option(
        "--feed", help="Feed steps 'TIME:FEED, ...', e.g. '0:5, 60:19, 200:12': ṁ* from each time (units "
                       "√(d/g)) on; the first time 0. Default: the case's transient.feed.", show_default=False)] = None,
    entry: Annotated[Optional[str], typer.Option(
        "--entry", help="'dense' (the highest-hold-up stable state with the feed enters, as through a gate) or "
                        "'loose' (the lowest, as falling from a hopper). Default: transient.entry, else dense.",
        show_default=False)] = None,
    initial: Annotated[Optional[str], typer.Option(
        "--initial", help="'empty' chute, or 'steady': the whole chute in the entry state of the first feed. "
                          "Default: transient.initial, else empty.", show_default=False)] = None,
    duration: Annotated[Optional[float], typer.Option(
        "--duration", help="Simulated time in units of √(d/g). Default: transient.duration (or duration_s), "
                           "else 10000.", show_default=False)] = None,
    cells: Annotated[Optional[int], typer.Option(
        "--cells", help="Finite-volume cells along the chute. Default: transient.cells, else 1000.",
        show_default=False)] = None,
    every: Annotated[Optional[float], typer.Option(
        "--every", help="Time between snapshots in xt.csv (outflow.csv: ten per snapshot), units √(d/g). "
                        "Default: duration/200.", show_default=False)] = None,
    hd: Annotated[Optional[str], typer.Option(
        "--hd", help="H/d range MIN:MAX of the traced steady curves (the flux law). Default: the case's [sweep] "
                     "range.", show_default=False)] = None,
    grid_points: Annotated[Optional[int], typer.Option(
        "--grid-points", "-n", min=3, help="Grid points across the layer for the traced curves; overrides "
                                           "numerics.grid_points.", show_default=False)] = None,
    set_: SetOpt = None,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", help="Output folder. Default: ./chute-out/<case-name>-transient/.", show_default=False)] = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Write xt.png and outflow.png.")] = True,
):
    """Simulate the chute in time: feed steps, dense or loose entry, fronts moving along it.

    Mass balance ∂m_T*/∂t + ∂ṁ*/∂x = 0 with ṁ*(m_T*) from the steady curves traced at this θ.

    A kinematic wave: the layer is taken as fully developed everywhere.  Finite volumes, Godunov.

    Writes xt.csv, outflow.csv, fronts.csv, transient.json, xt.png and outflow.png.
    """
    from .analysis.transient import ENTRY_CONDITIONS, INITIAL_CONDITIONS, front_summary, settings_from_case

    case = _with_flow(_load(case_path, set_), theta, None)
    for name, value, allowed in (("--entry", entry, ENTRY_CONDITIONS), ("--initial", initial, INITIAL_CONDITIONS)):
        if value is not None and value not in allowed:
            _fail(f"{name}: must be one of {', '.join(allowed)}; got {value!r}")
    from .workflows import TRANSIENT_LIMITS

    for name, value, key in (("--length", length, "length"), ("--duration", duration, "duration"),
                             ("--every", every, "duration"), ("--cells", cells, "cells")):
        lo, hi = TRANSIENT_LIMITS[key]
        if value is not None and not (np.isfinite(value) and lo <= value <= hi):
            _fail(f"{name}: must be in [{lo:g}, {hi:g}]; got {value!r}")
    try:
        settings = settings_from_case(case, length, duration, feed, entry, initial, cells, every)
    except ValueError as exc:
        _fail(f"--feed: {exc}" if feed is not None or "no feed" not in str(exc) else str(exc))
    snapshots = settings.duration / settings.output_interval + 1
    if snapshots * settings.cells > MAX_XT_VALUES:
        _fail(f"--every: {snapshots:.3g} snapshots of {settings.cells} cells would keep {snapshots * settings.cells:.3g} "
              f"hold-ups in memory and in xt.csv (at most {MAX_XT_VALUES:.0e}); give a larger --every")
    hd_range = _parse_hd_range(hd, case)
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    th = case.flow.theta_deg
    target, where = _target(out_dir, case, "-transient")
    with _writing(target, where):
        result, written = _transient_into(case, th, length, feed, entry, initial, duration, cells, every, hd_range, n,
                                          settings, target, plot)
    for note in result.notes:
        err.print(f"[yellow]warning:[/] {escape(note)}", highlight=False)
    final = result.final_state()
    table = Table(title=f"{case.name}: fronts at θ = {th:g}° ({settings.entry} entry, initially {settings.initial})",
                  title_justify="left", caption="speed (first to last seen) in √(g d), + down the chute; RH: median "
                                                "Δṁ*/Δm_T* of the states either side; states at mid-life", caption_justify="left")
    for col in ("front", "first seen t, x", "last seen t, x", "speed", "RH", "m_T* left → right", "branches"):
        table.add_column(col, justify="right")
    for f in front_summary(result.fronts):
        table.add_row(str(f["front"]), f"{f['t_first']:.5g}, {f['x_first']:.4g}", f"{f['t_last']:.5g}, {f['x_last']:.4g}",
                      f"{f['mean_speed']:.3g}", f"{f['speed_rh']:.3g}",
                      f"{f['m_T_star_left']:.4g} → {f['m_T_star_right']:.4g}", f"{f['branch_left']} → {f['branch_right']}")
    out.print(table)
    if final is not None:
        out.print(f"at t = {settings.duration:g}: the whole chute on branch {final['branch']}, m_T* = "
                  f"{final['m_T_star']:.5g}, ṁ* = {final['mdot_star']:.5g}"
                  f"{'' if result.steady_at_end() else ' (still changing)'}", highlight=False)
    else:
        out.print(f"at t = {settings.duration:g}: the chute is not in one uniform state (see xt.csv); outflow "
                  f"ṁ* = {result.outflow['mdot_out'][-1]:.5g}", highlight=False)
    out.print(f"mass balance: relative error {result.mass_error:.1e} over {result.steps} steps "
              f"({result.seconds:.2f} s)", highlight=False)
    out.print(f"wrote {target}/ ({', '.join(written)})", highlight=False)


def _transient_into(case, th, length, feed, entry, initial, duration, cells, every, hd_range, n, settings, target,
                    plot):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .workflows import transient as simulate_chute

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("t = {task.completed:.0f}"),
               TimeElapsedColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(f"tracing the steady curves of {case.name} at θ = {th:g}° (H/d {hd_range[0]:g}–"
                            f"{hd_range[1]:g}, N = {n}){_first_run_hint(progress=True)}", total=settings.duration)

        def note(msg):
            if getattr(msg, "done", None) is not None:
                bar.update(task, completed=msg.done)
            else:
                bar.update(task, description=str(msg))
                _stage(str(msg))
        try:
            result = simulate_chute(case, length=length, feed=feed, entry=entry, initial=initial, duration=duration,
                                    cells=cells, every=every, hd_range=hd_range, grid_points=n, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:  # e.g. a [transient] value of the case out of range
            _fail(str(exc))
    written = result.to_files(target, plot=plot and case.output.plot)
    return result.run, written


def main(argv: Optional[list[str]] = None):
    """Console-script entry point."""
    app(args=argv)


if __name__ == "__main__":
    main()
