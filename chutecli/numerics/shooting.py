"""Shooting from the free surface: every solution at one depth from one scalar.

For a fixed A = H/d the surface temperature T*(1) determines everything at
Y = 1: ν(1) from (3.11) with (3.7), Σ(1) = (π/6)(ν(1)/ν0)^{2/3}, and zero flux
(3.6).  Integrating (3.3), (3.11), (3.12) downwards to Y = 0 gives ν, T*, F and
the velocity *relative* to the surface; the slip condition (3.13) then fixes
the absolute velocity, and the base energy condition (3.5) is the one equation
left.  Its residual as a function of ln T*(1) is continuous, so a scan over
ln T*(1) brackets every solution at this depth.  This is used to seed the
banded Newton solver and, in tests, as an independent second solver.

State integrated: y = (z, ln T*, G, u*_rel) with z = ln(ν/(ν0−ν)) and
G = F/T*^{3/2}.  Σ = f1 T* + N_f* is explicit, and the pair (Σ′ = −Aν, definition
of F) is a 2×2 linear system for (z′, (ln T*)′) — no root-finding per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import equations as eq
from ..model.free_surface import condition
from ..model.parameters import FlowParameters
from . import compiled

#: Default range of ln T*(1) scanned for solutions.  Below about −60 the
#: surface is so cold that the layer is locked to within round-off of the
#: base; above +12 the layer is a dilute cloud far outside the paper's range.
LN_T_TOP_RANGE = (-60.0, 12.0)


def _derivatives(y, prm: FlowParameters, smoothing=0.0):
    """dy/dY for y = (z, lnT, G, u) stacked along axis 0 (:func:`~chutecli.model.equations.profile_derivatives`).

    ``prm.A`` may be an array with one depth per trajectory (a batch of
    scans at several depths).
    """
    return np.stack(eq.profile_derivatives(y[0], y[1], y[2], prm, smoothing))


def surface_state(ln_T_top, prm: FlowParameters):
    """(z, ln T*, G, u_rel) at Y = 1 for given ln T*(1), from the free-surface condition.

    ``condition(prm).surface_values``; e.g. force balance: ν(1) from (3.11)
    with (3.7), zero flux (3.6); asymptotic: ν(1) = ν⁰ and the asymptote's
    temperature gradient.
    """
    ln_T_top = np.asarray(ln_T_top, float)
    surface = condition(prm)
    if compiled.enabled() and surface.compiled:
        # the kernels' built-in condition (force balance), compiled: its vectorised root-finding is a third
        # of a cold solve
        from .compiled.scan import depthless_parameters, surface_volume_fractions

        T = np.ascontiguousarray(np.exp(ln_T_top), dtype=float).reshape(-1)
        nu1 = surface_volume_fractions(T, depthless_parameters(prm)).reshape(ln_T_top.shape)
        G1 = np.zeros_like(nu1)
    else:
        nu1, G1 = surface.surface_values(np.exp(ln_T_top), prm)
    z1 = eq.logit_from_volume_fraction(nu1, prm.nu0)
    return np.stack([z1, ln_T_top, G1, np.zeros_like(ln_T_top)])


def base_mismatch(y0, prm: FlowParameters, smoothing=0.0):
    """Residual of the base energy condition (3.5) given the state at Y = 0.

    Returns (residual / A², slip velocity u*(0)).
    """
    z, lnT, G, _ = y0
    nu = eq.volume_fraction_from_logit(z, prm.nu0)
    T = np.exp(lnT)
    slip_velocity = eq.slip_velocity(nu, T, prm, smoothing)
    g_base = eq.base_scaled_energy_flux(nu, T, slip_velocity, prm)
    return (G - g_base) / prm.A**2, slip_velocity


#: First RK4 step below Y = 1 under a condition with a thin top layer (the asymptotic surface).
FIRST_STEP = 1e-15


def scan_heights(prm: FlowParameters, n_steps=400):
    """Heights Y of the fixed RK4 steps, from Y = 1 down to Y = 0.

    Uniform, except under a condition with a thin top layer
    (:attr:`~chutecli.model.free_surface.FreeSurface.thin_top_layer`).  Under
    the asymptotic free surface a cold top makes ν rise from ν⁰ to near
    packing within ΔY ~ (T∞*/A) ln(ν0/ν⁰), which can be 1e-10 of the depth
    for a thick, cold block: the steps then start at FIRST_STEP below the
    matching height and grow geometrically (×1.1) to 1/n_steps.
    """
    h = 1.0 / n_steps
    if not condition(prm).thin_top_layer:
        return 1.0 - np.arange(n_steps + 1) * h
    k = int(np.ceil(np.log(h / FIRST_STEP) / np.log(1.1)))
    graded = FIRST_STEP * 1.1 ** np.arange(k)
    depth = np.cumsum(graded)
    rest = int(np.ceil((1.0 - depth[-1]) / h))
    steps = np.concatenate([graded, np.full(rest, (1.0 - depth[-1]) / rest)])
    return 1.0 - np.concatenate([[0.0], np.cumsum(steps)])


def scan(prm: FlowParameters, ln_T_top, n_steps=400, smoothing=0.0, return_paths=False):
    """Shoot from many surface temperatures at once (vectorised RK4).

    The RK4 loop runs in the compiled kernel :func:`.compiled.scan.rk4_scan`
    when :func:`.compiled.enabled`, else in numpy below (same arithmetic).

    Parameters
    ----------
    ln_T_top : array_like
        Values of ln T*(1) [dimensionless].
    n_steps : int
        Fixed RK4 steps from Y = 1 to Y = 0 (see :func:`scan_heights`).
    return_paths : bool
        Also return the states at every step.

    Returns
    -------
    mismatch : ndarray
        Residual of (3.5) over A² for each ln T*(1); NaN where the integration
        left the physical range (T* or ν over/underflowing).
    paths : ndarray, shape (steps + 1, 4, len(ln_T_top)), if ``return_paths``
        (z, ln T*, G, u*_rel) at the heights :func:`scan_heights`.
    """
    y = surface_state(ln_T_top, prm)
    if compiled.enabled():
        return _compiled_scan_from(y, prm, n_steps, smoothing, return_paths)
    heights = scan_heights(prm, n_steps)
    paths = [y] if return_paths else None
    with np.errstate(all="ignore"):
        for h in np.diff(heights):
            k1 = _derivatives(y, prm, smoothing)
            k2 = _derivatives(y + 0.5 * h * k1, prm, smoothing)
            k3 = _derivatives(y + 0.5 * h * k2, prm, smoothing)
            k4 = _derivatives(y + h * k3, prm, smoothing)
            y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            bad = ~np.isfinite(y).all(axis=0) | (np.abs(y[0]) > 50.0) | (np.abs(y[1]) > 300.0)
            y[:, bad] = np.nan
            if return_paths:
                paths.append(y)
        mismatch, _ = base_mismatch(y, prm, smoothing)
    mismatch = np.where(np.isfinite(mismatch), mismatch, np.nan)
    if return_paths:
        return mismatch, np.array(paths)
    return mismatch


def _compiled_scan_from(y, prm, n_steps, smoothing, return_paths):
    """The compiled RK4 loop from surface states ``y`` (4, …); returns as :func:`scan`."""
    from .compiled.scan import integrate

    y, paths = integrate(y, prm, scan_heights(prm, n_steps), smoothing, return_paths)
    with np.errstate(all="ignore"):
        mismatch, _ = base_mismatch(y, prm, smoothing)
    mismatch = np.where(np.isfinite(mismatch), mismatch, np.nan)
    return (mismatch, paths) if return_paths else mismatch


def bracket_paths(prm: FlowParameters, ln_T_top, mismatch, paths, smoothing=0.0, n_steps=400):
    """Approximate solutions from the scan: one per sign change of the mismatch.

    Between the two bracketing surface temperatures the paths are blended
    with the secant weight.  ``paths`` maps the index of each bracketing
    surface temperature to its path, shape (steps + 1, 4), as
    :func:`refined_scan` returns it (a full array of :func:`scan`, indexed
    ``paths[:, :, i]``, is accepted too).  Returns a list of
    (ln T*(1), profile) where ``profile(Y)`` gives (z, ln T*, G, u*) at
    heights Y, u* made absolute by the slip condition (3.13).  ``n_steps``
    must be the scan's (the heights follow from it, :func:`scan_heights`).
    """
    Y_path = scan_heights(prm, n_steps)[::-1]
    column = paths.__getitem__ if isinstance(paths, dict) else (lambda i: paths[:, :, i])
    out = []
    for i, j in bracket_roots(ln_T_top, mismatch):
        p_i, p_j = column(i), column(j)
        if p_i.shape[0] != Y_path.size:
            raise ValueError("paths do not match the scan heights: pass the scan's n_steps")
        w = mismatch[i] / (mismatch[i] - mismatch[j])
        path = ((1.0 - w) * p_i + w * p_j)[::-1]
        s = (1.0 - w) * ln_T_top[i] + w * ln_T_top[j]
        _, slip_velocity = base_mismatch(path[0], prm, smoothing)

        def profile(Y, path=path, slip_velocity=float(slip_velocity)):
            z, lnT, G, u_rel = (np.interp(Y, Y_path, path[:, k]) for k in range(4))
            return z, lnT, G, u_rel - path[0, 3] + slip_velocity

        out.append((float(s), profile))
    return out


def bracket_profiles(prm: FlowParameters, ln_T_top, mismatch, paths, Y, smoothing=0.0, n_steps=400):
    """:func:`bracket_paths` evaluated at heights Y: a list of (ln T*(1), z, ln T*, G, u*)."""
    return [(s, *profile(Y)) for s, profile in bracket_paths(prm, ln_T_top, mismatch, paths, smoothing, n_steps)]


def refined_scan(prm: FlowParameters, ln_T_top, n_steps=400, smoothing=0.0, levels=3, points=9, crowded=True):
    """:func:`scan`, then rescan finely wherever a root may hide in a gap.

    Some surface temperatures have no trajectory down to the base (T* falls
    to zero on the way: the layer would freeze), so the mismatch is NaN
    there.  When finite values of opposite sign flank such a gap, a root can
    sit inside it next to the NaN points; the gap is rescanned with
    ``points`` values, up to ``levels`` times.  With ``crowded``, the scan
    is then refined where roots crowd closer than its spacing: around bends
    of ln|mismatch| (:func:`_refine_bends`) and geometrically towards each
    edge of a NaN region (:func:`_refine_edges`).

    Returns (ln_T_top, mismatch, paths), sorted by ln T*(1), where ``paths``
    holds only the paths :func:`bracket_paths` uses: {index: (steps + 1, 4)
    array} for each surface temperature next to a sign change.
    """
    grid = np.asarray(ln_T_top, float)
    every = _keep_every_path(prm, grid.size, n_steps)
    mismatch, kept = _scan_keeping(prm, grid, n_steps, smoothing, every)
    grid, mismatch, kept = _refine_gaps(prm, grid, mismatch, kept, n_steps, smoothing, levels, points, every)
    if crowded:
        grid, mismatch, kept = _refine_bends(prm, grid, mismatch, kept, n_steps, smoothing, every)
        grid, mismatch, kept = _refine_edges(prm, grid, mismatch, kept, n_steps, smoothing, every)
    return grid, mismatch, _bracket_columns(prm, grid, mismatch, kept, n_steps, smoothing)


# A scan keeping every path holds (steps + 1) × 4 × M numbers (19 MB for the
# batched seed scan of a sweep) to use a handful of them.  With the compiled
# kernel a large scan keeps only the surface states (4 × M) and integrates the
# few bracketing trajectories again from them: the trajectories are
# independent, so that gives the same paths bit for bit, for ~0.2 ms per
# trajectory.  A small scan (one depth: 1.9 MB) keeps its paths, which is
# cheaper than integrating again; so does the numpy loop, whose cost per step
# is the same for 4 trajectories as for 1450.

#: Largest path array a compiled scan keeps instead of integrating the bracketing trajectories again.
PATHS_BYTES_MAX = 4 * 2**20


def _keep_every_path(prm, n_trajectories, n_steps):
    if not compiled.enabled():
        return True
    return n_trajectories * scan_heights(prm, n_steps).size * 4 * 8 <= PATHS_BYTES_MAX


def _scan_keeping(prm, ln_T_top, n_steps, smoothing, every):
    """(mismatch, kept), kept = every path if ``every``, else the surface states; last axis = ln_T_top."""
    if every:
        return scan(prm, ln_T_top, n_steps, smoothing, return_paths=True)
    y0 = surface_state(ln_T_top, prm)
    return _compiled_scan_from(y0, prm, n_steps, smoothing, False), y0


def _bracket_columns(prm, ln_T_top, mismatch, kept, n_steps, smoothing):
    """{i: path (steps + 1, 4)} for each ln T*(1) next to a sign change of the mismatch."""
    cols = sorted({k for pair in bracket_roots(ln_T_top, mismatch) for k in pair})
    if not cols:
        return {}
    if kept.ndim == 3:  # the paths themselves (copied, so the full array can be freed)
        return {c: kept[:, :, c].copy() for c in cols}
    _, p = _compiled_scan_from(kept[:, cols], prm, n_steps, smoothing, True)
    return {c: p[:, :, k] for k, c in enumerate(cols)}


def _refine_gaps(prm, grid, mismatch, kept, n_steps, smoothing, levels, points, every):
    for _ in range(levels):
        finite = np.isfinite(mismatch)
        idx = np.nonzero(finite)[0]
        new = []
        for a, b in zip(idx[:-1], idx[1:]):
            if b > a + 1 and mismatch[a] * mismatch[b] < 0:
                new.append(np.linspace(grid[a], grid[b], points + 2)[1:-1])
        if not new:
            break
        extra = np.concatenate(new)
        m2, k2 = _scan_keeping(prm, extra, n_steps, smoothing, every)
        grid = np.concatenate([grid, extra])
        mismatch = np.concatenate([mismatch, m2])
        kept = np.concatenate([kept, k2], axis=-1)
        order = np.argsort(grid)
        grid, mismatch, kept = grid[order], mismatch[order], kept[..., order]
    return grid, mismatch, kept


# Two roots closer than the scan spacing give no sign change, but they
# leave a mark: between them the mismatch dips through zero, so ln|mismatch|,
# nearly linear in ln T*(1) elsewhere (the mismatch grows or decays
# exponentially with the surface temperature), bends sharply next to them.
# Rough 19°, p_k = 0, H/d = 60: roots at −0.9011 and −0.8974, between scan
# points −1 and −0.5, where ln|mismatch| changes slope by 3 per spacing.

#: Change of slope of ln|mismatch| across a scan point, times the spacing,
#: above which the two intervals next to it are rescanned.  A straight
#: exponential gives 0; a root pair hidden in an interval of the default scan
#: gives ~3.  1 rescans 8–48 intervals' worth of trajectories in the cases
#: tried (smooth 15°–16°, rough 18°–20°, H/d 10–60).
BEND_TOL = 1.0
#: Rescans of the bends, each splitting the flagged intervals into BEND_SPLIT.
BEND_LEVELS = 6
BEND_SPLIT = 5
#: Intervals narrower than this in ln T*(1) are not split again.
BEND_MIN_SPACING = 1e-9


def _bends(grid, mismatch):
    """Indices i of the intervals (i, i+1) next to a bend of ln|mismatch| (see BEND_TOL).

    Points next to a sign change are skipped: ln|mismatch| bends there
    anyway, and that root is bracketed already.
    """
    m = mismatch
    s = np.where(np.isfinite(m), np.sign(m), 0.0)
    with np.errstate(all="ignore"):
        L = np.log(np.abs(m))
    h = np.diff(grid)
    slope = np.diff(L) / h
    out = set()
    for i in range(1, grid.size - 1):
        lo, hi = max(i - 2, 0), min(i + 2, grid.size - 1)
        if s[i] == 0.0 or np.any(s[lo:hi + 1] != s[i]):
            continue
        if abs(slope[i] - slope[i - 1]) * max(h[i - 1], h[i]) > BEND_TOL:
            out.update(k for k in (i - 1, i) if h[k] > BEND_MIN_SPACING)
    return sorted(out)


def _refine_bends(prm, grid, mismatch, kept, n_steps, smoothing, every):
    """Rescan finely around bends of ln|mismatch|, where roots may hide in pairs."""
    for _ in range(BEND_LEVELS):
        idx = _bends(grid, mismatch)
        if not idx:
            break
        extra = np.concatenate([np.linspace(grid[i], grid[i + 1], BEND_SPLIT + 1)[1:-1] for i in idx])
        m2, k2 = _scan_keeping(prm, extra, n_steps, smoothing, every)
        grid = np.concatenate([grid, extra])
        mismatch = np.concatenate([mismatch, m2])
        kept = np.concatenate([kept, k2], axis=-1)
        order = np.argsort(grid, kind="stable")
        grid, mismatch, kept = grid[order], mismatch[order], kept[..., order]
    return grid, mismatch, kept


# Roots crowd at the edge of a region with no trajectory.  Under a thick
# locked block the surface layer hardly feels the base: the surface
# temperatures of states with blocks of different thickness differ by
# amounts that shrink exponentially with the thickness (rough 19°, H/d = 60:
# 3.8e-3, 3.8e-5, 2.8e-8, 8.9e-11 from the edge), and just beyond them the
# trajectory runs away (NaN).  A grid uniform in ln T*(1) cannot separate
# them; a grid geometric in the distance to the edge, the scan variable in
# which these states are evenly spread (the distance is ~ e^(-κ × block
# thickness)), can.

#: Closest relative distance to an edge the edge scan resolves (well above
#: the 1e-16 at which ln T*(1) itself stops being resolved).
EDGE_TOL = 1e-12
#: Points per decade of distance from an edge: the observed roots are one to
#: three decades apart, and eight per decade separate roots whose distances
#: differ by a factor 1.33 or more.
EDGE_POINTS_PER_DECADE = 8
#: Points per round of the search for an edge (each round shrinks it 16-fold).
EDGE_SECTIONS = 15


def _locate_edges(prm, a, b, finite_at_a, n_steps, smoothing):
    """Edges between finite and NaN mismatch: every bracket [a, b] shrunk to EDGE_TOL, all at once.

    Returns the last surface temperature on the finite side of each edge.
    """
    a, b = a.astype(float).copy(), b.astype(float).copy()
    t = np.linspace(0.0, 1.0, EDGE_SECTIONS + 2)[1:-1]
    for _ in range(64):
        active = np.nonzero(b - a > EDGE_TOL * np.maximum(1.0, np.abs(a)))[0]
        if not active.size:
            break
        pts = a[active, None] + (b - a)[active, None] * t
        fin = np.isfinite(scan(prm, pts.ravel(), n_steps, smoothing)).reshape(pts.shape)
        for row, k in enumerate(active):
            x = np.concatenate([[a[k]], pts[row], [b[k]]])
            f = np.concatenate([[finite_at_a[k]], fin[row], [not finite_at_a[k]]])
            j = int(np.nonzero(f[:-1] != f[1:])[0][0])
            a[k], b[k] = x[j], x[j + 1]
    return np.where(finite_at_a, a, b)


def _refine_edges(prm, grid, mismatch, kept, n_steps, smoothing, every):
    """Add points geometrically closer to each edge between finite and NaN mismatch.

    From half the local spacing down to EDGE_TOL (relative), on the finite
    side, EDGE_POINTS_PER_DECADE per decade.
    """
    fin = np.isfinite(mismatch)
    idx = np.nonzero(fin[:-1] != fin[1:])[0]
    if not idx.size:
        return grid, mismatch, kept
    edges = _locate_edges(prm, grid[idx], grid[idx + 1], fin[idx], n_steps, smoothing)
    new = []
    for k, e in zip(idx, edges):
        width = 0.5 * (grid[k + 1] - grid[k])
        floor = EDGE_TOL * max(1.0, abs(e))
        decades = np.log10(width / floor)
        d = width * 10.0 ** (-np.arange(0.0, decades + 1e-9, 1.0 / EDGE_POINTS_PER_DECADE))
        new.append(e - d if fin[k] else e + d)
    extra = np.concatenate(new)
    if not extra.size:  # every edge already within EDGE_TOL of a scan point
        return grid, mismatch, kept
    m2, k2 = _scan_keeping(prm, extra, n_steps, smoothing, every)
    grid = np.concatenate([grid, extra])
    mismatch = np.concatenate([mismatch, m2])
    kept = np.concatenate([kept, k2], axis=-1)
    order = np.argsort(grid, kind="stable")
    return grid[order], mismatch[order], kept[..., order]


def refined_scan_depths(prm: FlowParameters, depths, ln_T_top, n_steps=400, smoothing=0.0, levels=3, points=9,
                        crowded=True):
    """:func:`refined_scan` at several depths, the main scan done as one batch.

    Returns a list, one (ln_T_top, mismatch, paths) per depth.
    """
    depths = np.asarray(depths, float)
    grid = np.asarray(ln_T_top, float)
    k, m = depths.size, grid.size
    batch = prm.at_depth(np.repeat(depths, m))
    every = _keep_every_path(prm, k * m, n_steps)
    mismatch, kept = _scan_keeping(batch, np.tile(grid, k), n_steps, smoothing, every)
    out = []
    for i, A in enumerate(depths):
        sl = slice(i * m, (i + 1) * m)
        prm_A = prm.with_depth(A)
        g, mm, kk = _refine_gaps(prm_A, grid.copy(), mismatch[sl].copy(), kept[..., sl].copy(), n_steps,
                                 smoothing, levels, points, every)
        if crowded:
            g, mm, kk = _refine_bends(prm_A, g, mm, kk, n_steps, smoothing, every)
            g, mm, kk = _refine_edges(prm_A, g, mm, kk, n_steps, smoothing, every)
        out.append((g, mm, _bracket_columns(prm_A, g, mm, kk, n_steps, smoothing)))
    return out


def bracket_roots(ln_T_top, mismatch):
    """Index pairs (i, i+1) between which ``mismatch`` changes sign."""
    m = np.asarray(mismatch)
    s = np.sign(m)
    ok = np.isfinite(m[:-1]) & np.isfinite(m[1:])
    idx = np.nonzero(ok & (s[:-1] * s[1:] < 0))[0]
    return [(int(i), int(i) + 1) for i in idx]


@dataclass
class ShotProfile:
    """An accurate (adaptive) integration from the surface for one ln T*(1).

    ``holdup`` and ``flow_rate`` are m_T* = A ∫ν dY and
    ṁ* = A^{3/2} (sinθ)^½ ∫ν u* dY, integrated along with the profile by the
    same adaptive integrator (an independent check of the grid solver).
    """

    ln_T_top: float
    mismatch: float
    slip_velocity: float
    solution: object  # scipy OdeResult with dense output
    holdup: float = float("nan")
    flow_rate: float = float("nan")

    def at(self, Y):
        """(z, ln T*, G, u*) at heights Y, with u* absolute (slip added)."""
        z, lnT, G, u_rel = self.solution.sol(np.asarray(Y, float))[:4]
        u0_rel = self.solution.sol(0.0)[3]
        return z, lnT, G, u_rel - u0_rel + self.slip_velocity


class _Abandoned(Exception):
    pass


def shoot(prm: FlowParameters, ln_T_top: float, rtol=1e-9, atol=1e-11, smoothing=0.0, max_evaluations=20000):
    """Integrate accurately from Y = 1 to Y = 0 for one surface temperature.

    Returns a :class:`ShotProfile`, or None if the integration failed (the
    trajectory left the physical range, stalled, or needed more than
    ``max_evaluations`` right-hand sides).
    """
    y1 = np.concatenate([surface_state(np.array([ln_T_top]), prm)[:, 0], [0.0, 0.0]])

    calls = [0]
    if compiled.enabled():
        # the same right-hand side, compiled (LSODA calls it thousands of times, one state at a time)
        from .compiled.scan import shooting_parameters, shooting_rhs

        P = shooting_parameters(prm)

        def rhs(Y, y):
            calls[0] += 1
            if calls[0] > max_evaluations:
                raise _Abandoned
            return shooting_rhs(y, P, smoothing)
    else:
        def rhs(Y, y):
            calls[0] += 1
            if calls[0] > max_evaluations:
                raise _Abandoned
            nu = eq.volume_fraction_from_logit(y[0], prm.nu0)
            return np.concatenate([_derivatives(y[:4], prm, smoothing), [nu, nu * y[3]]])

    def runaway(Y, y):
        return 250.0 - max(abs(y[1]), 6.0 * abs(y[0]))

    runaway.terminal = True
    from scipy.integrate import solve_ivp  # imported here: ~25 MB that a sweep worker rarely needs

    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(rhs, (1.0, 0.0), y1, method="LSODA", rtol=rtol, atol=atol,
                            dense_output=True, events=runaway)
    except (_Abandoned, ValueError):
        # ValueError: the integrator stalled (no progress in Y), a shot with no trajectory
        return None
    if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
        return None
    mismatch, slip_velocity = base_mismatch(sol.y[:4, -1], prm, smoothing)
    # Integrated from 1 down to 0, so the quadratures come out negated.
    int_nu, int_nu_urel = -sol.y[4, -1], -sol.y[5, -1]
    u_shift = float(slip_velocity) - sol.y[3, -1]
    holdup = prm.A * int_nu
    flow_rate = prm.A**1.5 * np.sqrt(prm.sin_theta) * (int_nu_urel + u_shift * int_nu)
    return ShotProfile(float(ln_T_top), float(mismatch), float(slip_velocity), sol, float(holdup), float(flow_rate))


def local_spacing(grid, s) -> float:
    """The spacing of the scan ``grid`` (ascending ln T*(1)) at ``s``: the half-width of the bracket
    :func:`refine_root` searches."""
    i = int(np.clip(np.searchsorted(grid, s), 1, len(grid) - 1))
    return float(grid[i] - grid[i - 1])


def refine_root(prm: FlowParameters, s, step, smoothing=0.0):
    """The adaptive shot (:func:`shoot`) at the root of the base mismatch in [s − step, s + step]
    (Brent's method, xtol 1e-10), or None when the mismatch does not change sign there.

    Used where Newton fails from a fixed-step scan profile that is too coarse for a thin shear layer."""
    from scipy.optimize import brentq

    def f(v):
        shot = shoot(prm, v, smoothing=smoothing)
        return np.nan if shot is None else shot.mismatch

    a, b = s - step, s + step
    fa, fb = f(a), f(b)
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0:
        return None
    return shoot(prm, brentq(f, a, b, xtol=1e-10), smoothing=smoothing)


def find_roots(prm: FlowParameters, lnT_range=LN_T_TOP_RANGE, n_scan=145, n_steps=400,
               xtol=1e-10, smoothing=0.0):
    """All ln T*(1) at which the shooting residual vanishes, ascending.

    A coarse vectorised RK4 scan brackets sign changes; each is refined with
    Brent's method on the adaptive integrator.  Returns a list of
    :class:`ShotProfile`.
    """
    from scipy.optimize import brentq

    grid, m, _ = refined_scan(prm, np.linspace(*lnT_range, n_scan), n_steps, smoothing)
    roots = []
    for i, j in bracket_roots(grid, m):
        def f(s):
            shot = shoot(prm, s, smoothing=smoothing)
            return np.nan if shot is None else shot.mismatch

        a, b = grid[i], grid[j]
        fa, fb = f(a), f(b)
        if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0:
            continue
        s = brentq(f, a, b, xtol=xtol)
        shot = shoot(prm, s, smoothing=smoothing)
        if shot is not None:
            roots.append(shot)
    return roots
