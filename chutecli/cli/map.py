"""``chute map``: fold loci of the ṁ*–m_T* curves continued in θ or a base/material parameter (issue 17)."""

from __future__ import annotations

from typing import Annotated, Optional

import numpy as np
import typer

from ..errors import ChuteError, SolverError
from ._app import EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, app, err, out
from ._common import _bad, _fail, _first_run_hint, _grid_points, _load, _override, _parse_hd_range, _stage, \
    _target, _writing
from .options import CaseArg, GridPointsOpt, SchedulerOpt, SetOpt, jobs_opt, out_opt, plot_opt


def _parse_pair(text: str, option: str):
    parts = text.split(":")
    try:
        lo, hi = (float(v) for v in parts)
    except ValueError:
        raise typer.BadParameter(f"expected MIN:MAX, e.g. 14:18; got {text!r}", param_hint=option)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise typer.BadParameter(f"need finite MIN < MAX; got {text!r}", param_hint=option)
    return lo, hi


@app.command("map")
def map_(
    case_path: CaseArg = None,
    theta: Annotated[Optional[str], typer.Option(
        "--theta", help="Inclination range MIN:MAX in degrees to continue the folds over; with --vary, the one "
                        "fixed inclination (default flow.theta_deg).", show_default=False)] = None,
    hd: Annotated[Optional[str], typer.Option(
        "--hd", help="H/d range MIN:MAX. Default: the case's [sweep] range (1:60).", show_default=False)] = None,
    vary: Annotated[Optional[str], typer.Option(
        "--vary", help="Continue in this parameter at fixed θ instead: specularity, e_w, Fr (dyn/cm²) or alpha.",
        show_default=False)] = None,
    range_: Annotated[Optional[str], typer.Option(
        "--range", help="Range MIN:MAX of the --vary parameter.", show_default=False)] = None,
    starts: Annotated[int, typer.Option(
        "--starts", min=1, max=50, help="Sweeps spread over the range whose folds are continued.")] = 3,
    check: Annotated[int, typer.Option(
        "--check", min=0, max=200, help="Ordinary sweeps across the range whose folds are compared with the "
                                        "map's (check.csv).")] = 0,
    regions: Annotated[int, typer.Option(
        "--regions", min=0, max=400, help="Values spread over the range (ends included) at which regions.csv "
                                          "counts the stable states: carried along the loci from the nearest "
                                          "sweep, swept where an event (cusp, locus end) is in the way.")] = 9,
    set_: SetOpt = None,
    grid_points: GridPointsOpt = None,
    jobs: jobs_opt("Sweeps and loci computed in parallel processes.") = 1,
    out_dir: out_opt("<case-name>-map") = None,
    plot: plot_opt("Write map.png.") = True,
    scheduler: SchedulerOpt = None,
):
    """Continue the folds of the ṁ*–m_T* curves in θ (or --vary a parameter): where hysteresis and jumps exist.

    Writes map.csv (every point of every fold locus), cusps.csv (where two folds meet and vanish),
    regions.csv (feed intervals with 0, 1, 2, … stable states at the swept values), map.json and map.png.
    """
    from ..workflows import map as map_workflow

    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    if vary is None:
        if range_ is not None:
            _bad("--range", "needs --vary (the parameter it is the range of)")
        if theta is None:
            _bad("--theta", "give the inclination range MIN:MAX, e.g. --theta 14:18")
        theta_arg, vary_range = _parse_pair(theta, "--theta"), None
        if not 0.0 < theta_arg[0] < theta_arg[1] < 90.0:
            _bad("--theta", f"the range must lie in (0, 90) degrees; got {theta!r}")
    else:
        from ..workflows import MAP_PARAMETERS

        if vary not in MAP_PARAMETERS[1:]:
            _bad("--vary", f"expected one of {', '.join(MAP_PARAMETERS[1:])}; got {vary!r}")
        if range_ is None:
            _bad("--range", f"give the range MIN:MAX of {vary}")
        vary_range = _parse_pair(range_, "--range")
        if theta is not None:
            try:
                theta_arg = float(theta)
            except ValueError:
                _bad("--theta", f"with --vary, one inclination in degrees; got {theta!r}")
        else:
            theta_arg = None
    H_over_d_range = _parse_hd_range(hd, case)
    n = int(_grid_points(grid_points) or case.numerics.grid_points)
    target, where = _target(out_dir, case, "-map")
    with _writing(target, where):
        with err.status(f"map {case.name} …{_first_run_hint()}") as st:
            def note(msg):
                st.update(str(msg))
                _stage(str(msg))
            try:
                result = map_workflow(case, theta_arg, H_over_d_range, vary=vary, vary_range=vary_range, starts=starts,
                                      check=check, regions=regions, grid_points=n, jobs=jobs, progress=note)
            except SolverError as exc:
                _fail(str(exc), EXIT_NOT_CONVERGED)
            except ChuteError as exc:  # bad arguments (ArgumentError), an unreachable scheduler
                _fail(str(exc))
            except KeyboardInterrupt:
                err.print("interrupted", highlight=False)
                raise typer.Exit(EXIT_INTERRUPTED)
        result.to_files(target, plot=plot and case.output.plot)
    _print_map(result, target, plot and case.output.plot)


def _print_map(result, target, wrote_plot):
    xname = "θ" if result.parameter == "theta" else result.parameter
    for row in result.loci_summary:
        out.print(f"locus {row['locus']}: {row['kind_at_start']} from {xname} = {row['start']:g} "
                  f"(H/d = {row['start_H_over_d']:.4g}), {row['points']} points, {row['cusps']} cusp(s); ends: "
                  f"{row['end_low']} / {row['end_high']}", highlight=False)
    for _, c in result.cusps.iterrows():
        q = c["theta_deg"] if result.parameter == "theta" else c["parameter_value"]
        out.print(f"cusp on locus {c['locus']} at {xname} = {q:.7g}, H/d = {c['H_over_d']:.7g}, "
                  f"ṁ* = {c['mdot_star']:.7g}: {c['meaning']}", highlight=False)
    if len(result.check):
        worst = result.check["relative_difference"].max()
        missing = int(result.check["relative_difference"].isna().sum())
        out.print(f"check: {len(result.check)} folds compared with ordinary sweeps, largest relative difference "
                  f"{worst:.2g}" + (f", {missing} without a counterpart" if missing else ""), highlight=False)
    out.print(f"wrote {target}/ (map.csv, cusps.csv, regions.csv, map.json{', map.png' if wrote_plot else ''}"
              f"{', check.csv' if len(result.check) else ''})", highlight=False)
