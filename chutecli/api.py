"""Python API: solve a case for one steady flow, or find every flow at one depth.

>>> import chutecli
>>> case = chutecli.default_case()
>>> sol = chutecli.solve(case, theta_deg=16, H_over_d=20)
>>> sol.holdup, sol.flow_rate            # m_T*, ṁ*
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .errors import SolverError
from .model.equations import volume_fraction_from_logit
from .model.free_surface import FREE_SURFACES, condition
from .model.parameters import FlowParameters
from .numerics import discretisation as disc
from .numerics import grids, shooting
from .numerics.grids import clustered_grid, tail_cell  # noqa: F401 (the grid policy lives in numerics.grids)
from .numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state, refine, state_from_profiles
from .solution import Solution, solution_from_state

#: Surface-temperature scan used to seed cold starts (see numerics/shooting.py).
SCAN_DEFAULTS = {"lnT_range": shooting.LN_T_TOP_RANGE, "n_scan": 145, "n_steps": 400}


def checked_arguments(function: str, case, *, theta_deg=None, H_over_d=None, grid_points=None, start=None,
                      scan=None, initial=None):
    """Validate the arguments of a public API function before any work; returns the case with the flow set.

    Errors name the function and the Python argument
    (``"solve: grid_points: expected an integer, got float 41.7"``), are
    :class:`~chutecli.errors.ArgumentError` (a ``ValueError``) or
    :class:`~chutecli.errors.ArgumentTypeError` (a ``TypeError``), or a
    :class:`~chutecli.errors.CaseError` for an invalid case.
    """
    import numbers

    from .case import GRID_POINTS_RANGE, START_STRATEGIES, validate_case
    from .errors import ArgumentError, ArgumentTypeError

    case = validate_case(case, f"{function}: case")
    for name, value in (("theta_deg", theta_deg), ("H_over_d", H_over_d)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise ArgumentTypeError(f"{function}: {name}: expected a number or None, got "
                                    f"{type(value).__name__} {value!r}")
    case = case.with_flow(theta_deg=theta_deg, H_over_d=H_over_d,
                          names=(f"{function}: theta_deg", f"{function}: H_over_d"))
    if grid_points is not None:
        if isinstance(grid_points, bool) or not isinstance(grid_points, numbers.Integral):
            raise ArgumentTypeError(f"{function}: grid_points: expected an integer or None, got "
                                    f"{type(grid_points).__name__} {grid_points!r}")
        lo, hi = GRID_POINTS_RANGE
        if not lo <= grid_points <= hi:
            raise ArgumentError(f"{function}: grid_points: must be in [{lo}, {hi}], got {grid_points}")
    if start is not None and start not in START_STRATEGIES:
        raise ArgumentError(f"{function}: start: must be one of {', '.join(map(repr, START_STRATEGIES))} or None, "
                            f"got {start!r}")
    if scan is not None:
        if not isinstance(scan, dict):
            raise ArgumentTypeError(f"{function}: scan: expected a dict, got {type(scan).__name__}")
        unknown = sorted(set(scan) - set(SCAN_DEFAULTS), key=str)
        if unknown:
            raise ArgumentError(f"{function}: scan: unknown key(s) {', '.join(map(repr, unknown))} "
                                f"(valid: {', '.join(SCAN_DEFAULTS)})")
        for key in ("n_scan", "n_steps"):
            v = scan.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 2 <= v <= 100_000):
                raise ArgumentError(f"{function}: scan: {key}: expected an integer in [2, 100000], got {v!r}")
        r = scan.get("lnT_range")
        if r is not None:
            try:
                a, b = (float(v) for v in r)
            except (TypeError, ValueError):
                raise ArgumentError(f"{function}: scan: lnT_range: expected (low, high), got {r!r}") from None
            if not (-100.0 <= a < b <= 100.0):
                raise ArgumentError(f"{function}: scan: lnT_range: expected -100 <= low < high <= 100 "
                                    f"(ln T*(1)), got {r!r}")
    if initial is not None and not isinstance(initial, Solution):
        raise ArgumentTypeError(f"{function}: initial: expected a Solution or None, got {type(initial).__name__}")
    return case


def no_steady_state_hint(prm: FlowParameters) -> str:
    """Why no steady state may exist at this inclination, or "" (for a "no solution" message).

    At or below the wall friction angle δ friction at the base can hold a
    dense layer at rest; where tan θ exceeds sin φ no part of the layer can
    lock, and a layer steep enough accelerates: collisions cannot dissipate
    what gravity supplies, so no fully developed state exists.
    """
    theta = np.degrees(prm.theta)
    delta = np.degrees(np.arctan(prm.tan_delta))
    if prm.B <= prm.tan_delta:
        return (f"θ = {theta:g}° is at or below the wall friction angle δ = {delta:g}°: wall friction alone can "
                f"hold a dense layer at rest, and a steady flowing state may not exist")
    if prm.B >= prm.sin_phi:
        return (f"θ = {theta:g}° is steep: tan θ = {prm.B:.3g} exceeds sin φ = {prm.sin_phi:.3g}, so friction "
                f"cannot lock any part of the layer, and the layer may accelerate without reaching a steady state")
    return ""


def _stall_hint(residual, case, n_points) -> str:
    """A note for a failed Newton solve whose residual stopped just above the tolerance.

    The scaled residual cannot fall below round-off, about N × 2e-15 on N
    points (4e-11 at N = 20001): a tolerance near that floor is the reason,
    not the flow.
    """
    tol = case.numerics.tolerance
    if not (np.isfinite(residual) and tol < residual < 1000.0 * tol):
        return ""
    return (f" (within 1000× of numerics.tolerance = {tol:g}: at N = {n_points} the residual's round-off floor "
            f"is about {n_points * 2e-15:.1g}; raise numerics.tolerance or use fewer grid points)")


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
    grid = grids.solve_grid(prm, n)  # under the asymptotic surface each seed gets its clustered grid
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

    ``scanned`` = (ln_T_top, mismatch, paths) of a scan already done at this
    depth (e.g. as part of a batch over depths); otherwise it is done here.
    """
    grid = problem.grid
    smoothing = problem.options.lock_smoothing
    if scanned is None:
        scanned = shooting.refined_scan(prm, np.linspace(*scan["lnT_range"], scan["n_scan"]), scan["n_steps"],
                                        smoothing)
    ln_T_top, mismatch, paths = scanned
    solutions, failure = [], None
    n_uniform = problem.grid.n_points
    guesses = shooting.bracket_paths(prm, ln_T_top, mismatch, paths, smoothing, scan["n_steps"])
    guesses += _stiff_guesses(prm, ln_T_top, mismatch, smoothing)
    for s, profile in guesses:
        if condition(prm).thin_top_layer:
            # resolve the thin layer below Y = 1 (the tail's e-folding length T∞*/A)
            grid = clustered_grid(prm, np.exp(s), n_uniform)
            problem = DiscreteProblem(prm, grid, problem.options)
        grid = problem.grid
        z, lnT, G, u = profile(grid.Y)
        result = problem.solve(state_from_profiles(prm, u, lnT, G, z))
        if not result.converged:
            # The fixed-step scan can be too coarse for a thin shear layer:
            # refine the root with the adaptive integrator and try again.
            shot = shooting.refine_root(prm, s, shooting.local_spacing(ln_T_top, s), smoothing)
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


def _stiff_guesses(prm, ln_T_top, mismatch, smoothing):
    """Roots hidden where the fixed-step scan failed, found with the stiff integrator.

    Under the asymptotic free surface a cold top has a tail whose e-folding
    length T∞*/A can be 1e-6 of the depth: explicit RK4 is unstable there at
    any practical step, while the adaptive BDF/Adams integrator is not.  Only
    brackets that involve such a re-shot point are returned (the others are
    already bracketed by the scan).
    """
    if not condition(prm).thin_top_layer:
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
        shot = shooting.shoot(prm, float(ln_T_top[i]), smoothing=smoothing, max_evaluations=5000)
        m[i] = np.nan if shot is None else shot.mismatch
    out = []
    for i, j in shooting.bracket_roots(ln_T_top, m):
        if not (bad[i] or bad[j]):
            continue
        from scipy.optimize import brentq

        def f(v):
            shot = shooting.shoot(prm, v, smoothing=smoothing, max_evaluations=5000)
            return np.nan if shot is None else shot.mismatch

        try:
            root = brentq(f, ln_T_top[i], ln_T_top[j], xtol=1e-10)
        except (ValueError, RuntimeError):
            continue  # a shot inside the bracket failed: no usable root here
        shot = shooting.shoot(prm, root, smoothing=smoothing, max_evaluations=5000)
        if shot is not None:
            out.append((shot.ln_T_top, shot.at))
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

    if not condition(prm).picard or prm.include_f4:
        surfaces = " or ".join(name for name, cond in FREE_SURFACES.items() if cond.picard)
        raise CaseError(f"{case.source}: numerics.method: 'picard' is the paper's scheme for the {surfaces} "
                        f"surface with f4 = 0; use 'newton' with model.free_surface = {prm.free_surface!r}, "
                        f"f4 = {str(prm.include_f4).lower()}")
    grid = problem.grid
    smoothing = problem.options.lock_smoothing
    ln_T_top, mismatch, paths = shooting.refined_scan(
        prm, np.linspace(*scan["lnT_range"], scan["n_scan"]), scan["n_steps"], smoothing)
    guesses = shooting.bracket_profiles(prm, ln_T_top, mismatch, paths, grid.Y, smoothing, scan["n_steps"])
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
    case = checked_arguments("find_solutions", case, theta_deg=theta_deg, H_over_d=H_over_d,
                             grid_points=grid_points, scan=scan)
    prm = case.flow_parameters()
    problem = _problem(case, prm, grid_points)
    solutions, _ = _converge_seeds(case, problem, prm, {**SCAN_DEFAULTS, **(scan or {})})
    return sorted(solutions, key=lambda s: -s.nu_mean)


def _richardson(case, sol: Solution, grid_points, options: NewtonOptions) -> Solution:
    """``sol`` (converged on n points) refined to 2n − 1 and 4n − 3 points, with m_T*, ṁ*, u*_slip
    extrapolated from the two finest (numerics.richardson; docs/model.md §7).

    The box scheme's error is c h² + O(h³) on every grid family of
    :mod:`chutecli.numerics.grids` (observed order 2.00 ± 0.02 also for thick
    blocks on thin shear layers, because the cell moments of max(0, x) keep
    the error smooth as the lock point moves through the grid), so
    q₄ + (q₄ − q₂)/3 removes the h² term.  Measured against Richardson from
    2561 and 5121 points (itself checked against 1281/2561 to ≤ 2e-8), the
    extrapolation from 321 and 641 is within 2.8e-6 in the 12 flows of
    tests/integration/test_accuracy.py, where the 161-point values were up to 1.9e-2 off.
    The two refinements cost 3–4 Newton steps each from the interpolated
    coarser state.  ``estimated_error`` is the difference of the
    extrapolations from (n, 2n − 1) and (2n − 1, 4n − 3) over 2³ − 1: the
    remaining error falls at order 3–4.5 in these flows, so this errs on the
    high side.  Under the asymptotic surface all three grids are clustered on
    the converged T*(1), one family.  Above n = 5001 (4n − 3 > 20001, where the
    residual's round-off floor nears the tolerance) ``sol`` is returned as it is
    (``richardson`` None: its numbers say N = n).
    """
    from .case import GRID_POINTS_RANGE

    prm = sol.parameters
    n = int(grid_points or case.numerics.grid_points)
    if grids.refined_counts(n)[1] > GRID_POINTS_RANGE[1]:
        return sol  # the finest grid would pass the residual's round-off floor: the n-point answer, as such
    T_top = float(sol.T_star[-1])
    grid = disc.Grid(sol.Y)
    targets = [grids.solve_grid(prm, m, T_top) for m in (n, *grids.refined_counts(n))]
    names = ("holdup", "flow_rate", "slip_velocity")
    same = targets[0] == grid  # sol is on the n-point grid already: nothing to solve there
    # the refinements in one call (compiled, with their functionals, when the kernels cover the case)
    results, q = refine(prm, sol.state, grid, targets[1:] if same else targets, options)
    for target, result in zip(targets[1:] if same else targets, results):
        if not result.converged:
            raise SolverError(
                f"the solve converged on {n} points but not on the refined grid of {target.n_points} "
                f"({result.message}, residual {result.residual_norm:.3e}); near a fold the finer grids "
                f"may have no state close by: set numerics.richardson = false for the {n}-point answer, "
                f"or change -n; {_describe(prm)}",
                residual_norm=result.residual_norm, iterations=result.iterations, parameters=prm)

    def level(x, target, residual, iterations):
        return solution_from_state(x, target, prm, case_name=sol.case_name, start=sol.start, converged=True,
                                   residual_norm=residual, iterations=iterations, model=sol.model,
                                   n_solutions_found=sol.n_solutions_found)

    last = results[-1]
    finest = level(last.x, targets[-1], last.residual_norm, last.iterations)
    if q is None:
        levels = [level(r.x, t, r.residual_norm, r.iterations) for t, r in zip(targets[-len(results):], results)]
        q = np.array([[getattr(s, k) for k in names] for s in levels])
        T_tops = [float(s.T_star[-1]) for s in levels]
    else:
        T_tops = [float(np.exp(disc.split(r.x)[1][-1])) for r in results]
    if same:
        q = np.vstack([[getattr(sol, k) for k in names], q])
        T_tops = [T_top, *T_tops]
    extrapolated = grids.richardson(q[2], q[1])
    previous = grids.richardson(q[1], q[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        order = np.log2(np.abs((q[0] - q[1]) / (q[1] - q[2])))
        estimated = (previous - extrapolated) / 7.0 / extrapolated
    info = {
        **dict(zip(names, map(float, extrapolated))),
        "on_profile_grid": dict(zip(names, map(float, q[2]))),
        "grid_points": [t.n_points for t in targets],
        "observed_order": dict(zip(names, map(float, order))),
        "estimated_error": dict(zip(names, map(float, estimated))),
        "T_star_top": T_tops,
    }
    from dataclasses import replace

    return replace(finest, richardson=info)


def solve(case, *, theta_deg=None, H_over_d=None, start=None, grid_points=None,
          initial: Solution | None = None, scan=None) -> Solution:
    """Solve one steady, fully developed chute flow (docs/model.md §4).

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
        Override ``case.numerics.grid_points`` (n).
    initial : Solution, optional
        Warm start from a converged neighbour (another depth or inclination);
        no scan is run and ``start`` is recorded as "warm".

    Returns
    -------
    Solution
        With ``case.numerics.richardson`` (the default) and Newton, the
        n-point solution refined to 2n − 1 and 4n − 3 points: m_T*, ṁ*,
        u*_slip are Richardson-extrapolated from those two (within ~3e-6 of
        the grid-converged values in tests/integration/test_accuracy.py at n = 161, where
        the n-point values are up to 2 % off), and the profiles are the
        (4n − 3)-point grid's (``Solution.richardson`` says so).

    Raises
    ------
    SolverError
        When no solution converged; the message gives the residual, the
        iteration count and the parameters.
    """
    case = checked_arguments("solve", case, theta_deg=theta_deg, H_over_d=H_over_d, grid_points=grid_points,
                             start=start, scan=scan, initial=initial)
    prm = case.flow_parameters()
    problem = _problem(case, prm, grid_points)
    start = case.numerics.start if start is None else start
    if initial is not None:
        if condition(prm).thin_top_layer:
            n_uniform = int(grid_points or case.numerics.grid_points)
            problem = DiscreteProblem(prm, clustered_grid(prm, initial.T_star[-1], n_uniform), problem.options)
        x0 = interpolate_state(initial.state, disc.Grid(initial.Y), problem.grid, prm)
        result = problem.solve(x0)
        if not result.converged:
            raise SolverError(
                f"Newton did not converge from the warm start ({result.message}): residual "
                f"{result.residual_norm:.3e} after {result.iterations} iterations"
                f"{_stall_hint(result.residual_norm, case, problem.grid.n_points)}; {_describe(prm)}",
                residual_norm=result.residual_norm, iterations=result.iterations, parameters=prm)
        warm = solution_from_state(
            result.x, problem.grid, prm, case_name=case.name, start="warm", converged=True,
            residual_norm=result.residual_norm, iterations=result.iterations, model=model_options(case))
        return _richardson(case, warm, grid_points, problem.options) if case.numerics.richardson else warm

    scan_options = {**SCAN_DEFAULTS, **(scan or {})}
    if case.numerics.method == "picard":
        return _solve_picard(case, problem, prm, start, scan_options)
    solutions, failure = _converge_seeds(case, problem, prm, scan_options)
    if not solutions:
        if failure is None:
            hint = no_steady_state_hint(prm)
            hint = f" ({hint})" if hint else ""
            raise SolverError(
                f"no steady solution found: the surface-temperature scan over ln T*(1) in "
                f"{tuple(scan_options['lnT_range'])} bracketed no root{hint}; {_describe(prm)}", parameters=prm)
        raise SolverError(
            f"Newton did not converge ({failure.message}): residual {failure.residual_norm:.3e} "
            f"after {failure.iterations} iterations"
            f"{_stall_hint(failure.residual_norm, case, problem.grid.n_points)}; {_describe(prm)}",
            residual_norm=failure.residual_norm, iterations=failure.iterations, parameters=prm)
    if start == "loose":
        chosen = min(solutions, key=lambda s: s.nu_mean)
    elif start == "dense":
        chosen = max(solutions, key=lambda s: s.nu_mean)
    else:
        raise ValueError(f"start must be 'loose' or 'dense', got {start!r}")
    from dataclasses import replace

    chosen = replace(chosen, start=start, n_solutions_found=len(solutions))
    return _richardson(case, chosen, grid_points, problem.options) if case.numerics.richardson else chosen
