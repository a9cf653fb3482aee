"""``chute fit``: uncertain parameters fitted to measured points by weighted least squares."""

from __future__ import annotations

from typing import Annotated, Optional

import numpy as np
import typer
from rich.table import Table

from ..errors import ChuteError, SolverError
from ._app import EXIT_NOT_CONVERGED, app, err, out
from ._common import (_data_hd_range, _fail, _first_run_hint, _grid_points, _load, _override, _read_data, _stage,
                      _synthetic_note, _target, _warn_bases, _writing)
from .options import CaseArg, DataOpt, HdRangeOpt, SchedulerOpt, SetOpt, grid_points_opt, jobs_opt, out_opt, plot_opt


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
    grid_points: grid_points_opt("Grid points across the layer for every traced curve.", optional=False) = 41,
    hd: HdRangeOpt = None,
    jobs: jobs_opt("Parallel processes (inclinations and parameter sets).") = 1,
    out_dir: out_opt("<case-name>-fit") = None,
    plot: plot_opt("Write fit.png.") = True,
    scheduler: SchedulerOpt = None,
    derivatives: Annotated[str, typer.Option(
        "--derivatives", help="How the local runs differentiate the misfit: 'branch' (along each point's nearest "
                              "stable branch, with every traced set: no extra sets) or 'differences' (finite "
                              "differences: two more parameter sets per step).")] = "branch",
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
    from ..analysis.fit import DERIVATIVES, RESIDUALS, parse_vary

    case = _load(case_path, set_)
    if scheduler is not None:
        case = _override(case, "--scheduler", f"parallel.scheduler={scheduler}")
    if residual not in RESIDUALS:
        raise typer.BadParameter(f"must be one of {', '.join(RESIDUALS)}; got {residual!r}", param_hint="--residual")
    if derivatives not in DERIVATIVES:
        raise typer.BadParameter(f"must be one of {', '.join(DERIVATIVES)}; got {derivatives!r}",
                                 param_hint="--derivatives")
    try:
        params = parse_vary(vary, bounds or ())
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--vary/--bounds")
    _grid_points(grid_points)
    target, where = _target(out_dir, case, "-fit")
    measured = _read_data(data, case)
    if len(measured.frame) <= len(params):
        _fail(f"{measured.path}: {len(measured.frame)} point(s) cannot determine {len(params)} parameter(s)")
    H_over_d_range = _data_hd_range(hd, case, measured.frame["m_T_star"])
    with _writing(target, where):
        _warn_bases(measured, case)
        err.print(measured.describe(), highlight=False, soft_wrap=True)
        flagged = _fit_into(case, measured, params, (vary, list(bounds or ())), H_over_d_range, grid_points, jobs, residual, grid,
                            starts, max_evals, target, plot, design, derivatives)
    if strict and flagged:
        raise typer.Exit(EXIT_NOT_CONVERGED)


def _fit_into(case, measured, params, vary_bounds, H_over_d_range, grid_points, jobs, residual, grid, starts, max_evals, target,
              plot, design=8, derivatives="branch"):
    from ..workflows import fit as fit_to

    with err.status(f"fitting {', '.join(p.name for p in params)} to {len(measured.frame)} points …"
                    f"{_first_run_hint()}") as st:
        def note(msg):
            st.update(str(msg))
            _stage(str(msg))
        try:
            fitted = fit_to(case, measured, vary=vary_bounds[0], bounds=vary_bounds[1], grid=grid, starts=starts, max_evals=max_evals, residual=residual,
                            grid_points=grid_points, H_over_d_range=H_over_d_range, jobs=jobs, progress=note,
                            design=design, derivatives=derivatives)
        except SolverError as exc:
            _fail(str(exc), EXIT_NOT_CONVERGED)
        except ChuteError as exc:
            _fail(str(exc))
    result = fitted.estimate
    written = fitted.to_files(target, plot=plot and case.output.plot)
    _synthetic_note(measured)
    table = Table(title=f"{case.name}: fit to {len(measured.frame)} points (N = {grid_points}, H/d "
                        f"{H_over_d_range[0]:.3g}–{H_over_d_range[1]:.3g})", title_justify="left")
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
