"""Accuracy per cost: chutecli's Newton against scipy's solve_bvp and the paper's Picard iteration.

    python benchmarks/peer_bvp.py            # about 3-6 minutes on the loaded 2-core machine
    python benchmarks/peer_bvp.py --quick    # two flows, fewer repeats
    → benchmarks/results-accuracy.json (--out to change)

The flows: smooth 16° and rough 19° at H/d 5, 10 and 20, the loose solution
(issue 15).  Every solver starts from the same state: the converged N = 81
Newton solution with u* and T* multiplied by 1.01.

The truth: Richardson from N = 1281 and 2561 (the box scheme on uniform grids),
after an order check on 641/1281/2561 (|p − 2| < 0.05), and compared with
Richardson from 2561/5121 (reported as ``truth_check``; ≤ 2e-8 for these flows).
Errors are max over m_T*, ṁ*, u*_slip of |q/q_true − 1|.

The peer, written as a user would: ``scipy.integrate.solve_bvp`` on the same
first-order system the shooting seeds integrate, y = (z, ln T*, G, u*) with the
right-hand side :func:`chutecli.model.equations.profile_derivatives` (numpy),
boundary conditions slip (3.13) and energy (3.5) at the base and the
force-balance surface (3.6)-(3.8) at the top, default finite-difference
Jacobians, initial mesh the 81 nodes, ``max_nodes=100000``.  The locking kink
max(0, x) is passed unsmoothed: solve_bvp converged on all six flows without
smoothing (``kink_smoothing`` records the ε used; the runner tries ε = 1e-4
and 1e-3 of the collisional pressure only if ε = 0 fails).  m_T* and ṁ* of a
solve_bvp answer are Simpson sums of its cubic interpolant on 20001 points
(inside the timing, as chutecli's functionals are: both `run`s return them).  A ``tol`` ladder
1e-1 … 1e-8 is run once; at each accuracy target the cheapest tol that meets
it (chosen with the truth in hand, per flow) is timed.

chutecli's configurations, from the same start, all with the same Newton and
through :func:`chutecli.numerics.steady.refine` (the call ``chute solve`` makes for
its refinements; with the kernels one compiled call per configuration):
``plain N`` (one uniform grid, N = 41 … 10241) and ``Richardson N`` (Newton on N
and on 2N − 1, the pair extrapolated, N = 11 … 641; what ``chute solve`` does with
N = 321, after its 161-point solve), each with Newton tolerance 1e-10 (the default), 1e-8
or 1e-6 (``numerics.tolerance``).  At each target the configuration with the fewest
grid points, then the loosest tolerance, that meets it is timed (chosen, like
solve_bvp's tol, with the truth in hand).

Three forms of every ratio (> 1: chutecli faster), per flow and as the median:
- *method*: chutecli on the numpy path (``CHUTECLI_KERNELS=numpy``: numpy residual,
  the banded Jacobian by the chain rule with complex steps through the pointwise
  physics, LAPACK's banded LU) against numpy code (solve_bvp, Picard);
- *as shipped*: chutecli with its compiled kernels;
- *equal true accuracy*: each solver at the cheapest setting within the target
  of the truth (1e-3, 1e-6; for Picard: its own N = 81 fixed point's error).

Timing: the process's CPU time (process_time) and wall clock (perf_counter) per
call, each sample the same call repeated until it lasts ≥ 20 ms with the garbage
collector off (as timeit does), samples alternating the solvers within one process; ratios of the
median CPU times, of the median wall times and of the minimum wall times.  On a
loaded machine the wall clock of a call of a few ms is mostly waiting for a
core, so the CPU-time ratio is the one to read there; on a quiet one they agree.
Every solver has had an untimed call first, so numba compilation and scipy's
imports are never timed.  The load average is recorded before and after.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path

# One BLAS thread for every solver, set before numpy loads OpenBLAS: its threads spin for a while
# after a large call (the compiled Newton's dot products at 2561+ points start them), and that
# spinning was charged to the next timed call's process CPU time (a numpy-path Richardson 81
# pair measured 35-46 ms after such calls against 15-22 ms alone, session 10).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.integrate import simpson, solve_bvp  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import chutecli  # noqa: E402
from chutecli.case import apply_overrides  # noqa: E402
from chutecli.model import equations as eq  # noqa: E402
from chutecli.model import free_surface  # noqa: E402
from chutecli.numerics import compiled, grids  # noqa: E402
from chutecli.numerics import discretisation as disc  # noqa: E402
from chutecli.numerics.picard import picard_solve, picard_state  # noqa: E402
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state, refine  # noqa: E402
from chutecli.solution import solution_from_state  # noqa: E402

FLOWS = [("smooth", 16.0, 5.0), ("smooth", 16.0, 10.0), ("smooth", 16.0, 20.0),
         ("rough", 19.0, 5.0), ("rough", 19.0, 10.0), ("rough", 19.0, 20.0)]
TARGETS = (1e-3, 1e-6)
BVP_TOLS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
PLAIN_N = (41, 81, 161, 321, 641, 1281, 2561, 5121, 10241)
#: Richardson pairs: finer steps below 81, where the cheapest pair for 1e-3 lies (r16 is within
#: 1e-3 on all six flows, r13 on three; r21 is 1.8e-4 – 2.8e-4 off).  solve_bvp's ladder needs no
#: finer steps there: at 1e-3 it sits at its loosest tol (0.1), 2.5e-5 – 7.4e-5 off.
RICHARDSON_N = (11, 13, 16, 21, 26, 31, 41, 61, 81, 161, 321, 641)
NAMES = ("holdup", "flow_rate", "slip_velocity")
#: Newton tolerances (max scaled residual, numerics.tolerance): the package's default, and looser
#: ones that are enough for 1e-6 and 1e-3 (quadratic convergence: a step fewer per grid).
NEWTON_TOLS = (1e-10, 1e-8, 1e-6)


def log(msg=""):
    print(msg, flush=True)


def functionals(x, grid, prm):
    s = solution_from_state(x, grid, prm, case_name="", start="", converged=True, residual_norm=0.0,
                            iterations=0)
    return np.array([getattr(s, k) for k in NAMES])


def error(q, truth):
    return float(np.max(np.abs(q / truth - 1.0)))


# --- the truth ---------------------------------------------------------------------------------

def newton_on(prm, x, grid, n, tol=1e-10):
    target = disc.Grid.uniform(n)
    r = DiscreteProblem(prm, target, NewtonOptions(tol=tol)).solve(interpolate_state(x, grid, target, prm))
    if not r.converged:
        raise RuntimeError(f"Newton failed on {n} points: {r.message}")
    return r.x, target


def truth_of(prm, x81, check=True):
    x, g = x81, disc.Grid.uniform(81)
    q = {}
    for n in (641, 1281, 2561) + ((5121,) if check else ()):
        x, g = newton_on(prm, x, g, n)
        q[n] = functionals(x, g, prm)
    order = np.log2(np.abs((q[641] - q[1281]) / (q[1281] - q[2561])))
    truth = grids.richardson(q[2561], q[1281])
    out = {"value": dict(zip(NAMES, truth.tolist())), "order_641_1281_2561": dict(zip(NAMES, order.tolist())),
           "definition": "Richardson (second order) from uniform N = 1281 and 2561, box scheme, Newton to 1e-10"}
    if check:
        out["truth_check"] = error(grids.richardson(q[5121], q[2561]), truth)
        out["truth_check_meaning"] = "max relative difference from Richardson 2561/5121"
    if np.any(np.abs(order - 2) > 0.05):
        raise RuntimeError(f"not in the asymptotic range: order {order}")
    return truth, out


# --- the solvers, from one start -------------------------------------------------------------

def start_state(x81):
    """The converged N = 81 state with u* and T* multiplied by 1.01 (Σ and z kept)."""
    u, lnT, G, S, z = disc.split(x81)
    return disc.join(1.01 * u, lnT + np.log(1.01), G, S, z)


class Chutecli:
    """Newton from the start on one grid (plain N) or on N and 2N − 1 (Richardson N).

    Through :func:`chutecli.numerics.steady.refine`, the call a default ``chute solve`` makes for its
    refinements: with the kernels, one compiled call interpolates, solves and evaluates the functionals
    on each grid; on the numpy path it is the Python loop (interpolate_state, Newton, Solution's sums).
    """

    def __init__(self, prm, x0):
        self.prm, self.x0, self.g81 = prm, x0, disc.Grid.uniform(81)

    def _chain(self, counts, tol):
        grids_ = [self.g81 if n == 81 else disc.Grid.uniform(n) for n in counts]
        results, q = refine(self.prm, self.x0, self.g81, grids_, NewtonOptions(tol=tol))
        if len(results) < len(grids_) or not results[-1].converged:
            return None
        if q is None:
            q = np.array([functionals(r.x, g, self.prm) for r, g in zip(results, grids_)])
        return q, results[-1].x, grids_[-1]

    def plain(self, n, tol=1e-10):
        out = self._chain((n,), tol)
        return None if out is None else (out[0][0], out[1], out[2])

    def richardson(self, n, tol=1e-10):
        out = self._chain((n, grids.refined_counts(n)[0]), tol)
        return None if out is None else (grids.richardson(out[0][1], out[0][0]), out[1], out[2])

    def run(self, config):
        kind, n, tol = config
        out = self.plain(n, tol) if kind == "plain" else self.richardson(n, tol)
        return None if out is None else out[0]


class Bvp:
    """scipy.integrate.solve_bvp on y = (z, ln T*, G, u*), written as a user would."""

    def __init__(self, prm, x0):
        self.prm = prm
        u, lnT, G, _, z = disc.split(x0)
        self.Y = disc.Grid.uniform(81).Y
        self.y0 = np.vstack([z, lnT, G, u])
        self.surface = free_surface.condition(prm)

    def solve(self, tol, smoothing=0.0):
        prm = self.prm

        def fun(Y, y):
            return np.stack(eq.profile_derivatives(y[0], y[1], y[2], prm, smoothing))

        def bc(ya, yb):
            nu0, T0 = eq.volume_fraction_from_logit(ya[0], prm.nu0), np.exp(ya[1])
            nu1, T1 = eq.volume_fraction_from_logit(yb[0], prm.nu0), np.exp(yb[1])
            r_flux, r_stress = self.surface.top_residuals(nu1, T1, yb[2], eq.normal_stress(nu1, T1, prm), prm)
            return np.array([ya[3] - eq.slip_velocity(nu0, T0, prm, smoothing),
                             (ya[2] - eq.base_scaled_energy_flux(nu0, T0, ya[3], prm)) / prm.A**2,
                             r_flux, r_stress])

        with np.errstate(all="ignore"):
            return solve_bvp(fun, bc, self.Y, self.y0, tol=tol, max_nodes=100000)

    def functionals(self, sol):
        prm = self.prm
        Y = np.linspace(0.0, 1.0, 20001)
        z, _, _, u = sol.sol(Y)
        nu = eq.volume_fraction_from_logit(z, prm.nu0)
        return np.array([prm.A * simpson(nu, x=Y), prm.A**1.5 * np.sqrt(prm.sin_theta) * simpson(nu * u, x=Y),
                         float(sol.sol(0.0)[3])])

    def run(self, config):
        tol, smoothing = config
        sol = self.solve(tol, smoothing)
        return self.functionals(sol) if sol.status == 0 else None


def picard_run(prm, x0):
    u, lnT, _, _, _ = disc.split(x0)
    g = disc.Grid.uniform(81)
    r = picard_solve(prm, g, u, np.exp(lnT))
    if not r.converged:
        return None
    return functionals(picard_state(r, prm), g, prm)


#: A timed sample is at least this long (calls repeated, as timeit does): single calls of 1-3 ms
#: had medians 2-3× their minima in one session-10 run, alternating with the numpy path's calls.
MIN_SAMPLE_S = 0.02


def timed(fn, arg):
    """((wall, CPU) seconds per call, result): the calls of one sample repeated until it lasts
    MIN_SAMPLE_S, with the garbage collector off during it (as timeit does); the process's CPU
    time is what a loaded machine does not inflate.  The solvers are deterministic from their
    start, so a repeated call does the same work."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        calls = 0
        t0, c0 = time.perf_counter(), time.process_time()
        while True:
            out = fn(arg)
            calls += 1
            if time.perf_counter() - t0 >= MIN_SAMPLE_S:
                break
        return ((time.perf_counter() - t0) / calls, (time.process_time() - c0) / calls), out
    finally:
        if enabled:
            gc.enable()


def kernels(on):
    compiled.set_enabled(on)
    os.environ["CHUTECLI_KERNELS"] = "numba" if on else "numpy"


def work(row):
    """Grid points solved (N for one grid, N + 2N − 1 for a Richardson pair), then the tighter Newton
    tolerance; for solve_bvp, 1/tol."""
    if "tol" in row:
        return 1.0 / row["tol"]
    kind, n, tol = row["config"]
    return (n if kind == "plain" else 3 * n - 1, 1.0 / tol)


def cheapest(ladder, target):
    """The least demanding setting of a ladder whose error is ≤ target, or None: the fewest grid
    points for chutecli, the loosest tol for solve_bvp.  Chosen by work, not by the ladder's single
    timings, which are noise on a loaded machine."""
    ok = [row for row in ladder if row["error"] is not None and row["error"] <= target]
    return min(ok, key=work) if ok else None


def both(ts):
    wall, cpu = np.array(ts).T
    return {"median": float(np.median(wall)), "min": float(np.min(wall)), "cpu_median": float(np.median(cpu))}


def ratio(a, b):
    """Peer over chutecli: of the median CPU times, of the median and of the minimum wall times."""
    return {"of_cpu_medians": a["cpu_median"] / b["cpu_median"], "of_medians": a["median"] / b["median"],
            "of_minima": a["min"] / b["min"]}


def measure_flow(flow, repeats, quick):
    base, theta, hd = flow
    case = chutecli.load_case(ROOT / "cases" / f"jnj1990-{base}.toml").with_flow(theta_deg=theta, H_over_d=hd)
    case = apply_overrides(case, ["numerics.richardson=false", "numerics.start=loose"])
    kernels(True)
    s81 = chutecli.solve(case, grid_points=81)
    prm = s81.parameters
    truth, truth_info = truth_of(prm, s81.state, check=not quick)
    x0 = start_state(s81.state)
    ours, peer = Chutecli(prm, x0), Bvp(prm, x0)
    rec = {"flow": f"{base} {theta:g}° H/d {hd:g}", "truth": truth_info, "start_error": error(
        functionals(x0, disc.Grid.uniform(81), prm), truth)}

    # ladders: one pass each, for the accuracy of every setting (times indicative only)
    bvp_ladder = []
    for tol in BVP_TOLS:
        for eps in (0.0, 1e-4, 1e-3):
            t, q = timed(peer.run, (tol, eps))
            if q is not None:
                break
        bvp_ladder.append({"tol": tol, "kink_smoothing": eps, "time_s": t[0], "cpu_s": t[1],
                           "error": None if q is None else error(q, truth)})
        if q is not None and error(q, truth) < 1e-8:
            break
    ladders = {}
    for on in (True, False):
        kernels(on)
        ours.run(("plain", 81, 1e-10))  # untimed first call on this path
        rows = []
        configs = [(kind, n, tol) for tol in NEWTON_TOLS for kind, ns in (("plain", PLAIN_N),
                                                                         ("richardson", RICHARDSON_N)) for n in ns]
        for config in configs:
            if not on and config[0] == "plain" and config[1] > 2561:
                continue  # the numpy path at 5121+ points costs seconds and is never the cheapest
            if config[2] != NEWTON_TOLS[0] and config[0] == "plain" and config[1] > 641:
                continue  # one grid that fine is never the cheapest either
            t, q = timed(ours.run, config)
            rows.append({"config": list(config), "time_s": t[0], "cpu_s": t[1],
                         "error": None if q is None else error(q, truth)})
        ladders["compiled" if on else "numpy"] = rows
    kernels(True)
    rec["ladders"] = {"solve_bvp": bvp_ladder, **ladders}

    # timed comparisons, alternating in this process
    comparisons = {}
    for target in TARGETS:
        b = cheapest(bvp_ladder, target)
        c = cheapest(ladders["compiled"], target)
        n_ = cheapest(ladders["numpy"], target)
        one = cheapest([r for r in ladders["compiled"] if r["config"][0] == "plain"], target)
        if b is None or c is None or n_ is None:
            comparisons[f"{target:g}"] = {"unavailable": "a solver did not reach the target"}
            continue
        tb, tc, tn, to = [], [], [], []
        for _ in range(repeats):
            tb.append(timed(peer.run, (b["tol"], b["kink_smoothing"]))[0])
            kernels(True)
            tc.append(timed(ours.run, tuple(c["config"]))[0])
            if one is not None:
                to.append(timed(ours.run, tuple(one["config"]))[0])
            kernels(False)
            tn.append(timed(ours.run, tuple(n_["config"]))[0])
            kernels(True)
        tb, tc, tn = map(both, (tb, tc, tn))
        comparisons[f"{target:g}"] = {
            "solve_bvp": {"tol": b["tol"], "kink_smoothing": b["kink_smoothing"], "error": b["error"], "time_s": tb},
            "compiled": {"config": c["config"], "error": c["error"], "time_s": tc},
            "numpy": {"config": n_["config"], "error": n_["error"], "time_s": tn},
            "ratio_as_shipped": ratio(tb, tc), "ratio_method_numpy": ratio(tb, tn)}
        if one is not None:  # before issue 15: one uniform grid, no extrapolation
            to = both(to)
            comparisons[f"{target:g}"]["compiled_one_grid"] = {"config": one["config"], "error": one["error"],
                                                               "time_s": to}
            comparisons[f"{target:g}"]["ratio_one_grid_compiled"] = ratio(tb, to)

    # Picard (numpy code, the paper's rule, N = 81) against Newton on the same grid, and at its accuracy
    picard_run(prm, x0)
    qp = picard_run(prm, x0)
    ep = error(qp, truth) if qp is not None else None
    tp, tc, tn = [], [], []
    c_eq = cheapest(ladders["compiled"], ep) if ep is not None else None
    n_eq = cheapest(ladders["numpy"], ep) if ep is not None else None
    teq_c, teq_n = [], []
    for _ in range(repeats):
        tp.append(timed(lambda _: picard_run(prm, x0), None)[0])
        kernels(True)
        tc.append(timed(ours.run, ("plain", 81, 1e-10))[0])
        if c_eq is not None:
            teq_c.append(timed(ours.run, tuple(c_eq["config"]))[0])
        kernels(False)
        tn.append(timed(ours.run, ("plain", 81, 1e-10))[0])
        if n_eq is not None:
            teq_n.append(timed(ours.run, tuple(n_eq["config"]))[0])
        kernels(True)
    tp, tc, tn = map(both, (tp, tc, tn))
    rec["picard"] = {
        "picard_error": ep, "picard_time_s": tp, "newton81_compiled_s": tc, "newton81_numpy_s": tn,
        "newton81_error": next(r["error"] for r in ladders["compiled"] if r["config"] == ["plain", 81, 1e-10]),
        "ratio_method_numpy": ratio(tp, tn), "ratio_as_shipped": ratio(tp, tc),
        "equal_accuracy": None if c_eq is None or n_eq is None else {
            "compiled": {"config": c_eq["config"], "error": c_eq["error"], "time_s": both(teq_c)},
            "numpy": {"config": n_eq["config"], "error": n_eq["error"], "time_s": both(teq_n)},
            "ratio_compiled": ratio(tp, both(teq_c)), "ratio_numpy": ratio(tp, both(teq_n))},
    }
    rec["comparisons"] = comparisons
    return rec


def summary(records):
    def med(values):
        v = [x for x in values if x is not None]
        if not v:
            return None
        out = {}
        for form in ("of_cpu_medians", "of_medians", "of_minima"):
            w = [x[form] for x in v]
            out[form] = {"median": float(np.median(w)), "min": float(np.min(w)), "max": float(np.max(w))}
        return out

    out = {}
    for target in TARGETS:
        rows = [r["comparisons"][f"{target:g}"] for r in records]
        rows = [r for r in rows if "unavailable" not in r]
        out[f"solve_bvp at {target:g} true accuracy"] = {
            "as shipped (compiled)": med([r["ratio_as_shipped"] for r in rows]),
            "method (numpy path)": med([r["ratio_method_numpy"] for r in rows]),
            "one uniform grid, no extrapolation (compiled; chutecli before issue 15)":
                med([r.get("ratio_one_grid_compiled") for r in rows]),
            "flows": len(rows)}
    p = [r["picard"] for r in records]
    out["Picard N = 81, paper's rule, vs Newton N = 81 (each to its own fixed point)"] = {
        "method (numpy path)": med([x["ratio_method_numpy"] for x in p]),
        "as shipped (compiled)": med([x["ratio_as_shipped"] for x in p])}
    out["Picard N = 81 vs Newton at Picard's true accuracy"] = {
        "method (numpy path)": med([x["equal_accuracy"]["ratio_numpy"] for x in p if x["equal_accuracy"]]),
        "as shipped (compiled)": med([x["equal_accuracy"]["ratio_compiled"] for x in p if x["equal_accuracy"]])}
    return out


#: The flows of the default-accuracy target (tests/integration/test_accuracy.py and issue 15).
COLD_FLOWS = [("smooth", 16.0, 20.0, []), ("smooth", 16.0, 60.0, []), ("rough", 19.0, 10.0, []),
              ("rough", 19.0, 60.0, []), ("smooth", 17.0, 5.0, []),
              ("smooth", 16.0, 20.0, ["model.free_surface=asymptotic"]),
              ("smooth", 16.0, 30.0, ["model.free_surface=asymptotic"]),
              ("smooth", 16.0, 45.0, ["model.free_surface=asymptotic"]),
              ("smooth", 16.0, 5.0, []), ("smooth", 16.0, 10.0, []), ("rough", 19.0, 5.0, []),
              ("rough", 19.0, 20.0, [])]


def cold_solve_cost(flows, repeats):
    """chutecli.solve(case) from nothing (scan, Newton on 161 points, and with numerics.richardson the
    refinements to 321 and 641): the default against numerics.richardson = false, alternating."""
    kernels(True)
    rows = []
    for base, theta, hd, extra in flows:
        case = chutecli.load_case(ROOT / "cases" / f"jnj1990-{base}.toml").with_flow(theta_deg=theta, H_over_d=hd)
        case = apply_overrides(case, extra) if extra else case
        plain = apply_overrides(case, ["numerics.richardson=false"])
        chutecli.solve(case), chutecli.solve(plain)
        t_on, t_off = [], []
        for _ in range(repeats):
            t_off.append(timed(chutecli.solve, plain)[0])
            t_on.append(timed(chutecli.solve, case)[0])
        on, off = both(t_on), both(t_off)
        rows.append({"flow": f"{base} {theta:g}° H/d {hd:g}{' ' + ' '.join(extra) if extra else ''}",
                     "default": on, "richardson_false": off, "ratio": ratio(on, off)})
        log(f"  cold solve {rows[-1]['flow']}: ×{rows[-1]['ratio']['of_cpu_medians']:.2f} CPU, "
            f"×{rows[-1]['ratio']['of_medians']:.2f} wall")
    cpu = [r["ratio"]["of_cpu_medians"] for r in rows]
    return {"meaning": "cost of the default cold solve over the same solve with numerics.richardson = false "
                       "(the 161-point answer alone, the cost before issue 15); ratios > 1: the default costs more",
            "flows": rows, "cpu_ratio_median": float(np.median(cpu)), "cpu_ratio_max": float(np.max(cpu))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two flows, two repeats, no truth check")
    ap.add_argument("--out", type=Path, default=HERE / "results-accuracy.json")
    opts = ap.parse_args(argv)
    flows = FLOWS[2::3] if opts.quick else FLOWS
    repeats = 2 if opts.quick else 7
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    records = []
    for flow in flows:
        log(f"{flow} …")
        rec = measure_flow(flow, repeats, opts.quick)
        for k, v in rec["comparisons"].items():
            if "unavailable" not in v:
                log(f"  {k}: solve_bvp tol {v['solve_bvp']['tol']:g} {1e3 * v['solve_bvp']['time_s']['median']:.1f} ms; "
                    f"compiled {v['compiled']['config']} {1e3 * v['compiled']['time_s']['median']:.2f} ms "
                    f"(×{v['ratio_as_shipped']['of_cpu_medians']:.1f} CPU, ×{v['ratio_as_shipped']['of_medians']:.1f} wall); numpy {v['numpy']['config']} "
                    f"{1e3 * v['numpy']['time_s']['median']:.1f} ms (×{v['ratio_method_numpy']['of_cpu_medians']:.1f} CPU, ×{v['ratio_method_numpy']['of_medians']:.1f} wall)")
        pc = rec["picard"]
        eq_ = pc["equal_accuracy"]
        log(f"  Picard: error {pc['picard_error']:.1e}, ×{pc['ratio_method_numpy']['of_cpu_medians']:.1f} numpy, "
            f"×{pc['ratio_as_shipped']['of_cpu_medians']:.1f} compiled; at its accuracy "
            f"×{eq_ and eq_['ratio_numpy']['of_cpu_medians']:.1f} numpy ({eq_ and eq_['numpy']['config']}), "
            f"×{eq_ and eq_['ratio_compiled']['of_cpu_medians']:.1f} compiled")
        records.append(rec)
    log("cold solves, default (Richardson) against numerics.richardson = false …")
    cold = cold_solve_cost(COLD_FLOWS[:3] if opts.quick else COLD_FLOWS, repeats)
    import scipy

    result = {
        "meaning": "ratios are peer time / chutecli time (> 1: chutecli faster); see benchmarks/peer_bvp.py",
        "summary": summary(records),
        "cold_solve_cost": cold,
        "flows": records,
        "environment": {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                        "cpus": os.cpu_count(), "blas_threads": os.environ["OPENBLAS_NUM_THREADS"], "load_average_before": load_before,
                        "load_average_after": os.getloadavg(), "quick": opts.quick,
                        "wall_s": time.perf_counter() - t0},
    }
    opts.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    log(json.dumps(result["summary"], indent=1))
    log(f"wrote {opts.out}")


if __name__ == "__main__":
    main()
