"""The fit with seeded traces (the default) against every set traced with the scan, on synthetic data
sets made as tests/test_fit_coverage.py makes them (true φ′ 0.35, e_w 0.85, 16° and 17°, 8 points, 5 %
noise, N = 41, H/d 1-30), or on the bundled file (seed "bundled"): the answers, χ², intervals and the CPU
time of each (one process, ``jobs=1``), printed as JSON lines (issue 16).

    python benchmarks/fit_seeded.py SEED [SEED ...]      # e.g. 106 117, or bundled

Asserts nothing; results-fit-cpu.json records the runs.
"""
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main():
    from chutecli.analysis.curves import hd_range_for
    from chutecli.analysis.fit import Fitter, parse_vary
    from chutecli.analysis.synthetic import make_synthetic
    from chutecli.case import apply_overrides, load_case
    from chutecli.data import read_curve_data

    case = load_case(ROOT / "cases" / "jnj1990-smooth.toml")
    for seed in sys.argv[1:]:
        if seed == "bundled":
            frame = read_curve_data(ROOT / "tests" / "data" / "synthetic_smooth.csv", case).frame
        else:
            truth = apply_overrides(case, ["base.specularity=0.35", "base.wall_restitution=0.85"])
            frame = make_synthetic(truth, [16.0, 17.0], 8, 0.05, int(seed), grid_points=41, H_over_d_range=(1.0, 30.0))
        hd = hd_range_for(frame["m_T_star"], case)
        for seeded in (True, False):
            c = time.process_time()
            with Fitter(case, frame, parse_vary("specularity,e_w"), hd, 41, jobs=1, seeded=seeded) as f:
                est = f.run(grid=3, starts=2, design=8, max_nfev=25)
            print(json.dumps({"seed": seed, "seeded": seeded, "cpu_s": round(time.process_time() - c, 1),
                              "sets": est.evaluations, "chi2": est.chi2_best, "p": est.p_value,
                              "seeded_inclinations": est.evaluation_counts.get("seeded"),
                              "seeded_failed": est.evaluation_counts.get("seeded_failed"),
                              "params": {p["name"]: {"best": p["best"], "ci95": p["ci95"],
                                                     "ci95_jacobian": p["ci95_jacobian"]} for p in est.parameters},
                              "warnings": est.warnings}), flush=True)


if __name__ == "__main__":
    main()
