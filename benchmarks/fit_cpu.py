"""CPU time of the bundled fit in one process (``Fitter(..., jobs=1)``, grid 3, 2 starts, 8 Sobol points,
25 evaluations per run, profiles), for a checkout ROOT, printed as one JSON line (issue 16), with the
CPU time per stage: the design (stage 1), the local runs, the profiles (their prefetch included), the
point metrics, and the rest (the answer's trace with the scan and its central-difference Jacobian).

CPU time, not wall time, so that two variants can run at once on a loaded machine: e.g.

    git worktree add --detach /tmp/fit4base main
    python benchmarks/fit_cpu.py /tmp/fit4base before & python benchmarks/fit_cpu.py . after

``--warm``: the opt-in warm evaluation; ``--no-seeded``: every set traced with the scan (a checkout
whose Fitter has the ``seeded`` option).  Asserts nothing.

Runs: see benchmarks/README.md and results-fit-cpu.json.
"""
import json
import sys
import time


def main():
    root, label = sys.argv[1], sys.argv[2]
    flags = sys.argv[3:]
    sys.path.insert(0, root)
    import chutecli
    from chutecli.analysis.fit import Fitter, parse_vary
    from chutecli.case import load_case
    from chutecli.data import read_curve_data

    assert chutecli.__file__.startswith(str(__import__("pathlib").Path(root).resolve())), chutecli.__file__
    case = load_case(root + "/cases/jnj1990-smooth.toml")
    fr = read_curve_data(root + "/tests/data/synthetic_smooth.csv", case).frame
    stages = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            c = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                stages[name] = stages.get(name, 0.0) + time.process_time() - c
        return wrapper

    for name, method in (("design", "grid_stage"), ("local_runs", "_run_from"), ("profiles", "_prefetch_profiles"),
                         ("profiles", "profile"), ("point_metrics", "point_metrics")):
        setattr(Fitter, method, timed(name, getattr(Fitter, method)))
    kw = {}
    if "--warm" in flags:
        kw["warm"] = True
    if "--no-seeded" in flags:
        kw["seeded"] = False
    t, c = time.perf_counter(), time.process_time()
    with Fitter(case, fr, parse_vary("specularity,e_w"), (1.0, 60.0), 41, jobs=1, **kw) as f:
        est = f.run(grid=3, starts=2, design=8, max_nfev=25)
    cpu = time.process_time() - c
    stages["rest"] = cpu - sum(stages.values())
    print(json.dumps({"label": label, "cpu_s": cpu, "wall_s": time.perf_counter() - t,
                      "stages_cpu_s": {k: round(v, 2) for k, v in stages.items()},
                      "sets": est.evaluations, "counts": est.evaluation_counts, "chi2": est.chi2_best,
                      "params": {p["name"]: [p["best"], p["ci95"], p["ci95_jacobian"]] for p in est.parameters},
                      "warnings": est.warnings}))


if __name__ == "__main__":
    main()
