"""What regions.csv adds to a regime map: the map with ``regions = 0`` (the starting sweeps and their loci
only) and with ``regions = K`` (the default 9), alternating, side by side in one process (issue 17).

Region values are carried along the loci from the nearest sweep where no event is in the way; the others
are swept and the folds those sweeps find on no traced locus are continued (at smooth 14–18°, N = 161: the
sweeps at 16.5° and 17°, and the loci of the deep fast states' separate curves, which no start sees).  So
the difference is the cost of those sweeps and loci, and of carrying (cheap).

    python benchmarks/map_regions.py [--theta 14:18] [--grid-points N] [--regions 9] [--jobs 1] [--repeats 1]
                                     [--out benchmarks/results-map-regions.json]

With ``--jobs 1`` everything runs in this process and CPU seconds (``time.process_time``) are the
measure; with more jobs only wall times (the pool's workers are not this process's children).  The
load average is recorded with them: on a shared machine only the ratio means anything.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's chutecli, not the installed one


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(Path(__file__).resolve().parents[1] / "cases" / "jnj1990-smooth.toml"))
    ap.add_argument("--theta", default="14:18")
    ap.add_argument("--grid-points", type=int, default=None)
    ap.add_argument("--regions", type=int, default=9)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results-map-regions.json"))
    args = ap.parse_args()

    from chutecli.case import load_case
    from chutecli.workflows import map as regime_map

    case = load_case(args.case)
    regime_map(case, theta_deg=(15.0, 15.2), grid_points=41, starts=1, regions=2)  # imports, compiled kernels
    runs = {0: [], args.regions: []}
    for _ in range(args.repeats):
        for k in (args.regions, 0):
            w, c = time.perf_counter(), time.process_time()
            res = regime_map(case, theta_deg=args.theta, grid_points=args.grid_points, jobs=args.jobs, regions=k)
            runs[k].append({"wall_s": time.perf_counter() - w, "cpu_s": time.process_time() - c,
                            "region_values": len(set(res.regions["theta_deg"])), "swept": len(res.sweeps),
                            "carried": len(res.regions_derived), "loci": len(res.loci_summary),
                            "cusps": len(res.cusps), "load": os.getloadavg()[0]})
            print(k, runs[k][-1], flush=True)
    key = "cpu_s" if args.jobs == 1 else "wall_s"
    out = {"case": case.name, "theta": args.theta, "grid_points": res.grid_points, "jobs": args.jobs,
           "measure": key, "runs": {str(k): v for k, v in runs.items()},
           "ratio_with_regions": min(r[key] for r in runs[args.regions]) / min(r[key] for r in runs[0])}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in ("measure", "ratio_with_regions")}))


if __name__ == "__main__":
    main()
