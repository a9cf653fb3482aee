"""The extrapolated sweep against the trace grid's own (issue 15): time and accuracy.

    python benchmarks/sweep_accuracy.py                 # → benchmarks/results-sweep-accuracy.json
    python benchmarks/sweep_accuracy.py --repeats 3 --out /tmp/r.json
    python benchmarks/sweep_accuracy.py --sections cli,cpu   # timing only
    python benchmarks/sweep_accuracy.py --sections cpu,accuracy,others   # what results-sweep-accuracy.json holds

1. Time: the benchmark sweep `chute sweep cases/jnj1990-smooth.toml --theta 15:18:0.5 --jobs 2`
   (plots on, as shipped) with numerics.richardson = true (the default: curves, folds and jumps
   Richardson-extrapolated, chutecli/analysis/sweep_accuracy.py) and = false (the trace grid's own
   values, the behaviour before), alternating, each in a fresh subprocess into a temporary folder.
   Wall time (time.perf_counter around the subprocess) and CPU time (user + system of the
   subprocess and the processes it waited for: resource.getrusage(RUSAGE_CHILDREN) deltas; the
   pool's workers are not among them, so this is mostly the coordinating process).  The load
   average is recorded before each run.
1b. CPU per inclination: sweep_inclination at each inclination of that sweep in this process,
   richardson false and true alternating, time.process_time (robust to a loaded machine, where the
   command's wall time is not).
2. Accuracy: for each inclination of that sweep, in this process, the trace (N = 161) analysed
   both ways and compared with fine_grid_truth (the same rows on 321, 641, 1281 points, solved
   to numerics.tolerance, events and landing states located exactly on each, Richardson from
   641/1281; its observed order recorded): the largest relative error of every fold/extremum
   (H/d, m_T*, ṁ*), every jump (ṁ*, m_T* and H/d from and to, depth ratio, front speed) and every
   10th curve point (m_T*, ṁ*; and H/d, u*_slip, ν̄ for the extrapolated), both ways.

It measures and reports; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "jnj1990-smooth.toml"
THETAS = "15:18:0.5"


def timed_sweep(richardson: bool, out: Path):
    cmd = [sys.executable, "-m", "chutecli", "sweep", str(CASE), "--theta", THETAS, "--jobs", "2",
           "--set", f"numerics.richardson={'true' if richardson else 'false'}", "--out", str(out)]
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"sweep failed ({proc.returncode}): {proc.stderr[-2000:]}")
    summary = json.loads((out / "sweep.json").read_text())
    seconds = sum(i["seconds"] for i in summary["inclinations"])
    shutil.rmtree(out)
    return {"wall_s": wall, "cpu_s": cpu, "inclination_seconds_sum": seconds, "load_before": load}


def timing(repeats: int):
    runs = {"richardson": [], "plain": []}
    with tempfile.TemporaryDirectory() as tmp:
        timed_sweep(False, Path(tmp) / "warm")  # kernels loaded from the cache, files in the page cache
        for k in range(repeats):
            for name, flag in (("plain", False), ("richardson", True)) if k % 2 == 0 else \
                    (("richardson", True), ("plain", False)):
                r = timed_sweep(flag, Path(tmp) / f"{name}-{k}")
                runs[name].append(r)
                print(f"  {name:10s} wall {r['wall_s']:6.1f} s  cpu {r['cpu_s']:6.1f} s  load {r['load_before']:.1f}",
                      flush=True)
    med = {name: {q: float(np.median([r[q] for r in rs])) for q in ("wall_s", "cpu_s", "inclination_seconds_sum")}
           for name, rs in runs.items()}
    ratio = {q: med["richardson"][q] / med["plain"][q] for q in ("wall_s", "cpu_s", "inclination_seconds_sum")}
    return {"command": f"chute sweep cases/jnj1990-smooth.toml --theta {THETAS} --jobs 2 "
                       "--set numerics.richardson=true|false",
            "runs": runs, "median": med, "ratio_richardson_over_plain": ratio}


def cpu_in_process(repeats: int):
    """CPU time (time.process_time, this process only: no pool) of sweep_inclination at each inclination
    of the benchmark sweep, richardson false and true alternating, after one untimed warm-up."""
    from chutecli.analysis.inclination import sweep_inclination
    from chutecli.case import load_case

    case = load_case(CASE)
    hd = (case.sweep.H_over_d_min, case.sweep.H_over_d_max)
    sweep_inclination(case, 16.0, (9.0, 11.0), case.numerics.grid_points, richardson=True)  # warm-up
    per = []
    for theta in np.arange(15.0, 18.0 + 1e-9, 0.5):
        theta = float(theta)
        times = {"plain": [], "richardson": []}
        for k in range(repeats):
            order = (("plain", False), ("richardson", True)) if k % 2 == 0 else (("richardson", True), ("plain", False))
            for name, flag in order:
                t0 = time.process_time()
                sweep_inclination(case, theta, hd, case.numerics.grid_points, richardson=flag)
                times[name].append(time.process_time() - t0)
        row = {"theta_deg": theta, **{k: float(np.median(v)) for k, v in times.items()}, "runs": times,
               "load": os.getloadavg()[0]}
        per.append(row)
        print(f"  θ = {theta:g}°: plain {row['plain']:.2f} s  richardson {row['richardson']:.2f} s  "
              f"ratio {row['richardson'] / row['plain']:.3f}  load {row['load']:.1f}", flush=True)
    total = {k: sum(r[k] for r in per) for k in ("plain", "richardson")}
    return {"what": "CPU seconds of sweep_inclination (seed scan, trace, analysis, and for richardson the "
                    "extrapolation), median of the repeats, in one process, alternating",
            "per_inclination": per, "total": total, "ratio_richardson_over_plain": total["richardson"] / total["plain"]}


#: Beyond the benchmark sweep (section accuracy_others): rough 19° (its loose curve at H/d 44-60, where
#: R(161, 321) was 2e-4 off) and the asymptotic surface (clustered grids): (case file, overrides, θ, H/d range).
OTHERS = [("jnj1990-rough.toml", (), 19.0, (1.0, 60.0)),
          ("jnj1990-smooth.toml", ("model.free_surface=asymptotic",), 16.0, (5.0, 30.0))]


def accuracy(runs=None):
    """``runs``: [(case, θ, H/d range)], default the benchmark sweep's inclinations."""
    from chutecli.analysis import sweep_accuracy as sa
    from chutecli.analysis.inclination import analyse
    from chutecli.case import load_case
    from chutecli.numerics.continuation import Continuation
    from chutecli.numerics.family import ChuteFamily
    from chutecli.tracing import TRACE_DEFAULTS, trace_inclination

    if runs is None:
        case = load_case(CASE)
        runs = [(case, float(theta), (case.sweep.H_over_d_min, case.sweep.H_over_d_max))
                for theta in np.arange(15.0, 18.0 + 1e-9, 0.5)]  # THETAS
    rel = lambda a, b: abs(a / b - 1.0)
    out = []
    jump_names = ("mdot_star", "m_T_star_from", "m_T_star_to", "H_over_d_from", "H_over_d_to", "depth_ratio",
                  "front_speed")
    for case, theta, hd in runs:
        trace = trace_inclination(case, theta, hd, case.numerics.grid_points)
        cont = Continuation(ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing),
                            **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
        plain = analyse(trace, cont, 0.01, case.name)
        result = sa.extrapolated_result(case, trace, plain, 0.01)
        truth = sa.fine_grid_truth(case, trace, plain)
        row = {"case": case.name, "free_surface": case.model.free_surface, "theta_deg": theta,
               "H_over_d_range": list(hd), "events": len(plain.events), "jumps": len(plain.jumps),
               "counts": {k: v for k, v in result.accuracy.items() if isinstance(v, int)},
               "not_extrapolated": result.accuracy["not_extrapolated"]}
        worst = {"plain": {}, "richardson": {}, "truth_order_range": [np.inf, -np.inf]}

        def note(kind, errs_plain, errs_rich, orders):
            worst["plain"][kind] = max(worst["plain"].get(kind, 0.0), *errs_plain)
            worst["richardson"][kind] = max(worst["richardson"].get(kind, 0.0), *errs_rich)
            # the order where the truth's two extrapolations differ measurably (> 1e-6)
            finite = [o for o, spread in orders.values() if np.isfinite(o) and spread > 1e-6]
            worst["truth_spread"] = max(worst.get("truth_spread", 0.0), *(sp for _, sp in orders.values()))
            if finite:
                worst["truth_order_range"] = [min(worst["truth_order_range"][0], *finite),
                                              max(worst["truth_order_range"][1], *finite)]

        for rp, rx in zip(plain.points, result.points):
            key = sa.row_key(rp["curve"], rp["s"])
            if key in truth["points"] and not rp["point"].startswith("event:"):
                v, o = truth["points"][key]
                note("curve_points", [rel(rp[k], v[k]) for k in ("m_T_star", "mdot_star")],
                     [rel(rx[k], v[k]) for k in sa.POINT_QUANTITIES], o)
        for rp, rx, t in zip(plain.events, result.events, truth["events"]):
            if t is not None:
                names = ("H_over_d", "m_T_star", "mdot_star")
                note("folds_and_extrema", [rel(rp[k], t[0][k]) for k in names], [rel(rx[k], t[0][k]) for k in names],
                     t[1])
        for rp, rx, t in zip(plain.jumps, result.jumps, truth["jumps"]):
            if t is not None:
                names = [k for k in jump_names if k in t[0] and np.isfinite(rp[k])]
                note("jumps", [rel(rp[k], t[0][k]) for k in names], [rel(rx[k], t[0][k]) for k in names], t[1])
        row.update(worst)
        out.append(row)
        print(f"  {case.name} θ = {theta:g}°: plain {worst['plain']}  richardson {worst['richardson']}  "
              f"counts {row['counts']}  "
              f"truth orders {worst['truth_order_range']} spread {worst.get('truth_spread')}", flush=True)
    overall = {way: {kind: max(r[way].get(kind, 0.0) for r in out)
                     for kind in ("curve_points", "folds_and_extrema", "jumps")} for way in ("plain", "richardson")}
    return {"per_inclination": out, "worst_relative_error": overall,
            "rows": "every row, extrapolated or not (a row that is not carries one grid's values)",
            "truth": "fine_grid_truth: Richardson from 641/1281 points of the trace grid family, order from "
                     "321/641/1281 where its two extrapolations differ by > 1e-6 (truth_order_range), truth_spread the "
                     "largest |R(641,1281) - R(321,641)|/|R|; curve points every 10th"}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--sections", default="cli,cpu,accuracy",
                    help="comma list of: cli (the command, wall and CPU), cpu (in-process CPU per inclination), "
                         "accuracy (against fine_grid_truth), others (the same for rough 19° and the asymptotic "
                         "surface, OTHERS)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results-sweep-accuracy.json")
    args = ap.parse_args()
    import platform

    import chutecli

    result = {"chutecli_version": chutecli.__version__, "python": platform.python_version(),
              "cpus": os.cpu_count(), "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    sections = set(args.sections.split(","))
    if "cli" in sections:
        print("1a. time: the benchmark sweep command, extrapolated (richardson) and the trace grid's own (plain), "
              "alternating")
        result["timing"] = timing(args.repeats)
        print("  ratio richardson/plain:",
              {k: round(v, 3) for k, v in result["timing"]["ratio_richardson_over_plain"].items()})
    if "cpu" in sections:
        print("1b. CPU per inclination, in one process")
        result["cpu_in_process"] = cpu_in_process(args.repeats)
        print(f"  total ratio richardson/plain: {result['cpu_in_process']['ratio_richardson_over_plain']:.3f}")
    if "accuracy" in sections:
        print("2. accuracy against fine_grid_truth")
        result["accuracy"] = accuracy()
        print("  worst:", result["accuracy"]["worst_relative_error"])
    if "others" in sections:
        from chutecli.case import apply_overrides, load_case

        print("3. accuracy against fine_grid_truth: rough 19° and the asymptotic surface")
        runs = [(apply_overrides(load_case(ROOT / "cases" / f), list(o)) if o else load_case(ROOT / "cases" / f),
                 theta, hd) for f, o, theta, hd in OTHERS]
        result["accuracy_others"] = accuracy(runs)
        print("  worst:", result["accuracy_others"]["worst_relative_error"])
    args.out.write_text(json.dumps(result, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
