"""``chute solve``: one steady state (:func:`steady`) or every state at a depth or feed (:func:`states`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.accuracy import discretisation_error
from ..api import checked_arguments, solve
from ..case import Case
from ..errors import ArgumentError, ArgumentTypeError, SolverError
from ._common import _reporter


# ---------------------------------------------------------------------------
# chute solve
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SteadyResult:
    """One steady flow with its estimated grid error (``chute solve``).

    Attributes
    ----------
    case : Case
        The case solved (with the θ and H/d asked for).
    solution : chutecli.solution.Solution
    accuracy : chutecli.analysis.accuracy.GridError
        The estimated discretisation error of m_T*, ṁ*, u*_slip and T*(1).
    """

    case: Case
    solution: Any
    accuracy: Any

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute solve``: profile.csv, summary.json, profile.png (``plot``)."""
        from ..output.solve_files import write_solution

        write_solution(Path(folder), self.solution, self.case, self.accuracy, plot=plot)
        return Path(folder)

    def plot(self):
        """The profile figure (matplotlib Figure)."""
        return self.solution.plot()


def steady(case: Case, *, theta_deg=None, H_over_d=None, start=None, grid_points=None) -> SteadyResult:
    """:func:`chutecli.solve` plus the grid-error estimate ``chute solve`` reports with it.

    Raises
    ------
    SolverError
        When no steady state converges (the message says why).
    """
    case = checked_arguments("steady", case, theta_deg=theta_deg, H_over_d=H_over_d, grid_points=grid_points,
                             start=start)
    sol = solve(case, start=start, grid_points=grid_points)
    return SteadyResult(case=case, solution=sol, accuracy=discretisation_error(case, sol, grid_points))


# ---------------------------------------------------------------------------
# chute solve --all / --mdot
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StatesResult:
    """Every state on the traced curves at one depth, or with one feed (``chute solve --all`` / ``--mdot``).

    Attributes
    ----------
    case : Case
        With ``flow.theta_deg`` (and ``flow.H_over_d`` for a depth) set.
    states : tuple of chutecli.analysis.inclination.State
        Each with its ``solution``, ``branch``, ``curve`` and ``stable``.
    accuracy : tuple
        The estimated grid error of each state.
    selected_by : dict
        ``{"H_over_d": …}`` or ``{"mdot_star": …}``.
    """

    case: Case
    states: tuple
    accuracy: tuple
    selected_by: dict = field(default_factory=dict)

    @property
    def table(self):
        """solutions.csv: one row per state."""
        from ..output.tables import states_frame

        return states_frame(list(self.states))

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute solve --all`` (or ``--mdot``) into ``folder``."""
        from ..output.solve_files import write_states

        write_states(Path(folder), self.case, list(self.states), list(self.accuracy), self.selected_by, plot=plot)
        return Path(folder)


def states(case: Case, *, theta_deg=None, H_over_d=None, flow_rate=None, grid_points=None,
           progress=False) -> StatesResult:
    """Every state on the traced curves of one inclination at a depth, or carrying a feed rate.

    Give ``H_over_d`` (default: ``flow.H_over_d``) or ``flow_rate`` (ṁ*, then
    the depth of each state is found).

    Raises
    ------
    SolverError
        When no state is found.
    """
    from ..analysis.inclination import states_at_depth, states_at_feed

    case = checked_arguments("states", case, theta_deg=theta_deg, H_over_d=H_over_d, grid_points=grid_points)
    if flow_rate is not None:
        if isinstance(flow_rate, bool) or not isinstance(flow_rate, numbers.Real):
            raise ArgumentTypeError(f"states: flow_rate: expected a number or None, got {type(flow_rate).__name__} "
                                    f"{flow_rate!r}")
        if not (np.isfinite(flow_rate) and flow_rate > 0):
            raise ArgumentError(f"states: flow_rate: must be a positive number, got {flow_rate!r}")
        if H_over_d is not None:
            raise ArgumentError("states: give H_over_d or flow_rate, not both")
    note = _reporter(progress)
    th = case.flow.theta_deg
    if flow_rate is not None:
        found = states_at_feed(case, th, float(flow_rate), grid_points=grid_points, progress=note)
        selected, what = {"mdot_star": float(flow_rate)}, f"ṁ* = {float(flow_rate):g}"
    else:
        found = states_at_depth(case, th, case.flow.H_over_d, grid_points=grid_points, progress=note)
        selected, what = {"H_over_d": case.flow.H_over_d}, f"H/d = {case.flow.H_over_d:g}"
    if not found:
        raise SolverError(f"no steady solution with {what} at θ = {th:g}° was found on the traced curves "
                          f"(H/d range {case.sweep.H_over_d_min:g}–{case.sweep.H_over_d_max:g})")
    accuracy = tuple(discretisation_error(case, s.solution, grid_points, traced=True) for s in found)
    return StatesResult(case=case, states=tuple(found), accuracy=accuracy, selected_by=selected)
