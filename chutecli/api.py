"""Python API: solve a case for one steady flow, or find every flow at one depth.

>>> import chutecli
>>> case = chutecli.default_case()
>>> sol = chutecli.solve(case, theta_deg=16, H_over_d=20)
>>> sol.holdup, sol.flow_rate            # m_T*, ṁ*
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .model.equations import volume_fraction_from_logit
from .model.parameters import FlowParameters
from .numerics import discretisation as ds
from .numerics import shooting
from .numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state, state_from_profiles
from .solution import Solution, solution_from_state

#: Surface-temperature scan used to seed cold starts (see numerics/shooting.py).
SCAN_DEFAULTS = {"lnT_range": shooting.LN_T_TOP_RANGE, "n_scan": 145, "n_steps": 400}


class SolverError(RuntimeError):
    """The solver did not converge; the message says where and how far off."""

    def __init__(self, message, *, residual_norm=float("nan"), iterations=0, parameters=None):
        super().__init__(message)
        self.residual_norm = residual_norm
        self.iterations = iterations
        self.parameters = parameters


def _describe(prm: FlowParameters) -> str:
    return (
        f"θ = {np.degrees(prm.theta):g}°, H/d = {prm.A:g}, "
        f"kinetic_pressure = {prm.kinetic_pressure}, f4 = {prm.include_f4}"
    )


def model_options(case) -> dict:
    """The model options of a case as a plain dict (recorded with every result)."""
    return asdict(case.model)



def _problem(case, prm, grid_points=None):
    n = int(grid_points or case.numerics.grid_points)
    grid = ds.Grid.uniform(n)
    options = NewtonOptions(
        tol=case.numerics.tolerance,
        maxiter=case.numerics.max_iterations,
        lock_smoothing=case.numerics.lock_smoothing,
    )
    return DiscreteProblem(prm, grid, options)


def _distinct(solutions, tol=1e-6):
    """Drop converged states that coincide (two seeds reaching one solution)."""
    kept = []
    for s in solutions:
        if all(abs(s.ln_T_top - k.ln_T_top) > tol * (1 + abs(k.ln_T_top)) or
               abs(s.flow_rate - k.flow_rate) > tol * (1 + abs(k.flow_rate)) for k in kept):
            kept.append(s)
    return kept


def _converge_seeds(case, problem, prm, scan, scanned=None):
    """Newton from every scan bracket; returns (solutions, best failure).

    ``scanned`` = (lnT_top, mismatch, paths) of a scan already done at this
    depth (e.g. as part of a batch over depths); otherwise it is done here.
    """
    grid = problem.grid
    smoothing = problem.options.lock_smoothing
    if scanned is None:
        scanned = shooting.refined_scan(prm, np.linspace(*scan["lnT_range"], scan["n_scan"]), scan["n_steps"],
                                        smoothing)
    lnT_top, mismatch, paths = scanned
    solutions, failure = [], None
    n_uniform = problem.grid.n_points
    guesses = shooting.bracket_paths(prm, lnT_top, mismatch, paths, smoothing, scan["n_steps"])
    guesses += _stiff_guesses(prm, lnT_top, mismatch, smoothing)
    for s, profile in guesses:
        if prm.free_surface == "asymptotic":
            # resolve the tail's e-folding length T∞*/A below the matching height
            grid = clustered_grid(prm, np.exp(s), n_uniform)
            problem = DiscreteProblem(prm, grid, problem.options)
        grid = problem.grid
        z, lnT, G, u = profile(grid.Y)
        result = problem.solve(state_from_profiles(prm, u, lnT, G, z))
        if not result.converged:
            # The fixed-step scan can be too coarse for a thin shear layer:
            # refine the root with the adaptive integrator and try again.
            shot = _refine_root(prm, s, _local_spacing(lnT_top, s), smoothing)
            if shot is not None:
                zz, ll, gg, uu = shot.at(grid.Y)
                result = problem.solve(state_from_profiles(prm, uu, ll, gg, zz))
        if result.converged:
            solutions.append(solution_from_state(
                result.x, grid, prm, case_name=case.name, start="scan",
                converged=True, residual_norm=result.residual_norm,
                iterations=result.iterations, model=model_options(case)))
        elif failure is None or result.residual_norm < failure.residual_norm:
            failure = result
    return _distinct(solutions), failure


def tail_cell(prm, T_top, n_uniform):
    """First cell below the matching height: a tenth of the tail's e-folding length
    T∞*/A on 161 points, and proportionally smaller on finer grids."""
    from .model.free_surface import condition

    T_inf = float(np.real(condition(prm).temperature_at_infinity(T_top, prm)))
    return min(0.1 * T_inf / prm.A * 160.0 / (n_uniform - 1), 0.5 / (n_uniform - 1))


def clustered_grid(prm, T_top, n_uniform):
    """The grid for one solution under the asymptotic surface.

    Every cell halves when ``n_uniform`` − 1 doubles (the first cell and the
    growth ratio 1.15^(160/(n−1)) of the cluster included), so the
    discretisation converges at second order on these grids too.
    """
    return ds.Grid.top_clustered(n_uniform, tail_cell(prm, T_top, n_uniform), 1.15 ** (160.0 / (n_uniform - 1)))


def _stiff_guesses(prm, lnT_top, mismatch, smoothing):
    """Roots hidden where the fixed-step scan failed, found with the stiff integrator.

    Under the asymptotic free surface a cold top has a tail whose e-folding
    length T∞*/A can be 1e-6 of the depth: explicit RK4 is unstable there at
    any practical step, while the adaptive BDF/Adams integrator is not.  Only
    brackets that involve such a re-shot point are returned (the others are
    already bracketed by the scan).
    """
    if prm.free_surface != "asymptotic":
        return []
    bad = ~np.isfinite(mismatch)
    if not bad.any():
        return []
    m = mismatch.copy()
    # Re-shoot only the NaN points at the edges of each gap (three on each
    # side): a root next to a region with no trajectory lies at its edge.
    idx = np.nonzero(bad)[0]
    edges = set()
    for i in idx:
        for k in range(1, 4):
            if (i - k >= 0 and not bad[i - k]) or (i + k < bad.size and not bad[i + k]):
                edges.add(int(i))
    for i in sorted(edges):
        shot = shooting.shoot(prm, float(lnT_top[i]), smoothing=smoothing, max_evaluations=5000)
        m[i] = np.nan if shot is None else shot.mismatch
    out = []
    for i, j in shooting.bracket_roots(lnT_top, m):
        if not (bad[i] or bad[j]):
            continue
        from scipy.optimize import brentq

        def f(v):
            shot = shooting.shoot(prm, v, smoothing=smoothing, max_evaluations=5000)
            return np.nan if shot is None else shot.mismatch

        try:
            root = brentq(f, lnT_top[i], lnT_top[j], xtol=1e-10)
        except (ValueError, RuntimeError):
            continue  # a shot inside the bracket failed: no usable root here
        shot = shooting.shoot(prm, root, smoothing=smoothing, max_evaluations=5000)
        if shot is not None:
            out.append((shot.lnT_top, shot.at))
    return out


def _solve_picard(case, problem, prm, start, scan):
    """The paper's under-relaxed Picard iteration (numerics/picard.py) from a scan guess.

    The scan brackets the solutions at this depth as for Newton; the bracket
    with the lowest ("loose") or highest ("dense") mean ν of its guess profile
    is handed to Picard.  Its stopping rule ("every change below 0.01 %") is
    the paper's; ``residual_norm`` of the result is the last relative change.
    """
    from .case import CaseError
    from .numerics.picard import picard_solve, picard_state

    if prm.free_surface != "force-balance" or prm.include_f4:
        raise CaseError(f"{case.source}: numerics.method: 'picard' is the paper's scheme for the force-balance "
                        f"surface with f4 = 0; use 'newton' with model.free_surface = {prm.free_surface!r}, "
                        f"f4 = {str(prm.include_f4).lower()}")
    grid = problem.grid
    smoothing = problem.options.lock_smoothing
    lnT_top, mismatch, paths = shooting.refined_scan(
        prm, np.linspace(*scan["lnT_range"], scan["n_scan"]), scan["n_steps"], smoothing)
    guesses = shooting.bracket_profiles(prm, lnT_top, mismatch, paths, grid.Y, smoothing, scan["n_steps"])
    if not guesses:
        raise SolverError(f"no starting guess: the surface-temperature scan bracketed no root; {_describe(prm)}",
                          parameters=prm)
    mean_nu = [np.trapezoid(volume_fraction_from_logit(z, prm.nu0), grid.Y) for _, z, _, _, _ in guesses]
    k = int(np.argmin(mean_nu) if start == "loose" else np.argmax(mean_nu))
    _, z, lnT, G, u = guesses[k]
    result = picard_solve(prm, grid, u, np.exp(lnT), maxiter=max(case.numerics.max_iterations, 20000))
    if not result.converged:
        raise SolverError(
            f"Picard did not converge ({result.message}): last relative change {result.max_change:.3e} "
            f"after {result.iterations} iterations; {_describe(prm)}",
            residual_norm=result.max_change, iterations=result.iterations, parameters=prm)
    return solution_from_state(picard_state(result, prm), grid, prm, case_name=case.name, start=start,
                               converged=True, residual_norm=result.max_change, iterations=result.iterations,
                               model=model_options(case), n_solutions_found=len(guesses))



def find_solutions_at_depths(case, depths, *, theta_deg=None, grid_points=None, scan=None) -> dict:
    """:func:`find_solutions` at several depths, with one batched scan.

    Returns {H/d: [Solution, …]} (densest first at each depth).
    """
    scan = {**SCAN_DEFAULTS, **(scan or {})}
    case = case.with_flow(theta_deg=theta_deg, H_over_d=float(depths[0]))
    prm = case.flow_parameters()
    scans = shooting.refined_scan_depths(prm, depths, np.linspace(*scan["lnT_range"], scan["n_scan"]),
                                         scan["n_steps"], case.numerics.lock_smoothing)
    out = {}
    for A, scanned in zip(depths, scans):
        prm_A = prm.with_depth(A)
        problem = _problem(case.with_flow(H_over_d=float(A)), prm_A, grid_points)
        sols, _ = _converge_seeds(case.with_flow(H_over_d=float(A)), problem, prm_A, scan, scanned)
        out[float(A)] = sorted(sols, key=lambda s: -s.nu_mean)
    return out


def _local_spacing(grid, s):
    i = int(np.clip(np.searchsorted(grid, s), 1, len(grid) - 1))
    return float(grid[i] - grid[i - 1])


def _refine_root(prm, s, step, smoothing):
    from scipy.optimize import brentq


    def f(v):
        shot = shooting.shoot(prm, v, smoothing=smoothing)
        return np.nan if shot is None else shot.mismatch

    a, b = s - step, s + step
    fa, fb = f(a), f(b)
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0:
        return None
    return shooting.shoot(prm, brentq(f, a, b, xtol=1e-10), smoothing=smoothing)


def find_solutions(case, *, theta_deg=None, H_over_d=None, grid_points=None, scan=None) -> list[Solution]:
    """Every steady solution the surface-temperature scan finds at one depth.

    Sorted from densest to loosest (by mean volume fraction).  The scan over
    ln T*(1) (numerics/shooting.py) brackets each solution; Newton's method on
    the grid converges each one.  The scan is refined where roots crowd
    (towards the edges of ranges with no trajectory, around bends of the
    mismatch; :func:`chutecli.numerics.shooting.refined_scan`), but a state
    whose T*(1) is within ~1e-13 of such an edge, or a pair hidden next to
    another root, can be missed: the sweep traces them by continuation from
    depths where they are seen (README, "What every curve means").
    """
    case = case.with_flow(theta_deg=theta_deg, H_over_d=H_over_d)
    prm = case.flow_parameters()
    problem = _problem(case, prm, grid_points)
    solutions, _ = _converge_seeds(case, problem, prm, {**SCAN_DEFAULTS, **(scan or {})})
    return sorted(solutions, key=lambda s: -s.nu_mean)


def solve(case, *, theta_deg=None, H_over_d=None, start=None, grid_points=None,
          initial: Solution | None = None, scan=None) -> Solution:
    """Solve one steady, fully developed chute flow (MODEL.md §5).

    Parameters
    ----------
    case : chutecli.case.Case
        Material, base, model options, numerics.
    theta_deg, H_over_d : float, optional
        Override the case's inclination [degrees] and depth [particle diameters].
    start : {"loose", "dense"}, optional
        Which solution to converge to when several exist at this depth: the
        one with the lowest ("loose") or highest ("dense") mean volume
        fraction among those found by the surface-temperature scan.
        Default: ``case.numerics.start``.
    grid_points : int, optional
        Override ``case.numerics.grid_points``.
    initial : Solution, optional
        Warm start from a converged neighbour (another depth or inclination);
        no scan is run and ``start`` is recorded as "warm".

    Returns
    -------
    Solution

    Raises
    ------
    SolverError
        When no solution converged; the message gives the residual, the
        iteration count and the parameters.
    """
    case = case.with_flow(theta_deg=theta_deg, H_over_d=H_over_d)
    prm = case.flow_parameters()
    problem = _problem(case, prm, grid_points)
    start = start or case.numerics.start
    if initial is not None:
        if prm.free_surface == "asymptotic":
            n_uniform = int(grid_points or case.numerics.grid_points)
            problem = DiscreteProblem(prm, clustered_grid(prm, initial.T_star[-1], n_uniform), problem.options)
        x0 = interpolate_state(initial.state, ds.Grid(initial.Y), problem.grid, prm)
        result = problem.solve(x0)
        if not result.converged:
            raise SolverError(
                f"Newton did not converge from the warm start ({result.message}): residual "
                f"{result.residual_norm:.3e} after {result.iterations} iterations; {_describe(prm)}",
                residual_norm=result.residual_norm, iterations=result.iterations, parameters=prm)
        return solution_from_state(
            result.x, problem.grid, prm, case_name=case.name, start="warm", converged=True,
            residual_norm=result.residual_norm, iterations=result.iterations, model=model_options(case))

    scan_options = {**SCAN_DEFAULTS, **(scan or {})}
    if case.numerics.method == "picard":
        return _solve_picard(case, problem, prm, start, scan_options)
    solutions, failure = _converge_seeds(case, problem, prm, scan_options)
    if not solutions:
        if failure is None:
            hint = ""
            if prm.B <= prm.tan_delta:
                hint = (f" (θ is at or below the wall friction angle δ = {np.degrees(np.arctan(prm.tan_delta)):g}°: "
                        f"wall friction alone can hold a dense layer at rest, and a steady flowing state "
                        f"may not exist)")
            raise SolverError(
                f"no steady solution found: the surface-temperature scan over ln T*(1) in "
                f"{tuple(scan_options['lnT_range'])} bracketed no root{hint}; {_describe(prm)}", parameters=prm)
        raise SolverError(
            f"Newton did not converge ({failure.message}): residual {failure.residual_norm:.3e} "
            f"after {failure.iterations} iterations; {_describe(prm)}",
            residual_norm=failure.residual_norm, iterations=failure.iterations, parameters=prm)
    if start == "loose":
        chosen = min(solutions, key=lambda s: s.nu_mean)
    elif start == "dense":
        chosen = max(solutions, key=lambda s: s.nu_mean)
    else:
        raise ValueError(f"start must be 'loose' or 'dense', got {start!r}")
    from dataclasses import replace

    return replace(chosen, start=start, n_solutions_found=len(solutions))


#: Why a `method = "picard"` solution has no grid-error estimate.
NOT_FOR_PICARD = "not estimated for method picard"


def discretisation_error(case, sol: Solution, grid_points=None, traced=False):
    """Estimated grid error of a solution of ``case`` (:mod:`chutecli.analysis.accuracy`).

    The coarse grid is of the solve's own family with (n + 1)/2 points
    (uniform, or :func:`clustered_grid` under the asymptotic surface), and the
    coarse solve uses the case's Newton options (tolerance, lock smoothing).
    ``grid_points``: the n the solve was given (default: the case's).
    ``traced``: ``sol`` is a state found on a traced curve
    (:func:`chutecli.sweep.states_at_depth`, ``states_at_feed``), whose grid is
    the trace's (:func:`chutecli.sweep.trace_grid`), not the solve's.
    Returns a :class:`~chutecli.analysis.accuracy.GridErrorEstimate`; where
    none can be made (a Picard solution, whose scheme the coarse Newton solve
    does not discretise; too few points; no coarse solution) it says why.
    """
    from .analysis.accuracy import grid_error, unavailable

    n = int(grid_points or case.numerics.grid_points)
    if case.numerics.method == "picard" and not traced:  # traced states are Newton's, whatever the method
        return unavailable(n, NOT_FOR_PICARD)
    n_c = (n + 1) // 2
    if n_c < 3:
        return unavailable(n, f"too few grid points ({n}) for a coarser grid")
    prm = sol.parameters
    ratio = (n - 1) / (n_c - 1)
    if traced:
        from .sweep import trace_grid  # sweep imports this module

        coarse = trace_grid(case, n_c, ratio)
    elif prm.free_surface == "asymptotic":
        coarse = clustered_grid(prm, float(sol.T_star[-1]), n_c)
    else:
        coarse = ds.Grid.uniform(n_c)
    return grid_error(sol, coarse, ratio, n, _problem(case, prm, n).options, n_c)
