"""Shared pieces of the benchmark: targets and constants, timing and table helpers, the starting guess both solvers get, the Picard stall stop."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parents[1]  # benchmarks/
ROOT = HERE.parent
CASES = ROOT / "cases"

from chutecli import api
from chutecli.model import equations as eq
from chutecli.numerics import discretisation as disc
from chutecli.numerics import picard as pc
from chutecli.numerics import shooting
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles
from chutecli.solution import solution_from_state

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




def mdot_state(x, grid, prm):
    """ṁ* of a Newton-layout state: :attr:`chutecli.solution.Solution.flow_rate`, the package's one
    definition (docs/model.md §6), on the state's grid."""
    return solution_from_state(x, grid, prm, case_name="", start="", converged=True, residual_norm=0.0,
                               iterations=0).flow_rate


def mdot_picard(prm, grid, result):
    """ṁ* of a Picard result (u, T, ν, Σ on the uniform ``grid``), through its Newton-layout state
    (:func:`chutecli.numerics.picard.picard_state`), so the same definition as :func:`mdot_state`."""
    return mdot_state(pc.picard_state(result, prm), grid, prm)


def lnT_top_state(x):
    return float(disc.split(np.asarray(x, float))[1][-1])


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
        shot = shooting.refine_root(prm, s, shooting.local_spacing(scanned[0], s), 0.0)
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
            nu, Sigma, _ = pc.momentum_march(T, prm, h, nu)
            out[k] = mdot_picard(prm, grid, SimpleNamespace(u=u, T=T, nu=nu, Sigma=Sigma))
    return out
