"""The regime map: fold loci of the ṁ*–m_T* curves continued in a second parameter (issue 17).

A sweep at one inclination locates the folds of its curves: extrema of ṁ*
(where a feed past the extreme value must jump), turning points of H/d and
extrema of m_T* (where branches split).  Each is continued here in the
second parameter q — the inclination θ, or a base/material constant at fixed
θ — by :mod:`chutecli.numerics.folds`, not sampled: every point of a locus is
a fold of the discrete equations to solver tolerance.

Along a locus q may have an extremum: there the two folds of a pair meet and
vanish (a *cusp*; for ṁ* folds, a hysteresis loop ends), or a curve is born
or dies as an isola.  These points are located to the continuation's event
tolerance (1e-10 in arclength) and the locus is followed on through them:
beyond a cusp of an ṁ* locus its maxima are minima and vice versa.  A locus
ends where it leaves the q range or the H/d range (the crossing located), ν
reaches close packing, or the step collapses; why is recorded.

Several starting sweeps (at several θ) are used because a curve that exists
only over part of the range (at smooth 17°, the dense fast states form
separate curves with their own fold pairs) is not seen at every θ; a fold of
a later sweep that lies on a locus already traced is not traced again.

Regions: at each swept value (the starting and check sweeps), the feed
intervals carried by 0, 1, 2, … stable states (kinematic-wave stability,
:mod:`chutecli.analysis.branches`) and the regimes of those states.  At any
other value q they are *carried* (:class:`Carrier`): between two events
(:func:`map_events`: cusps and singular points, a locus leaving the H/d
range or ending) the curves keep their topology, so the stable branches of
the nearest swept value with no event between are still there, each end on
the same locus (moved along it) or at the same end of the H/d range (moved
along a fixed-depth track in q, :func:`chutecli.numerics.chute_folds
.fixed_depth_track`), each branch with its regimes.  A value that cannot be
carried is swept by the workflow (and the folds that sweep finds on no
traced locus continued: how curves no starting sweep sees are found).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..numerics.chute_folds import ChuteTwoParameters, DepthTurning, FunctionalExtremum
from ..numerics.folds import FoldContinuation, FoldPoint, trace_both_ways

KINDS = ("mdot_max", "mdot_min", "H_over_d_turn", "m_T_turn")
#: Which functional each kind of fold is an extremum of (p = ln H/d for a turning point).
FUNCTIONAL = {"mdot_max": "flow_rate", "mdot_min": "flow_rate", "H_over_d_turn": "parameter",
              "m_T_turn": "holdup"}
MAP_DEFAULTS = {"ds": 0.05, "ds_max": 0.3, "max_steps": 400, "event_tol": 1e-10, "target_iterations": 4}
#: A fold of a sweep lies on a traced locus when the locus's crossing of its θ has the same state to this
#: (:func:`chutecli.tracing.state_distance`).  The sweep locates an ṁ* extremum by its value, quadratic in
#: arclength there: its state is off by ~sqrt of that (smooth N = 161, 17°: 1.5e-5 from the fold system's,
#: with ṁ* equal to 1e-11; 1e-5 made the map trace that locus a second time), while distinct folds at one θ
#: are 0.78 and more apart.
SAME_FOLD = 1e-3
#: … and the same ln(H/d) to this.
SAME_FOLD_P = 1e-4


def fold_kind(name: str, extremum: str) -> str:
    """The map's kind of a located event of a trace (``name`` the functional, ``extremum`` max/min)."""
    if name == "flow_rate":
        return "mdot_max" if extremum == "max" else "mdot_min"
    return "H_over_d_turn" if name == "parameter" else "m_T_turn"


@dataclass
class FoldStart:
    """A fold located by a sweep: where a locus starts."""

    kind: str
    q: float  # the second parameter's value at the sweep
    curve: int
    x: np.ndarray
    p: float
    tangent_x: np.ndarray
    tangent_p: float
    values: dict

    @property
    def name(self):
        return FUNCTIONAL[self.kind]


@dataclass
class Locus:
    """One fold locus: its points (numerics.folds.FoldPoint), cusps, and why each end stopped."""

    index: int
    start: FoldStart
    points: list
    cusps: list
    ends: tuple
    kinds: list = field(default_factory=list)  # the kind of each point (flips at a cusp of an ṁ* locus)
    seconds: float = 0.0


@dataclass(frozen=True)
class MapSetup:
    """What every locus of one map shares (picklable: sent to the workers)."""

    case: object
    parameter: str  # "theta" or a key of numerics.chute_folds.SECOND_PARAMETERS
    q_range: tuple
    H_over_d_range: tuple
    grid_points: int
    theta_deg: float | None = None  # the fixed inclination when the parameter is not θ

    def flow_case(self, q):
        """The case at parameter value q (for a sweep there)."""
        from ..numerics.chute_folds import case_key

        if self.parameter == "theta":
            return self.case.with_flow(theta_deg=float(q), H_over_d=self.H_over_d_range[0])
        c = self.case.with_flow(theta_deg=self.theta_deg, H_over_d=self.H_over_d_range[0])
        return c.replace(**{case_key(self.parameter): float(q)})

    def reference_q(self):
        """The parameter's value in the case (for θ: the case's inclination)."""
        from ..numerics.chute_folds import case_value

        return case_value(self.case, self.parameter) if self.parameter != "theta" else self.case.flow.theta_deg

    def chute(self, grid):
        base = self.case.with_flow(theta_deg=self.theta_deg) if self.parameter != "theta" else self.case
        return ChuteTwoParameters(base.flow_parameters(), grid, self.case.numerics.lock_smoothing, self.parameter,
                                  fr_dyn_cm2=base.material.friction_coefficient_dyn_cm2)

    def grid(self):
        from ..numerics.grids import trace_grid

        return trace_grid(self.case, self.grid_points)

    def continuation(self, name):
        chute = self.chute(self.grid())
        problem = DepthTurning(chute) if name == "parameter" else FunctionalExtremum(chute, name)
        span = self.q_range[1] - self.q_range[0]
        # q measured in quarters of its range, like ln(H/d) and the (normalised) state
        return problem, FoldContinuation(problem, **{**MAP_DEFAULTS, "tol": self.case.numerics.tolerance,
                                                     "q_weight": (4.0 / span) ** 2})

    def bounds(self):
        return {"q": tuple(self.q_range), "p": (float(np.log(self.H_over_d_range[0])), float(np.log(self.H_over_d_range[1])))}


def _y_mu(start: FoldStart):
    """The fold's unknowns (y, μ) and null-vector guess in the form of its problem."""
    if start.name == "parameter":
        return start.x, start.p, start.tangent_x
    return (np.concatenate([start.x, [start.p]]), float(np.log(start.values[start.name])),
            np.concatenate([start.tangent_x, [start.tangent_p]]))


def initial_sweep(setup: MapSetup, q: float):
    """Trace the curves at parameter value q: (InclinationResult, [FoldStart]) — a task for the executor."""
    import time

    from ..numerics.continuation import Continuation
    from ..numerics.family import ChuteFamily
    from ..tracing import TRACE_DEFAULTS, trace_inclination
    from .inclination import analyse

    t0 = time.perf_counter()
    case = setup.flow_case(q)
    trace = trace_inclination(case, case.flow.theta_deg, setup.H_over_d_range, setup.grid_points)
    cont = Continuation(ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing),
                        **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    result = analyse(trace, cont, case_name=case.name)
    result.stable_branches = stable_branches(trace, result)  # what regions between swept values start from
    result.seconds = time.perf_counter() - t0
    starts = [FoldStart(fold_kind(e.name, e.kind), float(q), k, e.point.x, e.point.p, e.point.tangent_x,
                        e.point.tangent_p, dict(e.point.values))
              for k, c in enumerate(trace.curves) for e in c.events]
    return result, starts


def continue_locus(setup: MapSetup, start: FoldStart, index: int = 0) -> Locus:
    """Continue one fold in the second parameter, both ways — a task for the executor."""
    import time

    t0 = time.perf_counter()
    problem, cont = setup.continuation(start.name)
    y0, mu0, c0 = _y_mu(start)
    y, mu, b, c = cont.refine(y0, mu0, start.q, c=c0)
    nu_limit = problem.chute.prm.nu0 - 1e-3

    def stop(pt):
        return "ν reached close packing ν0" if pt.values["nu_max"] > nu_limit else None

    points, cusps, ends = trace_both_ways(cont, y, mu, start.q, b, c, setup.bounds(), stop)
    ends = tuple(why_collapsed(setup, problem, pt, why) for pt, why in zip((points[0], points[-1]), ends))
    locus = Locus(index, start, points, cusps, ends, point_kinds(start.kind, points), time.perf_counter() - t0)
    return locus


#: The lock point is "at a node" when the smallest |Σ − N_f fr| at a node is below this fraction of the largest.
AT_NODE = 1e-3


def lock_at_node(problem, point):
    """(node, |Σ − N_f fr| there relative to its largest, locked nodes) at a locus point: where the material
    locks (docs/model.md §5) relative to the grid."""
    from ..model import equations as eq
    from ..numerics import discretisation as disc

    x, p = problem.split(point.y, point.mu)
    prm = problem.chute.family(point.q).parameters(p)
    _, _, _, Sigma, z = disc.split(x)
    margin = Sigma - eq.friction(eq.volume_fraction_from_logit(z, prm.nu0), prm) * prm.friction_ratio
    i = int(np.argmin(np.abs(margin)))
    return i, float(abs(margin[i]) / max(np.max(np.abs(margin)), 1e-300)), int(np.count_nonzero(margin > 0))


def why_collapsed(setup: MapSetup, problem, point, why):
    """The end reason, with the cause of a step collapse where it is found: with lock_smoothing = 0 the
    residual is C¹ but not C² where the lock point crosses a grid node (the positive part of the lock margin
    integrated over a cell), so the fold condition — a derivative of the Jacobian — has a kink there."""
    if not why.startswith("step collapse"):
        return why
    label = "θ" if setup.parameter == "theta" else setup.parameter
    where = f" at {label} = {point.q:.6g}, H/d = {point.values['H_over_d']:.6g}, ṁ* = {point.values['flow_rate']:.6g}"
    if setup.case.numerics.lock_smoothing == 0.0:
        node, rel, locked = lock_at_node(problem, point)
        if rel < AT_NODE:
            n = problem.chute.grid.n_points
            return (f"{why}{where}: the lock point is at grid node {node} of {n} (|Σ − N_f fr| there {rel:.1e} "
                    f"of its largest; {locked} nodes locked): with lock_smoothing = 0 the residual is only C¹ "
                    "where the lock point crosses a node, so the fold condition has a kink there")
        return f"{why}{where} (the lock point is not at a grid node: {rel:.1e}; cause not identified)"
    return f"{why}{where}"


def point_kinds(kind0, points):
    """The kind of each point: an ṁ* maximum becomes a minimum beyond a cusp (and back at the next)."""
    i0 = next(i for i, p in enumerate(points) if p.kind == "start")
    out = [kind0] * len(points)
    if not kind0.startswith("mdot"):
        return out
    flip = {"mdot_max": "mdot_min", "mdot_min": "mdot_max"}
    k = kind0
    for i in range(i0 + 1, len(points)):
        out[i] = k
        if points[i].kind == "cusp":
            k = flip[k]
    k = kind0
    for i in range(i0 - 1, -1, -1):
        if points[i].kind == "cusp":
            k = flip[k]
        out[i] = k
    return out


#: Locating a crossing costs corrector solves: when only crossings near a given depth are wanted, those whose
#: linear interpolation in ln(H/d) is further than this from it are skipped (loci points are ≤ 0.2 apart).
NEAR_P = 0.1


def locus_at(setup: MapSetup, locus: Locus, q: float, cont=None, near_p=None):
    """Every point of the locus at parameter value q (located with the corrector): FoldPoints.

    ``near_p``: only those within :data:`NEAR_P` of this ln(H/d) by linear interpolation.
    """
    if cont is None:
        _, cont = setup.continuation(locus.start.name)
    out = []
    pts = locus.points
    at = 1e-9 * max(1.0, abs(q))  # a locus end located on the range boundary, or a start, is there already
    for a in pts:
        if abs(a.q - q) < at:
            out.append(a)
    for a, b in zip(pts[:-1], pts[1:]):
        if abs(a.q - q) >= at and abs(b.q - q) >= at and (a.q - q) * (b.q - q) < 0.0:
            if near_p is not None:
                w = (q - a.q) / (b.q - a.q)
                if abs(a.values["p"] + w * (b.values["p"] - a.values["p"]) - near_p) > NEAR_P:
                    continue
            left, right = (a, b) if a.s < b.s else (b, a)
            if left is not a:  # the −q half was walked the other way: correct from the point walked first
                left = FoldPoint(left.y, left.mu, left.q, left.tangent, left.s, left.b, left.c, left.values)
            hit = cont._crossing(left, right, "q", q)  # one Newton solve at fixed q
            if hit is not None:
                out.append(hit)
    return out


def _state_of(point: FoldPoint, name):
    """(x, p) of a locus point."""
    if name == "parameter":
        return point.y, point.mu
    return point.y[:-1], float(point.y[-1])


def lies_on(setup: MapSetup, locus: Locus, start: FoldStart, cont=None) -> bool:
    """Is the sweep's fold ``start`` a point of this locus?"""
    from ..tracing import state_distance

    if start.name != locus.start.name:
        return False
    for pt in locus_at(setup, locus, start.q, cont, near_p=start.p):
        x, p = _state_of(pt, start.name)
        if abs(p - start.p) < SAME_FOLD_P and state_distance(x, start.x) < SAME_FOLD:
            return True
    return False


#: A step collapse this close (relative, in the parameter and in H/d) to a singular point of its own locus
#: is put down to it.
NEAR_SINGULAR = (1e-3, 0.05)


def near_singular_point(locus: Locus, why, point, cusp_rows, parameter):
    """The end reason, with the singular point of the curves (cusps.csv) that a step collapse follows: there
    the curve's Jacobian [F_x, F_p] is rank-deficient and so is the fold system's."""
    if not why.startswith("step collapse") or "lock point is at grid node" in why:
        return why
    key = "theta_deg" if parameter == "theta" else "parameter_value"
    for r in cusp_rows:
        if r["locus"] == locus.index and r["meaning"].startswith("singular point") \
                and abs(r[key] - point.q) <= NEAR_SINGULAR[0] * max(1.0, abs(point.q)) \
                and abs(r["H_over_d"] / point.values["H_over_d"] - 1.0) <= NEAR_SINGULAR[1]:
            return (f"{why.split(' (the lock point is not')[0]}: just past the singular point of the curves at "
                    f"{r[key]:.6g} (H/d = {r['H_over_d']:.6g}, cusps.csv), where the fold system is singular")
    return why


# ---------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------

def crossings(setup: MapSetup, locus: Locus, qs, cont=None, point="sweep"):
    """The locus's points at the parameter values ``qs`` that are not points of it already (each one Newton
    solve of the fold system at fixed q): [(FoldPoint with kind ``point``, map kind)]."""
    import dataclasses

    out = []
    for q in qs:
        for hit in locus_at(setup, locus, q, cont):
            if any(hit is pt for pt in locus.points):
                continue
            # the map kind of the nearest point that is not itself a cusp (a kind flips only at a cusp)
            near = sorted(range(len(locus.points)), key=lambda i: abs(locus.points[i].s - hit.s))
            i = next((i for i in near if locus.points[i].kind != "cusp"), near[0])
            out.append((dataclasses.replace(hit, kind=point), locus.kinds[i]))
    return out


def locus_rows(setup: MapSetup, locus: Locus, extra=()):
    """map.csv rows of one locus, in arclength order, with ``extra`` points [(FoldPoint, kind)] among them."""
    rows = []
    both = sorted([*zip(locus.points, locus.kinds), *extra], key=lambda t: t[0].s)
    for pt, kind in both:
        v = pt.values
        rows.append({
            "locus": locus.index, "kind": kind,
            "theta_deg": pt.q if setup.parameter == "theta" else setup.theta_deg,
            "parameter": "" if setup.parameter == "theta" else setup.parameter,
            "parameter_value": pt.q if setup.parameter != "theta" else np.nan,
            "H_over_d": v["H_over_d"], "m_T_star": v["holdup"], "mdot_star": v["flow_rate"],
            "stable_states": np.nan, "s": pt.s, "point": pt.kind,
        })
    return rows


def cusp_rows(setup: MapSetup, locus: Locus):
    rows = []
    for c in locus.cusps:
        i = min(range(len(locus.points)), key=lambda k: abs(locus.points[k].s - c.s))
        before = locus.kinds[max(i - 1, 0)]
        after = locus.kinds[min(i + 1, len(locus.points) - 1)]
        v = c.values
        rows.append({
            "locus": locus.index, "kind_before": before, "kind_after": after,
            "extremum": "max" if _is_max(locus, c) else "min",
            "theta_deg": c.q if setup.parameter == "theta" else setup.theta_deg,
            "parameter": "" if setup.parameter == "theta" else setup.parameter,
            "parameter_value": c.q if setup.parameter != "theta" else np.nan,
            "H_over_d": v["H_over_d"], "m_T_star": v["holdup"], "mdot_star": v["flow_rate"],
            "meaning": _meaning(before, _is_max(locus, c), setup.parameter),
        })
    return rows


def _meaning(kind, is_max, parameter):
    side = "above" if is_max else "below"
    what = "the ṁ* fold pair meets and vanishes (the hysteresis loop ends)" if kind.startswith("mdot") else \
        f"two {kind} folds meet and vanish"
    return f"{what}; none of this pair {side} this {'θ' if parameter == 'theta' else parameter}"


def _is_max(locus: Locus, c: FoldPoint) -> bool:
    """Is q largest at this extremum along the locus (the folds exist below it)?"""
    near = [p.q for p in locus.points if abs(p.s - c.s) > 0 and abs(p.s - c.s) < 0.5]
    return bool(near) and c.q >= max(near)


def region_rows(result, theta_deg, parameter="", parameter_value=np.nan, delta_deg=None):
    """regions.csv rows at one swept value: feed intervals with 0, 1, 2, … stable states and their regimes
    (``result`` may be None at θ ≤ δ, where nothing is swept)."""
    base = {"theta_deg": theta_deg, "parameter": parameter, "parameter_value": parameter_value}
    if delta_deg is not None and theta_deg <= delta_deg:
        return [{**base, "mdot_star_min": 0.0, "mdot_star_max": np.inf, "stable_states": 0,
                 "regimes": "none (θ ≤ δ: no steady flow)"}]
    stable = [b for b in result.branches if b["stable"] and not b["negligible"]]
    return interval_rows(base, [(b["mdot_star_min"], b["mdot_star_max"], b["regimes"]) for b in stable])


#: A sweep's fold and a locus point at the same value are the same fold when their states agree to this
#: (a loose sieve: the comparison of the fold values is the check).
MATCH_STATE = 1e-3


def _fold_value(name, x_p_values):
    """The value that defines a fold: H/d at a turning point, else the functional."""
    p, values = x_p_values
    return float(np.exp(p)) if name == "parameter" else float(values[name])


def check_rows(setup: MapSetup, loci, sweep_starts, q, conts=None):
    """check.csv rows at one swept value q: each locus point there against the sweep's fold of its kind.

    A locus point with no sweep fold of its functional within :data:`MATCH_STATE` gets an empty
    sweep_value, and a sweep fold no locus passes an empty map_value: either is a disagreement.
    """
    from ..tracing import state_distance

    rows, used = [], set()
    th = q if setup.parameter == "theta" else setup.theta_deg
    base = {"theta_deg": th, "parameter": "" if setup.parameter == "theta" else setup.parameter,
            "parameter_value": np.nan if setup.parameter == "theta" else q}
    for L in loci:
        name = L.start.name
        cont = (conts or {}).get(name)
        for pt in locus_at(setup, L, q, cont):
            x, p = _state_of(pt, name)
            cands = [(state_distance(x, st.x) + abs(p - st.p), j) for j, st in enumerate(sweep_starts)
                     if st.name == name]
            d, j = min(cands) if cands else (np.inf, -1)
            mine = _fold_value(name, (p, pt.values))
            row = {**base, "locus": L.index, "kind": L.start.kind if name != "flow_rate" else None,
                   "quantity": "H_over_d" if name == "parameter" else ("mdot_star" if name == "flow_rate"
                                                                        else "m_T_star"),
                   "map_value": mine, "sweep_value": np.nan, "relative_difference": np.nan}
            if d < MATCH_STATE:
                used.add(j)
                st = sweep_starts[j]
                theirs = _fold_value(name, (st.p, st.values))
                row.update(kind=st.kind, sweep_value=theirs, relative_difference=abs(mine - theirs) / abs(theirs))
            elif row["kind"] is None:
                row["kind"] = "mdot_max/min"
            rows.append(row)
    for j, st in enumerate(sweep_starts):
        if j not in used:
            rows.append({**base, "locus": -1, "kind": st.kind, "quantity": "",
                         "map_value": np.nan, "sweep_value": _fold_value(st.name, (st.p, st.values)),
                         "relative_difference": np.nan})
    return rows


#: Two extrema of the parameter on loci of different kinds at the same (q, H/d) to this relative
#: tolerance are one point (each is located to ~1e-10).
SAME_POINT = 1e-6


def classify_cusps(rows):
    """Tell cusps from singular points, in place: where loci of *different* kinds (turning points of H/d,
    extrema of ṁ* and of m_T*) all have their extremum of the parameter at one point, the curve itself is
    singular there — an isola is born or dies, or two curves touch and reconnect — and no fold pair of one
    kind merely meets and vanishes.  Sets ``meaning`` accordingly."""
    key = "parameter_value" if rows and rows[0]["parameter"] else "theta_deg"
    for r in rows:
        same = [o for o in rows if abs(o[key] - r[key]) <= SAME_POINT * max(1.0, abs(r[key]))
                and abs(o["H_over_d"] / r["H_over_d"] - 1.0) <= SAME_POINT]
        kinds = {o["kind_before"].replace("mdot_max", "mdot").replace("mdot_min", "mdot") for o in same}
        if len(kinds) > 1:
            r["meaning"] = ("singular point of the curves (loci of every kind meet): an isola is born or dies, "
                            "or curves split and rejoin")
    return rows


# ---------------------------------------------------------------------------
# Stable branches carried between swept values along the loci
# ---------------------------------------------------------------------------

@dataclass
class BranchEnd:
    """One end of a stable branch of a sweep: where its feed interval ends."""

    kind: str  # "flow_rate" / "holdup": a fold (an ṁ* or m_T* extremum), on a locus; "boundary": the H/d range
    mdot: float  # ṁ* there
    holdup: float  # m_T* there
    p: float  # ln(H/d) there
    x: np.ndarray | None = None  # the state, at a boundary end (the fixed-depth track starts from it)


@dataclass
class StableBranch:
    """A kinematically stable branch of a sweep (analysis.branches): its two ends by ṁ*, its regimes."""

    index: int
    low: BranchEnd
    high: BranchEnd
    regimes: tuple


def _branch_end(point, why):
    if why in ("event:flow_rate", "event:holdup"):
        return BranchEnd(why.split(":")[1], point.values["flow_rate"], point.values["holdup"], point.p)
    if why == "left the parameter range" and point.kind == "boundary":
        return BranchEnd("boundary", point.values["flow_rate"], point.values["holdup"], point.p, point.x)
    return BranchEnd(why, point.values["flow_rate"], point.values["holdup"], point.p)


def stable_branches(trace, result):
    """The stable branches of one traced inclination, with what ends each (for :func:`carried_branches`)."""
    from .branches import split_branches

    rows = {r["branch"]: r for r in result.branches}
    out = []
    for b in split_branches(trace.curves):
        if not b.stable:
            continue
        ends = sorted([_branch_end(b.points[0], b.start_kind), _branch_end(b.points[-1], b.end_kind)],
                      key=lambda e: e.mdot)
        out.append(StableBranch(b.index, ends[0], ends[1], tuple(rows[b.index]["regimes"])))
    return out


def negligible(low: BranchEnd, high: BranchEnd):
    """analysis.branches.NEGLIGIBLE on a monotone branch's ends: a cusp of the curve between two folds."""
    from .branches import NEGLIGIBLE

    folds = low.kind in ("flow_rate", "holdup") and high.kind in ("flow_rate", "holdup")
    dm = abs(high.mdot - low.mdot) < NEGLIGIBLE * max(abs(high.mdot), abs(low.mdot))
    dh = abs(high.holdup - low.holdup) < NEGLIGIBLE * max(abs(high.holdup), abs(low.holdup))
    return bool(folds and dm and dh)


def interval_rows(base, stable):
    """regions.csv rows from stable branches [(ṁ* low, ṁ* high, regimes)]: the feed intervals with 0, 1,
    2, … stable states (as :func:`region_rows` forms them from a sweep's branches)."""
    if not stable:
        return [{**base, "mdot_star_min": 0.0, "mdot_star_max": np.inf, "stable_states": 0, "regimes": "none"}]
    edges = sorted({0.0} | {lo for lo, _, _ in stable} | {hi for _, hi, _ in stable})
    rows = []
    for a, c in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + c)
        on = [r for lo, hi, r in stable if lo <= mid <= hi]
        regimes = "; ".join(dict.fromkeys(x for r in on for x in r)) or "none"
        row = {**base, "mdot_star_min": a, "mdot_star_max": c, "stable_states": len(on), "regimes": regimes}
        if rows and rows[-1]["stable_states"] == len(on) and rows[-1]["regimes"] == regimes:
            rows[-1]["mdot_star_max"] = c
        else:
            rows.append(row)
    rows.append({**base, "mdot_star_min": edges[-1], "mdot_star_max": np.inf, "stable_states": 0,
                 "regimes": "none within the H/d range"})
    return rows


def count_carrying(stable, f, rel=1e-5):
    """Stable states carrying feed f, a branch whose end is within ``rel`` of f included (the fold state
    itself when f is a fold's ṁ*; a sweep locates the ṁ* of an m_T* extremum to ~1e-6)."""
    return int(sum(b[0] * (1 - rel) <= f <= b[1] * (1 + rel) for b in stable))


class LocusSpline:
    """A locus's q, ln ṁ*, ln m_T* and ln(H/d) as cubic splines in its arclength (cheap values between its
    points; a crossing to solver accuracy is :func:`locus_at`)."""

    def __init__(self, locus: Locus):
        from scipy.interpolate import CubicSpline

        pts, s = [], []
        for pt in locus.points:
            if not s or pt.s > s[-1] + 1e-12:
                pts.append(pt)
                s.append(pt.s)
        self.s = np.array(s)
        self.q = np.array([pt.q for pt in pts])
        vals = np.array([[np.log(pt.values["flow_rate"]), np.log(pt.values["holdup"]), pt.values["p"]]
                         for pt in pts])
        self.ok = len(s) >= 2
        if self.ok:
            kind = "not-a-knot" if len(s) >= 4 else "natural"
            self._q = CubicSpline(self.s, self.q, bc_type=kind)
            self._v = CubicSpline(self.s, vals, axis=0, bc_type=kind)

    def values(self, s):
        v = self._v(s)
        return {"flow_rate": float(np.exp(v[0])), "holdup": float(np.exp(v[1])), "p": float(v[2])}

    def carry(self, s0, q0, q):
        """The arclength where the locus, walked from s0 (at q0) with q moving towards q, reaches q; None
        when it ends first.  (Between two events q is monotone along that walk.)"""
        from scipy.optimize import brentq

        if q == q0:
            return s0
        i = int(np.clip(np.searchsorted(self.s, s0) - 1, 0, len(self.s) - 2))
        slope = self._q(s0, 1)
        if slope == 0.0:
            return None
        d = 1 if slope * (q - q0) > 0 else -1
        knots = self.s[i + 1:] if d > 0 else self.s[:i + 1][::-1]
        a = s0
        at = 1e-12 * max(1.0, abs(q))  # a spline's value at its knot is its data to round-off only
        for b in knots:
            if abs(self._q(b) - q) <= at:
                return float(b)
            if (self._q(a) - q) * (self._q(b) - q) <= 0.0:
                return float(brentq(lambda t: float(self._q(t)) - q, min(a, b), max(a, b), xtol=1e-13))
            a = b
        return None


def map_events(loci, q_range):
    """Values of the second parameter where the stable-state topology may change: cusps and singular
    points, a locus leaving the H/d range, a locus ending for any other reason inside the range."""
    lo, hi = q_range
    at_edge = 1e-9 * max(1.0, abs(lo), abs(hi))
    out = set()
    for L in loci:
        out.update(float(c.q) for c in L.cusps)
        for pt, why in zip((L.points[0], L.points[-1]), L.ends):
            if why != "left the range of q" and lo + at_edge < pt.q < hi - at_edge:
                out.add(float(pt.q))
    return sorted(out)


class Carrier:
    """Stable branches of the sweeps carried to other values of the second parameter along the loci.

    Between two events (:func:`map_events`) the curves keep their topology: every stable branch of the
    nearest swept value on the same side of every event is still there, its ends on the same loci (or at
    the same end of the H/d range, followed by :func:`numerics.chute_folds.fixed_depth_track`), only moved.
    The feed intervals at q are then formed from the moved ends exactly as a sweep's are.  A value with an
    event between it and every swept value, or an end that cannot be matched or followed, is not derived
    (None).
    """

    def __init__(self, setup: MapSetup, loci, swept, conts, events, exact_at=(), tracks=None):
        self.setup, self.loci, self.conts, self.events = setup, loci, conts, events
        self.swept = dict(swept)  # q → [StableBranch]
        self.splines = {L.index: LocusSpline(L) for L in loci}
        self.matches = {}  # (q_r, branch, "low"/"high") → (locus index, s) or None
        # (q_r, branch, which, left, right) → (qs, mdot, holdup) of the fixed-depth track from q_r to its swept
        # neighbours: a function of those alone, so ``tracks`` may be shared by the Carriers of one map (each
        # round of region sweeps makes a new one, and a track cost ~1 s)
        self.tracks = {} if tracks is None else tracks
        self.exact_at = sorted(float(q) for q in exact_at)
        self._memo, self._track_splines = {}, {}
        span = setup.q_range[1] - setup.q_range[0]
        self.max_dq = span / 64.0

    # --- where from -------------------------------------------------------
    def reaches(self, r, q):
        """Whether swept value r can be carried to q: no event between them (inclusive)."""
        at = 1e-12 * max(1.0, abs(q))
        a, b = min(r, q), max(r, q)
        return not any(a - at <= e <= b + at for e in self.events)

    def reference(self, q):
        """The nearest swept value with no event between it and q (inclusive), or None."""
        return next((r for r in sorted(self.swept, key=lambda r: (abs(r - q), r)) if self.reaches(r, q)), None)

    def _match(self, r, br: StableBranch, which):
        key = (r, br.index, which)
        if key not in self.matches:
            end = getattr(br, which)
            best = None
            for L in self.loci:
                if L.start.name != end.kind:
                    continue
                for hit in locus_at(self.setup, L, r, self.conts.get(end.kind), near_p=end.p):
                    v = hit.values
                    d = abs(v[end.kind] / (end.mdot if end.kind == "flow_rate" else end.holdup) - 1.0)
                    if d < 1e-6 and abs(v["p"] - end.p) < 1e-4 and (best is None or d < best[0]):
                        best = (d, L.index, hit.s)
            self.matches[key] = None if best is None else best[1:]
        return self.matches[key]

    def _neighbours(self, r):
        """The swept values (or the range's ends) either side of the swept value r: where its tracks go."""
        lo, hi = self.setup.q_range
        others = sorted(self.swept)
        k = others.index(r)
        return (others[k - 1] if k > 0 else lo), (others[k + 1] if k + 1 < len(others) else hi)

    def _track(self, r, br: StableBranch, which):
        left, right = self._neighbours(r)
        key = (r, br.index, which, left, right)
        if key not in self.tracks:
            self.tracks[key] = boundary_track(self.setup, getattr(br, which), r, left, right, self.exact_at,
                                              self.max_dq)
        return self.tracks[key]

    def missing_tracks(self):
        """[(key, arguments of :func:`boundary_track`)] of every track from a boundary end of a swept branch
        not yet in ``tracks``: to compute them all at once on an executor (most are wanted)."""
        out = []
        for r, branches in self.swept.items():
            left, right = self._neighbours(r)
            for br in branches:
                for which in ("low", "high"):
                    end = getattr(br, which)
                    key = (r, br.index, which, left, right)
                    if end.kind == "boundary" and end.x is not None and key not in self.tracks:
                        out.append((key, (self.setup, end, r, left, right, tuple(self.exact_at), self.max_dq)))
        return out

    def _end_at(self, r, br, which, q, exact):
        """(ṁ*, m_T*, identity) of a branch end carried from r to q, or None; the identity (r, branch, which
        end) is the same at every value carried from r."""
        end = getattr(br, which)
        if q == r:
            return end.mdot, end.holdup, (r, br.index, which)
        if end.kind in ("flow_rate", "holdup"):
            m = self._match(r, br, which)
            if m is None:
                return None
            index, s0 = m
            sp = self.splines[index]
            s = sp.carry(s0, r, q) if sp.ok else None
            if s is None:
                return None
            if exact:
                L = self.loci[index]
                v = sp.values(s)
                hits = locus_at(self.setup, L, q, self.conts.get(end.kind), near_p=v["p"])
                if not hits:
                    return None
                hit = min(hits, key=lambda h: abs(h.s - s))
                return hit.values["flow_rate"], hit.values["holdup"], (r, br.index, which)
            v = sp.values(s)
            return v["flow_rate"], v["holdup"], (r, br.index, which)
        if end.kind == "boundary" and end.x is not None:
            qs, mdot, hold = self._track(r, br, which)
            if not qs[0] - 1e-12 <= q <= qs[-1] + 1e-12:
                return None
            j = np.flatnonzero(np.abs(qs - q) <= 1e-12 * max(1.0, abs(q)))
            if len(j):
                return float(mdot[j[0]]), float(hold[j[0]]), (r, br.index, which)
            if len(qs) < 2:
                return None
            key = (r, br.index, which)
            if key not in self._track_splines:
                from scipy.interpolate import CubicSpline

                kind = "not-a-knot" if len(qs) >= 4 else "natural"
                self._track_splines[key] = CubicSpline(qs, np.log(np.column_stack([mdot, hold])), axis=0,
                                                       bc_type=kind)
            m, h = np.exp(self._track_splines[key](q))
            return float(m), float(h), (r, br.index, which)
        return None

    def branches_at(self, q, exact=False):
        """[(ṁ* low, ṁ* high, regimes, (identity low, identity high))] of the stable, not negligible branches
        at q, or None when q cannot be derived.  ``exact``: fold ends by Newton on the fold system at q
        (else from the loci's splines)."""
        return self.branches_from(self.reference(q), q, exact)

    def branches_from(self, r, q, exact=False):
        """:meth:`branches_at` carried from the swept value r (None when r is None or cannot reach q)."""
        if r is None or not self.reaches(r, q):
            return None
        key = (float(r), float(q), bool(exact))
        if key not in self._memo:
            self._memo[key] = self._branches_from(r, float(q), exact)
        return self._memo[key]

    def _branches_from(self, r, q, exact):
        out = []
        for br in self.swept[r]:
            a = self._end_at(r, br, "low", q, exact)
            b = self._end_at(r, br, "high", q, exact)
            if a is None or b is None:
                return None
            lo_end = BranchEnd(br.low.kind, a[0], a[1], 0.0)
            hi_end = BranchEnd(br.high.kind, b[0], b[1], 0.0)
            if negligible(lo_end, hi_end):
                continue
            (lo, ilo), (hi, ihi) = sorted([(a[0], a[2]), (b[0], b[2])])
            out.append((lo, hi, br.regimes, (ilo, ihi)))
        return out


def boundary_track(setup: MapSetup, end: BranchEnd, r, left, right, exact_at, max_dq):
    """(q, ṁ*, m_T*) along the fixed-depth track of a branch end at the H/d range's boundary, from the swept
    value r to its neighbours ``left`` and ``right`` (steps ≤ ``max_dq``, and every value of ``exact_at``
    between), sorted, each q once — a task for the executor."""
    from ..numerics.chute_folds import fixed_depth_track

    chute = setup.chute(setup.grid())
    tol = setup.case.numerics.tolerance
    qs, mdot, hold = [r], [end.mdot], [end.holdup]
    for far in (left, right):
        grid = np.linspace(r, far, max(2, int(np.ceil(abs(far - r) / max_dq)) + 1))[1:]
        extra = [e for e in exact_at if min(r, far) < e < max(r, far)]
        targets = sorted(set(grid.tolist()) | set(extra), key=lambda t: abs(t - r))
        for q, _, v in fixed_depth_track(chute, end.x, end.p, r, targets, tol, max_dq):
            qs.append(q)
            mdot.append(v["flow_rate"])
            hold.append(v["holdup"])
    qs, first = np.unique(np.array(qs), return_index=True)  # sorted, each value once
    return qs, np.array(mdot)[first], np.array(hold)[first]


SHADING_COLUMNS = ["theta_deg", "parameter_value", "mdot_star_min", "mdot_star_max", "stable_states", "edge_low",
                   "edge_high", "reference"]
#: Values of the fine grid on which map.png's hysteresis regions are carried (plus the swept values).
SHADING_POINTS = 241


def shading_rows(carrier: Carrier, q_range, points=SHADING_POINTS):
    """The feed intervals with ≥ 2 stable states at a fine grid of the range, carried along the loci (from
    the loci's splines and the fixed-depth tracks): one row per interval, with the identities of the branch
    ends bounding it (a locus, or an end of the H/d range followed from a sweep) and the swept value carried
    from, so that map.png joins an interval to the next value's only where both are bounded by the same
    ends."""
    theta = carrier.setup.parameter == "theta"
    qs = sorted(set(np.linspace(q_range[0], q_range[1], points).tolist()) | set(carrier.swept))
    rows, last = [], None
    for q in qs:
        r = carrier.reference(q)
        refs = [r] if last in (None, r) or not carrier.reaches(last, q) else [last, r]
        last = r
        # where the value carried from changes, this value also from the last one: the bands of both
        # meet here (map.png joins intervals only within one reference)
        for r in refs:
            rows += _shading_at(carrier, q, r, theta)
    return rows


def _shading_at(carrier, q, r, theta):
    rows = []
    stable = carrier.branches_from(r, q)
    if stable is not None:
        ends = sorted({(lo, ilo) for lo, _, _, (ilo, _) in stable} | {(hi, ihi) for _, hi, _, (_, ihi) in stable})
        for (a, ia), (c, ic) in zip(ends[:-1], ends[1:]):
            mid = 0.5 * (a + c)
            n = sum(lo <= mid <= hi for lo, hi, _, _ in stable)
            if n >= 2:
                rows.append({"theta_deg": q if theta else carrier.setup.theta_deg,
                             "parameter_value": np.nan if theta else q, "mdot_star_min": a, "mdot_star_max": c,
                             "stable_states": n, "edge_low": repr(ia), "edge_high": repr(ic), "reference": r})
    return rows
