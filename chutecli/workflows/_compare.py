"""``chute compare``: the model against measured curves or profiles (:func:`compare`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..api import checked_arguments
from ..case import Case
from ..errors import SolverError
from ._common import Step, _FormerNames, _data, _data_hd_range, _grid, _positive_int, _renamed, _reporter, _scheduler


# ---------------------------------------------------------------------------
# chute compare
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class CompareResult(_FormerNames):
    """Measured points (and profiles) against the computed curves (``chute compare``).

    Attributes
    ----------
    case : Case
    data : chutecli.data.DataSet
    points : pandas.DataFrame
        comparison.csv: one row per measured point.
    metrics : dict
        metrics.json's errors: overall, per θ, per base, per entry.
    curves : dict θ → InclinationResult or None
    H_over_d_range : (float, float)
    grid_points : int
    profile_data : DataSet or None
    profile_results : tuple of dict
        Per measured profile: the stable states at its hold-up or feed, and how each compares.
    """

    case: Case
    data: Any
    points: Any
    metrics: dict
    curves: dict
    H_over_d_range: tuple
    grid_points: int
    profile_data: Any = None
    profile_results: tuple = ()

    @property
    def missing(self) -> list[float]:
        """Inclinations [degrees] at which no curve could be traced."""
        return [t for t, r in self.curves.items() if r is None]

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute compare``; returns their names."""
        from ..output.compare_files import write_compare

        return write_compare(Path(folder), self.case, self.data, self.points, self.metrics, self.curves,
                             self.H_over_d_range, self.grid_points, plot=plot,
                             profile_results=list(self.profile_results) if self.profile_data is not None else None,
                             profile_data=self.profile_data)

    def plot(self):
        """One panel per θ: stable branches solid, unstable dashed, the data on top."""
        from ..output.compare_files import _title, curves_with_data_figure, data_label

        return curves_with_data_figure(self.points, [self.curves], ["computed"],
                                       _title("compare", self.case, data_label(self.data.frame)))


def compare(case: Case, data, profiles=None, H_over_d_range=None, grid_points=None, jobs: int = 1,
            progress=False, scheduler=None, *, hd_range=None) -> CompareResult:
    """Compare measured (m_T*, ṁ*) points, and optionally velocity profiles, with the computed curves.

    Parameters
    ----------
    case : Case
    data : path or chutecli.data.DataSet
        Measured points (see :mod:`chutecli.data` for the columns).
    profiles : path or DataSet, optional
        Measured velocity profiles.
    H_over_d_range : (float, float), optional
        H/d range to trace. Default: from the data's hold-ups.
    grid_points : int, optional
    jobs : int
        Inclinations traced in parallel processes.
    scheduler : str, optional
        A dask.distributed scheduler to trace on (see :func:`sweep`).

    Raises
    ------
    DataError
        A bad data file.
    SolverError
        No curve could be traced at any inclination of the data.
    """
    H_over_d_range = _renamed("compare", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from ..analysis.compare import compare_points, compare_profile, metrics
    from ..analysis.curves import curves_for, states_at_levels

    case = checked_arguments("compare", case, grid_points=grid_points)
    jobs = _positive_int("compare", "jobs", jobs)
    measured = _data("compare", data, case)
    prof = _data("compare", profiles, case, profiles=True) if profiles is not None else None
    n = _grid("compare", case, grid_points)
    holdups = list(measured.frame["m_T_star"])
    if prof is not None and (prof.frame["key"] == "m_T_star").any():
        holdups += list(prof.frame["key_value"])
    hd = _data_hd_range("compare", H_over_d_range, case, holdups)
    note = _reporter(progress)
    thetas = measured.thetas
    note(f"tracing {case.name} at {len(thetas)} inclination(s)")
    results = curves_for(case, thetas, hd, n, jobs=jobs, scheduler=_scheduler("compare", scheduler, case),
                         progress=lambda th, done, total: note(Step(f"traced θ = {th:g}° ({done} of {total})",
                                                                    done, total)))
    if all(r is None for r in results.values()):
        raise SolverError(f"no computed curve could be traced at θ = {', '.join(f'{t:g}' for t in thetas)}° "
                          f"(H/d {hd[0]:g}–{hd[1]:g}, N = {n}); nothing written")
    note(f"compare {case.name}: comparing {len(measured.frame)} points with the traced curves")
    rows = compare_points(measured.frame, results, case.base.wall_friction_angle_deg)
    metric = metrics(rows)

    profile_results = []
    if prof is not None:
        groups = list(prof.frame.groupby(["theta_deg", "key", "key_value"], sort=True))
        name = {"m_T_star": "holdup", "mdot_star": "flow_rate"}
        note("locating the computed states of the measured profiles")
        by_theta: dict = {}
        for (th, key, value), _ in groups:
            by_theta.setdefault((th, key), []).append(value)
        located = {}
        for (th, key), values in by_theta.items():
            found = states_at_levels(case, th, name[key], values, hd, n)
            for v in values:
                located[(th, key, v)] = found[v]
        for (th, key, value), g in groups:
            st = located[(th, key, value)]
            profile_results.append({"theta_deg": th, "key": key, "key_value": value, "measured": g,
                                    "states": st, "summary": compare_profile(g, st)})
    return CompareResult(case=case, data=measured, points=rows, metrics=metric, curves=results, H_over_d_range=hd,
                         grid_points=n, profile_data=prof, profile_results=tuple(profile_results))
