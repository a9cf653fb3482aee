"""``chute compare``: measured (m_T*, ṁ*) points, and velocity profiles, against the computed curves."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.table import Table

from ..errors import ChuteError, SolverError
from ._app import EXIT_NOT_CONVERGED, app, err, out
from ._common import (_data_hd_range, _fail, _first_run_hint, _grid_points, _load, _override, _read_data, _stage,
                      _synthetic_note, _target, _warn_bases, _writing)
from .options import CaseArg, DataOpt, GridPointsOpt, HdRangeOpt, SchedulerOpt, SetOpt, jobs_opt, out_opt, plot_opt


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
    grid_points: GridPointsOpt = None,
    hd: HdRangeOpt = None,
    jobs: jobs_opt("Inclinations traced in parallel processes.") = 1,
    out_dir: out_opt("<case-name>-compare") = None,
    plot: plot_opt("Write compare.png (and profiles.png).") = True,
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
    measured = _read_data(data, case)
    prof = _read_data(profiles, case, profiles=True) if profiles is not None else None
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    holdups = list(measured.frame["m_T_star"])
    if prof is not None and (prof.frame["key"] == "m_T_star").any():
        holdups += list(prof.frame["key_value"])
    H_over_d_range = _data_hd_range(hd, case, holdups)
    with _writing(target, where):
        _warn_bases(measured, case)
        err.print(measured.describe(), highlight=False, soft_wrap=True)
        _compare_into(case, measured, prof, n, H_over_d_range, jobs, target, plot)


def _compare_into(case, measured, prof, n, H_over_d_range, jobs, target, plot):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..workflows import compare as compare_with

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        n_thetas = len(measured.thetas)
        task = bar.add_task(f"tracing {case.name} at {n_thetas} inclination(s){_first_run_hint(progress=True)}",
                            total=n_thetas)

        def note(msg):
            if getattr(msg, "done", None) is not None:
                bar.update(task, completed=msg.done, description=str(msg))
            _stage(str(msg))
        try:
            result = compare_with(case, measured, prof, H_over_d_range=H_over_d_range, grid_points=n, jobs=jobs, progress=note)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:
            _fail(str(exc))
    rows, metric, results = result.points, result.metrics, result.curves
    profile_results = list(result.profile_results) if prof is not None else None
    written = result.to_files(target, plot=plot and case.output.plot)
    _synthetic_note(measured)
    out.print(_metrics_table(f"{case.name}: data against computed curves (N = {n}, H/d {H_over_d_range[0]:.3g}–"
                             f"{H_over_d_range[1]:.3g})", metric))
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

