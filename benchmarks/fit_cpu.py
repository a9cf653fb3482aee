"""CPU time of the bundled fit in one process (``Fitter(..., jobs=1)``, grid 3, 2 starts, 8 Sobol points,
25 evaluations per run, profiles), for a checkout ROOT, printed as one JSON line (issue 16).

CPU time, not wall time, so that two variants can run at once on a loaded machine: e.g.

    python benchmarks/fit_cpu.py /work/main before & python benchmarks/fit_cpu.py . after --warm

Last run (2 concurrent, load 10-13): main 194.6 s CPU, 52 full traces; this checkout with --warm
204.8 s CPU, 39 full traces + 33 local evaluations (11 fallbacks); both phi' 0.365468, e_w 0.863041,
chi2 21.1528.  Asserts nothing.
"""
import json
import sys
import time


def main():
    root, label = sys.argv[1], sys.argv[2]
    warm = "--warm" in sys.argv[3:]
    sys.path.insert(0, root)
    import chutecli
    from chutecli.analysis.fit import Fitter, parse_vary
    from chutecli.case import load_case
    from chutecli.data import read_curve_data

    assert chutecli.__file__.startswith(str(__import__("pathlib").Path(root).resolve())), chutecli.__file__
    case = load_case(root + "/cases/jnj1990-smooth.toml")
    fr = read_curve_data(root + "/tests/data/synthetic_smooth.csv", case).frame
    t, c = time.perf_counter(), time.process_time()
    kw = {"warm": True} if warm else {}
    with Fitter(case, fr, parse_vary("specularity,e_w"), (1.0, 60.0), 41, jobs=1, **kw) as f:
        est = f.run(grid=3, starts=2, design=8, max_nfev=25)
    print(json.dumps({"label": label, "cpu_s": time.process_time() - c, "wall_s": time.perf_counter() - t,
                      "sets": est.evaluations, "counts": est.evaluation_counts, "chi2": est.chi2_best,
                      "params": {p["name"]: [p["best"], p["ci95"], p["ci95_jacobian"]] for p in est.parameters},
                      "warnings": est.warnings}))


if __name__ == "__main__":
    main()
