"""The fit with and without warm starts, side by side in one process (issue 16).

Fits φ′ and e_w to tests/data/synthetic_smooth.csv (21 SYNTHETIC points, 16° and 17°,
N = 41, H/d 1–60) with the same search (grid 3, 2 starts, no Sobol design, no profile, no
extra starts, so that only the evaluations differ), once with ``warm=True`` (sets near a
traced one continued from its states: chutecli/analysis/local_curves.py) and once with
``warm=False`` (every set traced in full), in alternating order over ``--repeats``.
Prints wall times, their ratio, the number of full traces and local evaluations, and the two
answers.  It asserts nothing; run it on a quiet machine and report the load.

    python benchmarks/fit_warm.py [--repeats 1] [--jobs 2]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one(warm, jobs):
    from chutecli.analysis.fit import Fitter, parse_vary
    from chutecli.case import load_case
    from chutecli.data import read_curve_data

    case = load_case(ROOT / "cases" / "jnj1990-smooth.toml")
    ds = read_curve_data(ROOT / "tests" / "data" / "synthetic_smooth.csv", case)
    t = time.perf_counter()
    with Fitter(case, ds.frame, parse_vary("specularity,e_w"), (1.0, 60.0), 41, jobs=jobs, warm=warm) as f:
        e = f.run(grid=3, starts=2, design=0, max_nfev=25, profile=False, extra_starts=0)
    return time.perf_counter() - t, e, dict(f.counts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    times = {True: [], False: []}
    for i in range(args.repeats):
        for warm in ((True, False) if i % 2 == 0 else (False, True)):
            load = os.getloadavg()[0]
            sec, e, counts = one(warm, args.jobs)
            times[warm].append(sec)
            print(f"warm={warm}: {sec:.1f} s (load {load:.1f}), best "
                  f"{[round(p['best'], 5) for p in e.parameters]}, chi2 {e.chi2_best:.6g}, {counts}", flush=True)
    ratio = sum(times[False]) / sum(times[True])
    print(f"full / warm wall time: {ratio:.2f}")


if __name__ == "__main__":
    main()
