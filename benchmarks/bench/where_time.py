"""Section 6: where the time goes (pyinstrument)."""

from __future__ import annotations

import math

import chutecli
import numpy as np
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.tracing import TRACE_DEFAULTS

from .common import N_PAPER, WARM_DS, log, ms, table, time_repeats
from .single_solve import converged_point

# ---------------------------------------------------------------------------
# 6. where the time goes
# ---------------------------------------------------------------------------

def _aggregate(frame, selfs, incl, stack=()):
    key = f"{frame.function} ({frame.file_path_short}:{frame.line_no})"
    child_time = 0.0
    for ch in frame.children:
        if getattr(ch, "is_synthetic", False) or ch.function.startswith("["):
            continue
        child_time += ch.time
    selfs[key] = selfs.get(key, 0.0) + max(frame.time - child_time, 0.0)
    if key not in stack:
        incl[key] = incl.get(key, 0.0) + frame.time
    for ch in frame.children:
        if getattr(ch, "is_synthetic", False) or ch.function.startswith("["):
            continue
        _aggregate(ch, selfs, incl, stack + (key,))


def profile(fn, repeats, interval=1e-4, top=12):
    """pyinstrument profile of ``repeats`` calls; per-function self and inclusive time.

    The profiler's hook slows Python calls down, so the sampled total is larger than the
    unprofiled time; ``unprofiled_median_s`` (measured separately) times each share gives
    the estimate printed in the report.
    """
    from pyinstrument import Profiler

    ts, _ = time_repeats(fn, max(3, min(repeats, 20)))
    unprofiled = float(np.median(ts))
    prof = Profiler(interval=interval)
    prof.start()
    for _ in range(repeats):
        fn()
    prof.stop()
    root = prof.last_session.root_frame()
    total = root.time
    selfs, incl = {}, {}
    _aggregate(root, selfs, incl)
    by_self = sorted(selfs.items(), key=lambda kv: -kv[1])[:top]
    app = {k: v for k, v in incl.items() if "chutecli" in k and "benchmarks" not in k}
    by_incl = sorted(app.items(), key=lambda kv: -kv[1])[:top]
    return {"total_s": total, "repeats": repeats, "interval_s": interval, "unprofiled_median_s": unprofiled,
            "top_self": [{"function": k, "seconds": v, "fraction": v / total} for k, v in by_self],
            "top_inclusive_chutecli": [{"function": k, "seconds": v, "fraction": v / total} for k, v in by_incl]}


def section6(opts):
    log("\n## 6. Where the time goes (pyinstrument)")
    case = chutecli.default_case()
    prm = case.flow_parameters()
    grid, x = converged_point(prm, N_PAPER)
    fam = ChuteFamily(prm, grid)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": 1e-10})
    p0 = math.log(prm.A)
    tx, tp = cont.tangent(x, p0)
    pt = cont.point(x, p0, tx, tp, 0.0)
    out = {"warm_step_N81": profile(lambda: cont.step_from(pt, WARM_DS), opts.profile_warm_repeats),
           "cold_solve_default_case": profile(lambda: chutecli.solve(case), 1)}
    for name, prof in out.items():
        u = prof["unprofiled_median_s"]
        log(f"\n6{'a' if name.startswith('warm') else 'b'}. {name}: {prof['repeats']} profiled run(s), "
            f"{ms(prof['total_s'] / prof['repeats'])} per run under the profiler, {ms(u)} without; "
            f"'est.' = share × unprofiled time")
        log(table(["share", "est.", "function"],
                  [[f"{100 * e['fraction']:.0f} %", ms(e["fraction"] * u), e["function"]]
                   for e in prof["top_self"][:10]], "  top by self time"))
        log(table(["share", "est.", "function"],
                  [[f"{100 * e['fraction']:.0f} %", ms(e["fraction"] * u), e["function"]]
                   for e in prof["top_inclusive_chutecli"][:10]], "  chutecli functions by inclusive time"))
    return out
