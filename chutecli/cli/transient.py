"""``chute transient``: the chute in time (feed steps, entry conditions, fronts), a kinematic wave."""

from __future__ import annotations

from typing import Annotated, Optional

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from ..errors import ChuteError, SolverError
from ._app import EXIT_NOT_CONVERGED, app, err, out
from ._common import _fail, _first_run_hint, _grid_points, _load, _parse_hd_range, _stage, _target, _with_flow, \
    _writing
from .options import CaseArg, SetOpt, ThetaOpt, grid_points_opt, out_opt, plot_opt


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
    grid_points: grid_points_opt("Grid points across the layer for the traced curves; overrides "
                                 "numerics.grid_points.") = None,
    set_: SetOpt = None,
    out_dir: out_opt("<case-name>-transient") = None,
    plot: plot_opt("Write xt.png and outflow.png.") = True,
):
    """Simulate the chute in time: feed steps, dense or loose entry, fronts moving along it.

    Mass balance ∂m_T*/∂t + ∂ṁ*/∂x = 0 with ṁ*(m_T*) from the steady curves traced at this θ.

    A kinematic wave: the layer is taken as fully developed everywhere.  Finite volumes, Godunov.

    Writes xt.csv, outflow.csv, fronts.csv, transient.json, xt.png and outflow.png.
    """
    from ..analysis.transient import ENTRY_CONDITIONS, INITIAL_CONDITIONS, front_summary, settings_from_case

    case = _with_flow(_load(case_path, set_), theta, None)
    for name, value, allowed in (("--entry", entry, ENTRY_CONDITIONS), ("--initial", initial, INITIAL_CONDITIONS)):
        if value is not None and value not in allowed:
            _fail(f"{name}: must be one of {', '.join(allowed)}; got {value!r}")
    from ..workflows import TRANSIENT_LIMITS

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
    H_over_d_range = _parse_hd_range(hd, case)
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    th = case.flow.theta_deg
    target, where = _target(out_dir, case, "-transient")
    with _writing(target, where):
        result, written = _transient_into(case, th, length, feed, entry, initial, duration, cells, every, H_over_d_range, n,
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


def _transient_into(case, th, length, feed, entry, initial, duration, cells, every, H_over_d_range, n, settings, target,
                    plot):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..workflows import transient as simulate_chute

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("t = {task.completed:.0f}"),
               TimeElapsedColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(f"tracing the steady curves of {case.name} at θ = {th:g}° (H/d {H_over_d_range[0]:g}–"
                            f"{H_over_d_range[1]:g}, N = {n}){_first_run_hint(progress=True)}", total=settings.duration)

        def note(msg):
            if getattr(msg, "done", None) is not None:
                bar.update(task, completed=msg.done)
            else:
                bar.update(task, description=str(msg))
                _stage(str(msg))
        try:
            result = simulate_chute(case, length=length, feed=feed, entry=entry, initial=initial, duration=duration,
                                    cells=cells, every=every, H_over_d_range=H_over_d_range, grid_points=n, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:  # e.g. a [transient] value of the case out of range
            _fail(str(exc))
    written = result.to_files(target, plot=plot and case.output.plot)
    return result.run, written
