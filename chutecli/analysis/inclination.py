"""One inclination's traced curves, analysed: branches, folds, jumps and the states at a depth or a feed.

The tracer (:mod:`chutecli.tracing`) follows the ṁ*–m_T* curves through
folds; this module turns its :class:`~chutecli.tracing.InclinationTrace` into
plain rows (:func:`analyse`, :func:`sweep_inclination`, the unit of work of a
sweep) and lists every state where a functional takes a value
(:func:`states_at_depth`, :func:`states_at_feed`: ``chute solve --all`` /
``--mdot``), using the branch and stability analysis of
:mod:`chutecli.analysis.branches`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..api import model_options
from ..numerics.continuation import Continuation
from ..numerics.family import ChuteFamily
from ..tracing import (P_TOL, SAME_STATE, SEED_DEPTHS, TRACE_DEFAULTS, InclinationTrace, level_crossings,
                       point_solution, state_distance, trace_inclination)
from .branches import crossing, find_jumps, multiplicity_intervals, split_branches


# ---------------------------------------------------------------------------
# Analysis of one inclination: branches, folds, jumps → plain tables
# ---------------------------------------------------------------------------

EVENT_LABELS = {
    "parameter": "turning point in H/d",
    "flow_rate": "extremum of mdot*",
    "holdup": "extremum of m_T*",
}


@dataclass
class InclinationResult:
    """What one inclination gives, as plain rows (picklable, writable)."""

    theta_deg: float
    points: list  # dicts, one per traced point (curves.csv)
    branches: list  # dicts, one per branch
    jumps: list  # dicts, one per forced jump (jumps.csv)
    events: list  # dicts, one per located fold / extremum
    intervals: list  # (ṁ* low, ṁ* high, number of stable states)
    gaps: list  # (H/d from, H/d to) with no solution found
    curves: list  # dicts: per curve H/d span and why each end stopped
    seconds: float = 0.0
    grid_points: int = 0
    #: What was Richardson-extrapolated (numerics.richardson; :mod:`chutecli.analysis.sweep_accuracy`),
    #: None for the trace grid's own values.
    accuracy: dict | None = None


def _refine_crossing(cont, branch, target, index):
    """Sharpen a linear crossing ṁ* = target to solver tolerance with the corrector."""
    left, right = branch.points[index], branch.points[index + 1]
    if left.s > right.s:
        left, right = right, left
    pt = cont.locate_level(left, right, "flow_rate", target, tol=1e-10)
    return pt.values["holdup"], float(np.exp(pt.p)), pt


def analyse(trace: InclinationTrace, cont: Continuation | None = None, overshoot=0.01, case_name=""):
    """Branches, stability, folds and jumps of the traced curves of one inclination."""
    branches = split_branches(trace.curves)
    jumps = find_jumps(branches, overshoot)
    by_index = {b.index: b for b in branches}
    jump_rows = []
    for j in jumps:
        m_to, A_to = j.m_T_star_to, j.H_over_d_to
        if cont is not None and j.branch_to >= 0:
            hit = crossing(by_index[j.branch_to], j.mdot_star)
            if hit is not None:
                m_to, A_to, _ = _refine_crossing(cont, by_index[j.branch_to], j.mdot_star, hit[2])
        jump_rows.append({
            "theta_deg": trace.theta_deg, "kind": j.kind, "mdot_star": j.mdot_star,
            "m_T_star_from": j.m_T_star_from, "m_T_star_to": m_to,
            "H_over_d_from": j.H_over_d_from, "H_over_d_to": A_to,
            "depth_ratio": A_to / j.H_over_d_from if np.isfinite(A_to) else np.nan,
            "front_speed": j.front_speed, "overshoot": j.overshoot,
            "branch_from": j.branch_from, "branch_to": j.branch_to,
        })

    point_rows, branch_rows = [], []
    seen = set()
    for b in branches:
        regimes = []
        for pt in b.points:
            sol = point_solution(trace, pt)
            regimes.append(sol.regime)
            key = (b.curve, round(pt.s, 12))
            if key in seen:
                continue
            seen.add(key)
            point_rows.append({
                "theta_deg": trace.theta_deg, "curve": b.curve, "branch": b.index, "s": pt.s,
                "H_over_d": float(np.exp(pt.p)), "m_T_star": pt.values["holdup"], "mdot_star": pt.values["flow_rate"],
                "nu_mean": sol.nu_mean, "u_slip_star": sol.slip_velocity, "locked_fraction": sol.locked_fraction,
                "regime": sol.regime, "stable": b.stable, "point": pt.kind,
            })
        q, m = b.values("flow_rate"), b.values("holdup")
        branch_rows.append({
            "theta_deg": trace.theta_deg, "branch": b.index, "curve": b.curve, "stable": b.stable,
            "negligible": b.negligible,
            "m_T_star_min": float(m.min()), "m_T_star_max": float(m.max()),
            "mdot_star_min": float(q.min()), "mdot_star_max": float(q.max()),
            "H_over_d_min": float(b.H_over_d.min()), "H_over_d_max": float(b.H_over_d.max()),
            "regimes": list(dict.fromkeys(regimes)), "starts_at": b.start_kind, "ends_at": b.end_kind,
        })
    event_rows = []
    for k, c in enumerate(trace.curves):
        for e in c.events:
            event_rows.append({
                "theta_deg": trace.theta_deg, "curve": k, "what": EVENT_LABELS[e.name], "kind": e.kind,
                "H_over_d": float(np.exp(e.point.p)), "m_T_star": e.point.values["holdup"],
                "mdot_star": e.point.values["flow_rate"],
            })
    curve_rows = [{"curve": k, "H_over_d_min": c.depth_range[0], "H_over_d_max": c.depth_range[1],
                   "seed_H_over_d": c.seed_H_over_d, "low_end": c.end_reasons[0], "high_end": c.end_reasons[1],
                   "points": len(c.points)} for k, c in enumerate(trace.curves)]
    return InclinationResult(trace.theta_deg, point_rows, branch_rows, jump_rows, event_rows,
                             multiplicity_intervals(branches), trace.gaps, curve_rows,
                             grid_points=trace.grid.n_points)


def sweep_inclination(case, theta_deg, H_over_d_range=None, grid_points=None, overshoot=0.01, progress=None,
                      seed_depths=SEED_DEPTHS, richardson=False, **trace_options):
    """Trace and analyse one inclination (the unit of work of a sweep).

    ``richardson``: every curve point, fold, extremum and jump
    Richardson-extrapolated from the trace grid and the one with every cell
    halved (:mod:`chutecli.analysis.sweep_accuracy`); ``chute sweep`` and
    :func:`chutecli.workflows.sweep` pass ``case.numerics.richardson``.  False
    (the default here, for the other users of traced curves: ``compare``,
    ``fit``, which compare with data on the trace grid's own terms): the trace
    grid's own values.  ``trace_options`` override
    :data:`TRACE_DEFAULTS` (e.g. a fixed step for reproducible point positions).
    """
    import time

    t0 = time.perf_counter()
    lo, hi = H_over_d_range or (case.sweep.H_over_d_min, case.sweep.H_over_d_max)
    n = int(grid_points or case.numerics.grid_points)
    trace = trace_inclination(case, theta_deg, (lo, hi), n, seed_depths, progress=progress, **trace_options)
    family = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    cont = Continuation(family, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance, **trace_options})
    result = analyse(trace, cont, overshoot, case.name)
    if richardson:
        from .sweep_accuracy import extrapolated_result

        result = extrapolated_result(case, trace, result, overshoot, trace_options, n)
    result.seconds = time.perf_counter() - t0
    return result


# ---------------------------------------------------------------------------
# Every state at one depth or one feed rate (chute solve --all / --mdot)
# ---------------------------------------------------------------------------

@dataclass
class State:
    """One solution located on a traced branch."""

    solution: object  # chutecli.solution.Solution
    branch: int
    curve: int
    stable: bool


def _states_where(case, theta_deg, name, target, H_over_d_range, grid_points, extra_seed_depths=(), progress=None):
    lo, hi = H_over_d_range
    n = int(grid_points or case.numerics.grid_points)
    depths = tuple(SEED_DEPTHS) + tuple(extra_seed_depths)
    trace = trace_inclination(case, theta_deg, (lo, hi), n, seed_depths=depths, progress=progress)
    return states_on_trace(case, trace, name, target), trace


def states_on_trace(case, trace: InclinationTrace, name, target):
    """Every state of the traced curves where functional ``name`` equals ``target``, each once.

    A state at a branch end is on two branches; it is listed with the first.
    """
    family = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    cont = Continuation(family, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    states, seen = [], []
    for b, pt in level_crossings(cont, split_branches(trace.curves), name, target):
        if any(abs(pt.p - p) < P_TOL and state_distance(pt.x, x) < SAME_STATE for p, x in seen):
            continue
        seen.append((pt.p, pt.x))
        sol = point_solution(trace, pt, case.name, model_options(case))
        residual = float(np.max(np.abs(family.residual(pt.x, pt.p))))
        states.append(State(replace(sol, residual_norm=residual), b.index, b.curve, b.stable))
    return sorted(states, key=lambda s: (s.solution.H_over_d, -s.solution.nu_mean))


def states_at_depth(case, theta_deg, H_over_d, H_over_d_range=None, grid_points=None, progress=None):
    """Every traced solution at one H/d, with its branch and stability."""
    lo, hi = H_over_d_range or (case.sweep.H_over_d_min, case.sweep.H_over_d_max)
    lo, hi = min(lo, H_over_d), max(hi, H_over_d)
    return _states_where(case, theta_deg, "parameter", float(np.log(H_over_d)), (lo, hi), grid_points,
                         (H_over_d,), progress)[0]


def states_at_feed(case, theta_deg, flow_rate, H_over_d_range=None, grid_points=None, progress=None):
    """Every traced solution carrying the feed ṁ* = ``flow_rate``, with its H/d, branch and stability."""
    lo, hi = H_over_d_range or (case.sweep.H_over_d_min, case.sweep.H_over_d_max)
    return _states_where(case, theta_deg, "flow_rate", float(flow_rate), (lo, hi), grid_points, (), progress)[0]
