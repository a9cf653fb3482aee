"""Section 4: time per converged point against N and the fitted exponent."""

from __future__ import annotations

import chutecli
import numpy as np
from chutecli.numerics import discretisation as disc
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles

from .common import SCALING_N, log, loose_guess, ms, stats, table, time_repeats
from .single_solve import warm_step

# ---------------------------------------------------------------------------
# 4. scaling with N
# ---------------------------------------------------------------------------

def section4(opts):
    log("\n## 4. Time per converged point against N (smooth 16°, H/d = 20)")
    case = chutecli.default_case()
    prm = case.flow_parameters()
    rows, out = [], []
    for n in SCALING_N:
        grid = disc.Grid.uniform(n)
        u, lnT, G, z, _ = loose_guess(prm, grid)
        x0 = state_from_profiles(prm, u, lnT, G, z)
        problem = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance))
        reps = opts.newton_repeats if n <= 321 else max(3, opts.newton_repeats // 2)
        ts, r = time_repeats(lambda: problem.solve(x0), reps)
        wreps = opts.warm_repeats if n <= 321 else max(10, opts.warm_repeats // 3)
        ws = warm_step(prm, n, wreps, (grid, r.x))
        row = {"N": n, "newton_from_scan_guess": {**stats(ts), "iterations": r.iterations},
               "newton_per_iteration": float(np.median(ts)) / max(r.iterations, 1), "warm_step": ws}
        out.append(row)
        rows.append([n, ms(ws["median"]), ws["corrector_iterations"], ms(np.median(ts)), r.iterations,
                     ms(row["newton_per_iteration"])])

    def fit(key):
        N = np.array([r["N"] for r in out], float)
        t = np.array([key(r) for r in out], float)
        k_all = float(np.polyfit(np.log(N), np.log(t), 1)[0])
        local = [float(np.log(t[i + 1] / t[i]) / np.log(N[i + 1] / N[i])) for i in range(len(N) - 1)]
        return {"fitted_exponent": k_all, "local_exponents": local}

    fits = {"warm_step": fit(lambda r: r["warm_step"]["median"]),
            "newton_from_scan_guess": fit(lambda r: r["newton_from_scan_guess"]["median"]),
            "newton_per_iteration": fit(lambda r: r["newton_per_iteration"])}
    log(table(["N", "warm step", "corr. its", "Newton from guess", "its", "per Newton it."], rows))
    for k, f in fits.items():
        log(f"  {k}: t ∝ N^{f['fitted_exponent']:.2f} (least squares over N = 81…1281); local exponents "
            + ", ".join(f"{a:.2f}" for a in f["local_exponents"]))
    return {"points": out, "fits": fits,
            "note": "the scan (N-independent, ~0.5 s) is excluded: a cold solve is dominated by it at every N here"}
