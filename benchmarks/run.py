#!/usr/bin/env python
"""Benchmark suite: Newton (this package) against the paper's Picard iteration (docs/model.md §7).

One command, no arguments needed::

    python benchmarks/run.py            # full run (a few minutes on 2 cores), writes benchmarks/results.json
    python benchmarks/run.py --quick    # smoke run (fewer repeats, no sweep), writes benchmarks/results-quick.json

Sections (see benchmarks/README.md for every definition):

0. single-solve costs: cold solve, Newton from the scan guess, warm continuation step,
   the pieces of one Newton iteration;
1. cost per converged point, Newton vs Picard, same grid (N = 81), same starting guess,
   same process — with each solver's own stopping rule and at equal accuracy of ṁ*;
2. the paper's procedure along the smooth 16° curve (H/d 1 → 60 and back, each Picard
   run started from the previous converged state) against Newton with continuation;
3. wall time of ``chute sweep --theta 15:18:0.5`` with --jobs 1 and --jobs 2;
4. time per converged point against N (81 … 1281) and the fitted exponent;
5. peak memory of the sweep;
6. where the time goes (pyinstrument) for one warm step and one cold solve.

Nothing here asserts anything: it measures and reports, and compares with the targets
of the issue.  It imports the installed package and changes no file outside benchmarks/.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import importlib.util
import json
import math
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES = ROOT / "cases"

import chutecli  # noqa: E402
from chutecli.output.files import _jsonable  # noqa: E402  (the JSON conventions of every output)
from chutecli import api  # noqa: E402
from chutecli.analysis import accuracy  # noqa: E402
from chutecli.analysis.branches import stability_from_slopes  # noqa: E402
from chutecli.model import equations as eq  # noqa: E402
from chutecli.numerics import compiled  # noqa: E402
from chutecli.numerics import discretisation as ds  # noqa: E402
from chutecli.numerics import picard as pc  # noqa: E402
from chutecli.numerics import shooting  # noqa: E402
from chutecli.numerics.continuation import Continuation  # noqa: E402
from chutecli.numerics.family import ChuteFamily  # noqa: E402
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state, state_from_profiles  # noqa: E402
from chutecli.tracing import TRACE_DEFAULTS, trace_inclination  # noqa: E402

#: The issue's targets.
TARGETS = {
    "newton_vs_picard_ratio_min": 100.0,     # Newton ≥ 100× faster per converged point (equal accuracy)
    "warm_step_ms_max": 2.0,                 # warm continuation step at N = 81, median
    "cold_solve_ms_max": 30.0,               # chutecli.solve(case) from nothing
    "sweep_jobs2_s_max": 10.0,               # chute sweep --theta 15:18:0.5 --jobs 2
    "scaling_exponent_max": 1.2,             # cost per point ∝ N^k, k ≤ 1.2
    "sweep_peak_memory_mb_max": 300.0,       # peak memory of the sweep
}

ACCURACY = 1e-6          # equal-accuracy criterion |ṁ* − ṁ*_ref|/ṁ*_ref
N_PAPER = 81             # the paper's grid
SECTION1_CASES = [("smooth", "jnj1990-smooth.toml", 16.0, h) for h in (5.0, 10.0, 20.0)] + \
                 [("rough", "jnj1990-rough.toml", 19.0, h) for h in (5.0, 10.0, 20.0)]
SCALING_N = (81, 161, 321, 641, 1281)
WARM_DS = 0.05           # arclength step of a typical trace (tracing.TRACE_DEFAULTS["ds"])


# ---------------------------------------------------------------------------
# small utilities
# ---------------------------------------------------------------------------

def log(msg=""):
    print(msg, flush=True)


def stats(ts):
    a = np.asarray(ts, float)
    if a.size == 0:
        return {"n": 0, "median": float("nan"), "min": float("nan"), "max": float("nan"), "iqr": float("nan")}
    q1, q3 = np.percentile(a, [25, 75])
    return {"n": int(a.size), "median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()),
            "iqr": float(q3 - q1)}


def time_repeats(fn, repeats, warmup=1):
    """Wall times (perf_counter) of ``repeats`` calls of fn after ``warmup`` untimed calls; returns (times, last result)."""
    out = None
    for _ in range(warmup):
        out = fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return ts, out


def ms(x):
    if x is None or not np.isfinite(x):
        return "—"
    return f"{x:.3g} s" if x >= 1.0 else f"{1e3 * x:.3g} ms"


def fmt(x, spec=".3g"):
    if x is None:
        return "—"
    if isinstance(x, float) and not np.isfinite(x):
        return "—"
    return format(x, spec)


def table(headers, rows, title=None, left=None):
    """Plain fixed-width table (returned as a string); text columns (default the first and any whose
    header is a word like 'note', 'status', 'function') are left-justified."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    if left is None:
        left = {0} | {i for i, h in enumerate(headers) if h in ("note", "status", "function", "measured", "goal",
                                                                 "per process (VmHWM)", "what", "case", "run")}
    just = [(str.ljust if i in left else str.rjust) for i in range(len(headers))]
    lines = []
    if title:
        lines.append(title)
    for k, r in enumerate(cells):
        lines.append("  ".join(j(c, w) for j, c, w in zip(just, r, widths)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)




def mdot_picard(prm, Y, nu, u):
    """ṁ* = A^{3/2} (sinθ)^½ ∫ν u* dY (trapezium rule; force-balance surface, no tail) — docs/model.md §6."""
    return float(prm.A ** 1.5 * math.sqrt(prm.sin_theta) * np.trapezoid(nu * u, Y))


def mdot_state(x, grid, prm):
    """ṁ* of a Newton-layout state (same formula as Solution.flow_rate for the force-balance surface)."""
    u, _, _, _, z = ds.split(np.asarray(x, float))
    return mdot_picard(prm, grid.Y, eq.volume_fraction_from_logit(z, prm.nu0), u)


def lnT_top_state(x):
    return float(ds.split(np.asarray(x, float))[1][-1])


def scan_guesses(prm, grid):
    """The surface-temperature scan of chutecli.solve and its bracket profiles on ``grid``."""
    sc = api.SCAN_DEFAULTS
    scanned = shooting.refined_scan(prm, np.linspace(*sc["lnT_range"], sc["n_scan"]), sc["n_steps"], 0.0)
    guesses = shooting.bracket_profiles(prm, *scanned, grid.Y, 0.0, sc["n_steps"])
    return scanned, guesses


def loose_guess(prm, grid, tol=1e-10):
    """The starting guess solve(start="loose") converges: the scan bracket with the lowest mean ν.

    If Newton does not converge from the bracket profile, the root is refined with the
    adaptive integrator exactly as chutecli.api does; that refined profile is then the
    guess given to *both* solvers.  Returns (u, lnT, G, z, info).
    """
    scanned, guesses = scan_guesses(prm, grid)
    if not guesses:
        raise RuntimeError("the scan bracketed no root")
    mean_nu = [np.trapezoid(eq.volume_fraction_from_logit(z, prm.nu0), grid.Y) for _, z, _, _, _ in guesses]
    k = int(np.argmin(mean_nu))
    s, z, lnT, G, u = guesses[k]
    info = {"n_brackets": len(guesses), "lnT_top_guess": float(s), "guess": "scan bracket profile"}
    x0 = state_from_profiles(prm, u, lnT, G, z)
    if not DiscreteProblem(prm, grid, NewtonOptions(tol=tol)).solve(x0).converged:
        shot = api._refine_root(prm, s, api._local_spacing(scanned[0], s), 0.0)
        if shot is None:
            raise RuntimeError("neither the bracket profile nor the refined shot gives a guess")
        z, lnT, G, u = shot.at(grid.Y)
        info["guess"] = "refined adaptive shot (Newton fails from the bracket profile, as in chutecli.api)"
    return u, lnT, G, z, info


class StallStop:
    """Picard callback: record iterates (optional) and stop when the change stalls."""

    def __init__(self, record=False, window=2000):
        self.record = record
        self.window = window
        self.iterates = []
        self.best = np.inf
        self.best_it = 0
        self.stalled = False

    def __call__(self, it, u, T, change):
        if self.record:
            self.iterates.append((u.copy(), T.copy()))
        if change < 0.999 * self.best:
            self.best, self.best_it = change, it
        if it - self.best_it > self.window:
            self.stalled = True
            return True
        return False


def picard_iterate_mdots(prm, grid, iterates):
    """ṁ* of each recorded Picard iterate (u_k, ν(T_k)); ν from the scheme's own momentum march."""
    h = float(grid.Y[1] - grid.Y[0])
    out = np.empty(len(iterates))
    nu = None
    with np.errstate(all="ignore"):
        for k, (u, T) in enumerate(iterates):
            nu, _, _ = pc.momentum_march(T, prm, h, nu)
            out[k] = mdot_picard(prm, grid.Y, nu, u)
    return out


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
    grid81 = ds.Grid.uniform(N_PAPER)
    ts, _ = time_repeats(lambda: scan_guesses(prm, grid81), opts.cold_repeats)
    res["scan_only"] = stats(ts)
    rows.append(["  of which: surface-temperature scan + brackets", ms(np.median(ts)), len(ts),
                 f"{api.SCAN_DEFAULTS['n_scan']} surface temperatures × {api.SCAN_DEFAULTS['n_steps']} RK4 steps"])
    # Newton from the scan guess
    for n in (N_PAPER, case.numerics.grid_points):
        grid = ds.Grid.uniform(n)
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
    how = "analytic, compiled kernel" if compiled.enabled() else "complex step of the numpy residual, 10 colours"
    lu = "compiled band LU" if compiled.enabled() else "LAPACK dgbtrf/dgbtrs via scipy"
    pieces = {
        "residual (real, one evaluation)": lambda: problem.residual(x),
        f"residual + banded Jacobian ({how})": lambda: problem.evaluate(x),
        f"banded LU factor + solve ({lu}, 5N unknowns)": lambda: banded.solve(ab, ds.BANDWIDTH, -r),
    }
    res["newton_iteration_pieces_N81"] = {}
    for name, fn in pieces.items():
        ts, _ = time_repeats(fn, opts.micro_repeats)
        res["newton_iteration_pieces_N81"][name] = stats(ts)
        rows.append([f"  one Newton iteration, N = 81: {name}", ms(np.median(ts)), len(ts), ""])
    # warm continuation step
    ws = warm_step(prm, N_PAPER, opts.warm_repeats)
    res["warm_step_N81"] = ws
    rows.append([f"warm step Continuation._step_from(ds = {WARM_DS}), N = 81", ms(ws["median"]), ws["n"],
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
    grid = ds.Grid.uniform(n)
    u, lnT, G, z, _ = loose_guess(prm, grid)
    r = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-10)).solve(state_from_profiles(prm, u, lnT, G, z))
    if not r.converged:
        raise RuntimeError(f"no converged point at N = {n}")
    return grid, r.x


def warm_step(prm, n, repeats, grid_x=None):
    """Median time of one Continuation._step_from(point, ds = 0.05) from a converged point at N = n."""
    grid, x = grid_x or converged_point(prm, n)
    fam = ChuteFamily(prm, grid)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": 1e-10})
    p0 = math.log(prm.A)
    tx, tp = cont.tangent(x, p0)
    pt = cont._point(x, p0, tx, tp, 0.0)
    ts, new = time_repeats(lambda: cont._step_from(pt, WARM_DS), repeats)
    if new is None:
        raise RuntimeError(f"the warm step failed at N = {n}")
    return {**stats(ts), "corrector_iterations": new.iterations, "ds": WARM_DS,
            "H_over_d_after": float(np.exp(new.p))}


# ---------------------------------------------------------------------------
# 1. cost per converged point: Newton vs Picard
# ---------------------------------------------------------------------------

def section1(opts):
    log(f"\n## 1. Cost per converged point, Newton vs Picard (N = {N_PAPER}, same guess, same process)")
    out = []
    for base, fname, theta, hd in SECTION1_CASES:
        case = chutecli.load_case(CASES / fname).with_flow(theta_deg=theta, H_over_d=hd)
        prm = case.flow_parameters()
        grid = ds.Grid.uniform(N_PAPER)
        u0, lnT0, G0, z0, info = loose_guess(prm, grid, case.numerics.tolerance)
        T0 = np.exp(lnT0)
        x0 = state_from_profiles(prm, u0, lnT0, G0, z0)
        row = {"base": base, "theta_deg": theta, "H_over_d": hd, "grid_points": N_PAPER, **info}

        # --- references, each solver's own fixed point on this grid -----------------
        nref = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-12, maxiter=60)).solve(x0)
        q_nref = mdot_state(nref.x, grid, prm)
        rec = StallStop(record=True, window=opts.stall_window)
        pref = pc.picard_solve(prm, grid, u0, T0, tol=1e-12, maxiter=opts.picard_ref_maxiter, callback=rec)
        q_pref = mdot_picard(prm, grid.Y, pref.nu, pref.u)
        q_it = picard_iterate_mdots(prm, grid, rec.iterates)
        err_it = np.abs(q_it - q_pref) / abs(q_pref)
        row["reference"] = {
            "newton": {"mdot_star": q_nref, "converged_to_1e-12": nref.converged, "residual": nref.residual_norm,
                       "iterations": nref.iterations},
            "picard": {"mdot_star": q_pref, "converged_to_1e-12": pref.converged, "stalled": rec.stalled,
                       "iterations": pref.iterations, "last_change": pref.max_change, "message": pref.message},
            "gap_between_fixed_points": abs(q_pref - q_nref) / abs(q_nref),
        }
        same_branch = abs(q_pref - q_nref) / abs(q_nref) < 0.05

        # --- iteration counts at equal accuracy ------------------------------------
        below = err_it <= ACCURACY
        k_first = int(np.argmax(below)) + 1 if below.any() else None
        above = np.nonzero(~below)[0]
        k_stay = (int(above[-1]) + 2 if above.size else 1) if below.any() and below[-1] else None
        if k_stay is not None and k_stay > len(err_it):
            k_stay = None
        nk, nerr = None, None
        for k in range(1, 61):
            rk = DiscreteProblem(prm, grid, NewtonOptions(tol=0.0, maxiter=k)).solve(x0)
            e = abs(mdot_state(rk.x, grid, prm) - q_nref) / abs(q_nref)
            if e <= ACCURACY:
                nk, nerr = k, e
                break
        # --- timed runs, interleaved -------------------------------------------------
        newton_rule = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance,
                                                               maxiter=case.numerics.max_iterations))
        newton_acc = DiscreteProblem(prm, grid, NewtonOptions(tol=0.0, maxiter=nk or 60))

        def run_newton_rule():
            return newton_rule.solve(x0)

        def run_newton_acc():
            return newton_acc.solve(x0)

        def run_picard_rule():
            return pc.picard_solve(prm, grid, u0, T0)

        def run_picard_first():
            return pc.picard_solve(prm, grid, u0, T0, tol=0.0, maxiter=k_first)

        def run_picard_stay():
            return pc.picard_solve(prm, grid, u0, T0, tol=0.0, maxiter=k_stay)

        timings = {k: [] for k in ("newton_rule", "newton_acc", "picard_rule", "picard_first", "picard_stay")}
        last = {}
        # warm-up (imports, caches)
        run_newton_rule(); run_newton_acc()
        n_rounds = max(opts.newton_repeats, opts.picard_repeats)
        for r in range(n_rounds):
            jobs = []
            if r < opts.newton_repeats:
                jobs += [("newton_rule", run_newton_rule), ("newton_acc", run_newton_acc)]
            if r < opts.picard_repeats:
                jobs.append(("picard_rule", run_picard_rule))
                if k_first is not None:
                    jobs.append(("picard_first", run_picard_first))
                if k_stay is not None and k_stay != k_first:
                    jobs.append(("picard_stay", run_picard_stay))
            for name, fn in jobs:
                gc.collect()
                t = time.perf_counter()
                last[name] = fn()
                timings[name].append(time.perf_counter() - t)
        nr, pr = last["newton_rule"], last["picard_rule"]
        q_nr = mdot_state(nr.x, grid, prm)
        q_pr = mdot_picard(prm, grid.Y, pr.nu, pr.u)
        row["own_stopping_rule"] = {
            "newton": {**stats(timings["newton_rule"]), "iterations": nr.iterations, "converged": nr.converged,
                       "rule": f"max scaled residual ≤ {case.numerics.tolerance:g}",
                       "mdot_error": abs(q_nr - q_nref) / abs(q_nref)},
            "picard": {**stats(timings["picard_rule"]), "iterations": pr.iterations, "converged": pr.converged,
                       "rule": "every relative change < 1e-4 (0.01 %), relaxation 0.2 (the paper's)",
                       "mdot_error": abs(q_pr - q_pref) / abs(q_pref), "message": pr.message},
        }
        row["own_stopping_rule"]["ratio_picard_over_newton"] = (
            row["own_stopping_rule"]["picard"]["median"] / row["own_stopping_rule"]["newton"]["median"])
        acc = {"criterion": f"|ṁ* − ṁ*_ref|/ṁ*_ref ≤ {ACCURACY:g}, each against its own fixed point",
               "newton": {**stats(timings["newton_acc"]), "iterations": nk, "mdot_error": nerr}}
        if k_first is not None:
            acc["picard_first"] = {**stats(timings["picard_first"]), "iterations": k_first,
                                   "mdot_error": float(err_it[k_first - 1])}
            acc["ratio_picard_over_newton"] = acc["picard_first"]["median"] / acc["newton"]["median"]
        else:
            acc["picard_first"] = {"iterations": None, "note": "Picard never reached the accuracy"}
            acc["ratio_picard_over_newton"] = None
        if k_stay is not None:
            t_stay = (np.median(timings["picard_stay"]) if timings["picard_stay"] else acc["picard_first"]["median"])
            acc["picard_stays_below"] = {"iterations": k_stay, "median": float(t_stay)}
            acc["ratio_stays_below"] = float(t_stay) / acc["newton"]["median"]
        row["equal_accuracy"] = acc
        row["picard_time_per_iteration"] = (row["own_stopping_rule"]["picard"]["median"] / max(pr.iterations, 1))
        row["newton_time_per_iteration"] = (row["own_stopping_rule"]["newton"]["median"] / max(nr.iterations, 1))
        row["same_branch"] = bool(same_branch)
        out.append(row)
        log(f"  {base} {theta:g}° H/d = {hd:g}: Newton {ms(row['own_stopping_rule']['newton']['median'])}, "
            f"Picard {ms(row['own_stopping_rule']['picard']['median'])} (rule); at 1e-6: "
            f"Newton {ms(acc['newton']['median'])}, Picard "
            f"{ms(acc['picard_first'].get('median', float('nan')))}")

    rows = []
    for r in out:
        o, a = r["own_stopping_rule"], r["equal_accuracy"]
        rows.append([f"{r['base']} {r['theta_deg']:g}°" + (" †" if r["guess"].startswith("refined") else ""),
                     f"{r['H_over_d']:g}",
                     ms(o["newton"]["median"]), o["newton"]["iterations"], fmt(o["newton"]["mdot_error"], ".1e"),
                     ms(o["picard"]["median"]), o["picard"]["iterations"], fmt(o["picard"]["mdot_error"], ".1e"),
                     fmt(o["ratio_picard_over_newton"], ".0f") + "×"])
    log(table(["case", "H/d", "Newton", "its", "ṁ* err", "Picard", "its", "ṁ* err", "Picard/Newton"], rows,
              "\n1a. Each solver with its own stopping rule (Newton: residual ≤ 1e-10; Picard: the paper's "
              "'every change < 0.01 %')\n    ṁ* err = |ṁ* − ṁ*_ref|/ṁ*_ref against the solver's own converged "
              "fixed point on the same grid; † = guess is the refined adaptive shot (Newton fails from the "
              "bracket profile there)"))
    rows = []
    for r in out:
        a = r["equal_accuracy"]
        pf = a["picard_first"]
        st = a.get("picard_stays_below", {})
        rows.append([f"{r['base']} {r['theta_deg']:g}°" + (" †" if r["guess"].startswith("refined") else ""),
                     f"{r['H_over_d']:g}",
                     ms(a["newton"]["median"]), a["newton"]["iterations"],
                     ms(pf.get("median")), pf.get("iterations") or "never",
                     fmt(a["ratio_picard_over_newton"], ".0f") + "×",
                     st.get("iterations", "—"), fmt(a.get("ratio_stays_below"), ".0f") + "×",
                     fmt(r["reference"]["gap_between_fixed_points"], ".1e")])
    log(table(["case", "H/d", "Newton", "its", "Picard", "its", "ratio", "its(stay)", "ratio(stay)",
               "|ṁ*P−ṁ*N|/ṁ*"], rows,
              f"\n1b. Equal accuracy: time until |ṁ* − ṁ*_ref|/ṁ*_ref ≤ {ACCURACY:g} (the ratio the target is about)\n"
              "    its(stay) = first Picard iteration after which the error stays below; last column: gap between "
              "the two fixed points (the two discretisations, O(h²))"))
    ratios = [r["equal_accuracy"]["ratio_picard_over_newton"] for r in out]
    rule_ratios = [r["own_stopping_rule"]["ratio_picard_over_newton"] for r in out]
    summary = {
        "equal_accuracy_ratio_min": min((x for x in ratios if x is not None), default=None),
        "equal_accuracy_ratio_median": float(np.median([x for x in ratios if x is not None])) if any(
            x is not None for x in ratios) else None,
        "own_rule_ratio_min": min(rule_ratios), "own_rule_ratio_median": float(np.median(rule_ratios)),
        "picard_never_reached": sum(x is None for x in ratios),
    }
    return {"cases": out, "summary": summary}


# ---------------------------------------------------------------------------
# 2. Picard stepping along the smooth 16° curve vs Newton continuation
# ---------------------------------------------------------------------------

def _sheets(curve):
    """Arclength intervals of one traced curve between turning points in H/d: [(s_lo, s_hi), …]."""
    cuts = sorted(e.point.s for e in curve.events if e.name == "parameter")
    s = [pt.s for pt in curve.points]
    edges = [min(s)] + cuts + [max(s)]
    return list(zip(edges[:-1], edges[1:]))


def traced_solutions_at(trace, cont, p):
    """Every traced solution at p = ln(H/d): dicts with ṁ*, ln T*(1), sheet, stability."""
    found = []
    for ci, curve in enumerate(trace.curves):
        pts = sorted(curve.points, key=lambda q: q.s)
        sheets = _sheets(curve)
        for a, b in zip(pts[:-1], pts[1:]):
            fa, fb = a.p - p, b.p - p
            if fa == 0.0:
                pt = a
            elif fa * fb < 0.0:
                pt = cont.locate_level(a, b, "parameter", p, tol=1e-11)
            else:
                continue
            if any(abs(pt.values["ln_T_top"] - f["ln_T_top"]) < 1e-7 for f in found):
                continue
            sheet = next(k for k, (lo, hi) in enumerate(sheets) if lo - 1e-12 <= pt.s <= hi + 1e-12)
            found.append({"curve": ci, "sheet": f"{ci}.{sheet}", "mdot_star": pt.values["flow_rate"],
                          "ln_T_top": pt.values["ln_T_top"], "s": pt.s, "x": pt.x,
                          "stable": stability_from_slopes(pt.slopes["flow_rate"], pt.slopes["holdup"])})
    return found


def section2(opts):
    log("\n## 2. The paper's procedure along the smooth 16° curve vs Newton with continuation (N = 81)")
    case = chutecli.load_case(CASES / "jnj1990-smooth.toml").with_flow(theta_deg=16.0, H_over_d=1.0)
    grid = ds.Grid.uniform(N_PAPER)
    # Newton with continuation: the whole curve, through its folds
    t = time.perf_counter()
    trace = trace_inclination(case, 16.0, (1.0, 60.0), N_PAPER)
    t_trace = time.perf_counter() - t
    fam = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    folds = [{"H_over_d": float(np.exp(e.point.p)), "mdot_star": e.point.values["flow_rate"], "kind": e.kind}
             for c in trace.curves for e in c.events if e.name == "parameter"]
    sheets = []
    for ci, c in enumerate(trace.curves):
        for k, (lo, hi) in enumerate(_sheets(c)):
            inside = [pt for pt in c.points if lo - 1e-12 <= pt.s <= hi + 1e-12]
            A = np.exp([pt.p for pt in inside])
            q = [pt.values["flow_rate"] for pt in inside]
            sheets.append({"sheet": f"{ci}.{k}", "H_over_d": (float(A.min()), float(A.max())),
                           "mdot_star": (float(min(q)), float(max(q)))})
    newton = {"wall_time_s": t_trace, "curves": len(trace.curves), "points": sum(len(c.points) for c in trace.curves),
              "folds_in_H_over_d": folds, "sheets": sheets,
              "end_reasons": [list(c.end_reasons) for c in trace.curves], "gaps": trace.gaps,
              "note": "trace_inclination: scan at 8 seed depths + pseudo-arclength continuation, N = 81"}
    log(f"  Newton continuation: {newton['points']} points on {newton['curves']} curve(s) in {t_trace:.2f} s; "
        f"turning points in H/d at " + ", ".join(f"{f['H_over_d']:.4g} ({f['kind']}, ṁ* = {f['mdot_star']:.4g})"
                                                for f in folds))

    depths = np.exp(np.linspace(0.0, math.log(60.0), opts.picard_depths))
    directions = [("up", depths)] + ([("down", depths[::-1])] if opts.picard_down else [])
    runs = {}
    for name, seq in directions:
        rows, u, T = [], None, None
        prev_sheet = None
        t_total = 0.0
        for hd in seq:
            prm = case.with_flow(H_over_d=float(hd)).flow_parameters()
            p = math.log(float(hd))
            start = "previous converged state"
            if u is None:
                if name == "up":
                    uu, lnT, _, _, _ = loose_guess(prm, grid)
                    u, T = uu, np.exp(lnT)
                    start = "loose scan guess"
                else:
                    # start the downward pass on the state the upward pass reached at H/d = 60
                    last = runs["up"]["_last_state"]
                    u, T = last
                    start = "upward pass's state at H/d = 60"
            t = time.perf_counter()
            res = pc.picard_solve(prm, grid, u, T, maxiter=opts.picard_maxiter)
            dt = time.perf_counter() - t
            t_total += dt
            row = {"H_over_d": float(hd), "start": start, "converged": res.converged, "iterations": res.iterations,
                   "seconds": dt, "message": res.message}
            if not res.converged:
                row["status"] = "failed"
                rows.append(row)
                continue
            q_stop = mdot_picard(prm, grid.Y, res.nu, res.u)
            row["mdot_star"] = q_stop
            row["ln_T_top"] = float(np.log(res.T[-1]))
            # Picard's own fixed point: the same iteration continued from the stopped state
            stall = StallStop(window=opts.stall_window)
            tight = pc.picard_solve(prm, grid, res.u, res.T, tol=1e-10, maxiter=opts.picard_tight_maxiter,
                                    callback=stall)
            q_fp = mdot_picard(prm, grid.Y, tight.nu, tight.u) if np.all(np.isfinite(tight.T)) else float("nan")
            row["fixed_point"] = {"converged_to_1e-10": tight.converged, "extra_iterations": tight.iterations,
                                  "mdot_star": q_fp, "message": tight.message}
            row["stopping_error"] = abs(q_stop - q_fp) / abs(q_fp) if np.isfinite(q_fp) else float("nan")
            # The Newton solution (box scheme) this Picard state corresponds to, on the traced curve:
            # Newton started from the Picard fixed point (or else the stopped state) and matched by
            # ln T*(1); when Newton converges from neither, the nearest traced solution in ṁ*.
            traced = traced_solutions_at(trace, cont, p)
            row["traced_solutions"] = len(traced)
            match, how = None, None
            tries = ([("fixed point", tight)] if np.all(np.isfinite(tight.T)) else []) + [("stopped state", res)]
            for label, pr_ in tries:
                with np.errstate(all="ignore"):
                    nr = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance)).solve(
                        pc.picard_state(pr_, prm))
                if nr.converged and traced:
                    q_n, l_n = mdot_state(nr.x, grid, prm), lnT_top_state(nr.x)
                    cand = min(traced, key=lambda f: abs(f["ln_T_top"] - l_n))
                    if abs(cand["mdot_star"] - q_n) <= 1e-6 * abs(q_n):
                        match, how = cand, f"Newton from the Picard {label}"
                        break
                    row["newton_off_curve"] = {"mdot_star": q_n, "ln_T_top": l_n, "from": label}
            if match is None and traced and np.isfinite(q_fp):
                cand = min(traced, key=lambda f: abs(f["mdot_star"] - q_fp))
                if abs(cand["mdot_star"] - q_fp) <= 0.1 * abs(cand["mdot_star"]):
                    match, how = cand, "nearest traced ṁ* (Newton did not converge from the Picard states)"
            if match is not None:
                q_n = match["mdot_star"]
                row["newton"] = {"mdot_star": q_n, "ln_T_top": match["ln_T_top"], "matched_by": how}
                row["sheet"], row["stable"] = match["sheet"], match["stable"]
                row["sheets_here"] = sorted({f["sheet"] for f in traced})
                row["gap_fixed_point_vs_newton"] = abs(q_fp - q_n) / abs(q_n) if np.isfinite(q_fp) else None
                # Newton's own discretisation error at N = 81 (Richardson with N = 161)
                g161 = ds.Grid.uniform(2 * N_PAPER - 1)
                n161 = DiscreteProblem(prm, g161, NewtonOptions(tol=case.numerics.tolerance)).solve(
                    interpolate_state(match["x"], grid, g161, prm))
                if n161.converged:
                    q161 = mdot_state(n161.x, g161, prm)
                    row["newton"]["disc_error_N81"] = abs(q_n - q161) * 4.0 / 3.0 / abs(q161)
            # classification
            not_solution = (not tight.converged and not (tight.max_change < 1e-6)) or \
                (np.isfinite(row["stopping_error"]) and row["stopping_error"] > 1e-2) or not np.isfinite(q_fp)
            if not_solution:
                row["status"] = "stopped, not a solution"
            elif match is None:
                row["status"] = "converged off the traced curve"
            elif prev_sheet is not None and match["sheet"] != prev_sheet:
                forced = prev_sheet not in row.get("sheets_here", [])
                row["status"] = "jump (" + ("forced: its sheet ended at a fold" if forced else
                                            "its sheet continues here") + f"), {prev_sheet} → {match['sheet']}"
            else:
                row["status"] = "ok"
            if how and how.startswith("nearest"):
                row["status"] += " [matched by ṁ*]"
            if match is not None:
                prev_sheet = match["sheet"]
            rows.append(row)
            u, T = res.u, res.T
        runs[name] = {"points": rows, "picard_wall_time_s": t_total, "_last_state": (u, T)}
    for name in runs:
        runs[name].pop("_last_state", None)

    # print
    for name, run in runs.items():
        table_rows = []
        for r in run["points"]:
            fp = r.get("fixed_point", {})
            nf = r.get("newton", {})
            table_rows.append([f"{r['H_over_d']:.3g}", r["iterations"], fmt(r["seconds"], ".2f"),
                               fmt(r.get("mdot_star"), ".5g"), fmt(fp.get("mdot_star"), ".5g"),
                               fmt(r.get("stopping_error"), ".1e"), fmt(nf.get("mdot_star"), ".5g"),
                               fmt(r.get("gap_fixed_point_vs_newton"), ".1e"), fmt(nf.get("disc_error_N81"), ".1e"),
                               r.get("sheet", "—"), {True: "yes", False: "no", None: "—"}[r.get("stable")],
                               r["status"]])
        log(table(["H/d", "its", "s", "ṁ* stop", "ṁ* fixpt", "stop err", "ṁ* Newton", "P−N gap", "N disc",
                   "sheet", "stable", "status"], table_rows,
                  f"\n2{'a' if name == 'up' else 'b'}. Picard stepping H/d {'1 → 60' if name == 'up' else '60 → 1'}"
                  f" ({len(run['points'])} depths, each from the previous converged state, maxiter "
                  f"{opts.picard_maxiter}); Picard total {run['picard_wall_time_s']:.1f} s"))
    summary = {}
    for name, run in runs.items():
        pts = run["points"]
        visited = {r.get("sheet") for r in pts if r.get("sheet")}
        summary[name] = {
            "depths": len(pts),
            "failed": sum(r["status"] == "failed" for r in pts),
            "jumps": [f"H/d {pts[i - 1]['H_over_d']:.3g} → {r['H_over_d']:.3g}: {r['status']}"
                      for i, r in enumerate(pts) if r["status"].startswith("jump")],
            "not_a_solution": [r["H_over_d"] for r in pts if r["status"] == "stopped, not a solution"],
            "stopping_error_max": max((r.get("stopping_error") for r in pts
                                       if r.get("stopping_error") is not None and np.isfinite(r["stopping_error"])),
                                      default=None),
            "stopping_error_over_1e-3": [r["H_over_d"] for r in pts if (r.get("stopping_error") or 0) > 1e-3],
            "sheets_never_visited": [s["sheet"] for s in sheets if s["sheet"] not in visited],
            "picard_wall_time_s": run["picard_wall_time_s"],
        }
    log("\n  Newton continuation sheets (pieces between turning points in H/d): " +
        "; ".join(f"{s['sheet']}: H/d {s['H_over_d'][0]:.4g}–{s['H_over_d'][1]:.4g}, "
                  f"ṁ* {s['mdot_star'][0]:.4g}–{s['mdot_star'][1]:.4g}" for s in sheets))
    for name, s in summary.items():
        log(f"  Picard {name}: {s['failed']} failed; jumps: {s['jumps'] or 'none'}; stopped-not-a-solution at "
            f"H/d {s['not_a_solution'] or 'none'}; max stopping error in ṁ* {fmt(s['stopping_error_max'], '.1e')} "
            f"(> 1e-3 at {len(s['stopping_error_over_1e-3'])} depths); sheets never reached: "
            f"{s['sheets_never_visited'] or 'none'}; Picard time {s['picard_wall_time_s']:.1f} s vs Newton "
            f"continuation {t_trace:.1f} s for the whole curve")
    return {"newton_continuation": newton, "picard": runs, "summary": summary,
            "classification": {
                "failed": "the stopping rule was not met within maxiter, or the iterate became non-finite",
                "stopped, not a solution": "the stopping rule was met but continuing the same iteration (tol 1e-10) "
                                           "moves ṁ* by more than 1 % (100× the 0.01 % rule), or does not settle",
                "jump": "the nearest Newton solution lies on another sheet of the traced curve than the previous "
                        "depth's (forced: the previous sheet has no solution at this depth, it ended at a fold)",
                "converged off the traced curve": "no traced Newton solution at this depth matches the Picard "
                                                  "state (Newton from it converged elsewhere, or no traced ṁ* "
                                                  "within 10 %)",
                "ok": "same sheet as before, and a solution",
                "columns": "ṁ* stop = at the paper's stopping rule; ṁ* fixpt = Picard continued to tol 1e-10 (its "
                           "own fixed point); stop err = |stop − fixpt|/fixpt; ṁ* Newton = the traced Newton (box scheme) "
                           "solution it corresponds to: Newton started from the Picard fixed point (else the stopped "
                           "state) and matched by ln T*(1), else the nearest traced ṁ* within 10 %; P−N gap = |fixpt − Newton|/Newton (the two "
                           "discretisations); N disc = Newton's own error at N = 81, |q81 − q161|·4/3/q161",
            }}


# ---------------------------------------------------------------------------
# 3 and 5. the sweep: wall time and peak memory
# ---------------------------------------------------------------------------

def _children_map():
    kids = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                txt = f.read()
            ppid = int(txt.rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(d))
    return kids


def _status_kb(pid, key):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def _pss_kb(pid):
    """Proportional set size: private pages plus each shared page divided by its sharers."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _physical_pages(pid):
    """Page frame numbers of every page present in the process (from /proc/<pid>/pagemap).

    The kernel shows the frame numbers to root only; otherwise they read as
    0 and this returns None.  Counting the distinct frames over a process
    tree gives its physical memory exactly: a page shared by forked workers,
    or a library page mapped by several processes, is counted once, and a
    page shared with a process outside the tree counts in full (which PSS
    would split with it).
    """
    frames = []
    try:
        with open(f"/proc/{pid}/maps") as maps, open(f"/proc/{pid}/pagemap", "rb") as pagemap:
            for line in maps:
                if "[vsyscall]" in line:
                    continue
                lo, hi = (int(v, 16) for v in line.split()[0].split("-"))
                pagemap.seek(lo // 4096 * 8)
                v = np.frombuffer(pagemap.read((hi - lo) // 4096 * 8), dtype=np.uint64)
                v = v[(v >> np.uint64(63)) & np.uint64(1) == 1] & np.uint64((1 << 55) - 1)
                frames.append(v)
    except OSError:
        return None
    frames = np.concatenate(frames) if frames else np.zeros(0, np.uint64)
    if frames.size and not frames.any():
        return None
    return frames


class TreeMemoryMonitor(threading.Thread):
    """Poll /proc for a process tree: per-process peak RSS (VmHWM), the peak of the summed RSS,
    of the summed PSS, and (every ``pages_every`` polls; 0 = never) of the distinct physical pages."""

    def __init__(self, root_pid, interval=0.02, pages_every=10):
        super().__init__(daemon=True)
        self.root, self.interval, self.pages_every = root_pid, interval, pages_every
        self.peaks, self.names, self.parents = {}, {}, {}
        self.peak_total_kb = 0
        self.peak_pss_kb = 0
        self.peak_pages_mb = None   # None: frame numbers not readable (not root)
        self.stop_flag = threading.Event()

    def run(self):
        polls = 0
        while not self.stop_flag.is_set():
            kids = _children_map()
            tree, todo = [], [(self.root, None)]
            while todo:
                p, parent = todo.pop()
                tree.append(p)
                self.parents.setdefault(p, parent)
                todo.extend((k, p) for k in kids.get(p, []))
            total = 0
            pss = 0
            for p in tree:
                hwm = _status_kb(p, "VmHWM")
                rss = _status_kb(p, "VmRSS")
                pss += _pss_kb(p) or 0
                if hwm is not None:
                    self.peaks[p] = max(self.peaks.get(p, 0), hwm)
                    if p not in self.names:
                        self.names[p] = _cmdline(p)[:120]
                if rss is not None:
                    total += rss
            self.peak_total_kb = max(self.peak_total_kb, total)
            self.peak_pss_kb = max(self.peak_pss_kb, pss)
            if self.pages_every and polls % self.pages_every == 0:
                frames = [f for f in (_physical_pages(p) for p in tree) if f is not None]
                if frames:
                    mb = np.unique(np.concatenate(frames)).size * 4096 / 2**20
                    self.peak_pages_mb = max(self.peak_pages_mb or 0.0, mb)
            polls += 1
            self.stop_flag.wait(self.interval)


def run_sweep(jobs, thetas="15:18:0.5", pages=False):
    out_dir = Path(tempfile.mkdtemp(prefix=f"chute-bench-sweep-j{jobs}-"))
    chute = shutil.which("chute")
    base = [chute] if chute else [sys.executable, "-m", "chutecli.cli"]
    cmd = base + ["sweep", "--theta", thetas, "--jobs", str(jobs), "--out", str(out_dir / "out"), "--no-plot"]
    gnu_time = Path("/usr/bin/time")
    tv_file = out_dir / "time-v.txt"
    full = ([str(gnu_time), "-v", "-o", str(tv_file)] + cmd) if gnu_time.exists() else cmd
    t = time.perf_counter()
    proc = subprocess.Popen(full, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=out_dir)
    # Counting physical pages reads every process's page table (~20 ms a process), which
    # would take CPU from the sweep: only the memory runs of section 5 do it.
    mon = TreeMemoryMonitor(proc.pid, pages_every=1 if pages else 0)
    mon.start()
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t
    mon.stop_flag.set()
    mon.join()
    res = {"command": "chute " + " ".join(cmd[len(base):]), "returncode": proc.returncode, "wall_s": wall}
    if proc.returncode != 0:
        res["stderr_tail"] = stderr.decode(errors="replace")[-2000:]
    if tv_file.exists():
        txt = tv_file.read_text()
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", txt)
        e = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", txt)
        c = re.search(r"Percent of CPU this job got: (\d+)%", txt)
        res["gnu_time"] = {"max_rss_mb": int(m.group(1)) / 1024 if m else None,
                           "elapsed": e.group(1) if e else None, "cpu_percent": int(c.group(1)) if c else None}
    res["rusage_children_maxrss_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    procs = []
    for pid, kb in sorted(mon.peaks.items()):
        name = mon.names.get(pid, "")
        if name.startswith("/usr/bin/time"):
            continue
        parent_name = mon.names.get(mon.parents.get(pid), "")
        role = ("resource tracker" if "resource_tracker" in name
                else "worker" if ("multiprocessing" in name and "spawn" in name)
                or ("forkserver" in name and "forkserver" in parent_name)
                else "fork server" if "forkserver" in name else "main")
        procs.append({"pid": pid, "role": role, "peak_rss_mb": kb / 1024, "cmd": name})
    res["processes"] = procs
    res["sum_of_process_peaks_mb"] = sum(p["peak_rss_mb"] for p in procs)
    res["max_process_peak_mb"] = max((p["peak_rss_mb"] for p in procs), default=None)
    res["peak_simultaneous_total_mb"] = mon.peak_total_kb / 1024
    res["peak_simultaneous_pss_mb"] = mon.peak_pss_kb / 1024
    res["peak_physical_pages_mb"] = mon.peak_pages_mb
    # per-inclination compute time, from the sweep's own records
    per = {}
    for f in sorted((out_dir / "out" / "inclinations").glob("theta-*/result.json")):
        try:
            d = json.loads(f.read_text())
            per[f.parent.name.replace("theta-", "")] = {"seconds": d.get("seconds"),
                                                        "points": len(d.get("points", [])),
                                                        "grid_points": d.get("grid_points")}
        except (OSError, ValueError):
            pass
    res["per_inclination"] = per
    res["sum_inclination_seconds"] = sum(v["seconds"] or 0.0 for v in per.values())
    shutil.rmtree(out_dir, ignore_errors=True)
    return res


BURN = "import time\nt = time.perf_counter()\ns = 0\nfor i in range(6_000_000):\n    s += i\nprint(time.perf_counter() - t)\n"


def parallel_capacity():
    """How much two CPU-bound processes actually run in parallel on this machine.

    A fixed pure-Python loop is run alone, then as two processes at once; effective
    parallelism = 2 × t_alone / t_pair (2.0 on two free cores, 1.0 if they only share one).
    """
    def once(k):
        t = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", BURN], stdout=subprocess.PIPE) for _ in range(k)]
        for pr in procs:
            pr.communicate()
        return time.perf_counter() - t

    alone = min(once(1) for _ in range(2))
    pair = min(once(2) for _ in range(2))
    return {"alone_s": alone, "two_at_once_s": pair, "effective_parallelism": 2.0 * alone / pair}


def section3(opts):
    log("\n## 3. Whole sweep: chute sweep --theta 15:18:0.5 (7 inclinations, H/d 1–60, the case's N)")
    cap = parallel_capacity()
    log(f"  machine check: a CPU-bound loop takes {cap['alone_s']:.2f} s alone, {cap['two_at_once_s']:.2f} s as two "
        f"processes at once → effective parallelism {cap['effective_parallelism']:.2f} of 2")
    runs = {"parallel_capacity": cap}
    for jobs in (1, 2):
        runs[f"jobs{jobs}"] = r = run_sweep(jobs)
        log(f"  --jobs {jobs}: {r['wall_s']:.1f} s wall (exit {r['returncode']}); compute inside the "
            f"inclinations {r['sum_inclination_seconds']:.1f} s; peak RSS per process "
            f"{fmt(r['max_process_peak_mb'], '.0f')} MB, sum of peaks {r['sum_of_process_peaks_mb']:.0f} MB")
    rows = []
    th = sorted(runs["jobs1"]["per_inclination"], key=float)
    for k in ("jobs1", "jobs2"):
        r = runs[k]
        per = sorted((v["seconds"] or 0.0 for v in r["per_inclination"].values()), reverse=True)
        bins = [0.0, 0.0]
        for v in per:  # longest-first onto two workers: the best a 2-process pool can do with these times
            bins[bins.index(min(bins))] += v
        r["two_worker_makespan_s"] = max(bins)
    for t in th:
        a = runs["jobs1"]["per_inclination"][t]
        b = runs["jobs2"]["per_inclination"].get(t, {})
        rows.append([f"{t}°", a["points"], fmt(a["seconds"], ".2f"), fmt(b.get("seconds"), ".2f")])
    log(table(["θ", "points", "s (jobs 1)", "s (jobs 2)"], rows,
              "\n3a. Time inside each inclination (sweep_inclination: seed scan at 8 depths + tracing + analysis)"))
    rows = []
    for k, r in runs.items():
        if not k.startswith("jobs"):
            continue
        rows.append([k.replace("jobs", "--jobs "), f"{r['wall_s']:.1f} s",
                     fmt((r.get("gnu_time") or {}).get("cpu_percent"), "d") + " %",
                     f"{r['sum_inclination_seconds']:.1f} s"])
    log(table(["run", "wall", "CPU", "Σ inclination time"], rows, "\n3b. Wall time"))
    log(f"  with the --jobs 1 per-inclination times, two truly parallel workers could at best finish in "
        f"{runs['jobs1']['two_worker_makespan_s']:.1f} s of compute (longest-first schedule) plus start-up "
        "(roughly: --jobs 1 scans on both cores, a --jobs 2 worker on one)")
    return runs


def section5(opts):
    log("\n## 5. Peak memory of the sweep (the section 3 command again, with the memory sampled)")
    rows, out = [], {}
    for jobs in (1, 2):
        k = f"jobs{jobs}"
        r = run_sweep(jobs, pages=True)
        procs = "; ".join(f"{p['role']} {p['peak_rss_mb']:.0f} MB" for p in r["processes"])
        pages = r["peak_physical_pages_mb"]
        rows.append([f"--jobs {jobs}", fmt(pages, ".0f") + " MB", f"{r['peak_simultaneous_pss_mb']:.0f} MB",
                     f"{r['peak_simultaneous_total_mb']:.0f} MB", f"{r['sum_of_process_peaks_mb']:.0f} MB",
                     fmt(r["max_process_peak_mb"], ".0f") + " MB", procs])
        out[k] = {"returncode": r["returncode"], "wall_s": r["wall_s"],
                  "peak_physical_pages_mb": pages,
                  "peak_simultaneous_pss_mb": r["peak_simultaneous_pss_mb"],
                  "peak_simultaneous_total_mb": r["peak_simultaneous_total_mb"],
                  "sum_of_process_peaks_mb": r["sum_of_process_peaks_mb"],
                  "max_process_peak_mb": r["max_process_peak_mb"],
                  "gnu_time_max_rss_mb": (r.get("gnu_time") or {}).get("max_rss_mb"),
                  "processes": r["processes"]}
    log(table(["run", "peak physical pages", "peak Σ PSS", "peak Σ RSS", "Σ of RSS peaks", "max per process",
               "per process (VmHWM)"], rows))
    log("  physical pages: the distinct page frames mapped by the process tree (/proc/<pid>/pagemap, read at "
        "every poll, ~0.1 s per poll for the tree, so a peak shorter than that can be missed), i.e. its memory "
        "with every shared page counted once; PSS splits a shared page among the "
        "processes that map it (so a page shared with this benchmark process counts in part); RSS counts a "
        "shared page in every process that maps it — the workers, forked from one fork server, share most of "
        "their pages, so their RSS sum counts those pages three times.")
    return out


# ---------------------------------------------------------------------------
# 4. scaling with N
# ---------------------------------------------------------------------------

def section4(opts):
    log("\n## 4. Time per converged point against N (smooth 16°, H/d = 20)")
    case = chutecli.default_case()
    prm = case.flow_parameters()
    rows, out = [], []
    for n in SCALING_N:
        grid = ds.Grid.uniform(n)
        u, lnT, G, z, _ = loose_guess(prm, grid)
        x0 = state_from_profiles(prm, u, lnT, G, z)
        problem = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance))
        reps = opts.newton_repeats if n <= 321 else max(3, opts.newton_repeats // 2)
        ts, r = time_repeats(lambda: problem.solve(x0), reps)
        wreps = opts.warm_repeats if n <= 321 else max(10, opts.warm_repeats // 3)
        ws = warm_step(prm, n, wreps, (grid, r.x))
        row = {"N": n, "newton_from_scan_guess": {**stats(ts), "iterations": r.iterations},
               "newton_per_iteration": float(np.median(ts)) / max(r.iterations, 1), "warm_step": ws}
        out.append(row)
        rows.append([n, ms(ws["median"]), ws["corrector_iterations"], ms(np.median(ts)), r.iterations,
                     ms(row["newton_per_iteration"])])

    def fit(key):
        N = np.array([r["N"] for r in out], float)
        t = np.array([key(r) for r in out], float)
        k_all = float(np.polyfit(np.log(N), np.log(t), 1)[0])
        local = [float(np.log(t[i + 1] / t[i]) / np.log(N[i + 1] / N[i])) for i in range(len(N) - 1)]
        return {"fitted_exponent": k_all, "local_exponents": local}

    fits = {"warm_step": fit(lambda r: r["warm_step"]["median"]),
            "newton_from_scan_guess": fit(lambda r: r["newton_from_scan_guess"]["median"]),
            "newton_per_iteration": fit(lambda r: r["newton_per_iteration"])}
    log(table(["N", "warm step", "corr. its", "Newton from guess", "its", "per Newton it."], rows))
    for k, f in fits.items():
        log(f"  {k}: t ∝ N^{f['fitted_exponent']:.2f} (least squares over N = 81…1281); local exponents "
            + ", ".join(f"{a:.2f}" for a in f["local_exponents"]))
    return {"points": out, "fits": fits,
            "note": "the scan (N-independent, ~0.5 s) is excluded: a cold solve is dominated by it at every N here"}


# ---------------------------------------------------------------------------
# 6. where the time goes
# ---------------------------------------------------------------------------

def _aggregate(frame, selfs, incl, stack=()):
    key = f"{frame.function} ({frame.file_path_short}:{frame.line_no})"
    child_time = 0.0
    for ch in frame.children:
        if getattr(ch, "is_synthetic", False) or ch.function.startswith("["):
            continue
        child_time += ch.time
    selfs[key] = selfs.get(key, 0.0) + max(frame.time - child_time, 0.0)
    if key not in stack:
        incl[key] = incl.get(key, 0.0) + frame.time
    for ch in frame.children:
        if getattr(ch, "is_synthetic", False) or ch.function.startswith("["):
            continue
        _aggregate(ch, selfs, incl, stack + (key,))


def profile(fn, repeats, interval=1e-4, top=12):
    """pyinstrument profile of ``repeats`` calls; per-function self and inclusive time.

    The profiler's hook slows Python calls down, so the sampled total is larger than the
    unprofiled time; ``unprofiled_median_s`` (measured separately) times each share gives
    the estimate printed in the report.
    """
    from pyinstrument import Profiler

    ts, _ = time_repeats(fn, max(3, min(repeats, 20)))
    unprofiled = float(np.median(ts))
    prof = Profiler(interval=interval)
    prof.start()
    for _ in range(repeats):
        fn()
    prof.stop()
    root = prof.last_session.root_frame()
    total = root.time
    selfs, incl = {}, {}
    _aggregate(root, selfs, incl)
    by_self = sorted(selfs.items(), key=lambda kv: -kv[1])[:top]
    app = {k: v for k, v in incl.items() if "chutecli" in k and "benchmarks" not in k}
    by_incl = sorted(app.items(), key=lambda kv: -kv[1])[:top]
    return {"total_s": total, "repeats": repeats, "interval_s": interval, "unprofiled_median_s": unprofiled,
            "top_self": [{"function": k, "seconds": v, "fraction": v / total} for k, v in by_self],
            "top_inclusive_chutecli": [{"function": k, "seconds": v, "fraction": v / total} for k, v in by_incl]}


def section6(opts):
    log("\n## 6. Where the time goes (pyinstrument)")
    case = chutecli.default_case()
    prm = case.flow_parameters()
    grid, x = converged_point(prm, N_PAPER)
    fam = ChuteFamily(prm, grid)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": 1e-10})
    p0 = math.log(prm.A)
    tx, tp = cont.tangent(x, p0)
    pt = cont._point(x, p0, tx, tp, 0.0)
    out = {"warm_step_N81": profile(lambda: cont._step_from(pt, WARM_DS), opts.profile_warm_repeats),
           "cold_solve_default_case": profile(lambda: chutecli.solve(case), 1)}
    for name, prof in out.items():
        u = prof["unprofiled_median_s"]
        log(f"\n6{'a' if name.startswith('warm') else 'b'}. {name}: {prof['repeats']} profiled run(s), "
            f"{ms(prof['total_s'] / prof['repeats'])} per run under the profiler, {ms(u)} without; "
            f"'est.' = share × unprofiled time")
        log(table(["share", "est.", "function"],
                  [[f"{100 * e['fraction']:.0f} %", ms(e["fraction"] * u), e["function"]]
                   for e in prof["top_self"][:10]], "  top by self time"))
        log(table(["share", "est.", "function"],
                  [[f"{100 * e['fraction']:.0f} %", ms(e["fraction"] * u), e["function"]]
                   for e in prof["top_inclusive_chutecli"][:10]], "  chutecli functions by inclusive time"))
    return out


# ---------------------------------------------------------------------------
# targets, environment, main
# ---------------------------------------------------------------------------

def verdicts(res):
    out = []

    def add(name, target, measured, met, note=""):
        out.append({"target": name, "goal": target, "measured": measured, "met": met, "note": note})

    s1 = res.get("section1", {}).get("summary")
    if s1:
        r = s1["equal_accuracy_ratio_min"]
        add("Newton ≥ 100× faster than Picard per converged point (equal accuracy, side by side)", "≥ 100×",
            f"min {fmt(r, '.0f')}×, median {fmt(s1['equal_accuracy_ratio_median'], '.0f')}× over 6 cases "
            f"(own stopping rules: min {s1['own_rule_ratio_min']:.0f}×, median {s1['own_rule_ratio_median']:.0f}×)",
            None if r is None else r >= TARGETS["newton_vs_picard_ratio_min"])
    s0 = res.get("section0")
    if s0:
        w = s0["warm_step_N81"]["median"] * 1e3
        add("warm continuation step at N = 81 (median)", "≤ 2 ms", f"{w:.2f} ms", w <= TARGETS["warm_step_ms_max"])
        c = s0[f"cold_solve_N{chutecli.default_case().numerics.grid_points}"]["median"] * 1e3
        c81 = s0["cold_solve_N81"]["median"] * 1e3
        nfg = s0["newton_from_scan_guess_N81"]["median"] * 1e3
        c1 = s0.get(f"cold_solve_one_thread_N{chutecli.default_case().numerics.grid_points}", {}).get("median")
        one = "" if c1 is None else f"; scan on one thread {c1 * 1e3:.0f} ms"
        add("cold solve chutecli.solve(case)", "≤ 30 ms",
            f"{c:.0f} ms (case N = 161), {c81:.0f} ms (N = 81); Newton from the scan guess alone {nfg:.1f} ms (N = 81)"
            + one,
            c <= TARGETS["cold_solve_ms_max"],
            f"the scan takes {s0['scan_only']['median'] * 1e3:.0f} ms of it, on {s0.get('scan_threads', 1)} thread(s)")
    s3 = res.get("section3")
    if s3:
        w = s3["jobs2"]["wall_s"]
        add("chute sweep --theta 15:18:0.5 --jobs 2 (wall)", "≤ 10 s",
            f"{w:.1f} s (--jobs 1: {s3['jobs1']['wall_s']:.1f} s)", w <= TARGETS["sweep_jobs2_s_max"],
            f"this machine runs two CPU-bound processes at {s3['parallel_capacity']['effective_parallelism']:.2f}× "
            f"one; ideal 2-worker compute from the --jobs 1 times {s3['jobs1']['two_worker_makespan_s']:.1f} s")
    s4 = res.get("section4")
    if s4:
        k = s4["fits"]["warm_step"]["fitted_exponent"]
        kn = s4["fits"]["newton_from_scan_guess"]["fitted_exponent"]
        kl = s4["fits"]["warm_step"]["local_exponents"][-1]
        add("cost per point grows no faster than N^1.2", "exponent ≤ 1.2",
            f"warm step N^{k:.2f} (641→1281 locally N^{kl:.2f}); Newton from guess N^{kn:.2f}",
            k <= TARGETS["scaling_exponent_max"] and kn <= TARGETS["scaling_exponent_max"])
    s5 = res.get("section5")
    if s5:
        lim = TARGETS["sweep_peak_memory_mb_max"]
        for k, label in (("jobs1", "--jobs 1 (one process)"), ("jobs2", "--jobs 2 (main, fork server, 2 workers)")):
            j = s5[k]
            phys = j["peak_physical_pages_mb"]
            judged = phys if phys is not None else j["peak_simultaneous_pss_mb"]
            add(f"peak memory of the sweep, {label}", "≤ 300 MB",
                (f"{phys:.0f} MB physical pages" if phys is not None else "physical pages not readable")
                + f" ({j['peak_simultaneous_pss_mb']:.0f} MB Σ PSS; Σ RSS {j['peak_simultaneous_total_mb']:.0f} MB, "
                f"largest process {j['max_process_peak_mb']:.0f} MB)",
                j["returncode"] == 0 and judged <= lim,
                "judged on the distinct physical pages of the process tree (Σ PSS where the page frames cannot "
                "be read, which undercounts pages shared with this process); Σ RSS counts every shared page once "
                "per process. Until 2026-12-13 the --jobs 2 line was judged on the sum of the per-process RSS "
                "peaks, which this run does not meet")
    return out


def numba_threading_layer():
    """The layer numba's thread pool (the scan's) runs on in this process; None if it never started."""
    try:
        import numba
        from numba.np.ufunc import parallel as numba_parallel
    except ImportError:
        return None
    return numba.threading_layer() if numba_parallel._is_initialized else None


def environment():
    env = {"python": sys.version.split()[0], "platform": platform.platform(), "machine": platform.machine(),
           "cpu_count": os.cpu_count(), "numpy": np.__version__, "chutecli": getattr(chutecli, "__version__", "?"),
           "date": _dt.datetime.now().isoformat(timespec="seconds")}
    try:
        import scipy
        env["scipy"] = scipy.__version__
    except ImportError:
        pass
    try:
        import numba
        env["numba"] = numba.__version__
        env["numba_num_threads"] = numba.config.NUMBA_NUM_THREADS
    except ImportError:
        env["numba"] = None
    try:
        with open("/proc/cpuinfo") as f:
            m = re.search(r"model name\s*:\s*(.*)", f.read())
            env["cpu"] = m.group(1) if m else None
    except OSError:
        pass
    try:
        env["loadavg_at_start"] = os.getloadavg()
    except OSError:
        pass
    env["threads_env"] = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    return env


DEFINITIONS = {
    "cold solve": "chutecli.solve(case) from nothing: the surface-temperature scan (145 surface temperatures, "
                  "400 RK4 steps each, refined in gaps; on numba's thread pool, one thread per core, with the kernels) "
                  "that finds every solution at this depth, "
                  "Newton from each "
                  "bracket, choice of the loose one. Default case: smooth, 16°, H/d = 20, N = 161.",
    "Newton from the scan guess": "DiscreteProblem.solve(x0) with x0 the scan bracket profile of the loose solution "
                                  "(what a cold solve costs after the scan), tol 1e-10.",
    "warm step": f"Continuation._step_from(point, ds = {WARM_DS}) from a converged point with its tangent: predictor, "
                 "Newton corrector on the bordered system to 1e-10, new tangent; median of repeated identical steps.",
    "same starting guess": "the scan bracket profile of the loose solution (lowest mean ν), as chutecli.solve "
                           "start='loose' uses it: Newton gets state_from_profiles(u, lnT, G, z), Picard (u, exp lnT). "
                           "Where Newton fails from it, the root refined by the adaptive integrator (as chutecli.api "
                           "does) is the guess for both.",
    "own stopping rule": "Picard: the paper's, every relative change of u* and T* in one iteration < 1e-4, "
                         "relaxation 0.2, maxiter 20000 (picard_solve defaults). Newton: the package's, max scaled "
                         "residual ≤ 1e-10.",
    "equal accuracy": f"reference ṁ*_ref = each solver's own fixed point on the same grid (Newton to residual 1e-12; "
                      f"Picard to change 1e-12, or until the change stops decreasing for 2000 iterations). The "
                      f"iterates of that reference Picard run are recorded by its callback and ṁ* of each (u_k, "
                      f"ν(T_k) from the scheme's momentum march) is computed afterwards, outside any timing; k_first "
                      f"= the first iteration with |ṁ* − ṁ*_ref|/ṁ*_ref ≤ {ACCURACY:g}, k_stay = the first after "
                      f"which it stays below. The timed run is picard_solve(..., tol=0, maxiter=k) — exactly k "
                      f"iterations plus the final momentum march, no callback. Newton: the smallest k for which "
                      f"newton with maxiter = k (tol 0) gives ṁ* within {ACCURACY:g}; the timed run is that solve. "
                      f"Medians of repeated runs, Newton and Picard interleaved in one process.",
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke run: fewer repeats and depths, no sweep")
    ap.add_argument("--out", type=Path, default=None,
                    help="results file (default benchmarks/results.json, --quick: benchmarks/results-quick.json)")
    ap.add_argument("--kernels", choices=("numba", "numpy"), default="numba",
                    help="numba: the compiled kernels (the default of the package); numpy: the pure-numpy path, "
                         "as with CHUTECLI_KERNELS=numpy (also passed to the sweep subprocesses)")
    ap.add_argument("--sections", default=None,
                    help="comma list of sections to run, e.g. 0,1,4 (default: all; --quick skips 3 and 5)")
    opts = ap.parse_args(argv)
    q = opts.quick
    opts.cold_repeats = 3 if q else 7
    opts.newton_repeats = 5 if q else 15
    opts.picard_repeats = 1 if q else 5
    opts.micro_repeats = 50 if q else 200
    opts.warm_repeats = 50 if q else 100
    opts.picard_ref_maxiter = 20000 if q else 60000
    opts.stall_window = 2000
    opts.picard_depths = 10 if q else 30
    opts.picard_down = not q
    opts.picard_maxiter = 5000
    opts.picard_tight_maxiter = 5000 if q else 10000
    opts.profile_warm_repeats = 100 if q else 300
    sections = {x.strip() for x in opts.sections.split(",")} if opts.sections else (
        {"0", "1", "2", "4", "6"} if q else {"0", "1", "2", "3", "4", "5", "6"})
    suffix = "" if opts.kernels == "numba" else "-numpy"
    out_path = opts.out or (HERE / (f"results-quick{suffix}.json" if q else f"results{suffix}.json"))
    os.environ["CHUTECLI_KERNELS"] = opts.kernels
    compiled.set_enabled(opts.kernels == "numba")
    if "6" in sections and importlib.util.find_spec("pyinstrument") is None:
        log("section 6 profiles with pyinstrument, which is not installed: python -m pip install '.[bench]' "
            "(or leave section 6 out with --sections)")
        return 2
    if opts.kernels == "numba" and not compiled.enabled():
        log("numba is not installed: cannot benchmark the compiled kernels (use --kernels numpy)")
        return 2

    t_start = time.perf_counter()
    env = environment()
    env["kernels"] = opts.kernels
    log(f"chutecli benchmark ({'quick' if q else 'full'}, kernels: {opts.kernels}) — {env.get('cpu')} × "
        f"{env['cpu_count']}, Python {env['python']}, numpy {env['numpy']}, scipy {env.get('scipy')}, numba "
        f"{env.get('numba')}, load average {env.get('loadavg_at_start')}")
    res = {"mode": "quick" if q else "full", "environment": env, "definitions": DEFINITIONS, "targets": TARGETS}
    if "0" in sections:
        res["section0"] = section0(opts)
    if "1" in sections:
        res["section1"] = section1(opts)
    if "2" in sections:
        res["section2"] = section2(opts)
    if "3" in sections:
        res["section3"] = section3(opts)
    if "5" in sections:
        res["section5"] = section5(opts)
    if "4" in sections:
        res["section4"] = section4(opts)
    if "6" in sections:
        res["section6"] = section6(opts)
    res["verdicts"] = verdicts(res)
    env["numba_threading_layer"] = numba_threading_layer()
    res["benchmark_wall_s"] = time.perf_counter() - t_start
    res["benchmark_process_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    log("\n## Targets")
    log(table(["target", "goal", "measured", "met"],
              [[v["target"], v["goal"], v["measured"], {True: "met", False: "NOT met", None: "n/a"}[v["met"]]]
               for v in res["verdicts"]]))
    log(f"\nbenchmark wall time {res['benchmark_wall_s']:.0f} s; results in {out_path}")
    out_path.write_text(json.dumps(_jsonable(res), indent=1, ensure_ascii=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
