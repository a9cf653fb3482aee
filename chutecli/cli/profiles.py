"""``chute profiles``: the profiles at several depths, on one figure."""

from __future__ import annotations

from typing import Annotated, Optional

import numpy as np
import typer
from rich.table import Table

from ..case import START_STRATEGIES
from ..errors import SolverError
from ._app import EXIT_NOT_CONVERGED, app, err, out
from ._common import (_bad, _fail, _first_run_hint, _grid_points, _load, _print_grid_errors, _stage, _target,
                      _warn_grid_error, _with_flow, _writing)
from .options import CaseArg, SetOpt, ThetaOpt, grid_points_opt, out_opt


@app.command()
def profiles(
    case_path: CaseArg = None,
    theta: ThetaOpt = None,
    hd: Annotated[str, typer.Option("--hd", help="Depths H/d, comma separated, e.g. 5,12,30.")] = "5,12,30",
    set_: SetOpt = None,
    start: Annotated[Optional[str], typer.Option("--start", help="'loose' or 'dense' at each depth.",
                                                 show_default=False)] = None,
    grid_points: grid_points_opt("Grid points; overrides numerics.grid_points.") = None,
    out_dir: out_opt("<case-name>-profiles") = None,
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
    from ..workflows import MAX_PROFILE_DEPTHS

    if len(depths) > MAX_PROFILE_DEPTHS:
        _bad("--hd", f"at most {MAX_PROFILE_DEPTHS} depths on one figure; got {len(depths)}")
    if start is not None and start not in START_STRATEGIES:
        raise typer.BadParameter(f"must be one of {', '.join(START_STRATEGIES)}; got {start!r}", param_hint="--start")
    _grid_points(grid_points)
    target, where = _target(out_dir, case, "-profiles")
    with _writing(target, where):
        _profiles_into(case, depths, start, grid_points, target)


def _profiles_into(case, depths, start, grid_points, target):
    from ..workflows import profiles as profiles_of

    with err.status(f"solving {case.name} at {len(depths)} depths …{_first_run_hint()}") as st:
        def note(msg):
            st.update(msg)
            _stage(msg)
        try:
            result = profiles_of(case, H_over_d=depths, start=start, grid_points=grid_points, progress=note)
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

