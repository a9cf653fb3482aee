"""``chute fit``: the model's parameters fitted to measured curves (:func:`fit`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..api import checked_arguments
from ..case import Case
from ..errors import ArgumentError, SolverError
from ._common import _FormerNames, _data, _data_hd_range, _frame, _positive_int, _renamed, _reporter, _scheduler


# ---------------------------------------------------------------------------
# chute fit
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FitResult(_FormerNames):
    """A weighted least-squares fit of uncertain parameters to measured points (``chute fit``).

    Attributes
    ----------
    case : Case
        The case the fit started from.
    fitted_case : Case
        The case with the fitted values (``fitted-case.toml``).
    data : chutecli.data.DataSet
    estimate : chutecli.analysis.fit.FitEstimate
        Values, standard errors, 95 % intervals, χ², covariance, the runs.
    points_start, points_best : pandas.DataFrame
        Per-point comparison at the start and at the fitted values.
    curves_start, curves_best : dict θ → InclinationResult or None
    H_over_d_range : (float, float)
    grid_points : int
    settings : dict
        The options of the fit (recorded in fit.json).
    """

    case: Case
    fitted_case: Case
    data: Any
    estimate: Any
    points_start: Any
    points_best: Any
    curves_start: dict
    curves_best: dict
    H_over_d_range: tuple
    grid_points: int
    settings: dict

    @property
    def parameters(self):
        """One row per fitted parameter: name, symbol, start, best, stderr (scaled), the 95 % interval of the
        summary (ci95: the profile one when computed), the Jacobian and profile 95 % intervals, bounds."""
        rows = []
        for p in self.estimate.parameters:
            jac = p.get("ci95_jacobian", p["ci95"])
            prof = p.get("ci95_profile", [math.nan, math.nan])
            rows.append({"name": p["name"], "symbol": p["symbol"], "start": p["start"], "best": p["best"],
                         "stderr": p["stderr_scaled"], "ci95_lo": p["ci95"][0], "ci95_hi": p["ci95"][1],
                         "ci95_jacobian_lo": jac[0], "ci95_jacobian_hi": jac[1],
                         "ci95_profile_lo": prof[0], "ci95_profile_hi": prof[1],
                         "lo": p["lo"], "hi": p["hi"], "at_bound": p["at_bound"]})
        return _frame(rows)

    @property
    def poor(self) -> bool:
        """True when the fit was flagged (p < 1e-3, no minimum, inconsistent Jacobian, a search failure)."""
        return bool(self.estimate.warnings)

    @property
    def best(self) -> dict:
        """{parameter name: fitted value}."""
        return {p["name"]: p["best"] for p in self.estimate.parameters}

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute fit``; returns their names."""
        from ..output.compare_files import write_fit

        return write_fit(Path(folder), self.case, self.fitted_case, self.data, self.estimate, self.points_start,
                         self.points_best, self.curves_start, self.curves_best, self.H_over_d_range, self.grid_points,
                         self.settings, plot=plot)

    def plot(self):
        """The curves at the start and at the fitted values over the data."""
        from ..output.compare_files import _title, curves_with_data_figure, data_label

        return curves_with_data_figure(self.points_best, [self.curves_start, self.curves_best], ["start", "fitted"],
                                       _title("fit", self.case, data_label(self.data.frame)))


def fit(case: Case, data, vary: Sequence[str] | str = ("specularity", "e_w"), bounds=(), grid: int = 3,
        starts: int = 2, max_evals: int = 25, residual: str = "distance", grid_points: int = 41, H_over_d_range=None,
        jobs: int = 1, progress=False, scheduler=None, design: int = 8, profile: bool = True,
        warm: bool = False, derivatives: str = "branch", *, hd_range=None) -> FitResult:
    """Fit uncertain parameters (φ′, e_w, Fr, α) to measured points by weighted least squares (``chute fit``).

    Parameters
    ----------
    case : Case
    data : path or chutecli.data.DataSet
    vary : sequence of str or str
        Parameters to fit: ``specularity`` (φ′), ``e_w``, ``Fr`` (log scale), ``alpha``.
    bounds : sequence of str
        Narrower bounds, each ``"name=lo:hi"``.
    grid : int
        Coarse-grid points per parameter (stage 1), 0–9.
    design : int
        Scrambled Sobol points over the bounds added to stage 1 (space-filling), 0–256.
    starts : int
        Local least-squares runs from the best points of stage 1 in distinct basins, 1–10 (more are
        added when a run stops before a minimum or a design point beats the answer).
    profile : bool
        Also compute profile-likelihood 95 % intervals (χ² re-minimised along each parameter).
    warm : bool
        Evaluate parameter sets within ``local_curves.RADIUS`` of a traced one from its states
        (analysis/local_curves.py: each point's nearest stable branches corrected at the new
        parameters) instead of tracing again; where that cannot vouch for the answer (the branch
        structure changed near a point, ...) the set is traced in full (``evaluation_counts``
        counts both).  The ``distance`` residual only; the answer is always from a full trace.
        Opt-in: on the bundled data it saves 13 of 52 full traces but costs as much CPU as it saves.
    derivatives : {"branch", "differences"}
        How the local runs get ∂r/∂u: ``branch`` (default), the derivative of each point's distance
        along its nearest stable branch, computed with every full trace (no extra parameter sets;
        rows whose nearest point is a fold end are differenced); ``differences``: branch-aware
        finite differences (two more parameter sets per Jacobian).  The answer's Jacobian (the
        intervals) is the central difference either way.
    max_evals : int
        Misfit evaluations per local run.
    residual : {"distance", "mdot"}
    grid_points : int
        Grid points for every traced curve.
    H_over_d_range : (float, float), optional
    jobs : int
        Parallel processes.
    scheduler : str, optional
        A dask.distributed scheduler to trace the parameter sets on (see :func:`sweep`).

    Raises
    ------
    DataError, SolverError
    """
    H_over_d_range = _renamed("fit", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from ..analysis.fit import DERIVATIVES, RESIDUALS, Fitter, overrides_for, parse_vary
    from ..case import apply_overrides

    case = checked_arguments("fit", case, grid_points=grid_points)
    if residual not in RESIDUALS:
        raise ArgumentError(f"fit: residual: must be one of {', '.join(RESIDUALS)}; got {residual!r}")
    if derivatives not in DERIVATIVES:
        raise ArgumentError(f"fit: derivatives: must be one of {', '.join(DERIVATIVES)}; got {derivatives!r}")
    grid = _positive_int("fit", "grid", grid, lo=0, hi=9)
    design = _positive_int("fit", "design", design, lo=0, hi=256)
    starts = _positive_int("fit", "starts", starts, lo=1, hi=10)
    max_evals = _positive_int("fit", "max_evals", max_evals)
    jobs = _positive_int("fit", "jobs", jobs)
    if isinstance(bounds, str):
        bounds = [bounds]
    try:
        params = parse_vary(vary if isinstance(vary, str) else ",".join(vary), list(bounds or ()))
    except (ValueError, TypeError) as exc:
        raise ArgumentError(f"fit: vary/bounds: {exc}") from None
    measured = _data("fit", data, case)
    if len(measured.frame) <= len(params):
        raise ArgumentError(f"fit: data: {len(measured.frame)} point(s) cannot determine {len(params)} parameter(s)")
    hd = _data_hd_range("fit", H_over_d_range, case, measured.frame["m_T_star"])
    note = _reporter(progress)
    with Fitter(case, measured.frame, params, hd, grid_points, jobs=jobs, residual=residual, warm=warm,
                derivatives=derivatives,
                progress=lambda msg: note(f"fit: {msg}"), scheduler=_scheduler("fit", scheduler, case)) as fitter:
        estimate = fitter.run(grid=grid, starts=starts, max_nfev=max_evals, design=design, profile=bool(profile))
        start_values = [p["start"] for p in estimate.parameters]
        best_values = [p["best"] for p in estimate.parameters]
        before, after = fitter.curves([start_values, best_values])
        rows_start, rows_best = fitter.rows(start_values), fitter.rows(best_values)
    if all(r is None for r in after.values()):
        raise SolverError(f"no computed curve could be traced at the fitted values at θ = "
                          f"{', '.join(f'{t:g}' for t in measured.thetas)}°; nothing written")
    fitted_case = apply_overrides(case, overrides_for(params, best_values), source="fit")
    settings = {"vary": [p.name for p in params], "grid": grid, "design": design, "starts": starts,
                "max_evals": max_evals, "jobs": jobs, "residual": residual, "diff_step_unit_box": fitter.diff_step,
                "profile": bool(profile), "warm_starts": fitter.warm, "seeded_traces": fitter.seeded,
                "derivatives": fitter.derivatives}
    return FitResult(case=case, fitted_case=fitted_case, data=measured, estimate=estimate, points_start=rows_start,
                     points_best=rows_best, curves_start=before, curves_best=after, H_over_d_range=hd,
                     grid_points=int(grid_points), settings=settings)
