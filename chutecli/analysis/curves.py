"""Computed curves and states for a set of measurements (the work behind compare and fit).

- :func:`hd_range_for` — the H/d range to trace so that the curves cover the
  data's hold-ups;
- :func:`curve_at` — one inclination traced with the sweep engine
  (:func:`chutecli.analysis.inclination.sweep_inclination`), optionally with parameter
  overrides; a module-level function so that it can run in a worker process;
- :func:`curves_for` — every inclination of a data set, cached per
  (case, θ, range, grid) in the calling process and optionally in parallel;
- :func:`states_at_levels` — exact states (solver tolerance, not
  interpolated) on the stable branches where the hold-up or the flow rate
  takes given values: velocity profiles and synthetic data.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from ..tracing import SEED_DEPTHS

#: ν̄ below which no traced flow is expected: the upper end of the H/d range is
#: 2.5 max(m_T*)/0.3 (docs/model.md §6, m_T* = (H/d) ν̄).
LOOSEST_MEAN_NU = 0.3


def hd_range_for(holdups, case, margin=2.5):
    """H/d range covering hold-ups ``holdups``: [0.5 min m_T*, 2.5 max m_T*/0.3], clipped to the case's sweep range."""
    m = np.asarray(holdups, float)
    lo_case, hi_case = case.sweep.H_over_d_min, case.sweep.H_over_d_max
    lo = float(np.clip(0.5 * m.min(), lo_case, hi_case))
    hi = float(np.clip(margin * m.max() / LOOSEST_MEAN_NU, lo_case, hi_case))
    if hi < 1.5 * lo:  # a very narrow data range: still trace a stretch of curve
        hi = min(hi_case, 1.5 * lo)
        lo = min(lo, hi / 1.5)
    return lo, hi


def case_key(case) -> str:
    """What a traced curve depends on in the case (not its name, flow or output)."""
    d = case.to_dict()
    for section in ("output", "sweep", "flow", "transient", "name", "description", "parallel"):
        d.pop(section, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def curve_at(case, theta_deg, H_over_d_range, grid_points, overrides=(), seed_depths=SEED_DEPTHS, trace_options=None,
             richardson=False):
    """One inclination traced and analysed (an InclinationResult), or None if nothing was found.

    ``overrides`` are ``section.key=value`` assignments applied to the case
    first (the fit's parameter values).  Exceptions inside the solver are
    caught: a parameter set where the tracer fails counts as "no curve".
    ``richardson``: as :func:`chutecli.analysis.inclination.sweep_inclination` (``chute study`` passes
    ``numerics.richardson``, so that its rows are what ``chute sweep`` reports; compare and fit do not).
    """
    from ..case import apply_overrides
    from .inclination import sweep_inclination

    if overrides:
        case = apply_overrides(case, list(overrides))
    try:
        res = sweep_inclination(case, float(theta_deg), tuple(H_over_d_range), int(grid_points), seed_depths=seed_depths,
                                richardson=richardson, **(trace_options or {}))
    except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError):
        return None
    return res if res.points else None


_CACHE: dict = {}


def curves_for(case, thetas, H_over_d_range, grid_points, jobs=1, progress=None, seed_depths=SEED_DEPTHS, scheduler=None):
    """{θ: InclinationResult or None} for every inclination, cached per (case, θ, range, grid).

    ``progress(theta, done, total)`` is called as each inclination finishes.
    With ``jobs > 1`` inclinations run in separate processes, with
    ``scheduler`` on a dask cluster (:func:`chutecli.parallel.executor`).
    """
    key0 = (case_key(case), tuple(float(v) for v in H_over_d_range), int(grid_points), tuple(seed_depths))
    out, todo = {}, []
    for th in thetas:
        key = (key0, float(th))
        if key in _CACHE:
            out[float(th)] = _CACHE[key]
        else:
            todo.append(float(th))
    total, done = len(thetas), len(out)
    if todo:
        from ..parallel import executor

        with executor(min(jobs, len(todo)), scheduler) as ex:
            args = [(case, th, H_over_d_range, grid_points, (), seed_depths) for th in todo]
            for i, res in ex.map_unordered(curve_at, args):
                th = todo[i]
                out[th] = _CACHE[(key0, th)] = res
                done += 1
                if progress:
                    progress(th, done, total)
    return {float(th): out[float(th)] for th in thetas}


# ---------------------------------------------------------------------------
# Exact states at given hold-ups / flow rates
# ---------------------------------------------------------------------------

def states_at_levels(case, theta_deg, name, targets, H_over_d_range, grid_points, stable_only=True,
                     seed_depths=SEED_DEPTHS):
    """States where functional ``name`` ("holdup" or "flow_rate") equals each target.

    One trace at this inclination; on every (stable, non-negligible) branch
    each crossing of each target is located with the continuation corrector
    (:meth:`Continuation.locate_level`) to solver tolerance.

    Returns
    -------
    dict target → list of dicts with keys ``branch, curve, stable, m_T_star,
    mdot_star, H_over_d, nu_mean, regime, solution`` (a Solution), sorted by
    the functional that is not ``name`` (ṁ* at a hold-up, m_T* at a flow rate).
    """
    from ..numerics.continuation import Continuation
    from ..numerics.family import ChuteFamily
    from ..tracing import TRACE_DEFAULTS, level_crossings, point_solution, trace_inclination
    from .branches import split_branches

    n = int(grid_points)
    trace = trace_inclination(case, float(theta_deg), tuple(H_over_d_range), n, seed_depths=seed_depths)
    family = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    cont = Continuation(family, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    branches = [b for b in split_branches(trace.curves) if not b.negligible and (b.stable or not stable_only)]
    out = {}
    for target in targets:
        found = []
        # a branch is monotone in m_T* and ṁ*: at most one crossing each
        for b, pt in level_crossings(cont, branches, name, target):
            sol = point_solution(trace, pt, case.name)
            found.append({"branch": b.index, "curve": b.curve, "stable": b.stable,
                          "m_T_star": pt.values["holdup"], "mdot_star": pt.values["flow_rate"],
                          "H_over_d": float(np.exp(pt.p)), "nu_mean": sol.nu_mean, "regime": sol.regime,
                          "solution": sol})
        # Order by the functional that is not fixed: the fixed one is equal to the
        # target in every state up to the locating tolerance, so sorting by it
        # would let round-off decide the order.
        free, fixed = ("mdot_star", "m_T_star") if name == "holdup" else ("m_T_star", "mdot_star")
        out[target] = sorted(found, key=lambda r: (r[free], r[fixed]))
    return out
