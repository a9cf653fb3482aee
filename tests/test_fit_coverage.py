"""Coverage of the fit's 95 % intervals over many SYNTHETIC data sets (issue 20), slow.

Each data set is made exactly like ``tests/data/synthetic_smooth.csv`` (true φ′ = 0.35,
e_w = 0.85, θ = 16° and 17°, 8 hold-ups each, 5 % noise, N = 41, H/d 1–30), with seeds
101, 102, …, and fitted as ``chute fit … --vary specularity,e_w --jobs 2`` does.

Asserted: the number of intervals holding the truth is inside the central 99.9 % range of
Binomial(n, 0.95) for each parameter and each interval kind (profile, Jacobian), and no
search fails silently: χ² at the answer is never above χ² at the truth (a failure the fit
flags in its warnings is still counted as a failure here).

Also a driver: ``python tests/test_fit_coverage.py [N_SETS] [JOBS] [OUT.json]`` prints the table
(coverage per interval kind, bias, observed sd against the mean reported stderr, search
failures, time per fit) and writes each fit as it finishes and the table to OUT.json
(default benchmarks/results-fit-coverage.json); run again, it resumes (fits already in
OUT.json are not repeated).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

N = 41
HD = (1.0, 30.0)
TRUE = {"specularity": 0.35, "e_w": 0.85}
FIRST_SEED = 101


def one_fit(case, seed, jobs=2):
    from chutecli.analysis.curves import hd_range_for
    from chutecli.analysis.fit import Fitter, parse_vary
    from chutecli.analysis.synthetic import make_synthetic
    from chutecli.case import apply_overrides

    truth = apply_overrides(case, [f"base.specularity={TRUE['specularity']}", f"base.wall_restitution={TRUE['e_w']}"])
    frame = make_synthetic(truth, [16.0, 17.0], 8, 0.05, seed, grid_points=N, H_over_d_range=HD)
    hd = hd_range_for(frame["m_T_star"], case)
    t0 = time.perf_counter()
    with Fitter(case, frame, parse_vary("specularity,e_w"), hd, N, jobs=jobs) as f:  # chute fit's defaults
        est = f.run(grid=3, starts=2, design=8, max_nfev=25)
        chi2_truth = f.chi2([TRUE["specularity"], TRUE["e_w"]], full=True)
    return {"seed": seed, "est": est, "chi2_truth": chi2_truth, "seconds": time.perf_counter() - t0}


def table(fits):
    rows = []
    for k, name in enumerate(TRUE):
        best = np.array([f["est"].parameters[k]["best"] for f in fits])
        se = np.array([f["est"].parameters[k]["stderr_scaled"] for f in fits])
        row = {"parameter": name, "n": len(fits), "bias": float(best.mean() - TRUE[name]),
               "sd_observed": float(best.std(ddof=1)) if len(fits) > 1 else math.nan,
               "stderr_mean": float(se.mean())}
        for kind in ("ci95_profile", "ci95_jacobian", "ci95_unscaled"):
            row[f"covered_{kind}"] = int(sum(f["est"].parameters[k][kind][0] <= TRUE[name]
                                             <= f["est"].parameters[k][kind][1] for f in fits))
        rows.append(row)
    failures = [f["seed"] for f in fits if f["est"].chi2_best > f["chi2_truth"] + 1e-6]
    return rows, failures


@pytest.mark.slow
def test_coverage_of_the_intervals(smooth_case):
    from scipy.stats import binom

    n = 50
    fits = [one_fit(smooth_case, FIRST_SEED + i) for i in range(n)]
    rows, failures = table(fits)
    for r in rows:
        print(r)
    print(f"search failures: {failures}; mean time per fit {np.mean([f['seconds'] for f in fits]):.0f} s")
    lo, hi = binom.ppf(0.0005, n, 0.95), binom.isf(0.0005, n, 0.95)
    assert failures == []
    for r in rows:
        for kind in ("ci95_profile", "ci95_jacobian"):
            assert lo <= r[f"covered_{kind}"] <= hi, (r["parameter"], kind, r[f"covered_{kind}"], (lo, hi))


if __name__ == "__main__":
    from chutecli.case import load_case

    import json
    import os
    from types import SimpleNamespace

    root = Path(__file__).resolve().parents[1]
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    jobs = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    out = Path(sys.argv[3]) if len(sys.argv) > 3 else root / "benchmarks" / "results-fit-coverage.json"
    case = load_case(root / "cases" / "jnj1990-smooth.toml")
    saved = json.loads(out.read_text()) if out.exists() else {"fits": []}
    done = {int(f["seed"]): f for f in saved["fits"]}

    def as_fit(d):
        est = SimpleNamespace(parameters=d["parameters"], chi2_best=d["chi2_best"])
        return {"seed": d["seed"], "est": est, "chi2_truth": d["chi2_truth"], "seconds": d["seconds"]}

    def save(records, rows=None, failures=None):
        body = {"truth": TRUE, "N": N, "noise": 0.05, "points_per_inclination": 8, "thetas": [16.0, 17.0],
                "jobs": jobs, "load_1min_at_end": os.getloadavg()[0], "fits": records}
        if rows is not None:
            body.update(table=rows, search_failures=failures,
                        mean_seconds_per_fit=float(np.mean([r["seconds"] for r in records])))
        out.write_text(json.dumps(body, indent=1, default=float))

    records, fits = [], []
    for i in range(count):
        seed = FIRST_SEED + i
        if seed in done:
            records.append(done[seed])
            fits.append(as_fit(done[seed]))
            continue
        f = one_fit(case, seed, jobs)
        e = f["est"]
        records.append({"seed": seed, "chi2_best": e.chi2_best, "chi2_truth": f["chi2_truth"], "p_value": e.p_value,
                        "seconds": f["seconds"], "warnings": e.warnings, "evaluation_counts": e.evaluation_counts,
                        "load_1min": os.getloadavg()[0],
                        "parameters": [{k: p[k] for k in ("name", "best", "stderr", "stderr_scaled", "ci95_profile",
                                                          "ci95_jacobian", "ci95_unscaled")} for p in e.parameters]})
        save(records)
        print(f"seed {f['seed']}: {[round(p['best'], 4) for p in e.parameters]} chi2 {e.chi2_best:.4g} "
              f"(truth {f['chi2_truth']:.4g}) p {e.p_value:.3g} profile {[p['ci95_profile'] for p in e.parameters]} "
              f"jacobian {[p['ci95_jacobian'] for p in e.parameters]} warnings {e.warnings} {f['seconds']:.0f} s "
              f"{e.evaluation_counts}", flush=True)
        fits.append(f)
    rows, failures = table(fits)
    for r in rows:
        print(r)
    print(f"search failures: {failures}; mean time per fit {np.mean([f['seconds'] for f in fits]):.0f} s")
    save(records, rows, failures)
