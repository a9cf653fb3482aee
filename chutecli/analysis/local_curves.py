"""Fit residuals at a parameter set from the curves of a nearby one (warm starts).

A fit evaluates the misfit at many parameter sets close to each other (the
steps and finite-difference perturbations of a local run).  A full trace
(:func:`chutecli.tracing.trace_inclination`: scan, seeds, continuation over
the whole H/d range) costs ~200 continuation steps per inclination; the
residual of a data point needs only the stable branches *near* that point.

*Reference.*  At some parameter set v_R every inclination is traced in full
(:func:`build_reference`).  Every traced curve's nodes are kept, and for each data
point i and each stable branch b whose scaled distance is within
:data:`CANDIDATE_MARGIN` of the nearest one (its *candidates*), the traced segment
holding the nearest point of b (the *anchor*).

*Local evaluation* at v near v_R (:func:`local_residuals`): per point and
candidate, a *window* of the curve's nodes around the anchor, two nodes to start
with, is corrected by Newton's method on F(x, p; v) = 0,
⟨t_k, (x − x_k, p − p_k)⟩_w = 0 — the corrector of the continuation
(:meth:`Continuation.correct`) with a zero step — from the previous evaluation's
state at that node (nodes at the H/d range boundary at fixed p).  The window is
cut into branches where the corrected curve has its extrema of m_T* and ṁ* now
(every sign change of a slope between consecutive corrected nodes, located by
the tracer's event locator, as a full trace finds them between its nodes), and
it grows one node at a time while the nearest point of one of its stable
branches lies within a node of a cut end (the curve goes on beyond it: near a
fold a branch slides along itself by many nodes for a small change of v).  The
distance is :meth:`BranchCurve.nearest` on the corrected nodes — the same
interpolant as :mod:`chutecli.analysis.compare`, on nodes at the reference's
arclengths.  A node whose hyperplane misses the new curve (a fold receded past
it) is a hole bridged by its neighbours, at most :data:`MAX_HOLE` in a row.

*When it is not used* (:class:`LocalFailure`, the caller traces in full and the
new trace becomes a reference): the branch structure changed near a point (a
stable branch of a window holds more than one node of another reference branch,
has the other stability, or two stable branches hold one's nodes: a fold
appeared, vanished, or moved by more than a node; nodes between the windows may
then hold a stable branch no window sees); more than :data:`MAX_HOLE` holes in a
row; a window that would grow beyond :data:`MAX_WINDOW` nodes; a nearest distance
so much larger than at the reference that a branch left out of the candidates
could now be nearer (it is assumed to move at most :data:`SHIFT_FACTOR` times the
largest change of a candidate's distance at that inclination); the ``mdot``
residual, which needs the branches at the measured hold-up.  Curves that appear
from nothing (a new isola away from every traced one) cannot be seen locally;
the caller limits the distance from the reference (:data:`RADIUS` in the unit
box, about one standard error of φ′ on the bundled data: beyond it the folds near
the bundled data's lowest points move by more than a node and the evaluation
gives way to a full trace anyway).

The residuals agree with those of a full trace at v to the accuracy of the
interpolant of the traced curve (different nodes): ~2e-3 of an error bar at
Δu = 1e-3 to 1e-2 on the bundled data (tests/test_fit.py).

*Seeded traces* (:func:`trace_seeded`, what the fit does by default near a set traced
with the scan): the whole trace again, but each curve started from the nearby set's seed
state corrected at its depth instead of from the scan's states (the scan is about half
of a trace's cost); accepted only with the nearby set's branch structure.

*Derivatives along the branch* (:func:`branch_sensitivities`, what the fit's
local runs use by default): with a full trace, the derivative of each
point's distance residual with respect to the fitted parameters, from the
envelope theorem on its nearest stable branch and the traced nodes either
side of the nearest point corrected at u + h e_k (the same plane corrector);
a nearest point at a fold end follows the fold, located again.  No parameter
set beyond the traced one is needed, and the derivative is that of one
branch, never a difference across a switch of branch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

from .compare import REFINE, RESIDUAL_CAP, BranchCurve, compare_points, nearest_on_polyline

#: Stable branches within this (scaled distance) of a point's nearest one are its candidates.
CANDIDATE_MARGIN = 20.0
#: A local evaluation is tried only within this distance (max norm, unit box) of its reference.
RADIUS = 0.01
SPLITS = ("flow_rate", "holdup")
#: Neighbouring nodes whose correction may fail (holes, bridged by the nodes either side).
MAX_HOLE = 2
#: A window around a point's nearest segment grows one node at a time up to this many nodes.
MAX_WINDOW = 40
#: A branch left out of a point's candidates is assumed to move at most this many times the largest
#: change of a candidate's distance at that inclination (see :func:`local_residuals`).
SHIFT_FACTOR = 2.0


class LocalFailure(Exception):
    """The local evaluation cannot vouch for its answer: trace in full."""


@dataclass
class CurveNodes:
    """One traced curve's nodes (reference values) and, per node, its reference branch."""

    theta_deg: float
    curve: int
    nodes: list  # continuation Points in arclength order (a located fold once, between its branches)
    branch_ids: list  # per node: reference branch index (a fold node: the branch it ends)
    branch_info: dict  # reference branch index -> stable
    last_x: dict = field(default_factory=dict)  # node index -> the last corrected state (warm start)


@dataclass
class Reference:
    """What a local evaluation needs from a full trace at one parameter set."""

    values: tuple
    unit: np.ndarray
    curves: dict  # (θ, curve) -> CurveNodes
    candidates: dict  # point row -> [(θ, reference branch index)]
    anchors: dict  # point row -> [(θ, curve, reference branch, node index of the nearest segment, distance)]
    nearest: np.ndarray  # per point: reference nearest distance


def reference_at(ref: Reference, theta_deg):
    """``ref`` with only the curves of inclination ``theta_deg`` (less to send to a worker)."""
    th = float(theta_deg)
    return Reference(ref.values, ref.unit, {key: c for key, c in ref.curves.items() if key[0] == th},
                     ref.candidates, ref.anchors, ref.nearest)


def lite_result(trace):
    """The parts of an InclinationResult that :func:`compare_points` reads (no per-point solutions)."""
    from .inclination import InclinationResult
    from .branches import multiplicity_intervals, split_branches

    branches = split_branches(trace.curves)
    rows, brows, seen = [], [], set()
    for b in branches:
        for pt in b.points:
            key = (b.curve, round(pt.s, 12))
            if key in seen:
                continue
            seen.add(key)
            rows.append({"theta_deg": trace.theta_deg, "curve": b.curve, "branch": b.index, "s": pt.s,
                         "H_over_d": float(np.exp(pt.p)), "m_T_star": pt.values["holdup"],
                         "mdot_star": pt.values["flow_rate"], "stable": b.stable, "point": pt.kind})
        brows.append({"theta_deg": trace.theta_deg, "branch": b.index, "curve": b.curve, "stable": b.stable,
                      "negligible": b.negligible})
    res = InclinationResult(trace.theta_deg, rows, brows, [], [], multiplicity_intervals(branches), trace.gaps, [],
                            grid_points=trace.grid.n_points)
    return (res if rows else None), branches


def trace_for_fit(case, theta_deg, H_over_d_range, grid_points, overrides=(), seed_depths=None, trace_options=None):
    """(lite InclinationResult or None, branches or None): a full trace, as :func:`curve_at` but lighter."""
    from ..case import apply_overrides
    from ..tracing import SEED_DEPTHS, trace_inclination

    if overrides:
        case = apply_overrides(case, list(overrides))
    try:
        trace = trace_inclination(case, float(theta_deg), tuple(H_over_d_range), int(grid_points),
                                  seed_depths=seed_depths or SEED_DEPTHS, **(trace_options or {}))
        res, branches = lite_result(trace)
    except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError):
        return None, None
    return res, (branches if res is not None else None)


# ---------------------------------------------------------------------------
# Building a reference
# ---------------------------------------------------------------------------

def _nearest_segment(curve: BranchCurve, m0, q0, sm, sq):
    """Index of the traced segment holding the nearest point of ``curve`` (on its dense samples)."""
    m, q = curve.dense()
    d = np.hypot((m - m0) / sm, (q - q0) / sq)
    k = int(np.argmin(d))
    return min(k // REFINE, curve.s.size - 2)


def build_reference(values, unit, frame, by_theta):
    """A :class:`Reference` from full traces ``by_theta`` = {θ: (lite result, branches)}.

    Raises LocalFailure when some inclination has no curve (nothing to continue).
    """
    from .compare import branch_curves

    results = {th: r for th, (r, _) in by_theta.items()}
    if any(r is None for r in results.values()):
        raise LocalFailure("an inclination without a curve")
    rows = compare_points(frame, results)
    nearest = rows["scaled_distance"].to_numpy(float)
    if not np.all(np.isfinite(nearest)):
        raise LocalFailure("a point without a stable branch")
    curves, spans = {}, {}
    for th, (res, branches) in by_theta.items():
        # each branch's nodes as they sit in its curve: branches of one curve share their end nodes
        per_curve: dict = {}
        for b in branches:
            nodes = per_curve.setdefault(b.curve, [])
            if nodes and nodes[-1] is b.points[0]:
                start = len(nodes) - 1
                nodes.extend(b.points[1:])
            else:
                start = len(nodes)
                nodes.extend(b.points)
            spans[(th, b.index)] = (b.curve, start, len(nodes) - 1)
        for k, nodes in per_curve.items():
            owner = [None] * len(nodes)
            for b in branches:
                if b.curve == k:
                    _, a, z = spans[(th, b.index)]
                    for j in range(a, z + 1):
                        if owner[j] is None:
                            owner[j] = b.index  # an end node shared by two branches: the first
            info = {b.index: bool(b.stable) for b in branches if b.curve == k}
            curves[(th, k)] = CurveNodes(th, k, nodes, owner, info)
    candidates, anchors = {}, {}
    bcs_of = {th: {c.branch: c for c in branch_curves(res)} for th, (res, _) in by_theta.items()}
    for i, rec in enumerate(frame.to_dict("records")):
        th = float(rec["theta_deg"])
        _, branches = by_theta[th]
        m0, q0, sm, sq = (float(rec[k]) for k in ("m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err"))
        candidates[i], anchors[i] = [], []
        for b in branches:
            if not b.stable or b.negligible:
                continue
            c = bcs_of[th][b.index]
            if not c.usable:
                continue
            d = c.nearest(m0, q0, sm, sq)[0]
            if d > nearest[i] + CANDIDATE_MARGIN or d > RESIDUAL_CAP:
                continue
            k, a, z = spans[(th, b.index)]
            j = a + _nearest_segment(c, m0, q0, sm, sq)
            candidates[i].append((th, b.index))
            anchors[i].append((th, k, b.index, min(j, z - 1), float(d)))
    return Reference(tuple(values), np.asarray(unit, float), curves, candidates, anchors, nearest)


# ---------------------------------------------------------------------------
# Evaluating near a reference
# ---------------------------------------------------------------------------

def _continuation(case, theta_deg, grid_points, overrides):
    from ..case import apply_overrides
    from ..numerics.continuation import Continuation
    from ..numerics.family import ChuteFamily
    from ..numerics.grids import trace_grid
    from ..tracing import TRACE_DEFAULTS

    if overrides:
        case = apply_overrides(case, list(overrides))
    c = case.with_flow(theta_deg=float(theta_deg), H_over_d=1.0)
    family = ChuteFamily(c.flow_parameters(), trace_grid(c, int(grid_points)), c.numerics.lock_smoothing)
    return Continuation(family, **{**TRACE_DEFAULTS, "tol": c.numerics.tolerance})


def _corrected_point(cont, pt):
    """One traced node corrected at ``cont``'s parameters (on its tangent hyperplane), with its new
    tangent and slopes, or None."""
    boundary = pt.kind == "boundary"
    tx, tp = (np.zeros_like(pt.x), 1.0) if boundary else (pt.tangent_x, pt.tangent_p)
    w = cont._w(pt.x, pt.p)
    res = _correct_on_plane(cont, pt, pt.x, tx, tp, w)
    if res is None:
        return None
    return _point_from_correction(cont, pt, res, boundary, w)


def _point_from_correction(cont, pt, res, boundary, w):
    """The continuation point of a corrector result ``res`` = (x, p, bordered LU) for the node ``pt``, with the
    tangent there: from the bordered system already factored, or, at a range boundary (corrected at fixed p),
    computed afresh; oriented as the node's."""
    x, p, lin = res
    if boundary:
        ntx, ntp = cont.tangent(x, p, ref=(pt.tangent_x, pt.tangent_p))
    else:
        rhs = np.zeros(x.size + 1)
        rhs[-1] = 1.0
        ntx, ntp = cont._normalise(*lin.solve(rhs), w, (pt.tangent_x, pt.tangent_p))
    return cont.point(x, p, ntx, ntp, pt.s, 0, pt.kind)


def _moved_fold(cont, lefts, fold, rights):
    """The fold ``fold`` (an event node; ``lefts``/``rights`` the traced nodes before/after it, nearest
    first) located again at ``cont``'s parameters: the neighbours corrected there, the one sign change
    of the slope among them located by the tracer's event locator.  The tracer puts a node close to a
    fold, so the fold can move past it: a second node each side is tried.  None if no single change."""
    name = fold.kind.split(":", 1)[1]
    for width in (1, 2):
        row = [*reversed(lefts[:width]), *rights[:width]]
        got = [_corrected_point(cont, pt) for pt in row]
        if any(g is None for g in got):
            return None
        sg = [np.sign(g.slopes[name]) for g in got]
        change = [j for j in range(len(sg) - 1) if sg[j] * sg[j + 1] < 0]
        if len(change) == 1 and 0 not in sg:
            j = change[0]
            return cont._locate(got[j], got[j + 1], name)
    return None


def _correct_on_plane(cont, pt, guess, tx, tp, w):
    """Newton on F(x, p) = 0, ⟨(tx, tp), (x − x_ref, p − p_ref)⟩_w = 0 from (guess, p_ref)."""
    from ..numerics.continuation import _Bordered

    opts = cont.opts
    x, p = np.array(guess, float), float(pt.p)
    prob = cont.problem
    lin = None
    for _ in range(opts["corrector_maxiter"] + 4):
        with np.errstate(all="ignore"):
            F, ab, Fp = prob.jacobian(x, p)
        g = cont._dot(tx, tp, x - pt.x, p - pt.p, w)
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(ab)) and np.all(np.isfinite(Fp))):
            return None
        if lin is not None and np.max(np.abs(F)) <= opts["tol"] and abs(g) <= opts["tol"]:
            return x, p, lin
        try:
            lin = _Bordered(ab, prob.bandwidth, Fp, w * tx, opts["parameter_weight"] * tp)
            dx, dp = lin.solve(-np.concatenate([F, [g]]))
        except RuntimeError:
            return None
        if not (np.all(np.isfinite(dx)) and np.isfinite(dp)):
            return None
        x, p = x + dx, p + dp
    return None


class _Window:
    """The corrected nodes of one reference curve at new parameters, corrected on demand, and the
    branches of any contiguous run of them (:meth:`branches`)."""

    def __init__(self, cont, cn: CurveNodes):
        self.cont, self.cn = cont, cn
        self.points: dict = {}  # node index -> corrected Point
        self.events: dict = {}  # node index j -> folds located between nodes j and j + 1
        self._branches: dict = {}  # (lo, hi) -> what branches(lo, hi) returns

    def point(self, j):
        if j not in self.points:
            pt = self.cn.nodes[j]
            boundary = pt.kind == "boundary"
            # a range end stays at its depth; any other node on the hyperplane through it normal to its tangent
            tx, tp = (np.zeros_like(pt.x), 1.0) if boundary else (pt.tangent_x, pt.tangent_p)
            w = self.cont._w(pt.x, pt.p)
            guess = self.cn.last_x.get(j, pt.x)
            res = _correct_on_plane(self.cont, pt, guess, tx, tp, w)
            if res is None and guess is not pt.x:
                res = _correct_on_plane(self.cont, pt, pt.x, tx, tp, w)
            if res is None:
                # its hyperplane misses the new curve nearby (a fold receded past the node): a hole,
                # bridged by the nodes either side (see _split)
                self.points[j] = None
                return None
            q = _point_from_correction(self.cont, pt, res, boundary, w)
            if q.kind.startswith("event:"):
                q.kind = "regular"  # the reference's fold, corrected on its hyperplane: a node near the fold now
            if any(np.sign(q.slopes[n]) == 0 for n in SPLITS):
                raise LocalFailure("a slope exactly zero at a corrected node")
            self.points[j] = q
            self.cn.last_x[j] = q.x
        return self.points[j]

    def folds(self, i, j):
        """The extrema of ṁ* and m_T* between corrected nodes i and j (any sign change of a slope)."""
        if (i, j) not in self.events:
            a, b = self.point(i), self.point(j)
            evs = []
            for n in SPLITS:
                if np.sign(a.slopes[n]) * np.sign(b.slopes[n]) < 0:
                    ev = self.cont._locate(a, b, n)
                    if ev is None or not np.isfinite(ev.p):
                        raise LocalFailure("a fold could not be located")
                    evs.append(ev)
            self.events[(i, j)] = sorted(evs, key=lambda q: q.s)
        return self.events[(i, j)]

    def branches(self, lo, hi):
        key = (lo, hi)
        if key not in self._branches:
            self._branches[key] = self._split(lo, hi)
        return self._branches[key]

    def _split(self, lo, hi):
        """[(identity, BranchCurve, starts at node lo, ends at node hi)] of the stable branches of nodes lo..hi.

        The cuts are where the corrected curve has them now: every sign change of dṁ*/ds or dm_T*/ds
        between consecutive corrected nodes, located by the tracer's event locator (a fold may have
        moved past its neighbours, vanished, or appeared); stable where the two slopes have one sign
        and negligible between two folds as :func:`chutecli.analysis.branches.split_curve` decides on
        a full trace, whose events are the sign changes between its nodes too.  A branch keeps its
        reference index as identity when it is the only one here holding that reference branch's
        nodes, with no node of another, and its stability is the reference's; otherwise its identity
        is new (``"<index>~<k>"``): a finite difference across it is one across a switch of branch.
        """
        from .branches import NEGLIGIBLE, _piece_sign

        good = [j for j in range(lo, hi + 1) if self.point(j) is not None]
        if len(good) < 2:
            return None  # the window must grow
        if any(b - a > MAX_HOLE + 1 for a, b in pairwise(good)):
            raise LocalFailure("the corrector failed at too many neighbouring nodes")
        j0 = good[0]
        seq, cuts = [self.point(j0)], []
        ids = [None if self.cn.nodes[j0].kind.startswith("event:") else self.cn.branch_ids[j0]]
        for i, j in pairwise(good):
            for ev in self.folds(i, j):
                cuts.append(len(seq))
                seq.append(ev)
                ids.append(None)
            seq.append(self.point(j))
            ids.append(None if self.cn.nodes[j].kind.startswith("event:") else self.cn.branch_ids[j])
        bounds = [0] + cuts + [len(seq) - 1]
        segs = []
        for a, z in pairwise(bounds):
            seg = seq[a:z + 1]
            if len(seg) < 2:
                continue
            stable = _piece_sign(seg, "flow_rate") * _piece_sign(seg, "holdup") > 0
            q = np.array([pt.values["flow_rate"] for pt in seg])
            m = np.array([pt.values["holdup"] for pt in seg])
            tiny = (np.ptp(q) < NEGLIGIBLE * np.max(np.abs(q))) and (np.ptp(m) < NEGLIGIBLE * np.max(np.abs(m)))
            if tiny and a in cuts and z in cuts:
                continue
            owners = [i for i in ids[a:z + 1] if i is not None]
            major = max(set(owners), key=owners.count) if owners else None
            # a fold that moved past the node next to it puts one node of the neighbouring branch here
            moved = len(owners) - owners.count(major) > 1 if owners else True
            segs.append((major, moved, stable, seg, a == 0, z == len(seq) - 1))
        out = []
        for n, (major, moved, stable, seg, first, last) in enumerate(segs):
            if not stable:
                continue
            same = (not moved and self.cn.branch_info.get(major) == stable
                    and sum(m == major and st for m, _, st, *_ in segs) == 1)
            ident = major if same else f"{major}~{n}"
            bc = BranchCurve(self.cn.theta_deg, ident, self.cn.curve, True, False, np.array([q.s for q in seg]),
                             np.array([q.values["holdup"] for q in seg]), np.array([q.values["flow_rate"] for q in seg]),
                             np.exp([q.p for q in seg]))
            out.append((ident, bc, first, last))
        return out


def local_residuals(case, frame, ref: Reference, overrides, grid_points, rows=None):
    """(residuals, nearest branch identity per point) at the parameters ``overrides`` near ``ref``.

    Per point and candidate branch, a window of the reference curve's nodes around the point's
    nearest segment is corrected at the new parameters (two nodes to start with) and grows one node
    at a time while a nearest point of one of its stable branches lies within a node of a cut end
    (the curve goes on beyond it).  ``rows``: only these rows of ``frame`` (the arrays returned are
    theirs, in that order), e.g. one inclination's.  Raises LocalFailure (see the module docstring).
    """
    conts, wins = {}, {}

    def window(th, k):
        if (th, k) not in wins:
            if th not in conts:
                conts[th] = _continuation(case, th, grid_points, overrides)
            wins[(th, k)] = _Window(conts[th], ref.curves[(th, k)])
        return wins[(th, k)]

    found = []  # per point: [(d, m, q, identity, reference distance of its anchor)]
    every = frame.to_dict("records")
    rows = list(range(len(every))) if rows is None else [int(i) for i in rows]
    recs = [every[i] for i in rows]
    for i, rec in zip(rows, recs):
        m0, q0, sm, sq = (float(rec[k]) for k in ("m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err"))
        spans = [[th, k, j, j + 1, d_ref] for th, k, _, j, d_ref in ref.anchors[i]]
        for _ in range(MAX_WINDOW):
            near, grow = [], None
            for w, (th, k, lo, hi, d_ref) in enumerate(spans):
                win = window(th, k)
                last = len(win.cn.nodes) - 1
                split = win.branches(lo, hi)
                if split is None:  # fewer than two nodes could be corrected: grow both ways
                    if lo > 0:
                        near.append((np.inf, 0.0, 0.0, None, d_ref, w, -1))
                    if hi < last:
                        near.append((np.inf, 0.0, 0.0, None, d_ref, w, +1))
                    if lo == 0 and hi == last:
                        raise LocalFailure("the corrector failed on a whole curve")
                    continue
                for ident, bc, first, end in split:
                    if not bc.usable:
                        continue
                    d, mn, qn = bc.nearest(m0, q0, sm, sq)
                    seg = _nearest_segment(bc, m0, q0, sm, sq)  # on the same dense samples (cached)
                    cut = -1 if (first and lo > 0 and seg < 1) else (+1 if (end and hi < last and seg > bc.s.size - 3)
                                                                    else 0)
                    near.append((d, mn, qn, (th, ident), d_ref, w, cut))
            settled = [x for x in near if x[6] == 0]
            # beyond a cut end the distance is lower than at it, by any amount (near a fold a branch
            # slides along itself fast): every such window grows until its nearest point is inside it
            grow = [x for x in near if x[6] != 0]
            if not grow:
                break
            for x in grow:
                sp = spans[x[5]]
                if x[6] < 0:
                    sp[2] -= 1
                else:
                    sp[3] += 1
                if sp[3] - sp[2] > MAX_WINDOW:
                    raise LocalFailure("a nearest point slid further than a window may grow")
        else:
            raise LocalFailure("a window did not settle")
        if not settled:
            raise LocalFailure("no candidate branch left for a point")
        if any(isinstance(x[3][1], str) and x[0] <= RESIDUAL_CAP for x in settled):
            # a fold appeared, vanished or moved past a reference branch's nodes near this point: nodes
            # between its windows may now hold a stable branch no window sees
            raise LocalFailure("the branch structure changed near a point")
        found.append(settled)
    # a branch that was no candidate (farther than nearest + CANDIDATE_MARGIN at the reference) moves
    # about as much as the candidates: the answer holds only while it cannot have come nearer
    shift = {}
    for rec, near in zip(recs, found):
        th = float(rec["theta_deg"])
        for d, *_, d_ref, _w, _c in near:
            shift[th] = max(shift.get(th, 0.0), abs(d - d_ref))
    r = np.empty(len(rows))
    ids = np.empty(len(rows), dtype=object)
    for n, (i, rec, near) in enumerate(zip(rows, recs, found)):
        m0, q0 = float(rec["m_T_star"]), float(rec["mdot_star"])
        d, mn, qn, key = min(near, key=lambda x: x[0])[:4]
        if d > ref.nearest[i] + CANDIDATE_MARGIN - SHIFT_FACTOR * shift[float(rec["theta_deg"])]:
            raise LocalFailure("a point moved so far that a branch left out of its candidates could be nearer")
        sign = 1.0 if (qn > q0 or (qn == q0 and mn < m0)) else -1.0
        r[n] = float(np.clip(sign * d, -RESIDUAL_CAP, RESIDUAL_CAP))
        ids[n] = key
    return r, ids


def reference_distance(ref: Reference, unit):
    return float(np.max(np.abs(np.asarray(unit, float) - ref.unit)))



# ---------------------------------------------------------------------------
# Derivatives of the residuals along the traced branches
# ---------------------------------------------------------------------------

def _nearest_on_dense(curve: BranchCurve, m0, q0, sm, sq):
    """(d, P, k, t, segment direction) on the dense polyline of ``curve``: as BranchCurve.nearest, with where."""
    m, q = curve.dense()
    X, Y = (m - m0) / sm, (q - q0) / sq
    d, px, py, k, t, dx, dy = nearest_on_polyline(X, Y)
    return d, np.array([px, py]), k, t, np.array([dx, dy]), X.size - 1


def branch_sensitivities(case, theta_deg, result, branches, points, perturbed, steps, grid_points, delta=None):
    """∂r_i/∂u_k of the distance residuals at one inclination, along each point's nearest stable branch.

    r_i = ±d_i, d_i the scaled distance from data point D_i to the nearest point P_i of its nearest
    stable branch (:func:`chutecli.analysis.compare.compare_points`).  P_i is a minimiser of the
    distance over the branch, so (envelope theorem) ∂d_i/∂v = n̂_i · ∂P_i/∂v with n̂_i = (P_i − D_i)/d_i
    in the scaled plane (m_T*/σ_m, ṁ*/σ_q): only the branch's motion normal to itself counts, and it
    is the motion *of that branch* — the derivative never straddles a switch of the nearest branch.
    ∂P/∂v comes from the two traced nodes either side of P, each corrected by Newton's method at the
    perturbed parameters on the hyperplane through it normal to its tangent (at fixed H/d for a node
    at the range boundary): δ ln m_T*, δ ln ṁ* at the nodes, interpolated linearly in the arclength
    (the interpolant of compare is in ln m_T*, ln ṁ*).

    ``points`` = rows (dicts) of the data at this inclination; ``perturbed[k]`` the overrides at
    u + steps[k] e_k.  Returns (residuals, nearest branch, J) with J[i, k] = ∂r_i/∂u_k, NaN in a row
    whose nearest point could not be followed (a correction failed, a fold that left its neighbours).
    A nearest point at a *fold end* of its branch moves along the curve too: there ∂P/∂v is the
    motion of the fold itself, located again at the perturbed parameters between its two corrected
    neighbours (the tracer's event locator); at a range end (fixed H/d) the corrected end node's.
    """
    import pandas as pd

    from .compare import branch_curves

    frame = pd.DataFrame(points)
    rows = compare_points(frame, {float(theta_deg): result}, delta)
    r = rows["residual"].to_numpy(float)
    ids = rows["branch_nearest"].to_numpy(int)
    J = np.zeros((len(points), len(perturbed)))
    if result is None:
        return r, ids, J
    bcs = {c.branch: c for c in branch_curves(result)}
    by_s = {}
    by_index = {b.index: b for b in branches}
    for b in branches:
        for pt in b.points:
            by_s[(b.index, round(pt.s, 12))] = pt
        # the located fold shared with the previous branch of the curve starts this one's interpolant
        by_s.setdefault((b.index, "first"), b.points[0])
    conts = [_continuation(case, theta_deg, grid_points, ov) for ov in perturbed]
    moved: dict = {}

    def node_shift(pt, k):
        key = (id(pt), k)
        if key not in moved:
            cont = conts[k]
            boundary = pt.kind == "boundary"
            tx, tp = (np.zeros_like(pt.x), 1.0) if boundary else (pt.tangent_x, pt.tangent_p)
            res = _correct_on_plane(cont, pt, pt.x, tx, tp, cont._w(pt.x, pt.p))
            if res is None:
                moved[key] = None
            else:
                g = cont._values(res[0], res[1])
                moved[key] = (np.log(g["holdup"] / pt.values["holdup"]), np.log(g["flow_rate"] / pt.values["flow_rate"]))
        return moved[key]

    for i, rec in enumerate(points):
        b = int(ids[i])
        if b < 0 or abs(r[i]) >= RESIDUAL_CAP:
            continue  # no curve, or a capped residual: flat in the parameters
        c = bcs[b]
        m0, q0, sm, sq = (float(rec[k]) for k in ("m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err"))
        d, P, k, t, seg, last = _nearest_on_dense(c, m0, q0, sm, sq)
        j = min(k // REFINE, c.s.size - 2)
        w = min(max((k - j * REFINE + t) / REFINE, 0.0), 1.0)
        nodes = [by_s.get((b, round(float(c.s[j + e]), 12))) for e in (0, 1)]
        if nodes[0] is None and j == 0:
            nodes[0] = by_s[(b, "first")]
        at_end = (k == 0 and t <= 0.0, k == last - 1 and t >= 1.0)
        if any(n is None for n in nodes):
            J[i, :] = np.nan
            continue
        fold = None  # (left, fold node, right) when the nearest point is a fold end of the branch
        for side, node in ((0, nodes[0]), (1, nodes[1])):
            if at_end[side] and node.kind.startswith("event:"):
                fold = _fold_neighbours(by_index, by_index[b], node, side)
                if fold is None:
                    J[i, :] = np.nan
        if not np.all(np.isfinite(J[i])):
            continue
        if d > 1e-12:
            normal = P / d
        else:  # on the curve: the normal of the nearest segment, pointing to larger ṁ*
            normal = np.array([-seg[1], seg[0]]) / max(np.hypot(*seg), 1e-300)
            normal = normal if normal[1] > 0 or (normal[1] == 0 and normal[0] < 0) else -normal
        sign = 1.0 if d <= 1e-12 else (1.0 if (P[1] > 0 or (P[1] == 0 and P[0] < 0)) else -1.0)
        mP, qP = m0 + P[0] * sm, q0 + P[1] * sq
        for kk in range(len(perturbed)):
            if fold is not None:
                key = ("fold", id(fold[1]), kk)
                if key not in moved:
                    ev = _moved_fold(conts[kk], *fold)
                    moved[key] = None if ev is None else (np.log(ev.values["holdup"] / fold[1].values["holdup"]),
                                                          np.log(ev.values["flow_rate"] / fold[1].values["flow_rate"]))
                if moved[key] is None:
                    J[i, :] = np.nan
                    break
                dlm, dlq = moved[key]
                J[i, kk] = sign * (normal[0] * mP * dlm / sm + normal[1] * qP * dlq / sq) / steps[kk]
                continue
            a, z = node_shift(nodes[0], kk), node_shift(nodes[1], kk)
            if a is None or z is None:
                J[i, :] = np.nan
                break
            dlm, dlq = (1 - w) * a[0] + w * z[0], (1 - w) * a[1] + w * z[1]
            J[i, kk] = sign * (normal[0] * mP * dlm / sm + normal[1] * qP * dlq / sq) / steps[kk]
    return r, ids, J


def _fold_neighbours(by_index, b, node, side):
    """(left, fold, right): the traced nodes either side of the fold ``node`` that ends branch ``b``
    at its start (side 0) or its end (side 1); the other side is the neighbouring branch of the curve."""
    other = by_index.get(b.index - 1 if side == 0 else b.index + 1)
    if other is None or other.curve != b.curve or len(other.points) < 2 or len(b.points) < 2:
        return None
    if side == 0:
        if other.points[-1] is not node:
            return None
        return other.points[-2::-1][:2], node, b.points[1:3]
    if other.points[0] is not node:
        return None
    return b.points[-2::-1][:2], node, other.points[1:3]


def trace_with_sensitivities(case, theta_deg, H_over_d_range, grid_points, overrides, perturbed, steps, points,
                             seed_depths=None, trace_options=None, delta=None, keep_branches=False):
    """A full trace for the misfit and the residuals' derivatives there (:func:`branch_sensitivities`).

    Returns (lite result or None, branches or None (unless ``keep_branches``), J at this inclination).
    """
    res, branches = trace_for_fit(case, theta_deg, H_over_d_range, grid_points, overrides, seed_depths, trace_options)
    J = _sensitivities(case, theta_deg, res, branches, points, perturbed, steps, grid_points, delta, overrides)
    return res, (branches if keep_branches else None), J


# ---------------------------------------------------------------------------
# Full traces seeded from a nearby set's curves (no scan)
# ---------------------------------------------------------------------------

#: A parameter set this close (max norm, unit box) to a set traced with the scan is traced from that
#: set's curves (:func:`trace_seeded`): ~6 standard errors of φ′ (3 half-widths of its 95 % interval) on the bundled data, what the
#: Jacobians, the profiles and the last steps of a local run need.
SEEDED_RADIUS = 0.05


@dataclass(frozen=True)
class Skeleton:
    """What a seeded trace needs from a trace with the scan at one inclination: every curve's seed
    (its node at s = 0, where the trace started it, oriented as the trace went) and the branch structure."""

    seeds: tuple  # per curve, in curve order: the seed Point
    signature: tuple  # per branch: (curve, stable, negligible, start kind, end kind)


def branch_signature(branches):
    return tuple((b.curve, bool(b.stable), bool(b.negligible), b.start_kind, b.end_kind) for b in branches)


def skeleton_of(branches):
    """The :class:`Skeleton` of a trace's branches, or None (a curve without its seed node)."""
    seeds = {}
    for b in branches:
        for pt in b.points:
            if pt.kind == "start" and pt.s == 0.0:
                seeds.setdefault(b.curve, pt)
    curves = sorted({b.curve for b in branches})
    if curves != list(range(len(curves))) or any(k not in seeds for k in curves):
        return None
    return Skeleton(tuple(seeds[k] for k in curves), branch_signature(branches))


def trace_seeded(case, theta_deg, H_over_d_range, grid_points, overrides, skeleton: Skeleton, trace_options=None):
    """(lite result, branches): every curve of ``skeleton`` traced again at the parameters ``overrides``.

    The full trace (:func:`chutecli.tracing.trace_inclination`) with the scan's seeds replaced by the
    nearby set's: each curve's seed state, corrected by Newton's method at its depth, is followed both
    ways by the same continuation, in the same curve order (so branch numbers keep their meaning).
    The scan (about half the cost of a full trace) is what finds curves; here the curves are the
    nearby set's, and the answer is accepted only if its branch structure is theirs: the same
    curves, each with the same sequence of branches (stability, negligible cusps, why each starts
    and ends).  A fold born, vanished or moved past a range end, two curves joined, a curve that
    closes or opens: LocalFailure (the caller traces with the scan).  A new curve born away from
    every traced one between the two sets is the one thing this cannot see; the caller keeps the
    sets within :data:`SEEDED_RADIUS` of a set traced with the scan.
    """
    from ..case import apply_overrides
    from ..numerics.continuation import Continuation
    from ..numerics.family import ChuteFamily
    from ..numerics.grids import trace_grid
    from ..tracing import TRACE_DEFAULTS, InclinationTrace, _Crossings, coverage_gaps, trace_curve

    if overrides:
        case = apply_overrides(case, list(overrides))
    lo, hi = (float(a) for a in H_over_d_range)
    c = case.with_flow(theta_deg=float(theta_deg), H_over_d=lo)
    family = ChuteFamily(c.flow_parameters(), trace_grid(c, int(grid_points)), c.numerics.lock_smoothing)
    cont = Continuation(family, **{**TRACE_DEFAULTS, "tol": c.numerics.tolerance, **(trace_options or {})})
    crossings = _Crossings(cont, family)
    curves = []
    try:
        for seed in skeleton.seeds:
            got = _correct_on_plane(cont, seed, seed.x, np.zeros_like(seed.x), 1.0, cont._w(seed.x, seed.p))
            if got is None:
                raise LocalFailure("a curve's seed did not converge at the new parameters")
            A = float(np.exp(seed.p))
            if curves and crossings.traced(curves, A, got[0]):
                raise LocalFailure("two curves' seeds on one curve")
            curves.append(trace_curve(cont, family, got[0], A, (np.log(lo), np.log(hi))))
        trace = InclinationTrace(float(theta_deg), (lo, hi), curves, len(curves), coverage_gaps(curves, lo, hi),
                                 family.prm, family.grid)
        res, branches = lite_result(trace)
    except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
        raise LocalFailure(f"the seeded trace failed ({type(exc).__name__})") from None
    if res is None or branch_signature(branches) != skeleton.signature:
        raise LocalFailure("the branch structure changed")
    return res, branches


def trace_for_fit_seeded(case, theta_deg, H_over_d_range, grid_points, overrides, perturbed, steps, points,
                         seed_depths=None, trace_options=None, delta=None, skeleton=None):
    """:func:`trace_with_sensitivities` from ``skeleton``'s seeds (:func:`trace_seeded`) when given and
    the branch structure holds, else with the scan.

    Returns (lite result or None, the skeleton of a trace with the scan (None after a seeded one),
    J at this inclination or None, how: ``"seeded"``, ``"scan"`` or ``"scan: <why the seeded one failed>"``).
    """
    how = "scan"
    res = branches = None
    if skeleton is not None:
        try:
            res, branches = trace_seeded(case, theta_deg, H_over_d_range, grid_points, overrides, skeleton,
                                         trace_options)
            how = "seeded"
        except LocalFailure as exc:
            how = f"scan: {exc}"
    if how != "seeded":
        res, branches = trace_for_fit(case, theta_deg, H_over_d_range, grid_points, overrides, seed_depths,
                                      trace_options)
    J = _sensitivities(case, theta_deg, res, branches, points, perturbed, steps, grid_points, delta, overrides)
    sk = skeleton_of(branches) if (how != "seeded" and branches) else None
    return res, sk, J, how


def _sensitivities(case, theta_deg, res, branches, points, perturbed, steps, grid_points, delta, overrides):
    """J at this inclination from the traced branches (:func:`branch_sensitivities`), or None where
    there is no trace or the derivative cannot be taken (the caller then differences)."""
    if res is None or not perturbed:
        return None
    from ..case import apply_overrides

    try:
        return branch_sensitivities(apply_overrides(case, list(overrides)) if overrides else case, theta_deg, res,
                                    branches, points, perturbed, steps, grid_points, delta)[2]
    except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError, KeyError):
        return None
