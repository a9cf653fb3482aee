"""The bundled fit command before and after the fit's speed work, alternating (issue 16).

Runs ``chute fit cases/jnj1990-smooth.toml --data tests/data/synthetic_smooth.csv --vary
specularity,e_w --jobs J --no-plot`` as a subprocess for each variant, in alternating order over
``--repeats`` rounds:

- ``baseline``: the checkout ``--baseline`` (e.g. ``git worktree add --detach /tmp/fit-base 82c6b43``),
  the fit before this work (every Jacobian by finite differences, profiles by least_squares);
- ``differences``: this checkout with ``--derivatives differences`` (only the profile's
  Gauss-Newton re-minimisation is new);
- ``branch``: this checkout as shipped (derivatives along the nearest branch, with every trace; sets near one
  traced with the scan traced from its curves, local_curves.trace_seeded).

Each run's wall time, the 1-minute load before it, the parameter sets traced (fit.json
``evaluation_counts``) and the answer (best, profile and Jacobian intervals, χ², p) are printed
and written to ``benchmarks/results-fit.json``.  The answers must lie inside the baseline's 95 %
intervals (printed as ``inside``).  It asserts nothing; report the load with the numbers.

    python benchmarks/fit_speed.py --baseline /tmp/fit-base [--repeats 1] [--jobs 2] [--variants baseline,branch]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHUTE = "import sys; sys.argv[0] = 'chute'; from chutecli.cli import main; main()"


def run_fit(root, extra, jobs, tmp):
    out = Path(tempfile.mkdtemp(prefix="fit-", dir=tmp)) / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))}
    cmd = [sys.executable, "-c", CHUTE, "fit", str(ROOT / "cases" / "jnj1990-smooth.toml"), "--data",
           str(ROOT / "tests" / "data" / "synthetic_smooth.csv"), "--vary", "specularity,e_w", "--jobs", str(jobs),
           "--no-plot", "--out", str(out), *extra]
    load = os.getloadavg()[0]
    t = time.perf_counter()
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, cwd=tmp)
    res = {"wall_s": time.perf_counter() - t, "load_1min_before": load, "returncode": proc.returncode}
    if proc.returncode != 0:
        res["stderr_tail"] = proc.stderr[-2000:]
        return res
    res.update(summarise(json.loads((out / "fit.json").read_text())))
    shutil.rmtree(out.parent, ignore_errors=True)
    return res


def summarise(fit):
    """What is compared from a fit.json: sets traced, χ², warnings, each parameter's answer and intervals."""
    return {"evaluations": fit["evaluations"], "evaluation_counts": fit.get("evaluation_counts"),
            "chi2": fit["misfit"]["chi2_best"], "p_value": fit["misfit"].get("p_value"),
            "warnings": fit.get("warnings"),
            "parameters": {p["name"]: {"best": p["best"], "ci95": p["ci95"], "ci95_jacobian": p.get("ci95_jacobian"),
                                       "stderr": p["stderr"]} for p in fit["parameters"]}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="a checkout of the code before (for the 'baseline' variant)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--variants", default="baseline,differences,branch")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results-fit.json")
    opts = ap.parse_args()
    variants = [v.strip() for v in opts.variants.split(",") if v.strip()]
    if "baseline" in variants and not (opts.baseline and (opts.baseline / "chutecli").is_dir()):
        ap.error("the 'baseline' variant needs --baseline CHECKOUT (a chutecli/ package there)")
    spec = {"baseline": (opts.baseline, []), "differences": (ROOT, ["--derivatives", "differences"]),
            "branch": (ROOT, [])}
    runs = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(opts.repeats):
            for v in (variants if i % 2 == 0 else variants[::-1]):
                root, extra = spec[v]
                r = run_fit(root, extra, opts.jobs, tmp)
                runs[v].append(r)
                print(f"{v}: {r['wall_s']:.1f} s (load {r['load_1min_before']:.1f}), rc {r['returncode']}, "
                      f"sets {r.get('evaluations')}, chi2 {r.get('chi2')}, "
                      f"{ {k: round(p['best'], 4) for k, p in r.get('parameters', {}).items()} }", flush=True)
    ref = runs.get("baseline", [{}])[0].get("parameters") if "baseline" in runs else None
    summary = {}
    for v, rs in runs.items():
        ok = [r for r in rs if r["returncode"] == 0]
        s = {"wall_s": [round(r["wall_s"], 2) for r in rs], "loads": [round(r["load_1min_before"], 2) for r in rs],
             "sets": [r.get("evaluations") for r in rs]}
        if ref and ok:
            s["inside_baseline_ci95"] = all(ref[k]["ci95"][0] <= p["best"] <= ref[k]["ci95"][1]
                                            for r in ok for k, p in r["parameters"].items())
        summary[v] = s
        print(v, s)
    if "baseline" in summary and summary["baseline"]["wall_s"]:
        base = sum(summary["baseline"]["wall_s"])
        for v in summary:
            if v != "baseline" and summary[v]["wall_s"]:
                print(f"baseline / {v} wall time: {base / sum(summary[v]['wall_s']):.2f}")
    opts.out.write_text(json.dumps({"runs": runs, "summary": summary, "command": " ".join(sys.argv)}, indent=1))
    print(f"wrote {opts.out}")


if __name__ == "__main__":
    main()
