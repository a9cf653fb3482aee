"""The regime map against its brute-force alternative, side by side in one process (issue 17).

    python benchmarks/map.py [--theta 14:18] [--grid-points 161] [--step 0.05] [--jobs 2] [--sample K]
                             [--out benchmarks/results-map.json]

Map: ``chutecli.map(case, theta)`` — the fold loci continued in θ.  Brute
force: ordinary sweeps every ``step`` degrees over the same range, which
give the folds at those inclinations only (each fold located to the sweep's
event tolerance, the accuracy of the map's points).  With ``--sample K`` only
K of the brute-force sweeps are timed and the total is extrapolated (their
mean times the count), which says so in the output.  Times are wall-clock
on this machine; the load average is printed with them: only the ratio,
measured in one process, means anything on a shared machine.  CPU seconds
are recorded beside the wall times with ``--jobs 1`` (everything runs in this process; a pool's
workers are not this process's children).  The brute force gives the folds
at its inclinations only: no cusp, no locus between them.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(Path(__file__).resolve().parents[1] / "cases" / "jnj1990-smooth.toml"))
    ap.add_argument("--theta", default="14:18")
    ap.add_argument("--grid-points", type=int, default=None)
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--sample", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results-map.json"))
    args = ap.parse_args()

    def cpu():
        # the pool's workers are children of multiprocessing's fork server, not of this process: their CPU time
        # is not visible here, so CPU seconds are only recorded with --jobs 1 (everything in this process)
        return time.process_time() if args.jobs == 1 else float("nan")

    import chutecli
    from chutecli.workflows import map as regime_map

    case = chutecli.load_case(args.case)
    lo, hi = (float(v) for v in args.theta.split(":"))
    load0 = os.getloadavg()
    t0, c0 = time.perf_counter(), cpu()
    res = regime_map(case, theta_deg=(lo, hi), grid_points=args.grid_points, jobs=args.jobs)
    t_map, c_map = time.perf_counter() - t0, cpu() - c0

    thetas = np.round(np.arange(lo, hi + 0.5 * args.step, args.step), 10)
    timed = thetas if not args.sample else thetas[np.linspace(0, len(thetas) - 1, args.sample).astype(int)]
    t0, c0 = time.perf_counter(), cpu()
    chutecli.sweep(case, theta_deg=[float(t) for t in timed], grid_points=args.grid_points, jobs=args.jobs)
    scale = len(thetas) / len(timed)
    t_sweeps, c_sweeps = (time.perf_counter() - t0) * scale, (cpu() - c0) * scale
    out = {"case": Path(args.case).name, "theta": [lo, hi], "step_deg": args.step, "jobs": args.jobs,
           "map_s": t_map, "map_cpu_s": c_map, "brute_force_s": t_sweeps, "brute_force_cpu_s": c_sweeps,
           "brute_force_sweeps": len(thetas), "cpu_ratio": c_sweeps / c_map,
           "map_points": len(res.map), "map_locus_seconds": [round(r["seconds"], 2) for r in res.loci_summary],
           "brute_force_timed": len(timed), "extrapolated": bool(args.sample), "ratio": t_sweeps / t_map,
           "loci": len(res.loci_summary), "cusps": len(res.cusps), "grid_points": res.grid_points,
           "loadavg_start": load0, "loadavg_end": os.getloadavg()}
    text = json.dumps(out, indent=1)
    print(text)
    Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
