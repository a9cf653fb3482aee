"""Fit residuals at a parameter set from the curves of a nearby one (warm starts).

A fit evaluates the misfit at many parameter sets close to each other (the
steps and finite-difference perturbations of a local run).  A full trace
(:func:`chutecli.tracing.trace_inclination`: scan, seeds, continuation over
the whole H/d range) costs ~200 continuation steps per inclination; the
residual of a data point needs only the stable branches *near* that point.

*Reference.*  At some parameter set v_R every inclination is traced in full
(:func:`reference_at`).  For each data point i and each stable branch b whose
scaled distance is within :data:`CANDIDATE_MARGIN` of the nearest one, the
traced nodes around the nearest point of b are kept — :data:`WINDOW` nodes
either side, extended so that every fold (extremum of m_T* or ṁ*, where a
branch ends) inside the piece has two nodes beyond it.

*Local evaluation* at v near v_R (:func:`local_residuals`): every kept node
(x_k, p_k) with unit tangent t_k is corrected by Newton's method on
F(x, p; v) = 0, ⟨t_k, (x − x_k, p − p_k)⟩_w = 0 — the corrector of the
continuation (:meth:`Continuation.correct`) with a zero step — from the
previous evaluation's state at that node; nodes at the H/d range boundary
are corrected at fixed p.  Each fold of the piece is located again with the
continuation's event locator (the same Illinois secant on dg/ds the tracer
uses), the piece is cut there into branches as
:func:`chutecli.analysis.branches.split_curve` does, and the distance is
:meth:`BranchCurve.nearest` on the corrected nodes — the same interpolant
as :mod:`chutecli.analysis.compare`, on nodes at the reference's arclengths.

*When it is not used* (:class:`LocalFailure`, the caller traces in full and
the new trace becomes a reference): a corrector failure; a slope of m_T* or
ṁ* along the piece that changed sign other than at the reference's folds
(the branch structure changed near a data point); a nearest point within two
nodes of a cut end of a piece (the piece is too short to be sure of it); a
nearest distance that came within :data:`CANDIDATE_MARGIN` / 2 of the
margin (a branch left out of the candidates could now be nearest); the
``mdot`` residual, which needs the branches at the measured hold-up.  Branches
that appear from nothing (a new isola away from every kept piece) cannot be
seen locally; the caller limits the distance from the reference
(:data:`RADIUS` in the unit box) so such a change can only be one that
appears within that distance.

The residuals agree with those of a full trace at v to the accuracy of the
interpolant of the traced curve (different nodes): ~1e-4 in units of the
error bars on the bundled data (tests/test_fit.py).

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

import numpy as np

from .compare import REFINE, RESIDUAL_CAP, BranchCurve, compare_points, nearest_on_polyline

#: Nodes kept either side of a data point's nearest segment.
WINDOW = 3
#: Branches within this (scaled distance) of a point's nearest one are candidates.
CANDIDATE_MARGIN = 4.0
#: A local evaluation is tried only within this distance (max norm, unit box) of its reference.
RADIUS = 0.04
SPLITS = ("flow_rate", "holdup")
#: Nodes kept beyond each fold in a piece: a fold may move past the nodes next to it.
FOLD_EXTRA = 4


class LocalFailure(Exception):
    """The local evaluation cannot vouch for its answer: trace in full."""


@dataclass
class Piece:
    """A contiguous run of traced nodes of one curve (reference values)."""

    theta_deg: float
    curve: int
    nodes: list  # continuation Points (reference), in arclength order
    branch_ids: list  # per node: reference branch index (an event node: the branch it ends)
    events: list  # indices into nodes of interior fold nodes (event:flow_rate / event:holdup), with name
    branch_info: dict  # reference branch index -> (stable, sign_q, sign_m)
    last_x: list = field(default_factory=list)  # warm start per node
    true_ends: tuple = (False, False)  # does the piece end where its curve ends (not cut)?


@dataclass
class Reference:
    """What a local evaluation needs from a full trace at one parameter set."""

    values: tuple
    unit: np.ndarray
    pieces: dict  # θ -> [Piece]
    candidates: dict  # point row -> [(θ, reference branch index)]
    nearest: np.ndarray  # per point: reference nearest distance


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
    wanted: dict = {}  # (θ, curve) -> set of node indices in the curve
    candidates = {}
    curves_of = {}
    for th, (res, branches) in by_theta.items():
        # each branch's nodes as they sit in its curve: branches of one curve share their end nodes
        per_curve: dict = {}
        for b in branches:
            per_curve.setdefault(b.curve, [])
            nodes = per_curve[b.curve]
            start = len(nodes) - 1 if nodes else 0
            if nodes and nodes[-1] is b.points[0]:
                nodes.extend(b.points[1:])
            else:
                start = len(nodes)
                nodes.extend(b.points)
            b._span = (start, len(nodes) - 1)
        curves_of[th] = (per_curve, branches)
    for i, rec in enumerate(frame.to_dict("records")):
        th = float(rec["theta_deg"])
        res, branches = by_theta[th]
        bcs = {c.branch: c for c in branch_curves(res)}
        m0, q0, sm, sq = (float(rec[k]) for k in ("m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err"))
        candidates[i] = []
        for b in branches:
            if not b.stable or b.negligible:
                continue
            c = bcs[b.index]
            if not c.usable:
                continue
            d = c.nearest(m0, q0, sm, sq)[0]
            if d > nearest[i] + CANDIDATE_MARGIN or d > RESIDUAL_CAP:
                continue
            seg = _nearest_segment(c, m0, q0, sm, sq)
            a, z = b._span
            lo, hi = max(a, a + seg - WINDOW), min(z, a + seg + 1 + WINDOW)
            wanted.setdefault((th, b.curve), set()).update(range(lo, hi + 1))
            candidates[i].append((th, b.index))
    pieces = {th: [] for th in by_theta}
    for (th, k), idx in sorted(wanted.items()):
        per_curve, branches = curves_of[th]
        nodes = per_curve[k]
        owner = {}
        for b in branches:
            if b.curve == k:
                a, z = b._span
                for j in range(a, z + 1):
                    owner.setdefault(j, b.index)  # an end node shared by two branches: the first
        events = {j for j, pt in enumerate(nodes) if pt.kind in {f"event:{n}" for n in SPLITS} and 0 < j < len(nodes) - 1}
        idx = set(idx)
        # two nodes beyond every fold inside a piece, so that it can be located again
        changed = True
        while changed:
            changed = False
            for j in sorted(events):
                if j in idx or j - 1 in idx or j + 1 in idx:
                    for jj in range(max(0, j - FOLD_EXTRA), min(len(nodes) - 1, j + FOLD_EXTRA) + 1):
                        if jj not in idx:
                            idx.add(jj)
                            changed = True
        runs, run = [], []
        for j in sorted(idx):
            if run and j != run[-1] + 1:
                runs.append(run)
                run = []
            run.append(j)
        if run:
            runs.append(run)
        info = {b.index: (b.stable, _sign(b.points, "flow_rate"), _sign(b.points, "holdup"))
                for b in branches if b.curve == k}
        for run in runs:
            sub = [nodes[j] for j in run]
            ev = [(n, nodes[j].kind.split(":", 1)[1]) for n, j in enumerate(run) if j in events]
            ends = (run[0] == 0, run[-1] == len(nodes) - 1)
            piece = Piece(th, k, sub, [owner[j] for j in run], ev, info)
            piece.true_ends = ends
            piece.last_x = [pt.x for pt in sub]
            pieces[th].append(piece)
    return Reference(tuple(values), np.asarray(unit, float), pieces, candidates, nearest)


def _sign(points, name):
    s = np.array([pt.slopes[name] for pt in points])
    return float(np.sign(s[np.argmax(np.abs(s))]))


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


def _correct_piece(cont, piece: Piece):
    """The piece's nodes corrected at the new parameters (continuation Points with new tangents)."""
    out = []
    for pt, x_guess in zip(piece.nodes, piece.last_x):
        boundary = pt.kind == "boundary"
        # a range end stays at its depth; any other node on the hyperplane through it normal to its tangent
        tx, tp = (np.zeros_like(pt.x), 1.0) if boundary else (pt.tangent_x, pt.tangent_p)
        w = cont._w(pt.x, pt.p)
        res = _correct_on_plane(cont, pt, x_guess, tx, tp, w)
        if res is None and x_guess is not pt.x:
            res = _correct_on_plane(cont, pt, pt.x, tx, tp, w)
        if res is None:
            raise LocalFailure("corrector failed")
        out.append(_point_from_correction(cont, pt, res, boundary, w))
    return out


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


def _branches_of_piece(cont, piece: Piece, new):
    """[(reference branch index, stable, [Points])]: the corrected piece cut at its re-located folds.

    A fold can move past the nodes next to it (the tracer put them close to it): its slope's one
    sign change among the two nodes either side of the reference fold node is where it is now.
    """
    segs, cur, pos = [], [], 0
    branch = piece.branch_ids[0]
    for n, name in piece.events:
        lo, hi = max(pos, n - FOLD_EXTRA), min(len(new) - 1, n + FOLD_EXTRA)
        sg = np.sign([q.slopes[name] for q in new[lo:hi + 1]])
        change = [k for k in range(len(sg) - 1) if sg[k] != sg[k + 1]]
        if len(change) != 1 or sg[0] == 0 or sg[-1] == 0 or False:
            raise LocalFailure(f"the slopes near a fold changed sign elsewhere ({name} {sg} at {n}, from {pos})")
        k = lo + change[0]
        if sg[change[0] + 1] == 0:  # exactly on a node
            ev, upto = new[k + 1], k + 2
            cur = cur + new[pos:k + 1]
        else:
            ev = cont._locate(new[k], new[k + 1], name)
            upto = k + 1
            cur = cur + new[pos:upto]
        segs.append((branch, cur + [ev]))
        cur, pos, branch = [ev], upto, piece.branch_ids[n + 1]
    segs.append((branch, cur + new[pos:]))
    out = []
    for bidx, seg in segs:
        stable, sq_, sm_ = piece.branch_info[bidx]
        # between folds the slopes of m_T* and ṁ* keep the reference branch's signs
        for q in (seg[1:-1] if len(seg) > 2 else seg):
            if np.sign(q.slopes["flow_rate"]) != sq_ or np.sign(q.slopes["holdup"]) != sm_:
                raise LocalFailure("a new extremum of m_T* or ṁ* near a data point")
        out.append((bidx, stable, seg))
    return out


def local_residuals(case, frame, ref: Reference, overrides, grid_points):
    """(residuals, nearest reference branch per point) at the parameters ``overrides`` near ``ref``.

    Raises LocalFailure (see the module docstring).
    """
    curves = {}  # (θ, branch) -> list of (BranchCurve, piece-end flags)
    for th, pieces in ref.pieces.items():
        cont = _continuation(case, th, grid_points, overrides)
        for piece in pieces:
            new = _correct_piece(cont, piece)
            for bidx, stable, seg in _branches_of_piece(cont, piece, new):
                if not stable:
                    continue
                s = np.array([q.s for q in seg])
                bc = BranchCurve(th, bidx, piece.curve, True, False, s, np.array([q.values["holdup"] for q in seg]),
                                 np.array([q.values["flow_rate"] for q in seg]), np.exp([q.p for q in seg]))
                cut_lo = seg[0] is new[0] and not piece.true_ends[0]
                cut_hi = seg[-1] is new[-1] and not piece.true_ends[1]
                curves.setdefault((th, bidx), []).append((bc, cut_lo, cut_hi))
            piece.last_x = [q.x for q in new]
    r = np.empty(len(frame))
    ids = np.empty(len(frame), dtype=object)
    for i, rec in enumerate(frame.to_dict("records")):
        m0, q0, sm, sq = (float(rec[k]) for k in ("m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err"))
        best = None
        for key in ref.candidates[i]:
            # the nearest point of this branch over its pieces (several when windows of other points are on it)
            near = None
            for bc, cut_lo, cut_hi in curves.get(key, []):
                if not bc.usable:
                    continue
                d, mn, qn = bc.nearest(m0, q0, sm, sq)
                if near is None or d < near[0]:
                    seg = _nearest_segment(bc, m0, q0, sm, sq)
                    at_cut = (cut_lo and seg < 1) or (cut_hi and seg > bc.s.size - 3)
                    near = (d, mn, qn, at_cut)
            if near is None:
                continue
            if near[3]:
                if near[0] <= ref.nearest[i] + CANDIDATE_MARGIN:
                    raise LocalFailure("a nearest point at the cut end of a piece")
                continue
            if best is None or near[0] < best[0]:
                best = (*near[:3], key)
        if best is None:
            raise LocalFailure("no candidate branch left for a point")
        d, mn, qn, key = best
        if d > ref.nearest[i] + CANDIDATE_MARGIN / 2:
            raise LocalFailure("a point moved away from every candidate branch")
        sign = 1.0 if (qn > q0 or (qn == q0 and mn < m0)) else -1.0
        r[i] = float(np.clip(sign * d, -RESIDUAL_CAP, RESIDUAL_CAP))
        ids[i] = key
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
    from ..case import apply_overrides

    res, branches = trace_for_fit(case, theta_deg, H_over_d_range, grid_points, overrides, seed_depths, trace_options)
    J = None
    if res is not None and perturbed:
        try:
            J = branch_sensitivities(apply_overrides(case, list(overrides)) if overrides else case, theta_deg, res,
                                     branches, points, perturbed, steps, grid_points, delta)[2]
        except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError, KeyError):
            J = None
    return res, (branches if keep_branches else None), J
