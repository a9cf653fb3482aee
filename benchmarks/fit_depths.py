"""Do the fit's traces find the same curves with 4 scan depths (1, 3.5, 10, 30) as with tracing.SEED_DEPTHS (8)?

Over the fit's stage-1 sets for the bundled command (the truth, the 3x3 grid, 8 Sobol points): the number
of branches and their stability per inclination, and chi2 for the bundled data and seeds 106 and 117,
with the CPU time of each variant (one process).  Asserts nothing.  Last run (load 8-14): 17 of 18 sets
the same; at phi' = 0.0245, e_w = 0.476 the 4-depth scan misses a second curve at 17 deg (chi2 7768 vs
7516); CPU 37.7 s vs 47.2 s.  So the fit keeps the 8 depths.

    python benchmarks/fit_depths.py
"""
import time
from pathlib import Path

import numpy as np

from chutecli.analysis import local_curves as L
from chutecli.analysis.compare import compare_points
from chutecli.analysis.fit import Fitter, overrides_for, parse_vary
from chutecli.analysis.synthetic import make_synthetic
from chutecli.case import apply_overrides, load_case
from chutecli.data import read_curve_data
from chutecli.tracing import SEED_DEPTHS

ROOT = Path(__file__).resolve().parents[1]
case = load_case(ROOT / "cases" / "jnj1990-smooth.toml")
params = parse_vary("specularity,e_w")
D4 = (1.0, 3.5, 10.0, 30.0)
frames = {"bundled": read_curve_data(ROOT / "tests" / "data" / "synthetic_smooth.csv", case).frame}
truth = apply_overrides(case, ["base.specularity=0.35", "base.wall_restitution=0.85"])
for seed in (106, 117):
    frames[f"seed{seed}"] = make_synthetic(truth, [16.0, 17.0], 8, 0.05, seed, grid_points=41, H_over_d_range=(1.0, 30.0))
f = Fitter(case, frames["bundled"], params, (1, 60), 41)
from scipy.stats import qmc

units = [np.array(u) for u in np.array(np.meshgrid(*[(np.arange(3) + 0.5) / 3] * 2, indexing="ij")).reshape(2, -1).T]
units += list(qmc.Sobol(d=2, scramble=True, seed=0).random(8))
sets = [[0.35, 0.85]] + [f.values_of(u) for u in units]
T = {8: 0.0, 4: 0.0}; diff = []
for v in sets:
    got = {}
    for nd, depths in ((8, SEED_DEPTHS), (4, D4)):
        t = time.process_time()
        got[nd] = {th: L.trace_for_fit(case, th, (1.0, 60.0), 41, overrides_for(params, v), depths) for th in (16.0, 17.0)}
        T[nd] += time.process_time() - t
    sig = {nd: [(len(g[1]) if g[1] else 0, [b.stable for b in g[1]] if g[1] else []) for g in got[nd].values()] for nd in got}
    chis = {}
    for name, fr in frames.items():
        for nd in got:
            r = compare_points(fr, {th: g[0] for th, g in got[nd].items()}, case.base.wall_friction_angle_deg)["residual"].to_numpy(float)
            chis[(name, nd)] = float(r @ r)
    same = sig[8] == sig[4] and all(abs(chis[(n, 8)] - chis[(n, 4)]) < 1e-6 for n in frames)
    print([round(x, 4) for x in v], "same" if same else "DIFFERENT", sig[8] if same else sig, {k: round(c, 4) for k, c in chis.items()} if not same else "", flush=True)
    diff.append(not same)
print("cpu 8 depths", round(T[8], 1), "4 depths", round(T[4], 1), "different:", sum(diff), "of", len(sets))
