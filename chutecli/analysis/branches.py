"""Branches, kinematic-wave stability and jumps of traced ṁ*–m_T* curves.

Stability.  Chute flows are fed at a fixed rate ṁ and choose their hold-up.
Along the chute a slowly varying layer obeys mass conservation
∂m_T/∂t + ∂ṁ/∂x = 0 with ṁ = ṁ(m_T) the steady relation, i.e. a kinematic
wave equation ∂m_T/∂t + c(m_T) ∂m_T/∂x = 0 with c = dṁ/dm_T.  Where
dṁ/dm_T > 0 a local excess of hold-up carries more flow away than arrives and
drains back (and disturbances travel downstream, out of the chute): the
state is stable.  Where dṁ/dm_T < 0 an excess of hold-up *reduces* the flow
out of it, so it keeps growing (and disturbances travel upstream against the
feed): the state cannot persist under feed control.  A *branch* here is a
maximal piece of a traced curve on which dṁ/dm_T has one sign; it is stable
when that sign is positive.  Pieces end where ṁ* or m_T* has an extremum
along the curve (located by the continuation code).

Jumps.  A stable branch that ends where the curve turns — at an extremum of
ṁ* or, where the curve folds back in hold-up, of m_T* — carries its largest
feed at its high-m_T* end and its smallest at its low end (ṁ* increases with
m_T* along it).  A feed raised past the largest (or lowered past the smallest)
must jump to another stable state with that feed: the hold-up and depth
before and after are reported.  Most jumps start at a maximum or minimum of
ṁ* along the curve; where a stable branch ends at a turning point of m_T*
the jump starts there, at that branch's extreme feed.  The new state enters with the feed and is separated from the
old one by a front (a shock of the kinematic wave equation) moving at
c = Δṁ*/Δm_T* (dimensionless, in units of (g d)^½), positive down the chute.
Exactly at the threshold both states carry the same feed and c → 0; the
speed is therefore reported for a feed that overshoots the threshold by a
relative ``overshoot`` (default 1 %), and it scales with that overshoot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EVENT_SPLITS = ("flow_rate", "holdup")
#: A piece between two extrema spanning less than this relative range in both
#: m_T* and ṁ* is a cusp of the curve, not a flow one could hold: it is kept
#: in the tables but is neither the source nor the target of a jump.
NEGLIGIBLE = 1e-3


@dataclass
class Branch:
    """A maximal piece of one traced curve on which dṁ*/dm_T* has one sign."""

    index: int
    curve: int
    points: list  # continuation Points, ordered by arclength
    stable: bool
    start_kind: str  # why the piece starts: "event:flow_rate", "event:holdup", or a curve end
    end_kind: str
    negligible: bool = False  # spans < NEGLIGIBLE relative in both m_T* and ṁ* (a cusp between two extrema)

    def values(self, name):
        return np.array([pt.values[name] for pt in self.points])

    @property
    def H_over_d(self):
        return np.exp([pt.p for pt in self.points])


@dataclass
class Jump:
    """A forced transition at the end of a stable branch."""

    kind: str  # "feed increase" (at a maximum of ṁ*) or "feed decrease" (at a minimum)
    mdot_star: float
    m_T_star_from: float
    m_T_star_to: float
    H_over_d_from: float
    H_over_d_to: float
    front_speed: float
    branch_from: int
    branch_to: int  # −1 when no other stable state exists at this feed
    overshoot: float

    @property
    def depth_ratio(self):
        return self.H_over_d_to / self.H_over_d_from


def _piece_sign(points, name):
    """Sign of dg/ds on a piece: where |dg/ds| is largest (it is ~0 only at the ends)."""
    s = np.array([pt.slopes[name] for pt in points])
    return float(np.sign(s[np.argmax(np.abs(s))]))


def split_curve(points, curve_index, first_index=0, curve_ends=("curve end", "curve end")):
    """Cut one curve into branches at the extrema of ṁ* and m_T* along it."""
    cut = [i for i, pt in enumerate(points) if pt.kind in {f"event:{n}" for n in EVENT_SPLITS}]
    bounds = [0] + [i for i in cut if 0 < i < len(points) - 1] + [len(points) - 1]
    branches = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        piece = points[a:b + 1]
        if len(piece) < 2:
            continue
        stable = _piece_sign(piece, "flow_rate") * _piece_sign(piece, "holdup") > 0
        start = points[a].kind if a > 0 else curve_ends[0]
        end = points[b].kind if b < len(points) - 1 else curve_ends[1]
        q = np.array([pt.values["flow_rate"] for pt in piece])
        m = np.array([pt.values["holdup"] for pt in piece])
        tiny = (np.ptp(q) < NEGLIGIBLE * np.max(np.abs(q))) and (np.ptp(m) < NEGLIGIBLE * np.max(np.abs(m)))
        tiny = bool(tiny and start.startswith("event:") and end.startswith("event:"))
        branches.append(Branch(first_index + len(branches), curve_index, piece, bool(stable), start, end, tiny))
    return branches


def split_branches(curves):
    """Branches of all curves of one inclination, numbered from 0."""
    out = []
    for k, c in enumerate(curves):
        out.extend(split_curve(c.points, k, len(out), c.end_reasons))
    return out


def crossing(branch: Branch, flow_rate):
    """(m_T*, H/d, index) where ṁ* = flow_rate on this branch, or None.

    On a branch ṁ* and m_T* are monotone along the curve, so there is at
    most one crossing; it is interpolated linearly between traced points
    (the sweep refines it with the continuation corrector).
    """
    q = branch.values("flow_rate")
    m = branch.values("holdup")
    p = np.array([pt.p for pt in branch.points])
    for i in range(len(q) - 1):
        if (q[i] - flow_rate) * (q[i + 1] - flow_rate) <= 0.0 and q[i] != q[i + 1]:
            w = (flow_rate - q[i]) / (q[i + 1] - q[i])
            return m[i] + w * (m[i + 1] - m[i]), float(np.exp(p[i] + w * (p[i + 1] - p[i]))), i
    return None


def _ends(branch: Branch):
    """(point, is_interior_event) at the low-m_T* and high-m_T* ends."""
    first, last = branch.points[0], branch.points[-1]
    lo, hi = (first, last) if first.values["holdup"] <= last.values["holdup"] else (last, first)
    def interior(pt):
        return pt.kind.startswith("event:")
    return (lo, interior(lo)), (hi, interior(hi))


def find_jumps(branches, overshoot=0.01):
    """Every forced jump at the ends of the stable branches."""
    stable = [b for b in branches if b.stable and not b.negligible]
    jumps = []
    for b in stable:
        (lo, lo_event), (hi, hi_event) = _ends(b)
        for end, is_event, kind, sign in ((hi, hi_event, "feed increase", +1), (lo, lo_event, "feed decrease", -1)):
            if not is_event:
                continue  # the branch runs to the H/d limit or a stop, not to a fold
            q0, m0, A0 = end.values["flow_rate"], end.values["holdup"], float(np.exp(end.p))
            target = q0 * (1.0 + sign * overshoot)
            candidates = []
            for c in stable:
                if c is b:
                    continue
                at = crossing(c, q0)
                if at is None:
                    continue
                if abs(at[0] - m0) < NEGLIGIBLE * abs(m0) and abs(at[1] - A0) < NEGLIGIBLE * A0:
                    continue  # the same state seen from the other side of a cusp: no jump
                beyond = crossing(c, target)
                candidates.append((c, at, beyond))
            if not candidates:
                jumps.append(Jump(kind, q0, m0, np.nan, A0, np.nan, np.nan, b.index, -1, overshoot))
                continue
            # a feed increase lands at larger hold-up, a decrease at smaller, if such a state exists
            ahead = [cd for cd in candidates if sign * (cd[1][0] - m0) > 0] or candidates
            c, (m1, A1, _), beyond = min(ahead, key=lambda cd: abs(cd[1][0] - m0))
            if beyond is not None and beyond[0] != m0:
                speed = (target - q0) / (beyond[0] - m0)
            else:
                speed = np.nan
            jumps.append(Jump(kind, q0, m0, m1, A0, A1, speed, b.index, c.index, overshoot))
    return jumps


def multiplicity_intervals(branches):
    """Ranges of ṁ* carried by two or more stable states (hysteresis intervals).

    Returns a list of (ṁ*_low, ṁ*_high, number of stable states).
    """
    stable = [b for b in branches if b.stable and not b.negligible]
    if len(stable) < 2:
        return []
    ranges = [(b.values("flow_rate").min(), b.values("flow_rate").max()) for b in stable]
    edges = np.unique(np.concatenate([np.array(ranges).ravel()]))
    out = []
    for a, c in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + c)
        count = sum(lo <= mid <= hi for lo, hi in ranges)
        if count >= 2:
            if out and out[-1][2] == count and abs(out[-1][1] - a) < 1e-12 * (1 + abs(a)):
                out[-1] = (out[-1][0], c, count)
            else:
                out.append((float(a), float(c), int(count)))
    return out


def stability_from_slopes(slope_flow_rate, slope_holdup):
    """Kinematic stability from the tangent: dṁ*/dm_T* = (dṁ*/ds)/(dm_T*/ds) > 0."""
    return bool(slope_flow_rate * slope_holdup > 0)
