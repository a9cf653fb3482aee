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

Each section is one module of benchmarks/bench/ (common.py holds what they share); this
script parses the options, runs the sections and writes the results.  The benchmark uses
the package's public functions (the solver pieces it times are public in chutecli.numerics).

Nothing here asserts anything: it measures and reports, and compares with the targets
of the issue.  It imports the installed package and changes no file outside benchmarks/.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import os
import platform
import re
import resource
import sys
import time
from pathlib import Path

import numpy as np

import chutecli
from bench.common import ACCURACY, HERE, TARGETS, WARM_DS, fmt, log, table
from bench.newton_picard import section1
from bench.paper_procedure import section2
from bench.scaling import section4
from bench.single_solve import section0
from bench.sweep_runs import section3, section5
from bench.where_time import section6
from chutecli.numerics import compiled
from chutecli.output.files import jsonable  # (the JSON conventions of every output)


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
    except ImportError:
        return None
    try:
        return numba.threading_layer()
    except ValueError:  # numba's documented answer before any parallel code has run
        return None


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
    "warm step": f"Continuation.step_from(point, ds = {WARM_DS}) from a converged point with its tangent: predictor, "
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
    out_path.write_text(json.dumps(jsonable(res), indent=1, ensure_ascii=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
