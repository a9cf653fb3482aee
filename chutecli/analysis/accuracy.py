"""How far a converged solution is from the grid-converged one (Richardson).

The box scheme is second order (MODEL.md §8; observed order 2.00 ± 0.02 in
``tests/test_convergence.py``), so a quantity q computed on N points and on
the grid of every other node, q_N and q_c, gives the error of q_N as

    q_N − q_∞ ≈ −(q_N − q_c) / (2² − 1).

The coarse solve is Newton from the fine solution restricted to the coarse
nodes: 2–4 iterations, well under a millisecond at N = 161.  The estimate is
good where the error is already in its asymptotic range; it is not a bound.
Measured against N = 1281 it came within 15 % of the true error of m_T*, ṁ*
and u*_slip at N = 161 for smooth 16° at H/d = 20 and 60 (ṁ* off by 0.2 % and
1.8 %), rough 19° at H/d = 10 and 60, and smooth 17° at H/d = 5
(``tests/test_accuracy.py`` checks these).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numerics import discretisation as ds
from ..numerics.steady import DiscreteProblem, NewtonOptions
from ..solution import Solution, solution_from_state

#: The quantities whose error is estimated, as Solution attributes.
QUANTITIES = ("holdup", "flow_rate", "slip_velocity")

#: Order of the discretisation (box scheme, MODEL.md §8).
ORDER = 2


@dataclass(frozen=True)
class GridErrorEstimate:
    """Estimated relative discretisation errors (q_N − q_∞)/q_N of one solution.

    ``holdup`` (m_T*), ``flow_rate`` (ṁ*) and ``slip_velocity`` (u*_slip) are
    relative errors [dimensionless]: +0.02 means the N-point value is ~2 %
    too high.  NaN where the value itself is zero.
    """

    grid_points: int
    coarse_grid_points: int
    holdup: float
    flow_rate: float
    slip_velocity: float

    def as_dict(self) -> dict:
        return {"grid_points": self.grid_points, "coarse_grid_points": self.coarse_grid_points,
                **{q: getattr(self, q) for q in QUANTITIES},
                "meaning": "estimated relative error (q_N - q_converged)/q_N, Richardson with the grid of "
                           "every other node (second order)"}


def grid_error(sol: Solution, options: NewtonOptions | None = None) -> GridErrorEstimate | None:
    """Estimate the discretisation error of a converged Newton solution.

    Parameters
    ----------
    sol : Solution
        A converged solution with its state (from :func:`chutecli.solve`).
    options : NewtonOptions, optional
        The solve's options (tolerance, iteration limit, lock smoothing: the
        coarse solve must solve the same equations).  Default: NewtonOptions().

    Returns
    -------
    GridErrorEstimate, or None when there is nothing to compare: an even
    number of grid points (the coarse grid must be a subset of the nodes),
    fewer than 5 points, or a coarse solve that did not converge.
    """
    n = sol.grid_points
    if sol.state is None or n < 5 or n % 2 == 0:
        return None
    options = options or NewtonOptions()
    coarse = ds.Grid(sol.Y[::2])
    x0 = np.asarray(sol.state, float).reshape(n, ds.NFIELDS)[::2].ravel()
    result = DiscreteProblem(sol.parameters, coarse, options).solve(x0)
    if not result.converged:
        return None
    c = solution_from_state(result.x, coarse, sol.parameters, case_name=sol.case_name, start="coarse grid",
                            converged=True, residual_norm=result.residual_norm, iterations=result.iterations)
    factor = 2.0**ORDER - 1.0
    rel = {}
    for q in QUANTITIES:
        fine, rough = getattr(sol, q), getattr(c, q)
        rel[q] = (rough - fine) / factor / fine if fine != 0 else float("nan")
    return GridErrorEstimate(n, coarse.n_points, **{q: float(v) for q, v in rel.items()})
