"""How far a converged solution is from the grid-converged one (Richardson).

The box scheme is second order (docs/model.md §7; observed order 2.00 ± 0.02 in
``tests/integration/test_convergence.py``), on uniform grids and on the clustered grids
of the asymptotic surface alike (every cell shrinks in proportion to
1/(n − 1), :func:`chutecli.numerics.grids.clustered_grid`).  A quantity computed with n
and with n_c points of the same grid family, q_n and q_c, gives the error of
q_n as

    q_n − q_∞ ≈ (q_c − q_n) / (r² − 1),   r = (n − 1)/(n_c − 1) ≈ 2.

The coarse solve is Newton from the fine solution carried to the coarse grid:
2–4 iterations, about a millisecond at N = 161.  The estimate is good where
the error is already in its asymptotic range; it is not a bound.  Measured
against n = 1281 for the eight flows of ``tests/integration/test_accuracy.py`` (uniform
and clustered grids), it was 1.02–1.20 times the true error of m_T*, ṁ*,
u*_slip and T*(1) at n = 161: the same sign, and on the high side.  Near a fold the
coarse grid may have no solution close by: the estimate is then unavailable,
and says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.free_surface import condition
from ..numerics import discretisation as disc
from ..numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state
from ..api import _problem
from ..numerics.grids import clustered_grid, trace_grid
from ..solution import Solution, solution_from_state

#: The quantities whose error is estimated: summary.json name → value of a Solution.
QUANTITIES = {
    "m_T_star": lambda s: s.holdup,
    "mdot_star": lambda s: s.flow_rate,
    "u_slip_star": lambda s: s.slip_velocity,
    "T_star_top": lambda s: float(s.T_star[-1]),
}

#: Order of the discretisation (box scheme, docs/model.md §7).
ORDER = 2


@dataclass(frozen=True)
class GridErrorEstimate:
    """Estimated relative discretisation errors (q_n − q_∞)/q_n of one solution.

    ``errors`` maps each of :data:`QUANTITIES` to a relative error
    [dimensionless]: +0.02 means the n-point value is ~2 % too high; NaN
    where the value itself is zero.  ``grid_points`` is the n of the solve
    (``-n``; under the asymptotic surface the grid has the cluster on top).
    When no estimate could be made, ``errors`` is empty and ``reason`` says why.
    """

    grid_points: int
    coarse_grid_points: int
    errors: dict
    reason: str = ""
    #: The solution's m_T*, ṁ*, u*_slip are Richardson-extrapolated (numerics.richardson): their
    #: errors are those of the extrapolated values; T*(1) is the profile grid's own.
    extrapolated: bool = False

    @property
    def meaning(self) -> str:
        """One line: what was compared with what."""
        if self.extrapolated:
            return (f"m_T*, ṁ*, u*_slip: their extrapolation from N = {self.coarse_grid_points} and "
                    f"{self.grid_points} against the one a grid coarser; T*(1): N = {self.grid_points} against "
                    f"{self.coarse_grid_points}")
        return f"Richardson, -n {self.grid_points} against {self.coarse_grid_points}"

    @property
    def available(self) -> bool:
        return bool(self.errors)

    def worst(self):
        """(name, relative error) of the largest finite error, or None."""
        finite = [(k, v) for k, v in self.errors.items() if np.isfinite(v)]
        return max(finite, key=lambda kv: abs(kv[1])) if finite else None

    def as_dict(self) -> dict:
        out = {"grid_points": self.grid_points, "coarse_grid_points": self.coarse_grid_points,
               **{q: self.errors.get(q) for q in QUANTITIES}}
        if self.reason:
            out["reason"] = self.reason
        if self.extrapolated:
            out["meaning"] = ("estimated relative error (q - q_converged)/q: for m_T_star, mdot_star, u_slip_star "
                              "(Richardson-extrapolated from grid_points and coarse_grid_points) the difference of "
                              "the extrapolations from (base, coarse) and (coarse, fine) grids over 7 (errs on the "
                              "high side); for T_star_top (the profile grid's own value) Richardson against "
                              "coarse_grid_points (second order)")
        else:
            out["meaning"] = ("estimated relative error (q_n - q_converged)/q_n, Richardson from the same flow "
                              "on a grid of the same family with about half the points (second order)")
        return out


def unavailable(grid_points: int, reason: str, coarse_grid_points: int = 0) -> GridErrorEstimate:
    return GridErrorEstimate(int(grid_points), int(coarse_grid_points), {}, reason)


def grid_error(sol: Solution, coarse: disc.Grid, ratio: float, grid_points: int,
               options: NewtonOptions | None = None, coarse_grid_points: int | None = None) -> GridErrorEstimate:
    """Estimate the discretisation error of a converged Newton solution.

    Parameters
    ----------
    sol : Solution
        A converged solution with its state.
    coarse : Grid
        The same grid family as the solution's with about half the points
        (for a uniform grid of odd n: every other node).
    ratio : float
        r, the factor by which every cell of ``coarse`` is larger: (n − 1)/(n_c − 1).
    grid_points, coarse_grid_points : int
        n, the point count the solve was asked for (reported, and the basis of
        the hint to refine), and n_c the same for ``coarse`` (default: its
        point count; a clustered grid has the cluster on top of n_c).
    options : NewtonOptions, optional
        The solve's options (tolerance, iteration limit, lock smoothing: the
        coarse solve must solve the same equations).  Default: NewtonOptions().
    """
    n_c = coarse.n_points if coarse_grid_points is None else int(coarse_grid_points)
    if sol.state is None:
        return unavailable(grid_points, "the solution carries no state", n_c)
    x0 = interpolate_state(sol.state, disc.Grid(sol.Y), coarse, sol.parameters)
    result = DiscreteProblem(sol.parameters, coarse, options or NewtonOptions()).solve(x0)
    if not result.converged:
        return unavailable(grid_points, f"the solve on the coarse grid ({coarse.n_points} points) did not converge "
                           f"({result.message}): near a fold, or the grid is too coarse for this flow", n_c)
    c = solution_from_state(result.x, coarse, sol.parameters, case_name=sol.case_name, start="coarse grid",
                            converged=True, residual_norm=result.residual_norm, iterations=result.iterations)
    factor = ratio**ORDER - 1.0
    errors = {}
    for name, value in QUANTITIES.items():
        fine, rough = value(sol), value(c)
        errors[name] = float((rough - fine) / factor / fine) if fine != 0 else float("nan")
    return GridErrorEstimate(int(grid_points), n_c, errors)


def extrapolation_error(sol: Solution) -> GridErrorEstimate:
    """The error estimate a Richardson solve (:func:`chutecli.api.solve`) carries in ``sol.richardson``:
    no further solve is needed."""
    info = sol.richardson
    _, mid, fine = info["grid_points"]
    errors = {"m_T_star": info["estimated_error"]["holdup"], "mdot_star": info["estimated_error"]["flow_rate"],
              "u_slip_star": info["estimated_error"]["slip_velocity"]}
    _, t_mid, t_fine = info["T_star_top"]
    errors["T_star_top"] = float((t_mid - t_fine) / (2.0**ORDER - 1.0) / t_fine)
    return GridErrorEstimate(int(fine), int(mid), errors, extrapolated=True)


#: Why a `method = "picard"` solution has no grid-error estimate.
NOT_FOR_PICARD = "not estimated for method picard"


def discretisation_error(case, sol: Solution, grid_points=None, traced=False):
    """Estimated grid error of a solution of ``case`` (:mod:`chutecli.analysis.accuracy`).

    The coarse grid is of the solve's own family with (n + 1)/2 points
    (uniform, or :func:`clustered_grid` under a condition with a thin top layer), and the
    coarse solve uses the case's Newton options (tolerance, lock smoothing).
    ``grid_points``: the n the solve was given (default: the case's).
    ``traced``: ``sol`` is a state found on a traced curve
    (:func:`chutecli.analysis.inclination.states_at_depth`, ``states_at_feed``), whose grid is
    the trace's (:func:`chutecli.tracing.trace_grid`), not the solve's.
    Returns a :class:`~chutecli.analysis.accuracy.GridErrorEstimate`; where
    none can be made (a Picard solution, whose scheme the coarse Newton solve
    does not discretise; too few points; no coarse solution) it says why.
    """
    n = int(grid_points or case.numerics.grid_points)
    if sol.richardson is not None and not traced:
        return extrapolation_error(sol)
    if case.numerics.method == "picard" and not traced:  # traced states are Newton's, whatever the method
        return unavailable(n, NOT_FOR_PICARD)
    n_c = (n + 1) // 2
    if n_c < 3:
        return unavailable(n, f"too few grid points ({n}) for a coarser grid")
    prm = sol.parameters
    ratio = (n - 1) / (n_c - 1)
    if traced:
        coarse = trace_grid(case, n_c, ratio)
    elif condition(prm).thin_top_layer:
        coarse = clustered_grid(prm, float(sol.T_star[-1]), n_c)
    else:
        coarse = disc.Grid.uniform(n_c)
    return grid_error(sol, coarse, ratio, n, _problem(case, prm, n).options, n_c)
