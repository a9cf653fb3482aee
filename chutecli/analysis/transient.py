"""Transient chute: feed changes, entry conditions and moving fronts (a kinematic wave).

Model.  A layer that is locally fully developed obeys the mass balance

    ∂m_T/∂t + ∂ṁ/∂x = 0,    ṁ = ṁ(m_T) from the traced steady curves,

per unit width and base area.  In the units of docs/model.md §6, m_T* = m_T/(ρp d),
ṁ* = ṁ/(ρp d (g d)^½), and with x* = x/d, t* = t/(d/g)^½,

    ∂m_T/∂t = ρp d (g/d)^½ ∂m_T*/∂t*,   ∂ṁ/∂x = ρp d (g d)^½ d⁻¹ ∂ṁ*/∂x* = ρp d (g/d)^½ ∂ṁ*/∂x*,

so ∂m_T*/∂t* + ∂ṁ*/∂x* = 0 holds exactly, with wave and front speeds
dṁ*/dm_T* and Δṁ*/Δm_T* in units of d/(d/g)^½ = (g d)^½, as in ``jumps.csv``.
Assumed: the layer is fully developed at every x (no inertia of the depth
profile, no development length), no sidewalls, no diffusion of hold-up.

Flux law.  Each traced curve is cut into *pieces* on which m_T* is monotone
(cuts at the extrema of m_T* along the curve).  On a piece ṁ* is a function
of m_T*, interpolated by PCHIP (monotone between nodes: no new extrema), and
may have extrema of its own (pieces of dṁ*/dm_T* < 0, whose waves run up the
chute): it is one non-convex flux, solved as such.  Where several pieces
cover a hold-up, a cell carries the piece it is on.

Scheme (conservative finite volumes, first order, uniform cells).
- Two neighbours on the same piece: Godunov's flux, exact for any scalar flux:
  min of ṁ* over [m_l, m_r] if m_l ≤ m_r, max over [m_r, m_l] otherwise.  On a
  PCHIP interpolant the extremes over an interval lie at its ends or at nodes,
  so this is exact and cheap.
- Two neighbours on different pieces (a *phase boundary*): the flux of the one
  shock joining the two states, upwinded by its Rankine–Hugoniot speed
  s = Δṁ*/Δm_T* (the left flux if s ≥ 0, else the right).  No states of any
  other piece appear inside it: under the piece-keeping rule no cell changes
  piece unless it must, so a front between two pieces is a jump, not a fan
  through the states in between.  That the jump joins the two given states
  directly is the model's kinetic relation (chosen, not derived: the
  fully developed states say nothing about the inside of a front); with it
  this flux is the exact Riemann solution at x/t = 0.
- Piece-keeping rule.  After each update a cell keeps its piece while its
  hold-up lies in the piece's range (hold-up is conserved, so a cell only
  changes piece at fixed m_T*).  When the hold-up leaves the range the state
  no longer exists; the cell moves to a piece that has a state at that
  hold-up: a stable one (dṁ*/dm_T* > 0) if any — an unstable one would be
  left again at the next disturbance — and among those the one whose flux is
  nearest to the flux at the end of the piece it left (the smallest jump in
  outflow seen by its neighbours).  No piece at that hold-up: the run stops
  with an error (the traced range is too small), never a guess.
- Entry: the feed is what enters (feed control: the hopper delivers it
  whatever the chute does), on the state the entry condition chooses (dense:
  the highest-hold-up stable state with that feed, loose: the lowest; the
  nearest stable state, with a note, if none carries it).  Since a cell keeps
  its piece, that choice acts where the entering material makes new states:
  the initial steady chute (``initial = "steady"``); material entering a
  flowing chute joins the state of the first cell, and it is pushed onto
  another piece only when its hold-up leaves its own.  (A ghost cell in the
  entry state with a Riemann flux at x = 0 was tried first: when a front
  moving up the chute reaches the entry it chokes the feed, e.g. a dense
  chute at ṁ* = 1.6 fed 4.1 from a loose ghost at 15° took 1.6 for ever.)
  Free outflow at the exit (the last cell's own flux).
- Time step: CFL number 0.9 on the largest wave speed across each interface
  (the largest |dṁ*/dm_T*| of the interpolant over the segments the interface
  spans, and |s| at phase boundaries, with |Δm_T*| counted as at least
  PHASE_DM of the hold-up: a jump between two pieces at nearly one hold-up has
  an unbounded s, which stalled the run, while this floor still keeps the
  change of a cell's hold-up per step below 0.9 PHASE_DM m_T* there), the
  entry counted as an interface
  between the entry state and the first cell; the Godunov scheme is monotone
  for CFL ≤ 1.  Steps stop exactly at feed changes and output times.
- Mass: every update is in flux form, so Σ m_i Δx changes by exactly
  Δt (F_in − F_out) up to round-off.

Below the smallest traced hold-up (H/d at the lower end of the traced range)
the loose piece is extended to m_T* = 0 by the power law ṁ* ∝ m_T*^p of its
first two traced points, so that an empty chute can fill; those states are
marked ``extrapolated``.

The loop over cells is compiled with numba when the kernels are enabled
(:mod:`chutecli.numerics.compiled`); otherwise the same loops run in Python,
about a hundred times slower.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..numerics import compiled

ENTRY_CONDITIONS = ("dense", "loose")
INITIAL_CONDITIONS = ("empty", "steady")
EXTRAPOLATED = "extrapolated"
#: CFL number of the time step (the Godunov scheme is monotone up to 1).
CFL = 0.9
#: Nodes of the power-law extension below the traced range: m_0 2^-k, k = 1..K, then 0.
EXTENSION_NODES = 24
#: Smallest hold-up difference, relative, counted in the speed of a jump between pieces.
PHASE_DM = 1e-3
#: Outflow samples per output interval of xt.csv.
OUTFLOW_PER_SNAPSHOT = 10


class TransientError(ValueError):
    """The simulation cannot go on (a hold-up outside every traced piece, a bad setting)."""


def _jit(func):
    # numba only when the project's kernels are wanted: the same source runs as Python otherwise
    if compiled.wanted():
        from numba import njit

        return njit(cache=True)(func)
    return func


# ---------------------------------------------------------------------------
# The flux law: pieces of traced curves, PCHIP on each
# ---------------------------------------------------------------------------

@dataclass
class FluxLaw:
    """ṁ*(m_T*) on pieces, as one set of node arrays.

    Piece k owns nodes ``first[k]..last[k]`` (ascending m_T*) and segments
    ``first[k]..last[k]-1`` (segment g joins nodes g and g+1).  Segments
    between two pieces are never used (``seg_piece == -1``).

    Attributes
    ----------
    M, Q, D : ndarray
        Node hold-ups m_T* [-], flow rates ṁ* [-] and slopes dṁ*/dm_T* [-]
        (long names :attr:`holdup`, :attr:`flow_rate`, :attr:`slopes`).
    seg_piece, seg_branch : ndarray of int
        Piece and branch (numbering of :mod:`chutecli.analysis.branches`) of
        each segment.
    seg_regime : list of str
        Flow regime of each segment (``extrapolated`` below the traced range).
    seg_stable : ndarray of bool
        dṁ*/dm_T* > 0 on the segment.
    seg_speed : ndarray
        Largest |dṁ*/dm_T*| of the interpolant on the segment [(g d)^½].
    first, last : ndarray of int
        Node range of each piece.
    theta_deg : float
        Inclination [deg] (nan for analytic laws).
    m_traced_min : float
        Smallest traced hold-up (below it: the power-law extension).
    """

    M: np.ndarray
    Q: np.ndarray
    D: np.ndarray
    seg_piece: np.ndarray
    seg_branch: np.ndarray
    seg_regime: list
    seg_stable: np.ndarray
    seg_speed: np.ndarray
    first: np.ndarray
    last: np.ndarray
    theta_deg: float = float("nan")
    m_traced_min: float = 0.0

    @property
    def holdup(self) -> np.ndarray:
        """m_T* at the nodes (the field :attr:`M`)."""
        return self.M

    @property
    def flow_rate(self) -> np.ndarray:
        """ṁ* at the nodes (the field :attr:`Q`)."""
        return self.Q

    @property
    def slopes(self) -> np.ndarray:
        """dṁ*/dm_T* at the nodes, the kinematic-wave speed [(g d)^½] (the field :attr:`D`)."""
        return self.D

    @property
    def n_pieces(self):
        return len(self.first)

    def piece_range(self, k):
        return float(self.M[self.first[k]]), float(self.M[self.last[k]])

    def flux(self, seg, m):
        """ṁ* of the states (segment, m_T*) (arrays or scalars)."""
        seg = np.asarray(seg, dtype=np.int64)
        m = np.asarray(m, dtype=float)
        return _hermite_array(self.M, self.Q, self.D, seg, m)

    def slope(self, seg, m):
        """dṁ*/dm_T* of the interpolant at the state (segment, m_T*) (scalars)."""
        g = int(seg)
        h = self.M[g + 1] - self.M[g]
        t = min(max((m - self.M[g]) / h, 0.0), 1.0)
        return float(((6 * t * t - 6 * t) * self.Q[g] + (3 * t * t - 4 * t + 1) * h * self.D[g]
                      + (-6 * t * t + 6 * t) * self.Q[g + 1] + (3 * t * t - 2 * t) * h * self.D[g + 1]) / h)

    def locate(self, piece, m):
        """Segment of piece ``piece`` holding hold-up m (clipped to the piece's range)."""
        a, b = self.first[piece], self.last[piece]
        g = int(np.searchsorted(self.M[a:b + 1], m, side="right")) - 1 + a
        return int(min(max(g, a), b - 1))

    def pieces_at(self, m):
        """Pieces whose range contains hold-up m."""
        return [k for k in range(self.n_pieces) if self.M[self.first[k]] <= m <= self.M[self.last[k]]]

    def states_with_flux(self, q, stable_only=True):
        """Every state (segment, m_T*) with ṁ* = q, on stable segments only by default."""
        out = []
        for g in range(len(self.M) - 1):
            if self.seg_piece[g] < 0 or (stable_only and not self.seg_stable[g]):
                continue
            q0, q1 = self.Q[g], self.Q[g + 1]
            if min(q0, q1) <= q <= max(q0, q1) and q0 != q1:
                out.append((g, _solve_on_segment(self, g, q)))
        # a state on a node shared by two segments of one piece counts once
        unique = []
        for g, m in out:
            if not any(self.seg_piece[g] == self.seg_piece[h] and abs(m - n) <= 1e-12 * (1 + abs(m))
                       for h, n in unique):
                unique.append((g, m))
        return unique


def _solve_on_segment(law, g, q):
    """m on segment g with ṁ*(m) = q (the segment is monotone: bisection to round-off)."""
    lo, hi = float(law.M[g]), float(law.M[g + 1])
    rising = law.Q[g + 1] > law.Q[g]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        above = float(law.flux(g, mid)) > q
        if above == rising:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def _hermite_array(M, Q, D, seg, m):
    h = M[seg + 1] - M[seg]
    t = np.clip((m - M[seg]) / h, 0.0, 1.0)
    return ((2 * t**3 - 3 * t**2 + 1) * Q[seg] + (t**3 - 2 * t**2 + t) * h * D[seg]
            + (-2 * t**3 + 3 * t**2) * Q[seg + 1] + (t**3 - t**2) * h * D[seg + 1])


def _segment_speed(M, Q, D, g):
    """max over the segment of |dṁ*/dm_T*| of the cubic Hermite (a quadratic in t: ends or vertex)."""
    h = M[g + 1] - M[g]
    a = (6 * Q[g] + 3 * h * D[g] - 6 * Q[g + 1] + 3 * h * D[g + 1]) / h
    b = (-6 * Q[g] - 4 * h * D[g] + 6 * Q[g + 1] - 2 * h * D[g + 1]) / h
    c = D[g]
    ts = [0.0, 1.0]
    if a != 0.0 and 0.0 < -b / (2 * a) < 1.0:
        ts.append(-b / (2 * a))
    return max(abs(a * t * t + b * t + c) for t in ts)


@dataclass
class PieceData:
    """One monotone-in-m_T* piece before assembly (ascending m_T*): node hold-ups ``m``, flow rates ``q``."""

    m: np.ndarray
    q: np.ndarray
    slopes: np.ndarray | None = None  # dṁ*/dm_T* at the nodes; None: PCHIP
    branch: np.ndarray | None = None  # per segment
    regime: list | None = None  # per segment

    @property
    def holdup(self) -> np.ndarray:
        """m_T* at the nodes (the field :attr:`m`)."""
        return self.m

    @property
    def flow_rate(self) -> np.ndarray:
        """ṁ* at the nodes (the field :attr:`q`)."""
        return self.q


def assemble(pieces, theta_deg=float("nan"), m_traced_min=0.0) -> FluxLaw:
    """A :class:`FluxLaw` from pieces with strictly increasing m_T*.

    With ``slopes`` given the Hermite interpolant uses them (exact for
    quadratic and cubic fluxes: the analytic tests); otherwise PCHIP slopes
    (Fritsch–Carlson: monotone on every segment, no new extrema).
    """
    from scipy.interpolate import PchipInterpolator

    M, Q, D, seg_piece, seg_branch, seg_regime, first, last = [], [], [], [], [], [], [], []
    for k, p in enumerate(pieces):
        m, q = np.asarray(p.m, float), np.asarray(p.q, float)
        if len(m) < 2 or np.any(np.diff(m) <= 0):
            raise ValueError(f"piece {k}: hold-ups must increase strictly and there must be two or more")
        d = np.asarray(p.slopes, float) if p.slopes is not None else PchipInterpolator(m, q)(m, 1)
        start = len(M)
        if start:  # the junction segment from the previous piece: never used
            seg_piece.append(-1)
            seg_branch.append(-1)
            seg_regime.append("")
        M += list(m)
        Q += list(q)
        D += list(d)
        first.append(start)
        last.append(len(M) - 1)
        n = len(m) - 1
        seg_piece += [k] * n
        seg_branch += list(p.branch) if p.branch is not None else [k] * n
        seg_regime += list(p.regime) if p.regime is not None else [""] * n
    M, Q, D = np.array(M), np.array(Q), np.array(D)
    seg_piece = np.array(seg_piece, dtype=np.int64)
    speeds = np.array([_segment_speed(M, Q, D, g) if seg_piece[g] >= 0 else 0.0 for g in range(len(M) - 1)])
    stable = np.array([seg_piece[g] >= 0 and Q[g + 1] > Q[g] for g in range(len(M) - 1)])
    return FluxLaw(M, Q, D, seg_piece, np.array(seg_branch, dtype=np.int64), seg_regime, stable, speeds,
                   np.array(first, dtype=np.int64), np.array(last, dtype=np.int64), float(theta_deg),
                   float(m_traced_min))


def law_from_curves(points, theta_deg, extend_to_zero=True) -> FluxLaw:
    """The flux law of one inclination from traced points (``InclinationResult.points`` rows).

    Each curve, ordered by arclength, is cut where m_T* turns back; a segment
    takes the branch and regime of its later point along the curve (the rows
    give a point shared by two branches to the earlier one).  Points closer
    than 1e-10 relative in m_T* to the previous one are dropped (the seed and
    the range boundary can coincide).
    """
    rows = [r for r in points if float(r["theta_deg"]) == float(theta_deg)]
    if not rows:
        raise TransientError(f"no traced states at θ = {theta_deg:g}°")
    pieces = []
    for c in sorted({int(r["curve"]) for r in rows}):
        cr = sorted((r for r in rows if int(r["curve"]) == c), key=lambda r: float(r["s"]))
        m = [float(cr[0]["m_T_star"])]
        q = [float(cr[0]["mdot_star"])]
        br, rg = [], []
        for r in cr[1:]:
            mi = float(r["m_T_star"])
            if abs(mi - m[-1]) <= 1e-10 * (1.0 + abs(mi)):
                continue
            m.append(mi)
            q.append(float(r["mdot_star"]))
            br.append(int(r["branch"]))
            rg.append(str(r["regime"]))
        m, q = np.array(m), np.array(q)
        if len(m) < 2:
            continue
        direction = np.sign(np.diff(m))
        start = 0
        for i in range(1, len(direction) + 1):
            if i == len(direction) or direction[i] != direction[start]:
                sl = slice(start, i + 1)
                pm, pq, pb, pr = m[sl], q[sl], br[start:i], rg[start:i]
                if direction[start] < 0:
                    pm, pq, pb, pr = pm[::-1], pq[::-1], pb[::-1], pr[::-1]
                pieces.append(PieceData(pm.copy(), pq.copy(), branch=np.array(pb), regime=list(pr)))
                start = i
    if not pieces:
        raise TransientError(f"the traced curves at θ = {theta_deg:g}° have fewer than two distinct hold-ups")
    m_min = min(p.m[0] for p in pieces)
    if extend_to_zero and m_min > 0:
        low = min(range(len(pieces)), key=lambda k: pieces[k].m[0])
        p = pieces[low]
        if p.q[0] > 0 and p.q[1] > p.q[0]:
            power = np.log(p.q[1] / p.q[0]) / np.log(p.m[1] / p.m[0])
            mk = p.m[0] * 2.0 ** -np.arange(EXTENSION_NODES, 0, -1)
            ext_m = np.concatenate([[0.0], mk])
            ext_q = np.concatenate([[0.0], p.q[0] * (mk / p.m[0]) ** power])
            pieces[low] = PieceData(np.concatenate([ext_m, p.m]), np.concatenate([ext_q, p.q]),
                                    branch=np.concatenate([[p.branch[0]] * len(ext_m), p.branch]),
                                    regime=[EXTRAPOLATED] * len(ext_m) + list(p.regime))
    return assemble(pieces, theta_deg, m_min)


# ---------------------------------------------------------------------------
# The compiled step loop
# ---------------------------------------------------------------------------

@_jit
def _hermite(M, Q, D, g, m):
    h = M[g + 1] - M[g]
    t = (m - M[g]) / h
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    t2 = t * t
    t3 = t2 * t
    return ((2 * t3 - 3 * t2 + 1) * Q[g] + (t3 - 2 * t2 + t) * h * D[g]
            + (-2 * t3 + 3 * t2) * Q[g + 1] + (t3 - t2) * h * D[g + 1])


@_jit
def _interface(M, Q, seg_piece, seg_speed, gl, ml, fl, gr, mr, fr):
    """(flux, largest wave speed) across one interface; see the module docstring.

    A jump between pieces at nearly one hold-up has an unbounded speed Δṁ*/Δm_T*;
    for the time step |Δm_T*| counts as at least PHASE_DM of the hold-up.
    """
    if seg_piece[gl] == seg_piece[gr]:
        a, b = (gl, gr) if gl <= gr else (gr, gl)
        speed = 0.0
        for g in range(a, b + 1):
            if seg_speed[g] > speed:
                speed = seg_speed[g]
        if ml <= mr:
            f = min(fl, fr)
            for j in range(gl + 1, gr + 1):
                if Q[j] < f:
                    f = Q[j]
        else:
            f = max(fl, fr)
            for j in range(gr + 1, gl + 1):
                if Q[j] > f:
                    f = Q[j]
        return f, speed
    speed = max(seg_speed[gl], seg_speed[gr])
    if mr != ml:
        s = (fr - fl) / (mr - ml)
        v = abs(fr - fl) / max(abs(mr - ml), PHASE_DM * 0.5 * (abs(ml) + abs(mr)) + 1e-300)
        if v > speed:
            speed = v
        return (fl if s >= 0.0 else fr), speed
    return fl, speed


@_jit
def _relocate(M, Q, D, seg_piece, seg_stable, first, last, g, m):
    """New segment of a cell with hold-up m that was on segment g (-1: no piece has m)."""
    k = seg_piece[g]
    a, b = first[k], last[k]
    tol = 1e-12 * (1.0 + abs(m))
    if M[a] - tol <= m <= M[b] + tol:
        while g > a and m < M[g]:
            g -= 1
        while g < b - 1 and m > M[g + 1]:
            g += 1
        return g
    q_end = Q[b] if m > M[b] else Q[a]
    best, best_stable, best_gap = -1, False, np.inf
    for h in range(len(M) - 1):
        if seg_piece[h] < 0 or seg_piece[h] == k or not (M[h] <= m <= M[h + 1]):
            continue
        gap = abs(_hermite(M, Q, D, h, m) - q_end)
        st = seg_stable[h]
        if best < 0 or (st and not best_stable) or (st == best_stable and gap < best_gap):
            best, best_stable, best_gap = h, st, gap
    return best


#: Time steps per compiled call at most (see :func:`run`: between calls Python sees Ctrl-C).
CHUNK_STEPS = 2000


@_jit
def _advance(m, seg, t, t_end, dx, feed, g_in, m_in, M, Q, D, seg_piece, seg_stable, seg_speed, first, last, cfl,
             max_steps, fluxes):
    """Step the cells from t to t_end.

    Returns (status, t reached, ∫F_in dt, ∫F_out dt, steps, bad cell); status 0
    done, 1 step limit, 2 a hold-up outside every piece (cell ``bad``).
    ``fluxes`` is work space of n + 1 interface fluxes.
    """
    n = len(m)
    int_in = 0.0
    int_out = 0.0
    steps = 0
    while t < t_end:
        if steps >= max_steps:
            return 1, t, int_in, int_out, steps, -1
        fr = _hermite(M, Q, D, seg[0], m[0])
        # the entering material's waves: as if a cell in the entry state stood upstream
        f, vmax = _interface(M, Q, seg_piece, seg_speed, g_in, m_in, feed, seg[0], m[0], fr)
        fluxes[0] = feed
        for i in range(n - 1):
            fl = fr
            gl = seg[i]
            gr = seg[i + 1]
            fr = _hermite(M, Q, D, gr, m[i + 1])
            if gl == gr:  # the common case, inline: both states on one monotone segment
                f = min(fl, fr) if m[i] <= m[i + 1] else max(fl, fr)
                v = seg_speed[gl]
            else:
                f, v = _interface(M, Q, seg_piece, seg_speed, gl, m[i], fl, gr, m[i + 1], fr)
            fluxes[i + 1] = f
            if v > vmax:
                vmax = v
        fluxes[n] = fr
        if seg_speed[seg[n - 1]] > vmax:
            vmax = seg_speed[seg[n - 1]]
        dt = t_end - t
        if vmax > 0.0 and cfl * dx / vmax < dt:
            dt = cfl * dx / vmax
        lam = dt / dx
        for i in range(n):
            mi = m[i] + lam * (fluxes[i] - fluxes[i + 1])
            m[i] = mi
            g = seg[i]
            if not (M[g] <= mi <= M[g + 1]):
                g = _relocate(M, Q, D, seg_piece, seg_stable, first, last, g, mi)
                if g < 0:
                    return 2, t, int_in, int_out, steps, i
                seg[i] = g
        int_in += dt * fluxes[0]
        int_out += dt * fluxes[n]
        steps += 1
        if t_end - (t + dt) <= 1e-13 * (1.0 + abs(t_end)):
            t = t_end
        else:
            t += dt
    return 0, t, int_in, int_out, steps, -1


# ---------------------------------------------------------------------------
# Settings, entry states, the run
# ---------------------------------------------------------------------------

def parse_feed(text):
    """``"0:5, 60:19, 200:12"`` → ((0, 5), (60, 19), (200, 12)); see :func:`chutecli.case.parse_feed_steps`."""
    from ..case import parse_feed_steps

    return parse_feed_steps(text)


def settings_from_case(case, length=None, duration=None, feed=None, entry=None, initial=None, cells=None,
                       output_interval=None):
    """Settings from the case's [transient] section, with command-line values first.

    SI spellings are converted with the case's d and g: x/d = x_m / d, t/(d/g)^½ = t_s / (d/g)^½.
    Defaults: length 2000 d, duration 10^4 (d/g)^½, 200 snapshots.  Raises
    ValueError naming the key when no feed is given.
    """
    tr = case.transient
    d_m = case.material.diameter_cm / 100.0
    tau_s = float(np.sqrt(case.material.diameter_cm / case.material.gravity_cm_s2))

    def pick(cli, plain, si, factor, default):
        if cli is not None:
            return float(cli)
        if plain is not None:
            return float(plain)
        if si is not None:
            return float(si) / factor
        return default

    length = pick(length, tr.length, tr.length_m, d_m, 2000.0)
    duration = pick(duration, tr.duration, tr.duration_s, tau_s, 1.0e4)
    every = pick(output_interval, tr.output_interval, tr.output_interval_s, tau_s, duration / 200.0)
    text = feed if feed is not None else tr.feed
    if text is None:
        raise ValueError("no feed: give --feed 'TIME:FEED, ...' or [transient] feed in the case file")
    return Settings(length=length, duration=duration, feed=parse_feed(text), entry=entry or tr.entry,
                    initial=initial or tr.initial, cells=int(cells if cells is not None else tr.cells),
                    output_interval=every)


@dataclass(frozen=True)
class Settings:
    """A transient run.

    Attributes
    ----------
    length : float
        Chute length [d].
    duration : float
        Simulated time [√(d/g)].
    feed : tuple of (float, float)
        (time [√(d/g)], ṁ* [-]) steps; the first at time 0.
    entry : str
        'dense' or 'loose'.
    initial : str
        'empty' or 'steady'.
    cells : int
        Finite-volume cells.
    output_interval : float
        Time between rows of xt.csv [√(d/g)]; outflow.csv every tenth of it.
    """

    length: float = 2000.0
    duration: float = 10000.0
    feed: tuple = ((0.0, 5.0),)
    entry: str = "dense"
    initial: str = "empty"
    cells: int = 1000
    output_interval: float = 50.0

    def feed_at(self, t):
        q = self.feed[0][1]
        for tk, qk in self.feed:
            if t >= tk:
                q = qk
        return q


@dataclass
class EntryState:
    """The state the entry imposes for one feed."""

    time: float
    feed: float
    seg: int
    m_T_star: float
    mdot_star: float
    branch: int
    note: str = ""  # why the state does not carry the feed exactly


def entry_state(law: FluxLaw, feed, entry, time=0.0) -> EntryState:
    """Dense: the highest-hold-up stable state with ṁ* = feed; loose: the lowest.

    If no stable state carries the feed, the stable state whose ṁ* is nearest
    (a node) is used, and ``note`` says so.
    """
    if entry not in ENTRY_CONDITIONS:
        raise TransientError(f"entry must be one of {', '.join(ENTRY_CONDITIONS)}; got {entry!r}")
    states = law.states_with_flux(feed)
    note = ""
    if not states:
        nodes = [(abs(law.Q[j] - feed), g, j) for g in range(len(law.M) - 1) if law.seg_stable[g]
                 for j in (g, g + 1)]
        _, g, j = min(nodes)
        states = [(g, float(law.M[j]))]
        note = (f"no stable state carries ṁ* = {feed:g} at t = {time:g}; the entry uses the nearest, "
                f"ṁ* = {law.Q[j]:.6g} (m_T* = {law.M[j]:.6g})")
    g, m = (max if entry == "dense" else min)(states, key=lambda s: s[1])
    return EntryState(time, float(feed), int(g), float(m), float(law.flux(g, m)), int(law.seg_branch[g]), note)


@dataclass
class Result:
    """A transient run: snapshots, outflow, fronts and the balance.

    Attributes
    ----------
    x : ndarray
        Cell centres [d] (also :attr:`x_over_d`).
    t : ndarray
        Snapshot times [√(d/g)] (also :attr:`time`).
    m, seg : ndarray (snapshots × cells)
        Hold-up m_T* (also :attr:`holdup`) and segment of each cell.
    outflow : dict of ndarray
        ``t, mdot_in, mdot_out, holdup_total``: fluxes averaged over the
        interval ending at t (instantaneous in the first row), ∫ m_T* dx [d].
    fronts : list of dict
        Discontinuities found in each snapshot (:func:`find_fronts`).
    entries : list of EntryState
    steps : int
    mass_error : float
        |M(end) − M(0) − ∫(F_in − F_out) dt| / max(M, ∫F_in dt) [-].
    """

    law: FluxLaw
    settings: Settings
    x: np.ndarray
    t: np.ndarray
    m: np.ndarray
    seg: np.ndarray
    outflow: dict
    fronts: list
    entries: list
    steps: int
    mass_error: float
    seconds: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def x_over_d(self) -> np.ndarray:
        """x/d, the cell centres down the chute (the field :attr:`x`)."""
        return self.x

    @property
    def time(self) -> np.ndarray:
        """t/(d/g)^½, the snapshot times (the field :attr:`t`)."""
        return self.t

    @property
    def holdup(self) -> np.ndarray:
        """m_T* of each cell, snapshots × cells (the field :attr:`m`)."""
        return self.m

    @property
    def dx(self):
        return self.settings.length / self.settings.cells

    def mdot(self, k):
        return self.law.flux(self.seg[k], self.m[k])

    def branch(self, k):
        return self.law.seg_branch[self.seg[k]]

    def regime(self, k=slice(None)):
        """Regime of each cell's state (snapshot k, or all): the segment's, 'empty' at m_T* = 0."""
        names = np.asarray(self.law.seg_regime, dtype=object)[self.seg[k]]
        return np.where(self.m[k] <= 0.0, "empty", names)

    def final_state(self, rel=1e-3):
        """The uniform final state {m_T_star, mdot_star, branch} or None if the chute is not uniform."""
        m, q, b = self.m[-1], self.mdot(-1), self.branch(-1)
        if np.all(b == b[0]) and np.ptp(m) <= rel * max(abs(m).max(), 1e-300):
            return {"m_T_star": float(m.mean()), "mdot_star": float(q.mean()), "branch": int(b[0])}
        return None

    def steady_at_end(self, rel=1e-4):
        """Outflow equals the last feed and nothing changed over the last output interval."""
        feed = self.settings.feed_at(self.t[-1])
        out_ok = abs(self.outflow["mdot_out"][-1] - feed) <= rel * max(feed, 1e-12)
        still = len(self.t) < 2 or np.max(np.abs(self.m[-1] - self.m[-2])) <= rel * max(np.abs(self.m[-1]).max(),
                                                                                          1e-12)
        return bool(out_ok and still)


def _initial(law, settings, first_entry):
    n = settings.cells
    if settings.initial == "steady":
        return np.full(n, first_entry.m_T_star), np.full(n, first_entry.seg, dtype=np.int64)
    if settings.initial == "empty":
        pieces = law.pieces_at(0.0)
        if not pieces:
            raise TransientError("an empty chute needs a flux law down to m_T* = 0 (no piece reaches it)")
        return np.zeros(n), np.full(n, law.locate(pieces[0], 0.0), dtype=np.int64)
    raise TransientError(f"initial must be one of {', '.join(INITIAL_CONDITIONS)}; got {settings.initial!r}")


def simulate(law: FluxLaw, settings: Settings, initial=None, progress=None, max_steps=50_000_000) -> Result:
    """Run the kinematic-wave model of the chute (see the module docstring).

    Parameters
    ----------
    law : FluxLaw
    settings : Settings
    initial : (ndarray, ndarray), optional
        Hold-up m_T* and piece of every cell, instead of ``settings.initial``.
    progress : callable(float), optional
        Called with the time reached [√(d/g)] after each outflow sample.
    max_steps : int
        Safety limit on the number of time steps.

    Raises
    ------
    TransientError
        A hold-up outside every piece of the law, or the step limit.
    """
    import time as _time

    t0 = _time.perf_counter()
    n = int(settings.cells)
    dx = settings.length / n
    x = (np.arange(n) + 0.5) * dx
    entries = {tk: entry_state(law, qk, settings.entry, tk) for tk, qk in settings.feed}
    if initial is None:
        m, seg = _initial(law, settings, entries[settings.feed[0][0]])
    else:
        m = np.array(initial[0], float)
        seg = np.array([law.locate(int(k), mi) for mi, k in zip(m, initial[1])], dtype=np.int64)
    m = m.copy()
    seg = seg.copy()

    dt_out = settings.output_interval / OUTFLOW_PER_SNAPSHOT
    n_out = int(np.floor(settings.duration / dt_out + 1e-9))
    sample_times = [k * dt_out for k in range(1, n_out + 1)]
    if not sample_times or sample_times[-1] < settings.duration * (1 - 1e-12):
        sample_times.append(settings.duration)
    changes = [tk for tk, _ in settings.feed if 0.0 < tk < settings.duration]
    stops = sorted(set(sample_times) | set(changes))
    samples = set(sample_times)

    def holdup():
        return float(np.sum(m) * dx)

    def instant_flux():
        return entries[settings.feed[0][0]].mdot_star, float(law.flux(seg[-1], m[-1]))

    t = 0.0
    snaps_t, snaps_m, snaps_g = [0.0], [m.copy()], [seg.copy()]
    fin, fout = instant_flux()
    out = {"t": [0.0], "mdot_in": [fin], "mdot_out": [fout], "holdup_total": [holdup()]}
    total_in = total_out = 0.0
    steps = 0
    mass0 = holdup()
    work = np.empty(n + 1)
    acc_in = acc_out = 0.0
    t_last_sample = 0.0
    snap_every = OUTFLOW_PER_SNAPSHOT
    k_sample = 0
    for stop in stops:
        e = entries[max(tk for tk in entries if tk <= t + 1e-12 * (1 + t))]
        while True:
            # a compiled call cannot be interrupted: return to Python every CHUNK_STEPS steps so that
            # Ctrl-C stops a run with many cells or long sample intervals at once
            cap = min(CHUNK_STEPS, max_steps - steps)
            status, t_new, a_in, a_out, k, bad = _advance(m, seg, t, stop, dx, e.mdot_star, e.seg, e.m_T_star,
                                                          law.M, law.Q, law.D,
                                                          law.seg_piece, law.seg_stable, law.seg_speed,
                                                          law.first, law.last, CFL, cap, work)
            steps += k
            acc_in += a_in
            acc_out += a_out
            total_in += a_in
            total_out += a_out
            if status != 1 or steps >= max_steps:
                break
            t = t_new
        if status == 2:
            lo = min(law.M[law.first]), max(law.M[law.last])
            raise TransientError(f"at t = {t_new:.6g} the hold-up of the cell at x = {x[bad]:.6g} d, "
                                 f"m_T* = {m[bad]:.6g}, lies on no traced piece (traced m_T* {lo[0]:.4g}–"
                                 f"{lo[1]:.4g}): trace a wider H/d range")
        if status == 1:
            raise TransientError(f"more than {max_steps} time steps by t = {t_new:.6g}")
        t = stop
        if stop in samples:
            span = t - t_last_sample
            out["t"].append(t)
            out["mdot_in"].append(acc_in / span)
            out["mdot_out"].append(acc_out / span)
            out["holdup_total"].append(holdup())
            acc_in = acc_out = 0.0
            t_last_sample = t
            k_sample += 1
            if k_sample % snap_every == 0 or stop == stops[-1]:
                snaps_t.append(t)
                snaps_m.append(m.copy())
                snaps_g.append(seg.copy())
            if progress:
                progress(t)
    mass1 = holdup()
    scale = max(mass0, mass1, total_in, 1e-300)
    mass_error = abs(mass1 - mass0 - (total_in - total_out)) / scale
    result = Result(law, settings, x, np.array(snaps_t), np.array(snaps_m), np.array(snaps_g),
                    {k: np.array(v) for k, v in out.items()}, [], list(entries.values()), steps, mass_error)
    result.fronts = track_fronts(result)
    result.notes = [e.note for e in result.entries if e.note]
    result.seconds = _time.perf_counter() - t0
    return result


# ---------------------------------------------------------------------------
# Fronts
# ---------------------------------------------------------------------------

#: A front: a change of hold-up or of flow rate of at least FRONT_JUMP of the
#: largest in the chute (a jump between pieces can change ṁ* much more than
#: m_T*), completed within FRONT_WIDTH cells, across which the
#: characteristics converge (dṁ*/dm_T* upstream ≥ downstream: a shock, not a
#: fan, which the convergence test excludes).  Godunov's scheme keeps a shock
#: within a few cells, but within 20 or more where the characteristic speeds
#: either side differ little (15°, 0.99 against 0.72 across a shock of speed 0.86).
FRONT_JUMP = 0.05
FRONT_WIDTH = 32
FRONT_REACH = 4


def find_fronts(law, x, m, seg):
    """Discontinuities in one snapshot: list of dicts (x, states either side, Rankine–Hugoniot speed)."""
    n = len(m)
    top = float(np.max(np.abs(m))) if n else 0.0
    if n < 3 or top <= 0:
        return []
    q = law.flux(seg, m)
    top_q = float(np.max(np.abs(q)))
    dm = np.diff(m)
    small = 0.1 * FRONT_JUMP * top  # interfaces that take part in a front
    fronts = []
    i = 0
    while i < n - 1:
        if abs(dm[i]) <= small:
            i += 1
            continue
        sign = np.sign(dm[i])
        j = i
        while j + 1 < n - 1 and np.sign(dm[j + 1]) == sign and abs(dm[j + 1]) > small:
            j += 1
        # the states either side: FRONT_REACH cells beyond the transition, out of a weak shock's tails
        a, b = max(i - FRONT_REACH, 0), min(j + 1 + FRONT_REACH, n - 1)
        converging = law.slope(seg[a], m[a]) >= law.slope(seg[b], m[b]) - 1e-9 * (1.0 + abs(q[a]))
        big = abs(m[b] - m[a]) >= FRONT_JUMP * top or abs(q[b] - q[a]) >= FRONT_JUMP * top_q
        if (j - i + 1) <= FRONT_WIDTH and big and converging:
            mid = 0.5 * (m[a] + m[b])
            xs = x[a]
            for c in range(a, b):
                if (m[c] - mid) * (m[c + 1] - mid) <= 0 and m[c + 1] != m[c]:
                    xs = x[c] + (x[c + 1] - x[c]) * (mid - m[c]) / (m[c + 1] - m[c])
                    break
            fronts.append({"x": float(xs), "m_T_star_left": float(m[a]), "mdot_star_left": float(q[a]),
                           "branch_left": int(law.seg_branch[seg[a]]), "m_T_star_right": float(m[b]),
                           "mdot_star_right": float(q[b]), "branch_right": int(law.seg_branch[seg[b]]),
                           "speed_rh": float((q[b] - q[a]) / (m[b] - m[a]))})
        i = j + 1
    return fronts


#: A front missing from up to this many snapshots in a row (its profile briefly
#: wider than FRONT_WIDTH, or a state either side briefly not on a plateau) keeps its id.
FRONT_GAP = 3


def track_fronts(result: Result):
    """Fronts of every snapshot, linked in time: each with an id and its measured speed.

    A front continues one seen in the last FRONT_GAP snapshots, with the same
    sign of jump, whose Rankine–Hugoniot prediction x + s Δt lands within 3
    cells plus a quarter of the predicted travel; its measured speed is then
    Δx/Δt since it was last seen (nan for a new front).
    """
    rows, active, next_id = [], {}, 0
    dx = result.dx
    for k, t in enumerate(result.t):
        current = []
        for f in find_fronts(result.law, result.x, result.m[k], result.seg[k]):
            f = {"t": float(t), "front": -1, **f, "speed": float("nan")}
            sign = np.sign(f["m_T_star_right"] - f["m_T_star_left"])
            best = None
            for fid, (kp, p) in active.items():
                if any(c["front"] == fid for c in current):
                    continue
                dt = t - p["t"]
                gap = abs(f["x"] - (p["x"] + p["speed_rh"] * dt))
                if (gap <= 3 * dx + 0.25 * abs(p["speed_rh"]) * dt
                        and sign == np.sign(p["m_T_star_right"] - p["m_T_star_left"])
                        and (best is None or gap < best[0])):
                    best = (gap, fid, p)
            if best is not None:
                f["front"] = best[1]
                f["speed"] = (f["x"] - best[2]["x"]) / (t - best[2]["t"])
            else:
                f["front"] = next_id
                next_id += 1
            current.append(f)
        for f in current:
            active[f["front"]] = (k, f)
        active = {fid: v for fid, v in active.items() if k - v[0] <= FRONT_GAP}
        rows += current
    return rows


def front_summary(fronts):
    """Per front id: where and when it was first and last seen, its mean speed [(g d)^½], the states
    either side at the middle of its life and its median Rankine–Hugoniot speed."""
    out = []
    for fid in sorted({f["front"] for f in fronts}):
        seen = [f for f in fronts if f["front"] == fid]
        a, b = seen[0], seen[-1]
        speed = (b["x"] - a["x"]) / (b["t"] - a["t"]) if b["t"] > a["t"] else float("nan")
        mid = seen[len(seen) // 2]  # the states either side once the front has formed, not as it forms
        out.append({"front": fid, "t_first": a["t"], "x_first": a["x"], "t_last": b["t"], "x_last": b["x"],
                    "mean_speed": speed, "direction": "down the chute" if speed > 0 else
                    ("up the chute" if speed < 0 else "stationary"),
                    "m_T_star_left": mid["m_T_star_left"], "mdot_star_left": mid["mdot_star_left"],
                    "branch_left": mid["branch_left"], "m_T_star_right": mid["m_T_star_right"],
                    "mdot_star_right": mid["mdot_star_right"], "branch_right": mid["branch_right"],
                    "speed_rh": float(np.median([f["speed_rh"] for f in seen])), "snapshots": len(seen)})
    return out
