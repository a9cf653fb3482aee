"""``chute sweep``: the ṁ*–m_T* curves of each inclination, their branches and the jumps between them."""

from __future__ import annotations

from concurrent.futures.process import BrokenProcessPool
from typing import Annotated, Optional

import numpy as np
import typer
from rich.table import Table

from ..case import FREE_SURFACE_CONDITIONS, CaseError, with_free_surface
from ..errors import ChuteError, SolverError
from ._app import EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_WORKER, app, err, out
from ._common import _fail, _first_run_hint, _grid_points, _load, _override, _parse_hd_range, _parse_thetas, \
    _stage, _target, _with_flow, _writing
from .options import CaseArg, GridPointsOpt, SchedulerOpt, SetOpt, jobs_opt, out_opt, plot_opt, resume_opt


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
    grid_points: GridPointsOpt = None,
    jobs: jobs_opt("Inclinations computed in parallel processes.") = 1,
    resume: resume_opt("Reuse inclinations already finished in the output folder (same case and options).") = False,
    overshoot: Annotated[float, typer.Option(
        "--overshoot", min=1e-6, max=0.5,
        help="Relative feed overshoot past a threshold used for the jump front speed.")] = 0.01,
    out_dir: out_opt("<case-name>-sweep") = None,
    plot: plot_opt("Write curves.png.") = True,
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
    from ..workflows import free_surface_comparison_folder, write_free_surface_comparison

    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    thetas = _parse_thetas(theta, case)
    H_over_d_range = _parse_hd_range(hd, case)
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    target, where = _target(out_dir, case, "-sweep")
    for th in thetas:
        _with_flow(case, th, H_over_d_range[0])  # validates each θ like the file does
    other = _other_free_surface(case) if compare_free_surface else None
    plot = plot and case.output.plot

    with _writing(target, where) as folder:
        results = _sweep_into(folder, case, thetas, H_over_d_range, n, overshoot, jobs, target, resume)
        results.to_files(target, plot=plot, inclinations=False)  # the inclinations are written as they finish
        _print_sweep(case, results.inclinations, target, plot)
        if other is not None:
            sub = free_surface_comparison_folder(target, other)
            second = _sweep_into(folder, other, thetas, H_over_d_range, n, overshoot, jobs, sub, resume)
            write_free_surface_comparison(results, second, target, plot=plot)
            out.print(f"wrote {sub}/ and {target}/curves-compare.png", highlight=False)


def _sweep_into(folder, case, thetas, H_over_d_range, n, overshoot, jobs, target, resume):
    """Every inclination of a sweep, written to inclinations/ as each finishes (for --resume)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..output.sweep_files import inclination_folder
    from ..workflows import sweep as sweep_cases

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
            result = sweep_cases(case, thetas, H_over_d_range, n, jobs=jobs, overshoot=overshoot, progress=note,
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
    other = next(name for name in FREE_SURFACE_CONDITIONS if name != case.model.free_surface)
    try:
        return with_free_surface(case, other, source="--compare-free-surface")
    except CaseError as exc:
        _fail(str(exc))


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
    out.print(_accuracy_line(results), highlight=False)
    out.print(f"wrote {target}/ (curves.csv, jumps.csv, sweep.json{', curves.png' if wrote_plot else ''}, "
              f"inclinations/)", highlight=False)


def _accuracy_line(results) -> str:
    """What the sweep's numbers are: Richardson-extrapolated (numerics.richardson) or one grid's."""
    acc = [r.accuracy for r in results if r.accuracy is not None]
    if not acc:
        n = results[0].grid_points if results else "N"
        return (f"accuracy: every number is the trace grid's own (N = {n}, numerics.richardson = false): "
                f"~0.2 % off, ~2 % on thick blocks")
    grids = acc[0]["grid_points"]
    counts = {k: sum(a.get(k, 0) for a in acc) for k in ("points", "points_extrapolated", "events",
                                                         "events_extrapolated", "jumps", "jumps_extrapolated",
                                                         "points_third_grid", "events_third_grid", "jumps_third_grid")}
    line = (f"accuracy: curve points, folds/extrema and jumps Richardson-extrapolated from N = {grids[1]} and "
            f"{grids[2]} (order checked against {grids[0]}): {counts['points_extrapolated']} of {counts['points']} "
            f"points, {counts['events_extrapolated']} of {counts['events']} events, {counts['jumps_extrapolated']} "
            f"of {counts['jumps']} jumps")
    third = [counts[f"{k}_third_grid"] for k in ("points", "events", "jumps")]
    if any(third):
        line += (f"; {third[0]} points, {third[1]} events, {third[2]} jumps also on N = "
                 f"{acc[0]['third_grid_points']} (Romberg; the grids column)")
    missed = sum(len(a["not_extrapolated"]) for a in acc)
    if missed:
        line += "; the rest are not extrapolated (extrapolated = False in the CSVs; why: sweep.json accuracy)"
    return line
