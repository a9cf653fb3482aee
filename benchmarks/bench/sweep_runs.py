"""Sections 3 and 5: wall time and peak memory of `chute sweep --theta 15:18:0.5`."""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .common import fmt, log, table

# ---------------------------------------------------------------------------
# 3 and 5. the sweep: wall time and peak memory
# ---------------------------------------------------------------------------

def _children_map():
    kids = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                txt = f.read()
            ppid = int(txt.rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(d))
    return kids


def _status_kb(pid, key):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def _pss_kb(pid):
    """Proportional set size: private pages plus each shared page divided by its sharers."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _physical_pages(pid):
    """Page frame numbers of every page present in the process (from /proc/<pid>/pagemap).

    The kernel shows the frame numbers to root only; otherwise they read as
    0 and this returns None.  Counting the distinct frames over a process
    tree gives its physical memory exactly: a page shared by forked workers,
    or a library page mapped by several processes, is counted once, and a
    page shared with a process outside the tree counts in full (which PSS
    would split with it).
    """
    frames = []
    try:
        with open(f"/proc/{pid}/maps") as maps, open(f"/proc/{pid}/pagemap", "rb") as pagemap:
            for line in maps:
                if "[vsyscall]" in line:
                    continue
                lo, hi = (int(v, 16) for v in line.split()[0].split("-"))
                pagemap.seek(lo // 4096 * 8)
                v = np.frombuffer(pagemap.read((hi - lo) // 4096 * 8), dtype=np.uint64)
                v = v[(v >> np.uint64(63)) & np.uint64(1) == 1] & np.uint64((1 << 55) - 1)
                frames.append(v)
    except OSError:
        return None
    frames = np.concatenate(frames) if frames else np.zeros(0, np.uint64)
    if frames.size and not frames.any():
        return None
    return frames


class TreeMemoryMonitor(threading.Thread):
    """Poll /proc for a process tree: per-process peak RSS (VmHWM), the peak of the summed RSS,
    of the summed PSS, and (every ``pages_every`` polls; 0 = never) of the distinct physical pages."""

    def __init__(self, root_pid, interval=0.02, pages_every=10):
        super().__init__(daemon=True)
        self.root, self.interval, self.pages_every = root_pid, interval, pages_every
        self.peaks, self.names, self.parents = {}, {}, {}
        self.peak_total_kb = 0
        self.peak_pss_kb = 0
        self.peak_pages_mb = None   # None: frame numbers not readable (not root)
        self.stop_flag = threading.Event()

    def run(self):
        polls = 0
        while not self.stop_flag.is_set():
            kids = _children_map()
            tree, todo = [], [(self.root, None)]
            while todo:
                p, parent = todo.pop()
                tree.append(p)
                self.parents.setdefault(p, parent)
                todo.extend((k, p) for k in kids.get(p, []))
            total = 0
            pss = 0
            for p in tree:
                hwm = _status_kb(p, "VmHWM")
                rss = _status_kb(p, "VmRSS")
                pss += _pss_kb(p) or 0
                if hwm is not None:
                    self.peaks[p] = max(self.peaks.get(p, 0), hwm)
                    if p not in self.names:
                        self.names[p] = _cmdline(p)[:120]
                if rss is not None:
                    total += rss
            self.peak_total_kb = max(self.peak_total_kb, total)
            self.peak_pss_kb = max(self.peak_pss_kb, pss)
            if self.pages_every and polls % self.pages_every == 0:
                frames = [f for f in (_physical_pages(p) for p in tree) if f is not None]
                if frames:
                    mb = np.unique(np.concatenate(frames)).size * 4096 / 2**20
                    self.peak_pages_mb = max(self.peak_pages_mb or 0.0, mb)
            polls += 1
            self.stop_flag.wait(self.interval)


def run_sweep(jobs, thetas="15:18:0.5", pages=False):
    out_dir = Path(tempfile.mkdtemp(prefix=f"chute-bench-sweep-j{jobs}-"))
    chute = shutil.which("chute")
    base = [chute] if chute else [sys.executable, "-m", "chutecli.cli"]
    cmd = base + ["sweep", "--theta", thetas, "--jobs", str(jobs), "--out", str(out_dir / "out"), "--no-plot"]
    gnu_time = Path("/usr/bin/time")
    tv_file = out_dir / "time-v.txt"
    full = ([str(gnu_time), "-v", "-o", str(tv_file)] + cmd) if gnu_time.exists() else cmd
    t = time.perf_counter()
    proc = subprocess.Popen(full, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=out_dir)
    # Counting physical pages reads every process's page table (~20 ms a process), which
    # would take CPU from the sweep: only the memory runs of section 5 do it.
    mon = TreeMemoryMonitor(proc.pid, pages_every=1 if pages else 0)
    mon.start()
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t
    mon.stop_flag.set()
    mon.join()
    res = {"command": "chute " + " ".join(cmd[len(base):]), "returncode": proc.returncode, "wall_s": wall}
    if proc.returncode != 0:
        res["stderr_tail"] = stderr.decode(errors="replace")[-2000:]
    if tv_file.exists():
        txt = tv_file.read_text()
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", txt)
        e = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", txt)
        c = re.search(r"Percent of CPU this job got: (\d+)%", txt)
        res["gnu_time"] = {"max_rss_mb": int(m.group(1)) / 1024 if m else None,
                           "elapsed": e.group(1) if e else None, "cpu_percent": int(c.group(1)) if c else None}
    res["rusage_children_maxrss_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    procs = []
    for pid, kb in sorted(mon.peaks.items()):
        name = mon.names.get(pid, "")
        if name.startswith("/usr/bin/time"):
            continue
        parent_name = mon.names.get(mon.parents.get(pid), "")
        role = ("resource tracker" if "resource_tracker" in name
                else "worker" if ("multiprocessing" in name and "spawn" in name)
                or ("forkserver" in name and "forkserver" in parent_name)
                else "fork server" if "forkserver" in name else "main")
        procs.append({"pid": pid, "role": role, "peak_rss_mb": kb / 1024, "cmd": name})
    res["processes"] = procs
    res["sum_of_process_peaks_mb"] = sum(p["peak_rss_mb"] for p in procs)
    res["max_process_peak_mb"] = max((p["peak_rss_mb"] for p in procs), default=None)
    res["peak_simultaneous_total_mb"] = mon.peak_total_kb / 1024
    res["peak_simultaneous_pss_mb"] = mon.peak_pss_kb / 1024
    res["peak_physical_pages_mb"] = mon.peak_pages_mb
    # per-inclination compute time, from the sweep's own records
    per = {}
    for f in sorted((out_dir / "out" / "inclinations").glob("theta-*/result.json")):
        try:
            d = json.loads(f.read_text())
            per[f.parent.name.replace("theta-", "")] = {"seconds": d.get("seconds"),
                                                        "points": len(d.get("points", [])),
                                                        "grid_points": d.get("grid_points")}
        except (OSError, ValueError):
            pass
    res["per_inclination"] = per
    res["sum_inclination_seconds"] = sum(v["seconds"] or 0.0 for v in per.values())
    shutil.rmtree(out_dir, ignore_errors=True)
    return res


BURN = "import time\nt = time.perf_counter()\ns = 0\nfor i in range(6_000_000):\n    s += i\nprint(time.perf_counter() - t)\n"


def parallel_capacity():
    """How much two CPU-bound processes actually run in parallel on this machine.

    A fixed pure-Python loop is run alone, then as two processes at once; effective
    parallelism = 2 × t_alone / t_pair (2.0 on two free cores, 1.0 if they only share one).
    """
    def once(k):
        t = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", BURN], stdout=subprocess.PIPE) for _ in range(k)]
        for pr in procs:
            pr.communicate()
        return time.perf_counter() - t

    alone = min(once(1) for _ in range(2))
    pair = min(once(2) for _ in range(2))
    return {"alone_s": alone, "two_at_once_s": pair, "effective_parallelism": 2.0 * alone / pair}


def section3(opts):
    log("\n## 3. Whole sweep: chute sweep --theta 15:18:0.5 (7 inclinations, H/d 1–60, the case's N)")
    cap = parallel_capacity()
    log(f"  machine check: a CPU-bound loop takes {cap['alone_s']:.2f} s alone, {cap['two_at_once_s']:.2f} s as two "
        f"processes at once → effective parallelism {cap['effective_parallelism']:.2f} of 2")
    runs = {"parallel_capacity": cap}
    for jobs in (1, 2):
        runs[f"jobs{jobs}"] = r = run_sweep(jobs)
        log(f"  --jobs {jobs}: {r['wall_s']:.1f} s wall (exit {r['returncode']}); compute inside the "
            f"inclinations {r['sum_inclination_seconds']:.1f} s; peak RSS per process "
            f"{fmt(r['max_process_peak_mb'], '.0f')} MB, sum of peaks {r['sum_of_process_peaks_mb']:.0f} MB")
    rows = []
    th = sorted(runs["jobs1"]["per_inclination"], key=float)
    for k in ("jobs1", "jobs2"):
        r = runs[k]
        per = sorted((v["seconds"] or 0.0 for v in r["per_inclination"].values()), reverse=True)
        bins = [0.0, 0.0]
        for v in per:  # longest-first onto two workers: the best a 2-process pool can do with these times
            bins[bins.index(min(bins))] += v
        r["two_worker_makespan_s"] = max(bins)
    for t in th:
        a = runs["jobs1"]["per_inclination"][t]
        b = runs["jobs2"]["per_inclination"].get(t, {})
        rows.append([f"{t}°", a["points"], fmt(a["seconds"], ".2f"), fmt(b.get("seconds"), ".2f")])
    log(table(["θ", "points", "s (jobs 1)", "s (jobs 2)"], rows,
              "\n3a. Time inside each inclination (sweep_inclination: seed scan at 8 depths + tracing + analysis)"))
    rows = []
    for k, r in runs.items():
        if not k.startswith("jobs"):
            continue
        rows.append([k.replace("jobs", "--jobs "), f"{r['wall_s']:.1f} s",
                     fmt((r.get("gnu_time") or {}).get("cpu_percent"), "d") + " %",
                     f"{r['sum_inclination_seconds']:.1f} s"])
    log(table(["run", "wall", "CPU", "Σ inclination time"], rows, "\n3b. Wall time"))
    log(f"  with the --jobs 1 per-inclination times, two truly parallel workers could at best finish in "
        f"{runs['jobs1']['two_worker_makespan_s']:.1f} s of compute (longest-first schedule) plus start-up "
        "(roughly: --jobs 1 scans on both cores, a --jobs 2 worker on one)")
    return runs


def section5(opts):
    log("\n## 5. Peak memory of the sweep (the section 3 command again, with the memory sampled)")
    rows, out = [], {}
    for jobs in (1, 2):
        k = f"jobs{jobs}"
        r = run_sweep(jobs, pages=True)
        procs = "; ".join(f"{p['role']} {p['peak_rss_mb']:.0f} MB" for p in r["processes"])
        pages = r["peak_physical_pages_mb"]
        rows.append([f"--jobs {jobs}", fmt(pages, ".0f") + " MB", f"{r['peak_simultaneous_pss_mb']:.0f} MB",
                     f"{r['peak_simultaneous_total_mb']:.0f} MB", f"{r['sum_of_process_peaks_mb']:.0f} MB",
                     fmt(r["max_process_peak_mb"], ".0f") + " MB", procs])
        out[k] = {"returncode": r["returncode"], "wall_s": r["wall_s"],
                  "peak_physical_pages_mb": pages,
                  "peak_simultaneous_pss_mb": r["peak_simultaneous_pss_mb"],
                  "peak_simultaneous_total_mb": r["peak_simultaneous_total_mb"],
                  "sum_of_process_peaks_mb": r["sum_of_process_peaks_mb"],
                  "max_process_peak_mb": r["max_process_peak_mb"],
                  "gnu_time_max_rss_mb": (r.get("gnu_time") or {}).get("max_rss_mb"),
                  "processes": r["processes"]}
    log(table(["run", "peak physical pages", "peak Σ PSS", "peak Σ RSS", "Σ of RSS peaks", "max per process",
               "per process (VmHWM)"], rows))
    log("  physical pages: the distinct page frames mapped by the process tree (/proc/<pid>/pagemap, read at "
        "every poll, ~0.1 s per poll for the tree, so a peak shorter than that can be missed), i.e. its memory "
        "with every shared page counted once; PSS splits a shared page among the "
        "processes that map it (so a page shared with this benchmark process counts in part); RSS counts a "
        "shared page in every process that maps it — the workers, forked from one fork server, share most of "
        "their pages, so their RSS sum counts those pages three times.")
    return out
