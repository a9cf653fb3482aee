"""Benchmark of the executors (issue 16): local processes against a dask.distributed cluster.

    python benchmarks/parallel.py            # the real numbers, ~20 min on a quiet 2-core machine
    python benchmarks/parallel.py --quick    # smoke run at small sizes, ~3 min → benchmarks/results-parallel-quick.json
    python benchmarks/parallel.py --sections a,b     # only some sections

Three sections, each on a ``distributed.LocalCluster`` of worker processes (one
thread each) started by this script:

a. The local default is no slower: ``chute sweep cases/jnj1990-smooth.toml
   --theta 15:18:0.5 --jobs 2`` (LocalExecutor: the preloaded local pool)
   against the same command with ``--scheduler`` at a 2-worker LocalCluster,
   as subprocesses, in alternating pairs.
b. The overhead per task: trivial tasks (``operator.add``) through
   ``LocalExecutor(1)`` (in this process), ``LocalExecutor(2)`` (the local
   pool) and ``DaskExecutor`` on a 2-worker cluster: ms per task.
c. ``chute study`` (``chutecli.study``) of 200 parameter sets × 2
   inclinations on a cluster of 1 worker and of 2 workers (the scaling), and
   with ``jobs=2`` locally for reference.

It measures and reports; it asserts nothing.  Times are wall-clock
(``time.perf_counter``); compared runs alternate in one process, after an
untimed warm-up on the same workers, so the kernels are loaded from numba's
on-disk cache, never compiled, in the timed runs.  The load average is
recorded before and after each section: on a shared machine only the ratios
mean anything.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import operator
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import chutecli
from chutecli.parallel import DaskExecutor, LocalExecutor

SMOOTH = ROOT / "cases" / "jnj1990-smooth.toml"

#: Section a: the sweep of issue 16 (the case's N = 161, H/d 1–60), and a small one for --quick.
SWEEP_FULL = ["--theta", "15:18:0.5"]
SWEEP_QUICK = ["--theta", "16,16.5", "--hd", "8:12", "-n", "41"]

#: Section c: the study.  200 sets = 20 specularities × 10 wall restitutions around the smooth base's
#: (0.25, 0.91), at θ = 16° and 17°, over a narrow H/d range on a coarse grid (~1 s per task on one core).
STUDY_FULL = {"n_specularity": 20, "n_restitution": 10}
STUDY_QUICK = {"n_specularity": 5, "n_restitution": 2}
STUDY_THETA = [16.0, 17.0]
STUDY_HD = [9.0, 11.0]
STUDY_N = 21


def log(msg=""):
    print(msg, flush=True)


def loadavg():
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def summary(ts):
    ts = sorted(ts)
    return {"median": statistics.median(ts), "min": ts[0], "max": ts[-1], "all": ts}


def local_cluster(workers):
    from distributed import LocalCluster

    # no dashboard, and the scheduler's HTTP routes on a free port (not 8787, which another cluster may hold)
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                        scheduler_kwargs={"dashboard": False}, host="127.0.0.1", silence_logs=40)


def _warm_worker():
    """Run on every worker before timing: import chutecli and load the kernels (from the on-disk cache)."""
    import chutecli as c

    c.sweep(c.load_case(str(SMOOTH)), theta_deg=16.0, H_over_d_range=(9.0, 10.0), grid_points=21)
    return os.getpid()


def warm(cluster):
    """:func:`_warm_worker` as one task pinned to each worker (not ``client.run``, which would block the
    worker's event loop for the whole trace); returns the seconds it took."""
    from distributed import Client

    with Client(cluster.scheduler_address, set_as_default=False) as client:
        t = time.perf_counter()
        client.wait_for_workers(len(cluster.workers))
        workers = list(client.scheduler_info()["workers"])
        futures = [client.submit(_warm_worker, workers=[w], allow_other_workers=False, pure=False) for w in workers]
        pids = client.gather(futures)
        if len(set(pids)) != len(workers):
            raise RuntimeError(f"warm-up reached {len(set(pids))} of {len(workers)} workers")
        return time.perf_counter() - t


# the machine check of benchmarks/run.py, so both report the same measure
from bench.sweep_runs import parallel_capacity  # noqa: E402


# ---------------------------------------------------------------------------
# a. chute sweep: local pool against a LocalCluster
# ---------------------------------------------------------------------------

CHUTE = "import sys; sys.argv[0] = 'chute'; from chutecli.cli import main; main()"


def run_chute(args, tmp, root=ROOT):
    """``chute ARGS --out TMP/out`` as a subprocess (the console script's entry point ``chutecli.cli:main``,
    which a module ``cli.py`` and a package ``cli/`` both provide), the package of the checkout ``root``
    first on the path; wall time, and each inclination's compute time from its result.json."""
    out = Path(tempfile.mkdtemp(prefix="run-", dir=tmp)) / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))}
    cmd = [sys.executable, "-c", CHUTE, *map(str, args), "--out", str(out)]
    t = time.perf_counter()
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, cwd=tmp)
    wall = time.perf_counter() - t
    res = {"wall_s": wall, "returncode": proc.returncode}
    if proc.returncode != 0:
        res["stderr_tail"] = proc.stderr[-2000:]
    per = {}
    for f in sorted((out / "inclinations").glob("theta-*/result.json")):
        try:
            per[f.parent.name.removeprefix("theta-")] = json.loads(f.read_text()).get("seconds")
        except (OSError, ValueError):
            pass
    res["inclination_seconds"] = per
    shutil.rmtree(out.parent, ignore_errors=True)
    return res


def section_a(opts, tmp):
    sweep = SWEEP_QUICK if opts.quick else SWEEP_FULL
    rounds = 1 if opts.quick else opts.pairs
    base = ["sweep", str(SMOOTH), *sweep, "--no-plot"]
    local_cmd = [*base, "--jobs", "2"]
    shown = " ".join(["sweep", "cases/" + SMOOTH.name, *local_cmd[2:]])
    log(f"\n## a. chute {shown}: local pool against a 2-worker LocalCluster"
        f"{' and the baseline checkout ' + str(opts.baseline) if opts.baseline else ''}, {rounds} alternating round(s)")
    res = {"local_command": "chute " + " ".join(local_cmd), "rounds": rounds,
           "baseline": str(opts.baseline) if opts.baseline else None}
    with local_cluster(2) as cluster:
        dask_cmd = [*base, "--scheduler", cluster.scheduler_address]
        res["dask_command"] = "chute " + " ".join(dask_cmd)
        res["worker_warmup_s"] = warm(cluster)
        variants = {"local": (local_cmd, ROOT), "dask": (dask_cmd, ROOT)}
        if opts.baseline:
            variants["baseline"] = (local_cmd, opts.baseline)  # the same command, the older package
        # untimed warm-up of each (page cache, the fork server's preload, the workers' first tasks, and the
        # baseline's own numba cache, which its first run may have to compile)
        res["warmup"] = {k: run_chute(cmd, tmp, root) for k, (cmd, root) in variants.items()}
        runs = {k: [] for k in variants}
        names = list(variants)
        for k in range(rounds):
            for which in names[k % len(names):] + names[:k % len(names)]:  # rotate who goes first
                cmd, root = variants[which]
                r = run_chute(cmd, tmp, root)
                runs[which].append(r)
                log(f"  round {k + 1}, {which:8s}: {r['wall_s']:6.2f} s wall (exit {r['returncode']})"
                    + (f"\n{r['stderr_tail']}" if r["returncode"] else ""))
    res["runs"] = runs
    ok = all(r["returncode"] == 0 for rs in runs.values() for r in rs)
    res["all_exit_0"] = ok
    for k, rs in runs.items():
        res[f"{k}_wall_s"] = summary([r["wall_s"] for r in rs])
    if not ok:
        log("  a run failed: no ratio (see stderr_tail in the JSON)")
        return res
    line = [f"local --jobs 2: median {res['local_wall_s']['median']:.2f} s"]
    for other in names[1:]:
        ratios = [o["wall_s"] / l["wall_s"] for l, o in zip(runs["local"], runs[other])]
        res[f"ratio_{other}_over_local"] = summary(ratios)
        line.append(f"{other}: median {res[f'{other}_wall_s']['median']:.2f} s, {other}/local per round "
                    f"median {statistics.median(ratios):.3f}")
    log("  " + "; ".join(line) + " (> 1: the local default is faster)")
    return res


# ---------------------------------------------------------------------------
# b. overhead per task
# ---------------------------------------------------------------------------

def _map_all(ex, n):
    """Run n trivial tasks through ``ex.map_unordered``; seconds, and whether every result came back right."""
    t = time.perf_counter()
    got = dict(ex.map_unordered(operator.add, [(i, 1) for i in range(n)]))
    wall = time.perf_counter() - t
    return wall, got == {i: i + 1 for i in range(n)}


def section_b(opts, tmp):
    n = 200 if opts.quick else opts.tasks
    repeats = 1 if opts.quick else opts.repeats
    log(f"\n## b. Overhead per task: {n} trivial tasks (operator.add) through each executor, {repeats} repeat(s), "
        f"alternating")
    res = {"tasks": n, "repeats": repeats, "task": "operator.add(i, 1)"}
    with local_cluster(2) as cluster:
        res["worker_warmup_s"] = warm(cluster)
        makers = {"LocalExecutor(1), in process": lambda: LocalExecutor(1),
                  "LocalExecutor(2), local pool": lambda: LocalExecutor(2),
                  "DaskExecutor, 2-worker LocalCluster": lambda: DaskExecutor(cluster.scheduler_address)}
        per = {k: {"start_s": [], "wall_s": [], "correct": True} for k in makers}
        for rep in range(repeats):
            for name, make in makers.items():
                t = time.perf_counter()
                with make() as ex:
                    _map_all(ex, 4)  # start the workers / connect: counted as start-up, not per task
                    start = time.perf_counter() - t
                    wall, right = _map_all(ex, n)
                per[name]["start_s"].append(start)
                per[name]["wall_s"].append(wall)
                per[name]["correct"] &= right
    for name, r in per.items():
        r["ms_per_task"] = summary([1e3 * w / n for w in r["wall_s"]])
        r["start_s"] = summary(r["start_s"])
        r["wall_s"] = summary(r["wall_s"])
        log(f"  {name:38s}: {r['ms_per_task']['median']:8.3f} ms per task (median of {repeats}); "
            f"start-up {r['start_s']['median']:.2f} s; results right: {r['correct']}")
    res["executors"] = per
    # Part of the dask path's cost: _run_task asks compiled.cached() (a recursive glob of numba's cache
    # folder) on every task to decide whether to log a first compile.
    from chutecli.numerics import compiled

    t = time.perf_counter()
    for _ in range(20):
        compiled.cached()
    res["compiled_cached_ms_per_call"] = 1e3 * (time.perf_counter() - t) / 20
    log(f"  of which, on the dask path, compiled.cached() (checked by every task): "
        f"{res['compiled_cached_ms_per_call']:.3f} ms per call in this process")
    return res


# ---------------------------------------------------------------------------
# c. chute study on 1 and 2 workers
# ---------------------------------------------------------------------------

def study_text(n_specularity, n_restitution):
    import numpy as np

    spec = [round(float(v), 4) for v in np.linspace(0.20, 0.30, n_specularity)]
    e_w = [round(float(v), 4) for v in np.linspace(0.86, 0.95, n_restitution)]
    return (f'case = "{SMOOTH.as_posix()}"\ntheta_deg = {STUDY_THETA}\nhd_range = {STUDY_HD}\n'
            f'grid_points = {STUDY_N}\n[vary]\n"base.specularity" = {spec}\n"base.wall_restitution" = {e_w}\n')


def run_study(path, tmp, **kw):
    out = Path(tempfile.mkdtemp(prefix="study-", dir=tmp)) / "out"
    t = time.perf_counter()
    res = chutecli.study(path, out, **kw)
    wall = time.perf_counter() - t
    import pandas as pd

    rows = pd.read_parquet(out / "rows")
    r = {"wall_s": wall, "computed": res.computed, "total": res.total, "rows": len(rows),
         "rows_traced": int(rows["traced"].sum())}
    shutil.rmtree(out.parent, ignore_errors=True)
    return r


def section_c(opts, tmp):
    sizes = STUDY_QUICK if opts.quick else STUDY_FULL
    sets = sizes["n_specularity"] * sizes["n_restitution"]
    path = Path(tmp) / "STUDY.toml"
    path.write_text(study_text(**sizes), encoding="utf-8")
    log(f"\n## c. chute study: {sets} parameter sets × {len(STUDY_THETA)} inclinations ({STUDY_THETA}°), "
        f"H/d {STUDY_HD[0]:g}–{STUDY_HD[1]:g}, N = {STUDY_N}")
    res = {"study_toml": path.read_text(), "parameter_sets": sets, "inclinations": STUDY_THETA,
           "tasks": sets * len(STUDY_THETA)}
    runs = {}
    for workers in (1, 2):
        with local_cluster(workers) as cluster:
            warm_s = warm(cluster)
            load0 = loadavg()
            r = run_study(path, tmp, scheduler=cluster.scheduler_address)
            r.update(worker_warmup_s=warm_s, loadavg_before=load0, loadavg_after=loadavg())
        runs[f"dask_{workers}_worker{'s' if workers > 1 else ''}"] = r
        log(f"  LocalCluster, {workers} worker(s): {r['wall_s']:7.1f} s for {r['computed']} rows "
            f"({1e3 * r['wall_s'] / max(r['computed'], 1):.0f} ms per row; {r['rows_traced']} traced)")
    if not opts.no_local_study:
        r = run_study(path, tmp, jobs=2)
        runs["local_jobs_2"] = r
        log(f"  local, jobs = 2:            {r['wall_s']:7.1f} s for {r['computed']} rows")
    one, two = runs["dask_1_worker"]["wall_s"], runs["dask_2_workers"]["wall_s"]
    res["runs"] = runs
    res["scaling_1_to_2_workers"] = one / two
    res["parallel_efficiency"] = one / two / 2.0
    log(f"  scaling 1 → 2 workers: {one / two:.2f}× (efficiency {one / two / 2.0:.0%}); the machine check's "
        f"effective parallelism bounds it")
    return res


def environment():
    env = {"python": sys.version.split()[0], "platform": platform.platform(), "cpu_count": os.cpu_count(),
           "chutecli": getattr(chutecli, "__version__", "?"), "chutecli_path": chutecli.__file__,
           "date": _dt.datetime.now().isoformat(timespec="seconds")}
    for mod in ("numpy", "numba", "dask", "distributed"):
        try:
            env[mod] = __import__(mod).__version__
        except ImportError:
            env[mod] = None
    try:
        env["git_commit"] = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=False,
                                           capture_output=True,
                                           text=True).stdout.strip() or None
    except OSError:
        env["git_commit"] = None
    return env


SECTIONS = {"a": section_a, "b": section_b, "c": section_c}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, one repeat: checks that it runs")
    ap.add_argument("--sections", default="a,b,c", help="comma-separated subset of a,b,c")
    ap.add_argument("--pairs", type=int, default=3, help="section a: alternating rounds (local, dask[, baseline])")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="section a: a checkout of older code (e.g. `git worktree add /tmp/s5 <commit>`) whose "
                         "`chute sweep --jobs 2` is timed in the same rounds")
    ap.add_argument("--tasks", type=int, default=2000, help="section b: trivial tasks per run")
    ap.add_argument("--repeats", type=int, default=3, help="section b: repeats")
    ap.add_argument("--no-local-study", action="store_true", help="section c: skip the local jobs = 2 reference")
    ap.add_argument("--out", type=Path, default=None,
                    help="default benchmarks/results-parallel.json (-quick.json with --quick)")
    opts = ap.parse_args(argv)
    out = opts.out or HERE / ("results-parallel-quick.json" if opts.quick else "results-parallel.json")
    chosen = [s.strip() for s in opts.sections.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        ap.error(f"--sections: unknown {', '.join(unknown)} (valid: a, b, c)")
    if opts.baseline and not (opts.baseline / "chutecli" / "__init__.py").is_file():
        ap.error(f"--baseline: {opts.baseline}: no chutecli/ package there (expected a checkout of this repository)")
    try:
        import distributed  # noqa: F401
    except ImportError:
        ap.error("dask.distributed is not installed (pip install 'chutecli[cluster]')")

    env = environment()
    log(f"# chutecli parallel benchmark{' (quick)' if opts.quick else ''}: {env['date']}, {env['cpu_count']} CPUs, "
        f"load average {loadavg()}, distributed {env['distributed']}")
    results = {"quick": opts.quick, "environment": env, "machine_check_before": parallel_capacity()}
    cap = results["machine_check_before"]
    log(f"  machine check: effective parallelism {cap['effective_parallelism']:.2f} of 2")
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="chute-bench-parallel-") as tmp:
        for s in chosen:
            load0, t = loadavg(), time.perf_counter()
            results[s] = SECTIONS[s](opts, tmp)
            results[s].update(loadavg_before=load0, loadavg_after=loadavg(), section_wall_s=time.perf_counter() - t)
    results["machine_check_after"] = parallel_capacity()
    results["total_wall_s"] = time.perf_counter() - t_all
    results["loadavg_at_end"] = loadavg()
    out.write_text(json.dumps(results, indent=1, default=str) + "\n", encoding="utf-8")
    log(f"\nwrote {out} ({results['total_wall_s']:.0f} s; load average at the end {results['loadavg_at_end']})")


if __name__ == "__main__":
    main()
