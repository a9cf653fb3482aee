"""Section 0: single-solve costs (cold solve, Newton from the scan guess, a warm continuation step, the pieces of one Newton iteration)."""

from __future__ import annotations

import math

import chutecli
import numpy as np
from chutecli import api
from chutecli.analysis import accuracy
from chutecli.numerics import compiled
from chutecli.numerics import discretisation as disc
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles
from chutecli.tracing import TRACE_DEFAULTS

from .common import N_PAPER, WARM_DS, log, loose_guess, ms, scan_guesses, stats, table, time_repeats

# ---------------------------------------------------------------------------
# 0. single-solve costs
# ---------------------------------------------------------------------------

def section0(opts):
    log("\n## 0. Single-solve costs (smooth base, θ = 16°, H/d = 20: the built-in default case)")
    case = chutecli.default_case()
    res = {"case": f"{case.name}, θ = {case.flow.theta_deg:g}°, H/d = {case.flow.H_over_d:g}"}
    rows = []
    # cold solves
    for n in (case.numerics.grid_points, N_PAPER):
        label = f"N = {n}" + (" (case default)" if n == case.numerics.grid_points else "")
        kw = {} if n == case.numerics.grid_points else {"grid_points": n}
        ts, sol = time_repeats(lambda: chutecli.solve(case, **kw), opts.cold_repeats)
        res[f"cold_solve_N{n}"] = {**stats(ts), "mdot_star": sol.flow_rate, "n_solutions_found": sol.n_solutions_found}
        rows.append([f"cold solve chutecli.solve(case), {label}", ms(np.median(ts)), len(ts),
                     f"ṁ* = {sol.flow_rate:.6g}; scan found {sol.n_solutions_found}"])
    # the same on one thread: the compiled scan is the only part on numba's thread pool
    res["scan_threads"] = compiled.scan_threads() if compiled.enabled() else 1
    if compiled.enabled():
        old_threads = compiled.set_scan_threads(1)
        try:
            ts, sol = time_repeats(lambda: chutecli.solve(case), opts.cold_repeats)
        finally:
            compiled.set_scan_threads(old_threads)
        res[f"cold_solve_one_thread_N{case.numerics.grid_points}"] = stats(ts)
        rows.append([f"cold solve, the scan on one thread, N = {case.numerics.grid_points}", ms(np.median(ts)),
                     len(ts), "set_scan_threads(1), as in a --jobs worker"])
    # the scan alone
    prm = case.flow_parameters()
    grid81 = disc.Grid.uniform(N_PAPER)
    ts, _ = time_repeats(lambda: scan_guesses(prm, grid81), opts.cold_repeats)
    res["scan_only"] = stats(ts)
    rows.append(["  of which: surface-temperature scan + brackets", ms(np.median(ts)), len(ts),
                 f"{api.SCAN_DEFAULTS['n_scan']} surface temperatures × {api.SCAN_DEFAULTS['n_steps']} RK4 steps"])
    # Newton from the scan guess
    for n in (N_PAPER, case.numerics.grid_points):
        grid = disc.Grid.uniform(n)
        u, lnT, G, z, info = loose_guess(prm, grid)
        x0 = state_from_profiles(prm, u, lnT, G, z)
        problem = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance,
                                                           maxiter=case.numerics.max_iterations))
        ts, r = time_repeats(lambda: problem.solve(x0), opts.newton_repeats)
        res[f"newton_from_scan_guess_N{n}"] = {**stats(ts), "iterations": r.iterations, "converged": r.converged,
                                               "per_iteration": float(np.median(ts)) / max(r.iterations, 1), **info}
        rows.append([f"Newton from the scan guess, N = {n}", ms(np.median(ts)), len(ts),
                     f"{r.iterations} iterations, {ms(np.median(ts) / max(r.iterations, 1))}/iteration"])
    # the grid-error estimate chute solve adds (Richardson against (n + 1)/2 points)
    from chutecli.case import apply_overrides

    for label, c in (("", case), (", asymptotic surface", apply_overrides(case, ["model.free_surface=asymptotic"]))):
        sol = chutecli.solve(c)
        ts, est = time_repeats(lambda: accuracy.discretisation_error(c, sol), opts.newton_repeats)
        key = "grid_error_estimate" + ("_asymptotic" if label else "")
        res[key] = {**stats(ts), "grid_points": sol.grid_points,
                    "mdot_star_error": est.errors.get("mdot_star"), "reason": est.reason}
        rows.append([f"grid-error estimate of chute solve, N = {case.numerics.grid_points}{label}", ms(np.median(ts)),
                     len(ts), f"{sol.grid_points} points; ṁ* error est. {est.errors.get('mdot_star', float('nan')):+.2e}"])
    # pieces of one Newton iteration at N = 81
    grid = grid81
    u, lnT, G, z, _ = loose_guess(prm, grid)
    problem = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance))
    x = problem.solve(state_from_profiles(prm, u, lnT, G, z)).x
    from chutecli.numerics import banded
    r, ab = problem.evaluate(x)
    how = ("analytic, compiled kernel" if compiled.enabled() else
           "numpy: the chain rule above the pointwise physics, complex steps only through f2, f3, f5, f4, "
           "the kink's cell moments and the base rows")
    lu = "compiled band LU" if compiled.enabled() else "LAPACK dgbtrf/dgbtrs via scipy"
    pieces = {
        "residual (real, one evaluation)": lambda: problem.residual(x),
        # residual_and_jacobian, not problem.evaluate: that reuses the residual the line search computed
        f"residual + banded Jacobian ({how})": lambda: disc.residual_and_jacobian(x, grid, prm, 0.0,
                                                                                 depth_derivative=False),
        f"banded LU factor + solve ({lu}, 5N unknowns)": lambda: banded.solve(ab, disc.BANDWIDTH, -r),
    }
    res["newton_iteration_pieces_N81"] = {}
    for name, fn in pieces.items():
        ts, _ = time_repeats(fn, opts.micro_repeats)
        res["newton_iteration_pieces_N81"][name] = stats(ts)
        rows.append([f"  one Newton iteration, N = 81: {name}", ms(np.median(ts)), len(ts), ""])
    # warm continuation step
    ws = warm_step(prm, N_PAPER, opts.warm_repeats)
    res["warm_step_N81"] = ws
    rows.append([f"warm step Continuation.step_from(ds = {WARM_DS}), N = 81", ms(ws["median"]), ws["n"],
                 f"{ws['corrector_iterations']} corrector iterations"])
    fam = ChuteFamily(prm, grid)
    p = math.log(prm.A)
    ts, _ = time_repeats(lambda: fam.jacobian(x, p), opts.micro_repeats)
    res["warm_step_pieces_N81"] = {"ChuteFamily.jacobian (F, F_x, F_p)": stats(ts)}
    rows.append(["  of which per corrector iteration: ChuteFamily.jacobian", ms(np.median(ts)), len(ts), ""])
    ts, _ = time_repeats(lambda: fam.residual(x, p), opts.micro_repeats)
    res["warm_step_pieces_N81"]["ChuteFamily.residual"] = stats(ts)
    rows.append(["  of which per corrector iteration: ChuteFamily.residual", ms(np.median(ts)), len(ts), ""])
    log(table(["what", "median", "runs", "note"], rows))
    return res


def converged_point(prm, n):
    """A converged Newton state at N = n (smooth-16° default case), from the scan guess."""
    grid = disc.Grid.uniform(n)
    u, lnT, G, z, _ = loose_guess(prm, grid)
    r = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-10)).solve(state_from_profiles(prm, u, lnT, G, z))
    if not r.converged:
        raise RuntimeError(f"no converged point at N = {n}")
    return grid, r.x


def warm_step(prm, n, repeats, grid_x=None):
    """Median time of one Continuation.step_from(point, ds = 0.05) from a converged point at N = n."""
    grid, x = grid_x or converged_point(prm, n)
    fam = ChuteFamily(prm, grid)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": 1e-10})
    p0 = math.log(prm.A)
    tx, tp = cont.tangent(x, p0)
    pt = cont.point(x, p0, tx, tp, 0.0)
    ts, new = time_repeats(lambda: cont.step_from(pt, WARM_DS), repeats)
    if new is None:
        raise RuntimeError(f"the warm step failed at N = {n}")
    return {**stats(ts), "corrector_iterations": new.iterations, "ds": WARM_DS,
            "H_over_d_after": float(np.exp(new.p))}
