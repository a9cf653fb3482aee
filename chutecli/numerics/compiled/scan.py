"""Compiled fixed-step RK4 surface scan, the kernel behind :func:`chutecli.numerics.shooting.scan`.

:func:`rk4_scan` integrates y = (z, ln T*, G, u*_rel) for M trajectories from
Y = heights[0] down the given heights with the arithmetic of the numpy code
(the right-hand side is the model's own
:func:`chutecli.model.equations.profile_derivatives`, compiled by
:mod:`.physics`; RK4 stages and update in the same order, no fastmath), so
the two agree to the last bit or to round-off.
A trajectory that leaves the physical range (a non-finite component,
|z| > 50 or |ln T*| > 300 after a step) is NaN from that step on, as in numpy.

The surface state and the base mismatch stay in numpy (once per scan); only
the step loop is compiled.  Every option of the numpy path is covered: depth
per trajectory (batched scans), ``include_f4``, ``kinetic_pressure``, lock
smoothing ≥ 0, any (non-uniform) heights.

The trajectories are independent, and a scan of one depth (145 of them, ~27 ms
on one core) is most of a cold solve: :func:`integrate` runs scans of two
blocks or more on numba's thread pool (:func:`rk4_scan_threads`, as many
threads as :func:`chutecli.numerics.compiled.scan_threads` allows), with
results identical to the serial kernel.  The ``--jobs`` workers, one
process per core, scan on one thread.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._jit import jit
from .physics import eq, params, with_depth

#: Limits of the "bad" rule (kept equal to the numpy code in shooting.scan).
Z_MAX = 50.0
LNT_MAX = 300.0


@jit(inline="always")
def derivatives(z, lnT, G, P, smoothing):
    """dy/dY at one state: :func:`chutecli.model.equations.profile_derivatives`, compiled."""
    return eq.profile_derivatives(z, lnT, G, P, smoothing)


@jit(inline="always")
def _trajectory(m, y0, A, heights, P, smoothing, paths, out):
    """Integrate trajectory m of :func:`rk4_scan`, writing out[:, m] (and paths[:, :, m] if kept)."""
    K = heights.shape[0] - 1
    keep = paths.shape[0] > 0
    nan = np.nan
    Pm = with_depth(P, A[m])
    z, lnT, G, u = y0[0, m], y0[1, m], y0[2, m], y0[3, m]
    if keep:
        paths[0, 0, m] = z
        paths[0, 1, m] = lnT
        paths[0, 2, m] = G
        paths[0, 3, m] = u
    for j in range(K):
        h = heights[j + 1] - heights[j]
        hh = 0.5 * h
        k1z, k1t, k1g, k1u = derivatives(z, lnT, G, Pm, smoothing)
        k2z, k2t, k2g, k2u = derivatives(z + hh * k1z, lnT + hh * k1t, G + hh * k1g, Pm, smoothing)
        k3z, k3t, k3g, k3u = derivatives(z + hh * k2z, lnT + hh * k2t, G + hh * k2g, Pm, smoothing)
        k4z, k4t, k4g, k4u = derivatives(z + h * k3z, lnT + h * k3t, G + h * k3g, Pm, smoothing)
        h6 = h / 6.0
        z = z + h6 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        lnT = lnT + h6 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        G = G + h6 * (k1g + 2.0 * k2g + 2.0 * k3g + k4g)
        u = u + h6 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        finite = np.isfinite(z) and np.isfinite(lnT) and np.isfinite(G) and np.isfinite(u)
        if not finite or abs(z) > Z_MAX or abs(lnT) > LNT_MAX:
            if keep:
                for i in range(j + 1, K + 1):
                    for c in range(4):
                        paths[i, c, m] = nan
            for c in range(4):
                out[c, m] = nan
            return
        if keep:
            paths[j + 1, 0, m] = z
            paths[j + 1, 1, m] = lnT
            paths[j + 1, 2, m] = G
            paths[j + 1, 3, m] = u
    out[0, m], out[1, m], out[2, m], out[3, m] = z, lnT, G, u


@jit
def rk4_scan(y0, A, heights, P, smoothing, paths):
    """Fixed-step RK4 from heights[0] down to heights[-1] for M trajectories.

    Parameters
    ----------
    y0 : float64 (4, M)
        (z, ln T*, G, u*_rel) at heights[0].
    A : float64 (M,)
        Depth A = H/d of each trajectory.
    heights : float64 (K+1,)
        Heights Y of the steps (step j is heights[j+1] − heights[j]).
    P : :class:`.physics.Params` (its A is not used: each trajectory has its own).
    smoothing : float
        Lock smoothing ε ≥ 0.
    paths : float64 (K+1, 4, M), or (0, 4, M) for none
        Filled with the state at every height when not empty.

    Returns
    -------
    y : float64 (4, M), the states at heights[-1] (NaN for bad trajectories).
    """
    out = np.empty((4, y0.shape[1]))
    for m in range(y0.shape[1]):
        _trajectory(m, y0, A, heights, P, smoothing, paths, out)
    return out


@jit(parallel=True)
def rk4_scan_threads(y0, A, heights, P, smoothing, paths, order):
    """:func:`rk4_scan` on numba's thread pool, trajectory ``order[k]`` as the k-th.

    The trajectories are independent, so each comes out bit for bit as in the
    serial kernel.  numba gives each thread one contiguous share of the k's,
    and the cost of a trajectory varies smoothly with its surface temperature:
    ``order`` (:func:`thread_order`) deals them out so the shares cost alike.
    """
    out = np.empty((4, y0.shape[1]))
    for k in prange(order.shape[0]):
        _trajectory(order[k], y0, A, heights, P, smoothing, paths, out)
    return out


#: Trajectories dealt out together: 16 doubles of each row of ``paths`` (two
#: cache lines, or three where a row does not start on a line), so threads
#: share a line only at the edges of blocks.
BLOCK = 16


def thread_order(M, threads):
    """The trajectories 0 … M−1 in blocks of :data:`BLOCK`, dealt round-robin to ``threads`` shares."""
    block = np.arange(M) // BLOCK
    return np.lexsort((np.arange(M), block, block % threads)).astype(np.int64)


_warned = []


def _pool_threads(threads):
    """Cap numba's thread count for this thread at ``threads``; returns the old count, or None if
    numba's thread pool cannot start (a threading layer that does not load: the scan goes serial)."""
    import numba

    try:
        old = numba.get_num_threads()  # starts the pool on first use
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except (ValueError, RuntimeError, OSError) as exc:
        from . import set_scan_threads

        set_scan_threads(1)
        if not _warned:
            _warned.append(True)
            import warnings

            warnings.warn(f"chutecli: numba's thread pool is unavailable ({type(exc).__name__}: {exc}); "
                          "the scan runs on one thread", RuntimeWarning, stacklevel=4)
        return None
    return old


def _run(y, A, heights, P, smoothing, paths):
    from . import scan_threads

    M = y.shape[1]
    threads = min(scan_threads(), M // BLOCK)
    if threads > 1:
        from . import scan_pool_lock as lock

        if lock.acquire(blocking=False):
            try:
                old = _pool_threads(threads)
                if old is not None:
                    import numba

                    try:
                        return rk4_scan_threads(y, A, heights, P, smoothing, paths, thread_order(M, threads))
                    finally:
                        numba.set_num_threads(old)
            finally:
                lock.release()
    return rk4_scan(y, A, heights, P, smoothing, paths)


def integrate(y0, prm, heights, smoothing=0.0, return_paths=False):
    """Run :func:`rk4_scan` for a FlowParameters whose A is a scalar or one depth per trajectory.

    ``y0`` has shape (4, ...) as returned by ``shooting.surface_state``.
    Returns (y at heights[-1], paths or None), shaped like the numpy path.
    """
    y0 = np.asarray(y0, float)
    shape = y0.shape[1:]
    y = np.ascontiguousarray(y0.reshape(4, -1))
    M = y.shape[1]
    # Fresh writable C arrays, so that every call has the one compiled signature.
    A = np.array(np.broadcast_to(np.asarray(prm.A, float), shape).reshape(M))
    # The kernel takes the depths from A, not from P (which needs a scalar A).
    P = depthless_parameters(prm)
    heights = np.ascontiguousarray(heights, dtype=float)
    paths = np.empty((heights.size if return_paths else 0, 4, M))
    out = _run(y, A, heights, P, float(smoothing), paths)
    out = out.reshape((4,) + shape)
    if return_paths:
        return out, paths.reshape((heights.size, 4) + shape)
    return out, None


@jit
def shooting_rhs(y, P, smoothing):
    """The right-hand side of ``shooting.shoot``: (dz, d lnT, dG, du_rel, ν, ν u_rel) at one state.

    The first four are :func:`derivatives`; the last two integrate the holdup
    and flow-rate quadratures along with the profile.
    """
    dz, dlnT, dG, du = derivatives(y[0], y[1], y[2], P, smoothing)
    nu = eq.volume_fraction_from_logit(y[0], P.nu0)
    out = np.empty(6)
    out[0] = dz
    out[1] = dlnT
    out[2] = dG
    out[3] = du
    out[4] = nu
    out[5] = nu * y[3]
    return out


def shooting_parameters(prm):
    """The :class:`.physics.Params` for :func:`shooting_rhs`, from a FlowParameters with a scalar depth."""
    return params(prm)


def depthless_parameters(prm):
    """The parameters with A unused (A enters the scan per trajectory, :func:`rk4_scan`)."""
    return params(prm.at_depth(0.0))


@jit
def surface_volume_fractions(T_top, P):
    """ν(1) for each T*(1) under the force-balance surface: ``equations.surface_volume_fraction``.

    The non-zero root of f1(ν) T* + N_f*(ν) = (π/6)(ν/ν0)^{2/3}, (3.11) with
    (3.7): the model's :func:`~chutecli.model.equations.surface_equation` and
    :func:`~chutecli.model.equations.bracketed_newton_step`, each value
    stopping at its own first converged step as in the vectorised numpy code
    (so the two agree to the last bit): for the scan's 145 values that is
    ~1500 steps instead of the ~8000 of running all of them until the slowest
    has converged.
    """
    M = T_top.size
    out = np.empty(M)
    for m in range(M):
        lo = -45.0
        hi = 30.0
        z = 0.0
        for _ in range(80):
            f, df = eq.surface_equation(z, T_top[m], P)
            z, lo, hi, converged = eq.bracketed_newton_step(z, f, df, lo, hi)
            if converged:
                break
        out[m] = eq.volume_fraction_from_logit(z, P.nu0)
    return out
