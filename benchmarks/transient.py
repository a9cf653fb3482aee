"""Benchmark of ``chute transient``: the finite-volume run once the steady curves are traced.

    python benchmarks/transient.py                 # smooth 16°, N = 161, H/d 1–30 → benchmarks/results-transient.json
    python benchmarks/transient.py -n 41 --quick   # coarse trace, one repeat

The issue's target: a 2000 d chute over 10^4 (d/g)^½ with 1000 cells in at most
5 s after the curves are traced.  The run fills an empty chute at ṁ* = 12, raises
the feed to 17 (inside the hysteresis interval) and then to 19.5, past the loose
branch's maximum, so that a front between the branches crosses the chute: the
time step then follows the large wave speeds near the fold.  Timed: ``simulate``
alone (median of the repeats, after an untimed warm-up that loads the compiled
kernel from numba's cache), and the writing of the files (CSV, JSON, figures).
It measures and reports; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from chutecli.analysis import transient as tr  # noqa: E402
from chutecli.analysis.curves import curves_for  # noqa: E402
from chutecli.case import default_case  # noqa: E402
from chutecli.output.files import jsonable  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", "--grid-points", type=int, default=161)
    ap.add_argument("--hd", default="1:30")
    ap.add_argument("--theta", type=float, default=16.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="one repeat")
    ap.add_argument("--out", type=Path, default=HERE / "results-transient.json")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    lo, hi = (float(v) for v in args.hd.split(":"))

    case = default_case()
    t0 = time.perf_counter()
    traced = curves_for(case, [args.theta], (lo, hi), args.grid_points)[args.theta]
    trace_s = time.perf_counter() - t0
    law = tr.law_from_curves(traced.points, args.theta)
    settings = tr.Settings(length=2000.0, duration=1.0e4, feed=((0.0, 12.0), (2000.0, 17.0), (5000.0, 19.5)),
                           entry="loose", initial="empty", cells=1000, output_interval=50.0)

    warm = tr.Settings(length=10.0, duration=1.0, feed=((0.0, 12.0),), cells=10, output_interval=1.0)
    tr.simulate(law, warm)
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = tr.simulate(law, settings)
        times.append(time.perf_counter() - t0)
    times.sort()
    median = times[len(times) // 2]

    from chutecli.output.transient_files import write_transient

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_transient(Path(tmp) / "run", case, result, {}, plot=False)
        files_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_transient(Path(tmp) / "run2", case, result, {}, plot=True)
        files_plot_s = time.perf_counter() - t0

    report = {
        "what": "chute transient: simulate() of a 2000 d chute, 1000 cells, 10^4 (d/g)^0.5, feed 12 -> 17 -> 19.5 "
                "(loose entry, initially empty), smooth 16 deg; the trace is not part of it",
        "trace": {"theta_deg": args.theta, "H_over_d": [lo, hi], "grid_points": args.grid_points,
                  "seconds": trace_s},
        "simulate_seconds": {"median": median, "min": times[0], "max": times[-1], "repeats": repeats},
        "time_steps": result.steps,
        "ns_per_cell_step": median / (result.steps * settings.cells) * 1e9,
        "mass_balance_relative_error": result.mass_error,
        "final_state": result.final_state(),
        "write_files_seconds": files_s, "write_files_with_figures_seconds": files_plot_s,
        "target_seconds": 5.0,
        "kernels": "numba" if tr.compiled.wanted() else "python",
        "environment": {"python": platform.python_version(), "machine": platform.machine(),
                        "cpus": os.cpu_count()},
    }
    print(f"trace (N = {args.grid_points}, H/d {lo:g}-{hi:g}): {trace_s:.1f} s (not part of the target)")
    print(f"simulate: median {median:.3f} s over {repeats} (min {times[0]:.3f}, max {times[-1]:.3f}); "
          f"{result.steps} steps, {report['ns_per_cell_step']:.0f} ns per cell and step; target <= 5 s")
    print(f"mass balance {result.mass_error:.1e}; files {files_s:.2f} s, with figures {files_plot_s:.2f} s")
    args.out.write_text(json.dumps(jsonable(report), indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
