"""What the commands share: loading a case, naming and opening the output folder, one-line failures,
progress lines, and the grid-error lines under a result."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from ..analysis.accuracy import NOT_FOR_PICARD
from ..case import GRID_POINTS_RANGE, H_OVER_D_RANGE, CaseError, apply_overrides, default_case, load_case
from ..errors import OutputError, one_line
from ._app import EXIT_BAD_INPUT, _err_line, err, out


def _first_run_hint(progress: bool = False) -> str:
    """A note for status lines: numba compiles the kernels on a machine's first
    run (then loads them from its disk cache), up to a minute with nothing to
    show, which should not look like a hang.  Every update of the status
    carries it (the first update comes before the compiling starts); a
    progress bar's one-line description (``progress``) has it until the first
    item is done.  Empty when the kernels are off or already in the cache."""
    from ..numerics import compiled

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
    from ..output.files import OutputFolder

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



def _override(case, option: str, assignment: str):
    """One ``section.key=value`` from a command-line option, its errors naming that option."""
    try:
        return apply_overrides(case, [assignment], source=option)
    except CaseError as exc:
        _fail(str(exc).replace(f"{option} {assignment.partition('=')[0]}", option, 1))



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
    from ..case import parse_theta_values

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


def _read_data(path: Path, case, profiles: bool = False):
    from ..data import DataError, read_curve_data, read_profile_data

    try:
        return read_profile_data(path) if profiles else read_curve_data(path, case)
    except DataError as exc:
        _fail(str(exc))


def _data_hd_range(text, case, holdups):
    from ..analysis.curves import hd_range_for

    return _parse_hd_range(text, case) if text is not None else hd_range_for(holdups, case)


def _warn_bases(data, case):
    bases = sorted(set(data.frame["base"].fillna("").astype(str)) - {""})
    if len(bases) > 1:
        err.print(f"note: {data.path} labels {len(bases)} bases ({', '.join(bases)}) but the case has one "
                  f"({case.base.name}); every point is compared with it (metrics are still given per label)",
                  highlight=False, soft_wrap=True)


def _synthetic_note(data):
    from ..output.compare_files import SYNTHETIC_LABEL, data_label

    label = data_label(data.frame)
    if label == "synthetic":
        out.print(f"[bold]{SYNTHETIC_LABEL}[/]", highlight=False)
    elif label:
        out.print("[bold]data partly SYNTHETIC[/] (rows with source = synthetic)", highlight=False)

