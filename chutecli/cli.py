"""The ``chute`` command line.  Commands parse, call the API, print and exit.

Exit codes: 0 success; 1 the solver did not converge (no result files are
written); 2 bad input (case file, ``--set``, options, data files).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from . import __version__
from .api import NOT_FOR_PICARD, SolverError, discretisation_error, solve as solve_case
from .case import START_STRATEGIES, CaseError, apply_overrides, default_case, load_case

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="Steady frictional–collisional granular chute flow (Johnson, Nott & Jackson, JFM 210, 1990).",
)
out = Console()
err = Console(stderr=True)

EXIT_NOT_CONVERGED = 1
EXIT_BAD_INPUT = 2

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
OutOpt = Annotated[Optional[Path], typer.Option("--out", help="Output folder. Default: ./chute-out/<case-name>/.",
                                                show_default=False)]


def _first_run_hint(progress: bool = False) -> str:
    """A note for status lines: numba compiles the kernels on a machine's first
    run (then loads them from its disk cache), up to a minute with nothing to
    show, which should not look like a hang.  Every update of the status
    carries it (the first update comes before the compiling starts); a
    progress bar's one-line description (``progress``) has it until the first
    item is done."""
    from .numerics import compiled

    if not compiled.wanted():
        return ""
    return " (first run: compiling, ≤ 1 min)" if progress else \
        "\n  (a first run on a machine compiles the kernels: up to a minute)"


def _fail(message: str, code: int = EXIT_BAD_INPUT):
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _load(case_path: Optional[Path], assignments: Optional[list[str]]):
    try:
        case = load_case(case_path) if case_path is not None else default_case()
        if assignments:
            case = apply_overrides(case, list(assignments))
    except CaseError as exc:
        _fail(str(exc))
    return case


def _check_target(target: Path):
    """Fail early (exit 2) when the output folder cannot be one."""
    if target.exists() and not target.is_dir():
        _fail(f"--out {target}: exists and is not a folder")
    return target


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
    from .output.files import staged_directory, to_json, write_atomic
    from .output.tables import profile_frame, summary_dict

    case = _with_flow(_load(case_path, list(set_ or []) + ([f"numerics.method={method}"] if method else [])),
                      theta, hd)
    if start is not None and start not in START_STRATEGIES:
        raise typer.BadParameter(f"must be one of {', '.join(START_STRATEGIES)}; got {start!r}",
                                 param_hint="--start")
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / case.name)
    if all_ or mdot is not None:
        if mdot is not None and not (np.isfinite(mdot) and mdot > 0):
            raise typer.BadParameter(f"must be a positive number; got {mdot!r}", param_hint="--mdot")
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
    with staged_directory(target) as stage:
        profile_frame(sol).to_csv(stage / "profile.csv", index=False, float_format="%.10g")
        write_atomic(stage / "summary.json", to_json(summary_dict(sol, case, accuracy)))
        if plot and case.output.plot:
            from .output.figures import plot_profile

            plot_profile(sol, stage / "profile.png", title=case.name)

    _print_solution(case, sol, target, wrote_plot=plot and case.output.plot, accuracy=accuracy)


def _solve_many(case, target: Path, grid_points, plot, mdot):
    """chute solve --all / --mdot: every state at this H/d, or with this feed."""
    from .output.files import staged_directory, to_json, write_atomic
    from .output.tables import profile_frame, summary_dict, states_frame
    from .sweep import states_at_depth, states_at_feed

    what = f"ṁ* = {mdot:g}" if mdot is not None else f"H/d = {case.flow.H_over_d:g}"
    hint = _first_run_hint()
    with err.status(f"tracing {case.name} at θ = {case.flow.theta_deg:g}° to find every state with {what} …"
                    f"{hint}") as st:
        note = lambda msg: st.update(msg + hint)  # noqa: E731
        if mdot is not None:
            states = states_at_feed(case, case.flow.theta_deg, mdot, grid_points=grid_points, progress=note)
        else:
            states = states_at_depth(case, case.flow.theta_deg, case.flow.H_over_d, grid_points=grid_points,
                                     progress=note)
    if not states:
        _fail(f"no steady solution with {what} at θ = {case.flow.theta_deg:g}° was found on the traced curves "
              f"(H/d range {case.sweep.H_over_d_min:g}–{case.sweep.H_over_d_max:g})", EXIT_NOT_CONVERGED)
    frame = states_frame(states)
    accuracy = [discretisation_error(case, s.solution, grid_points, traced=True) for s in states]
    with staged_directory(target) as stage:
        frame.to_csv(stage / "solutions.csv", index=False, float_format="%.10g")
        for k, state in enumerate(states, start=1):
            profile_frame(state.solution).to_csv(stage / f"profile-{k}.csv", index=False, float_format="%.10g")
            if plot:
                from .output.figures import plot_profile

                plot_profile(state.solution, stage / f"profile-{k}.png",
                             title=f"{case.name} #{k} (branch {state.branch}, "
                                   f"{'stable' if state.stable else 'unstable'})")
        write_atomic(stage / "summary.json", to_json({
            "case": case.name, "theta_deg": case.flow.theta_deg,
            "selected_by": {"mdot_star": mdot} if mdot is not None else {"H_over_d": case.flow.H_over_d},
            "solutions": [{**summary_dict(s.solution, case, a), "branch": s.branch, "curve": s.curve,
                           "stable": s.stable} for s, a in zip(states, accuracy)],
        }))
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
        ("converged", f"yes, residual {sol.residual_norm:.1e} in {sol.iterations} Newton steps", f"N = {sol.grid_points}"),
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
    return list(dict.fromkeys(thetas))  # a repeated inclination is computed once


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
):
    """Trace the ṁ*–m_T* curve at each inclination through its folds and report the jumps.

    Writes curves.csv, jumps.csv, sweep.json and curves.png; each inclination is
    also kept in inclinations/theta-<θ>/ as soon as it finishes, so an
    interrupted sweep can be continued with --resume.
    """
    from .output.sweep_files import fingerprint, load_inclination, write_combined, write_inclination

    case = _load(case_path, set_)
    thetas = _parse_thetas(theta, case)
    hd_range = _parse_hd_range(hd, case)
    n = int(grid_points or case.numerics.grid_points)
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / f"{case.name}-sweep")
    for th in thetas:
        _with_flow(case, th, hd_range[0])  # validates each θ like the file does

    results, todo = [], []
    for th in thetas:
        fp = fingerprint(case, th, hd_range, n, overshoot)
        done = load_inclination(target, th, fp) if resume else None
        (results.append(done) if done is not None else todo.append((th, fp)))
    if resume and results:
        err.print(f"resuming: {len(results)} of {len(thetas)} inclinations already finished in {target}",
                  highlight=False)
    try:
        results += _run_inclinations(case, todo, hd_range, n, overshoot, jobs, target, write_inclination)
    except KeyboardInterrupt:
        err.print(f"interrupted: finished inclinations are kept in {target}/inclinations; rerun with --resume",
                  highlight=False)
        raise typer.Exit(130)
    write_combined(case, results, target, hd_range, n, plot=plot and case.output.plot)
    _print_sweep(case, results, target, plot and case.output.plot)
    if compare_free_surface:
        _compare_free_surface(case, thetas, hd_range, n, overshoot, jobs, target, resume, plot)


def _compare_free_surface(case, thetas, hd_range, n, overshoot, jobs, target, resume, plot):
    from .output.figures import compare_curves_figure, save_figure
    from .output.sweep_files import fingerprint, load_inclination, write_combined, write_inclination

    other_name = "asymptotic" if case.model.free_surface == "force-balance" else "force-balance"
    sets = [f"model.free_surface={other_name}"]
    if other_name == "asymptotic":
        sets += ["model.kinetic_pressure=true", "model.f4=false"]  # the asymptote needs the full theory
    try:
        other = apply_overrides(case, sets)
    except CaseError as exc:
        _fail(str(exc))
    folder = target / f"compare-{other_name}"
    done, todo = [], []
    for th in thetas:
        fp = fingerprint(other, th, hd_range, n, overshoot)
        prev = load_inclination(folder, th, fp) if resume else None
        (done.append(prev) if prev is not None else todo.append((th, fp)))
    done += _run_inclinations(other, todo, hd_range, n, overshoot, jobs, folder, write_inclination)
    write_combined(other, done, folder, hd_range, n, plot=False)
    first = {r.theta_deg: r for r in load_all(target, case, thetas, hd_range, n, overshoot)}
    if plot and case.output.plot:
        fig = compare_curves_figure(list(first.values()), done,
                                    (f"free surface: {case.model.free_surface}", f"free surface: {other_name}"),
                                    title=f"{case.name}: free-surface conditions compared")
        save_figure(fig, target / "curves-compare.png")
    out.print(f"wrote {folder}/ and {target}/curves-compare.png", highlight=False)


def load_all(target, case, thetas, hd_range, n, overshoot):
    from .output.sweep_files import fingerprint, load_inclination

    return [r for r in (load_inclination(target, th, fingerprint(case, th, hd_range, n, overshoot))
                        for th in thetas) if r is not None]


def _run_inclinations(case, todo, hd_range, n, overshoot, jobs, target, write):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .sweep import sweep_inclination

    finished = []
    if not todo:
        return finished
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    first_run = _first_run_hint(progress=True)
    with Progress(*columns, console=err, transient=False) as bar:
        task = bar.add_task(f"sweep {case.name}: starting{first_run}", total=len(todo))
        if jobs == 1:
            for th, fp in todo:
                def note(msg, th=th):
                    bar.update(task, description=msg + ("" if finished else first_run))
                res = sweep_inclination(case, th, hd_range, n, overshoot, progress=note)
                write(res, target, fp)
                finished.append(res)
                bar.advance(task)
        else:
            from concurrent.futures import as_completed

            from .parallel import process_pool

            k = min(jobs, len(todo))
            with process_pool(k) as pool:
                futures = {pool.submit(sweep_inclination, case, th, hd_range, n, overshoot): (th, fp)
                           for th, fp in todo}
                bar.update(task, description=f"sweep {case.name}: starting {k} processes{first_run}")
                for fut in as_completed(futures):
                    bar.update(task, description=f"sweep {case.name} ({k} processes)")
                    th, fp = futures[fut]
                    res = fut.result()
                    write(res, target, fp)
                    finished.append(res)
                    bar.advance(task)
    return finished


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
    from .output.figures import plot_profiles
    from .output.files import staged_directory, to_json, write_atomic
    from .output.tables import profile_frame, summary_dict

    case = _with_flow(_load(case_path, set_), theta, None)
    try:
        depths = [float(v) for v in hd.split(",") if v.strip()]
    except ValueError:
        raise typer.BadParameter(f"expected comma-separated numbers, got {hd!r}", param_hint="--hd")
    if not depths or any(not (np.isfinite(a) and a > 0) for a in depths):
        raise typer.BadParameter(f"every H/d must be a positive number; got {hd!r}", param_hint="--hd")
    if start is not None and start not in START_STRATEGIES:
        raise typer.BadParameter(f"must be one of {', '.join(START_STRATEGIES)}; got {start!r}", param_hint="--start")
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / f"{case.name}-profiles")
    sols = []
    with err.status(f"solving {case.name} at {len(depths)} depths …{_first_run_hint()}"):
        for a in depths:
            try:
                sols.append(solve_case(case, H_over_d=a, start=start, grid_points=grid_points))
            except SolverError as exc:
                _fail(str(exc), EXIT_NOT_CONVERGED)
    accuracy = [discretisation_error(case, sol, grid_points) for sol in sols]
    with staged_directory(target) as stage:
        frames = []
        for sol in sols:
            f = profile_frame(sol)
            f.insert(0, "H_over_d", sol.H_over_d)
            frames.append(f)
        import pandas as pd

        pd.concat(frames, ignore_index=True).to_csv(stage / "profiles.csv", index=False, float_format="%.10g")
        write_atomic(stage / "summary.json",
                     to_json({"solutions": [summary_dict(s, case, a) for s, a in zip(sols, accuracy)]}))
        if case.output.plot:
            plot_profiles(sols, stage / "profiles.png",
                          title=f"{case.name}: θ = {case.flow.theta_deg:g}°, free surface: {case.model.free_surface}")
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
):
    """Compare measured (m_T*, ṁ*) points with the computed curves at their inclinations.

    For each point: ṁ* computed at its hold-up on the nearest stable branch,
    the scaled distance to that branch, ṁ* on every branch at that hold-up,
    and whether it lies in a hysteresis interval.  Metrics per θ, base and
    entry condition.  Writes comparison.csv, metrics.json and compare.png
    (profiles.csv and profiles.png with --profiles).
    """
    from .analysis.compare import compare_points, compare_profile, metrics
    from .analysis.curves import states_at_levels
    from .output.compare_files import write_compare

    case = _load(case_path, set_)
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / f"{case.name}-compare")
    ds = _read_data(data, case)
    prof = _read_data(profiles, case, profiles=True) if profiles is not None else None
    n = int(grid_points or case.numerics.grid_points)
    holdups = list(ds.frame["m_T_star"])
    if prof is not None and (prof.frame["key"] == "m_T_star").any():
        holdups += list(prof.frame["key_value"])
    hd_range = _data_hd_range(hd, case, holdups)
    _warn_bases(ds, case)
    err.print(ds.describe(), highlight=False, soft_wrap=True)
    thetas = ds.thetas
    results = _trace_for_data(case, thetas, hd_range, n, jobs)
    if all(r is None for r in results.values()):
        _fail(f"no computed curve could be traced at θ = {', '.join(f'{t:g}' for t in thetas)}° "
              f"(H/d {hd_range[0]:g}–{hd_range[1]:g}, N = {n}); nothing written", EXIT_NOT_CONVERGED)
    rows = compare_points(ds.frame, results, case.base.wall_friction_angle_deg)
    metric = metrics(rows)

    profile_results = None
    if prof is not None:
        profile_results = []
        groups = list(prof.frame.groupby(["theta_deg", "key", "key_value"], sort=True))
        name = {"m_T_star": "holdup", "mdot_star": "flow_rate"}
        with err.status("locating the computed states of the measured profiles …"):
            by_theta = {}
            for (th, key, value), _ in groups:
                by_theta.setdefault((th, key), []).append(value)
            located = {}
            for (th, key), values in by_theta.items():
                found = states_at_levels(case, th, name[key], values, hd_range, n)
                for v in values:
                    located[(th, key, v)] = found[v]
        for (th, key, value), g in groups:
            states = located[(th, key, value)]
            profile_results.append({"theta_deg": th, "key": key, "key_value": value, "measured": g,
                                    "states": states, "summary": compare_profile(g, states)})

    written = write_compare(target, case, ds, rows, metric, results, hd_range, n, plot=plot and case.output.plot,
                            profile_results=profile_results, profile_data=prof)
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
            text = (f"best branch {best[0]['branch']}: rms relative error of u {best[0]['rms_rel_error_u']:.3g}, "
                    f"{best[0]['fraction_within_error_u']:.0%} within error") if best else "no stable state found"
            out.print(f"profile θ = {pr['theta_deg']:g}°, {pr['key']} = {pr['key_value']:.4g}: "
                      f"{len(pr['states'])} stable state(s); {text}", highlight=False)
    out.print(f"wrote {target}/ ({', '.join(written)})", highlight=False)


def _trace_for_data(case, thetas, hd_range, n, jobs):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .analysis.curves import curves_for

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(f"tracing {case.name} at {len(thetas)} inclination(s){_first_run_hint(progress=True)}",
                            total=len(thetas))

        def note(th, done, total):
            bar.update(task, completed=done, description=f"traced θ = {th:g}°")
        return curves_for(case, thetas, hd_range, n, jobs=jobs, progress=note)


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
):
    """Fit uncertain parameters (φ′, e_w, Fr, α) to measured points by weighted least squares.

    Stage 1 evaluates the misfit on a coarse grid in the bounds (it has jumps
    where branches appear); stage 2 runs bounded least squares
    (scipy.optimize.least_squares) from the best points.  Reports the best
    values, 95 % intervals from the Jacobian, the misfit before and after.
    Writes fit.json, fit-points.csv, fitted-case.toml and fit.png.
    """
    from .analysis.fit import RESIDUALS, Fitter, overrides_for, parse_vary
    from .output.compare_files import write_fit

    case = _load(case_path, set_)
    if residual not in RESIDUALS:
        raise typer.BadParameter(f"must be one of {', '.join(RESIDUALS)}; got {residual!r}", param_hint="--residual")
    try:
        params = parse_vary(vary, bounds or ())
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--vary/--bounds")
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / f"{case.name}-fit")
    ds = _read_data(data, case)
    if len(ds.frame) <= len(params):
        _fail(f"{ds.path}: {len(ds.frame)} point(s) cannot determine {len(params)} parameter(s)")
    hd_range = _data_hd_range(hd, case, ds.frame["m_T_star"])
    _warn_bases(ds, case)
    err.print(ds.describe(), highlight=False, soft_wrap=True)
    with err.status(f"fitting {', '.join(p.name for p in params)} to {len(ds.frame)} points …"
                    f"{_first_run_hint()}") as st:
        with Fitter(case, ds.frame, params, hd_range, grid_points, jobs=jobs, residual=residual,
                    progress=lambda msg: st.update(f"fit: {msg}")) as fitter:
            result = fitter.run(grid=grid, starts=starts, max_nfev=max_evals)
            start_values = [p["start"] for p in result.parameters]
            best_values = [p["best"] for p in result.parameters]
            before, after = fitter.curves([start_values, best_values])
            rows_start, rows_best = fitter.rows(start_values), fitter.rows(best_values)
    if all(r is None for r in after.values()):
        _fail(f"no computed curve could be traced at the fitted values at θ = "
              f"{', '.join(f'{t:g}' for t in ds.thetas)}°; nothing written", EXIT_NOT_CONVERGED)
    try:
        fitted_case = apply_overrides(case, overrides_for(params, best_values), source="fit")
    except CaseError as exc:
        _fail(str(exc))
    settings = {"vary": [p.name for p in params], "grid": grid, "starts": starts, "max_evals": max_evals,
                "jobs": jobs, "residual": residual, "diff_step_unit_box": fitter.diff_step}
    written = write_fit(target, case, fitted_case, ds, result, rows_start, rows_best, before, after, hd_range,
                        grid_points, settings, plot=plot and case.output.plot)
    _synthetic_note(ds)
    table = Table(title=f"{case.name}: fit to {len(ds.frame)} points (N = {grid_points}, H/d "
                        f"{hd_range[0]:.3g}–{hd_range[1]:.3g})", title_justify="left")
    for col in ("parameter", "start", "fitted", "± std. error", "95 % interval", "bounds"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    for p in result.parameters:
        lo, hi = p["ci95"]
        table.add_row(f"{p['name']} ({p['symbol']})", f"{p['start']:.4g}", f"{p['best']:.4g}"
                      + (" (at bound)" if p["at_bound"] else ""),
                      f"{p['stderr_scaled']:.2g}", f"[{lo:.4g}, {hi:.4g}]", f"[{p['lo']:g}, {p['hi']:g}]")
    out.print(table)
    ms, mb = result.metrics_start["overall"], result.metrics_best["overall"]
    out.print(f"misfit χ²: {result.chi2_start:.4g} at the start → {result.chi2_best:.4g} fitted "
              f"({result.n_points} points, χ²/dof = {result.reduced_chi2:.3g}); rms relative error of ṁ* "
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
    out.print(f"wrote {target}/ ({', '.join(written)})", highlight=False)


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
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .analysis.curves import curves_for
    from .analysis.transient import (ENTRY_CONDITIONS, INITIAL_CONDITIONS, TransientError, front_summary,
                                     law_from_curves, settings_from_case, simulate)
    from .output.transient_files import write_transient

    case = _with_flow(_load(case_path, set_), theta, None)
    for name, value, allowed in (("--entry", entry, ENTRY_CONDITIONS), ("--initial", initial, INITIAL_CONDITIONS)):
        if value is not None and value not in allowed:
            _fail(f"{name}: must be one of {', '.join(allowed)}; got {value!r}")
    for name, value in (("--length", length), ("--duration", duration), ("--every", every), ("--cells", cells)):
        if value is not None and not (np.isfinite(value) and value > 0):
            _fail(f"{name}: must be a positive number; got {value!r}")
    if cells is not None and cells < 3:
        _fail(f"--cells: must be at least 3; got {cells}")
    try:
        settings = settings_from_case(case, length, duration, feed, entry, initial, cells, every)
    except ValueError as exc:
        _fail(f"--feed: {exc}" if feed is not None or "no feed" not in str(exc) else str(exc))
    snapshots = settings.duration / settings.output_interval + 1
    if snapshots * settings.cells > MAX_XT_VALUES:
        _fail(f"--every: {snapshots:.3g} snapshots of {settings.cells} cells would keep {snapshots * settings.cells:.3g} "
              f"hold-ups in memory and in xt.csv (at most {MAX_XT_VALUES:.0e}); give a larger --every")
    hd_range = _parse_hd_range(hd, case)
    n = int(grid_points or case.numerics.grid_points)
    th = case.flow.theta_deg
    target = _check_target(out_dir if out_dir is not None else Path(case.output.directory) / f"{case.name}-transient")
    with err.status(f"tracing the steady curves of {case.name} at θ = {th:g}° (H/d {hd_range[0]:g}–{hd_range[1]:g}, "
                    f"N = {n}) …{_first_run_hint()}"):
        traced = curves_for(case, [th], hd_range, n)[float(th)]
    if traced is None:
        _fail(f"no steady curve could be traced at θ = {th:g}° (H/d {hd_range[0]:g}–{hd_range[1]:g}, N = {n}); "
              f"nothing written", EXIT_NOT_CONVERGED)
    try:
        law = law_from_curves(traced.points, th)
        columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("t = {task.completed:.0f}"),
                   TimeElapsedColumn())
        with Progress(*columns, console=err, transient=True) as bar:
            task = bar.add_task(f"transient θ = {th:g}°, {settings.cells} cells", total=settings.duration)
            result = simulate(law, settings, progress=lambda t: bar.update(task, completed=t))
    except TransientError as exc:
        _fail(f"{exc}; nothing written", EXIT_NOT_CONVERGED)
    info = {"H_over_d_range": list(hd_range), "grid_points": n, "branches": traced.branches, "jumps": traced.jumps}
    written = write_transient(target, case, result, info, plot=plot and case.output.plot)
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


def main(argv: Optional[list[str]] = None):
    """Console-script entry point."""
    app(args=argv)


if __name__ == "__main__":
    main()
