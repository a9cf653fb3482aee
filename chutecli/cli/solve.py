"""``chute solve``: one steady flow, or every state at a depth (--all) or with a feed (--mdot)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.table import Table

from ..workflows import steady as solve_case
from ..case import SOLVER_METHODS, START_STRATEGIES, CaseError
from ..errors import SolverError
from ._app import EXIT_NOT_CONVERGED, app, err, out
from ._common import (ERROR_LABELS, _bad, _fail, _first_run_hint, _grid_points, _load, _override, _percent,
                      _print_grid_errors, _stage, _target, _warn_grid_error, _with_flow, _writing)
from .options import CaseArg, DepthOpt, GridPointsOpt, SetOpt, ThetaOpt, out_opt, plot_opt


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
    grid_points: GridPointsOpt = None,
    out_dir: out_opt("<case-name>") = None,
    plot: plot_opt("Write profile.png.") = True,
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
                result = solve_case(case, start=start, grid_points=grid_points)
            except SolverError as exc:
                _fail(str(exc), EXIT_NOT_CONVERGED)
            except CaseError as exc:
                _fail(str(exc))
        result.to_files(target, plot=plot and case.output.plot)

    _print_solution(case, result.solution, target, wrote_plot=plot and case.output.plot, accuracy=result.accuracy)



def _solve_many(case, target: Path, grid_points, plot, mdot):
    """chute solve --all / --mdot: every state at this H/d, or with this feed."""
    from ..workflows import states as every_state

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
         sol.grid_note + (" (the paper's rule: every change below 0.01 %)"
                         if case.numerics.method == "picard" else "")),
    ]
    if accuracy is not None:
        if accuracy.available:
            value = ", ".join(f"{label} {_percent(accuracy.errors[q])}" for q, label in ERROR_LABELS.items())
            meaning = accuracy.meaning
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
