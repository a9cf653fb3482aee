"""Trace the ṁ*–m_T* curves of one inclination through folds (docs/model.md §6–§9).

The paper stepped H/d and re-converged, so it could not follow a curve round a
fold and could miss separate branches.  Here, for each inclination:

1. *Seeds*: every solution the surface-temperature scan finds at several
   depths across the H/d range (``seed_depths``, and both ends of the range
   exactly).  A curve that does not reach the ends of the range (an isola,
   or a piece bounded by folds) is found as long as the scan sees it at one
   of these depths.
2. *Tracing*: each seed not already on a traced curve — the same *state*,
   compared field by field with the located crossings of the traced curves
   at its depth (:func:`state_distance`), never by its surface temperature
   alone — is followed in both directions by pseudo-arclength continuation
   in ln(H/d) (:mod:`chutecli.numerics.continuation`), through folds, until
   the curve leaves the H/d range, ν reaches ν0, the curve closes on itself,
   or the step collapses.  Why each end stopped is recorded.
3. *More seeds*: between neighbouring seed depths where the number of states
   the scan found differs from the number of crossings of the traced curves
   (the scan misses states there, or states of an untraced curve were
   found), the interval is halved in ln(H/d) and scanned again, up to
   :data:`SEED_REFINE_LEVELS` times.
4. *Check*: every seed lies on a traced curve (by construction), and the
   parts of the H/d range that no curve covers are reported.

Branch, stability and jump analysis of the traced curves, and the states
at one depth or feed, are in :mod:`chutecli.analysis.inclination`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .api import find_solutions_at_depths
from .numerics import discretisation as disc
from .numerics.continuation import Continuation, Event, Point
from .numerics.family import ChuteFamily
from .numerics.grids import TRACE_CLUSTER_RATIO, TRACE_TOP_CELL, trace_grid  # noqa: F401 (grid policy: numerics.grids)
from .solution import solution_from_state

#: Depths [H/d] at which the scan looks for seeds (clipped to the sweep range).
SEED_DEPTHS = (1.0, 2.0, 3.5, 6.0, 10.0, 17.0, 30.0, 60.0)
TRACE_DEFAULTS = {"ds": 0.05, "ds_max": 0.15, "tol": 1e-10, "max_steps": 3000}
EVENTS = ("parameter", "flow_rate", "holdup")


@dataclass
class Curve:
    """One connected piece of the solution set, ordered by arclength."""

    points: list  # of numerics.continuation.Point, p = ln(H/d)
    events: list  # of numerics.continuation.Event
    end_reasons: tuple  # (at the low-s end, at the high-s end)
    seed_H_over_d: float

    @property
    def depth_range(self):
        A = [np.exp(pt.p) for pt in self.points]
        return min(A), max(A)


@dataclass
class InclinationTrace:
    """All curves traced at one inclination, and what the tracer could not cover."""

    theta_deg: float
    H_over_d_range: tuple
    curves: list
    seeds_found: int
    gaps: list = field(default_factory=list)  # (H/d from, H/d to) with no traced solution
    prm: object = None
    grid: object = None


#: Two states at one depth are the same when every field of their state
#: vectors (on the trace grid) agrees to this, relative to 1 + the field's
#: largest magnitude (:func:`state_distance`).  Converged states agree to
#: ~1e-9; distinct states differ at 1e-3 or more somewhere even when their
#: surface temperatures agree to 1e-10 (rough 19°, H/d = 60), except near a
#: fold, where two arms meet: their distance shrinks like the square root of
#: the distance to the fold in ln(H/d), so within ~1e-12 of it they are one.
SAME_STATE = 1e-6

#: A located crossing is within this of its depth in ln(H/d), or within
#: LOCATE_TOL in arclength of the crossing; either is far below what
#: SAME_STATE can tell.
LOCATE_PTOL = 1e-13
LOCATE_TOL = 1e-9

#: A traced point closer than this in p = ln(H/d) to a depth is a crossing of it
#: (curve ends are located on the range boundary to ~1e-12).
P_TOL = 1e-9


def state_distance(x, y):
    """Distance of two state vectors on one grid: the largest difference of a
    field (u*, ln T*, G, Σ, logit ν) relative to 1 + its largest magnitude.

    Field by field because G and Σ grow like H/d while u* stays O(1): one
    scale for all would hide differences in u*.
    """
    return float(max(np.max(np.abs(a - b)) / (1.0 + max(np.max(np.abs(a)), np.max(np.abs(b))))
                     for a, b in zip(disc.split(np.asarray(x)), disc.split(np.asarray(y)))))


def curve_crossings(cont: Continuation, curve: "Curve", p, p_tol=P_TOL, near=None):
    """Every point of a traced curve at p = ln(H/d), located with the corrector.

    Traced points within ``p_tol`` of p (a curve end on the range boundary, a
    seed) count as they are; between two traced points that straddle p the
    crossing is located to solver tolerance (:meth:`Continuation.locate_level`).
    ``near`` = functionals {name: value} of a state: only crossings that can
    be that state are located (see :func:`_may_hold`).
    """
    pts = curve.points
    out = [a for a in pts if abs(a.p - p) < p_tol]
    for a, b in zip(pts[:-1], pts[1:]):
        if abs(a.p - p) >= p_tol and abs(b.p - p) >= p_tol and (a.p - p) * (b.p - p) < 0.0:
            if near is not None and not _may_hold(a, b, near):
                continue
            left, right = (a, b) if a.s < b.s else (b, a)
            out.append(cont.locate_level(left, right, "parameter", float(p), tol=LOCATE_TOL, ftol=LOCATE_PTOL))
    kept = []
    for pt in out:
        if not any(state_distance(pt.x, k.x) < SAME_STATE for k in kept):
            kept.append(pt)
    return kept


def _may_hold(a: Point, b: Point, values):
    """Can the step from a to b pass through a state with these hold-up and flow rate?

    Only a sieve before the exact test by state.  Every extremum of m_T* and
    ṁ* along a curve is located and kept as a traced point, so between two
    neighbouring points both are monotonic and the crossing's values lie
    between the end values (the slack is a margin, not a need).
    """
    for name in ("holdup", "flow_rate"):
        va, vb, v = a.values[name], b.values[name], values[name]
        slack = abs(vb - va) + 1e-6 * (1.0 + abs(v))
        if not min(va, vb) - slack <= v <= max(va, vb) + slack:
            return False
    return True


class _Crossings:
    """Is a seed on a traced curve?  Decided by the whole state at the seed's depth."""

    def __init__(self, cont, family):
        self.cont, self.family = cont, family

    def traced(self, curves, A, x):
        """Is the state x at depth A (on the trace grid) already on a traced curve?"""
        p = float(np.log(A))
        near = self.family.functionals(x, p)
        return any(state_distance(x, pt.x) < SAME_STATE
                   for c in curves for pt in curve_crossings(self.cont, c, p, near=near))


def _closes_on(start: Point, cont: Continuation):
    """Stop test: the curve has come back to its starting state (an isola).

    When a step crosses the starting depth again the crossing is located and
    compared with the start as a whole state: two arms of one curve can have
    the same surface temperature there to 1e-6 (rough 19°, H/d = 60).
    """
    last = [start]

    def check(pt: Point):
        prev, last[0] = last[0], pt
        if pt.s < 0.5 or (prev.p - start.p) * (pt.p - start.p) > 0.0:
            return None
        if abs(pt.p - start.p) < P_TOL:
            here = pt
        elif abs(prev.p - start.p) < P_TOL:
            here = prev
        else:
            here = cont.locate_level(prev, pt, "parameter", start.p, tol=1e-11)
        if state_distance(here.x, start.x) < SAME_STATE:
            return "closed on itself (an isola)"
        return None

    return check


def _stop_tests(family: ChuteFamily, start: Point, cont: Continuation):
    closes = _closes_on(start, cont)
    nu_limit = family.prm.nu0 - 1e-3

    def stop(pt: Point):
        if family.max_volume_fraction(pt.x) > nu_limit:
            return "ν reached close packing ν0"
        return closes(pt)

    return stop


def trace_curve(cont: Continuation, family: ChuteFamily, x0, A0, p_bounds, progress=None) -> Curve:
    """Follow the family through one seed, both ways, and join the halves."""
    p0 = float(np.log(A0))
    tx, tp = cont.tangent(x0, p0)
    start = cont.point(x0, p0, tx, tp, 0.0)
    stop = _stop_tests(family, start, cont)
    up = cont.trace(x0, p0, direction=+1, p_bounds=p_bounds, stop=stop, events=EVENTS, progress=progress)
    if up.stop_reason.startswith("closed"):
        return Curve(up.points, up.events, ("closed", up.stop_reason), float(A0))
    down = cont.trace(x0, p0, direction=-1, p_bounds=p_bounds, stop=stop, events=EVENTS, progress=progress)
    back = [_reflect(pt) for pt in reversed(down.points[1:])]
    # An extremum of g is a maximum (or minimum) whichever way the curve is walked.
    events = [Event(e.name, _reflect(e.point), e.kind) for e in down.events] + up.events
    events.sort(key=lambda e: e.point.s)
    return Curve(back + up.points, events, (down.stop_reason, up.stop_reason), float(A0))


def _reflect(pt: Point) -> Point:
    """The same point seen from the other direction of travel."""
    return Point(pt.x, pt.p, -pt.tangent_x, -pt.tangent_p, -pt.s,
                 pt.values, {k: -v for k, v in pt.slopes.items()}, pt.iterations, pt.kind)


def trace_inclination(case, theta_deg, H_over_d_range=None, grid_points=None, seed_depths=SEED_DEPTHS,
                      progress=None, **trace_options) -> InclinationTrace:
    """Every curve of solutions at one inclination over the H/d range.

    Parameters
    ----------
    case : chutecli.case.Case
    theta_deg : float
        Inclination [degrees].
    H_over_d_range : (float, float), optional
        H/d range; default the case's [sweep] range.
    grid_points : int, optional
        Grid; default ``case.numerics.grid_points``.
    progress : callable(str), optional
        Called with a short message as the work proceeds.
    """
    lo, hi = H_over_d_range or (case.sweep.H_over_d_min, case.sweep.H_over_d_max)
    n = int(grid_points or case.numerics.grid_points)
    case = case.with_flow(theta_deg=theta_deg, H_over_d=lo)
    family = ChuteFamily(case.flow_parameters(), trace_grid(case, n), case.numerics.lock_smoothing)
    cont = Continuation(family, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance, **trace_options})
    p_bounds = (np.log(lo), np.log(hi))
    depths = sorted({float(np.clip(a, lo, hi)) for a in seed_depths} | {float(lo), float(hi)})

    if progress:
        progress(f"θ = {theta_deg:g}°: scanning {len(depths)} depths for solutions")
    found = find_solutions_at_depths(case, depths, grid_points=n)
    crossings = _Crossings(cont, family)
    curves, n_seeds, todo = [], 0, depths
    for level in range(SEED_REFINE_LEVELS + 1):
        n_curves = len(curves)
        for A in todo:
            seeds = found[A]
            n_seeds += len(seeds)
            for seed in seeds:
                x0 = _on_trace_grid(seed, family, case)
                if x0 is None or crossings.traced(curves, A, x0):
                    continue
                if progress:
                    progress(f"θ = {theta_deg:g}°: tracing from H/d = {A:g} (curve {len(curves) + 1})")
                curves.append(trace_curve(cont, family, x0, A, p_bounds))
        # Halve again only where the last halving paid: a disagreement that
        # persists without a new curve is a state the scan cannot resolve at
        # that depth (one beyond round-off next to an edge), not a hidden curve.
        fruitless = level > 0 and len(curves) == n_curves
        todo = _depths_to_add(found, curves, lo, hi) if level < SEED_REFINE_LEVELS and not fruitless else []
        if not todo:
            break
        if progress:
            progress(f"θ = {theta_deg:g}°: scanning {len(todo)} more depths for solutions")
        found.update(find_solutions_at_depths(case, todo, grid_points=n))
    return InclinationTrace(theta_deg, (lo, hi), curves, n_seeds, coverage_gaps(curves, lo, hi),
                            family.prm, family.grid)


#: Seed depths are added between two neighbours where the number of states
#: the scan finds differs from the number of crossings of the curves traced
#: so far: there the scan is shown to miss states (or the traced curves to
#: miss some), so a curve born at a fold between the two, and hidden from
#: the scan at both, may exist.  The interval is halved in ln(H/d) up to this
#: many times, and again only after a halving that found a new curve ...
SEED_REFINE_LEVELS = 3
#: ... while the neighbours are more than this ratio apart in H/d.
SEED_REFINE_RATIO = 1.1


def crossing_count(curve: Curve, p, p_tol=P_TOL):
    """How many times a traced curve crosses p = ln(H/d) (without locating the crossings)."""
    pts = curve.points
    at = []  # a seed on the range boundary is there twice, as start and as boundary point
    for a in pts:
        if abs(a.p - p) < p_tol and not any(state_distance(a.x, b.x) < SAME_STATE for b in at):
            at.append(a)
    return len(at) + sum(abs(a.p - p) >= p_tol and abs(b.p - p) >= p_tol and (a.p - p) * (b.p - p) < 0.0
                       for a, b in zip(pts[:-1], pts[1:]))


def _depths_to_add(found, curves, lo, hi, ratio=SEED_REFINE_RATIO):
    """Midpoints (in ln H/d) of neighbouring seed depths at which the scan and the traced curves disagree."""
    depths = sorted(found)
    unexplained = {A: len(found[A]) != sum(crossing_count(c, np.log(A)) for c in curves) for A in depths}
    new = [float(np.sqrt(a * b)) for a, b in zip(depths[:-1], depths[1:])
           if b > a * ratio and (unexplained[a] or unexplained[b])]
    return [A for A in new if lo < A < hi and A not in found]


def _on_trace_grid(seed, family: ChuteFamily, case):
    """A seed solution re-converged on the trace's grid (None if that fails)."""
    from .numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state

    seed_grid = disc.Grid(seed.Y)
    if seed_grid == family.grid:
        return seed.state
    prm = family.prm.with_depth(seed.H_over_d)
    x0 = interpolate_state(seed.state, seed_grid, family.grid, prm)
    options = NewtonOptions(tol=case.numerics.tolerance, maxiter=case.numerics.max_iterations,
                            lock_smoothing=family.smoothing)
    res = DiscreteProblem(prm, family.grid, options).solve(x0)
    return res.x if res.converged else None


def coverage_gaps(curves, lo, hi, rel=1e-6):
    """Sub-ranges of [lo, hi] in H/d where no traced curve has a solution."""
    spans = sorted(c.depth_range for c in curves)
    gaps, reach = [], lo
    for a, b in spans:
        if a > reach * (1 + rel):
            gaps.append((reach, a))
        reach = max(reach, b)
    if reach < hi * (1 - rel):
        gaps.append((reach, hi))
    return gaps


def point_solution(trace: InclinationTrace, pt: Point, case_name="", model=None):
    """A :class:`~chutecli.solution.Solution` for a traced point."""
    prm = trace.prm.with_depth(float(np.exp(pt.p)))
    return solution_from_state(pt.x, trace.grid, prm, case_name=case_name, start="continuation",
                               converged=True, residual_norm=float("nan"), iterations=pt.iterations,
                               model=model or {})


# ---------------------------------------------------------------------------
# Crossings of a level (analysis.inclination and analysis.curves list states with them)
# ---------------------------------------------------------------------------

def level_crossings(cont: Continuation, branches, name, target, tol=1e-11):
    """Every point of the branches where functional ``name`` equals ``target``.

    Crossings are bracketed between traced points and located with the
    continuation corrector (:meth:`Continuation.locate_level`) to ``tol`` in
    arclength.  A traced point at the level itself (for the depth: within
    :data:`P_TOL`, as a curve end on the range boundary is) counts as it is,
    the last point of a branch too.  Yields (branch, point).
    """
    at_level = P_TOL if name == "parameter" else 0.0
    for b in branches:
        pts = b.points
        for a in pts:
            if abs(a.values[name] - target) <= at_level:
                yield b, a
        for a, c in zip(pts[:-1], pts[1:]):
            va, vc = a.values[name] - target, c.values[name] - target
            if abs(va) > at_level and abs(vc) > at_level and va * vc < 0.0:
                left, right = (a, c) if a.s < c.s else (c, a)
                yield b, cont.locate_level(left, right, name, float(target), tol=tol)
