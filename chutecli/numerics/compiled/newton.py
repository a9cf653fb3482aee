"""The damped Newton iteration of :func:`chutecli.numerics.newton.newton`, compiled, for the box equations.

Same algorithm, step for step: the full Newton step from the banded LU of
the analytic Jacobian (:mod:`.box`, :mod:`.band`), shortened uniformly to
the per-unknown limits, then backtracking λ = 1, ½, ¼, … on the residual
2-norm until it decreases (or the residual is below tol).  The residual,
Jacobian and LU are the kernels the Python loop calls, so the iterates and
the residual history are the same numbers (``tests/test_compiled_newton.py``
compares them).

Why a second loop: at the paper's N = 81 one Newton iteration is ~0.1 ms of
arithmetic, and the Python loop around it (dispatch, temporary arrays,
errstate, reductions) cost as much again.  Only the force-balance free
surface is compiled (its two top rows are in the box kernel); any other
condition, a rounded locking kink or a state the kernel cannot take uses the
Python loop, which stays the reference.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from .band import factor as band_factor
from .band import matvec as band_matvec
from .band import solve as band_solve
from .box import UPPER, box
from .physics import c, eq, with_depth

LOWER = UPPER

# Outcomes of newton_box (the wrapper turns them into NewtonResult messages).
CONVERGED = 0
LIMIT = 1
START_NOT_FINITE = 2
SINGULAR = 3
STEP_NOT_FINITE = 4
LINE_SEARCH_FAILED = 5


@jit(inline="always")
def _all_finite(v):
    for i in range(v.size):
        if not math.isfinite(v[i]):
            return False
    return True


@jit(inline="always")
def _max_abs(v):
    m = 0.0
    for i in range(v.size):
        a = abs(v[i])
        if a > m:
            m = a
    return m


@jit
def newton_box(x0, h, w, P, tol, maxiter, max_step, min_damping, x, history):
    """Newton on the box residual from ``x0``; the last iterate goes to ``x``.

    Returns (outcome, iterations, residual norm, entries of ``history``
    written, zero-pivot column (1-based) if singular).  ``history`` needs
    ``maxiter + 1`` entries.
    """
    n = x0.size
    r = np.empty(n)
    r_trial = np.empty(n)
    F = np.empty(n)
    ab = np.empty((2 * UPPER + 1, n))
    Fp = np.empty(n)
    lu = np.empty((n, 2 * LOWER + UPPER + 1)).T  # Fortran order, as BandLU allocates it
    piv = np.empty(n, dtype=np.int64)
    dx = np.empty(n)
    trial = np.empty(n)
    no2 = np.empty((0, 0))
    no1 = np.empty(0)
    for i in range(n):
        x[i] = x0[i]
    box(x, h, w, P, False, r, no2, no1)
    if not _all_finite(r):
        return START_NOT_FINITE, 0, np.inf, 0, 0
    norm = _max_abs(r)
    merit = math.sqrt(np.dot(r, r))
    for it in range(maxiter):
        history[it] = norm
        if norm <= tol:
            return CONVERGED, it, norm, it + 1, 0
        box(x, h, w, P, True, F, ab, Fp)
        info = band_factor(ab, LOWER, UPPER, lu, piv)
        if info != 0:
            return SINGULAR, it, norm, it + 1, info
        for i in range(n):
            dx[i] = -F[i]
        band_solve(lu, LOWER, UPPER, piv, dx)
        ratio = 0.0
        for i in range(n):
            q = abs(dx[i]) / max_step[i]
            if q > ratio or math.isnan(q):
                ratio = q
        if ratio > 1.0:
            for i in range(n):
                dx[i] = dx[i] / ratio
        if not _all_finite(dx):
            return STEP_NOT_FINITE, it, norm, it + 1, 0
        lam = 1.0
        while True:
            for i in range(n):
                trial[i] = x[i] + lam * dx[i]
            box(trial, h, w, P, False, r_trial, no2, no1)
            if _all_finite(r_trial):
                trial_merit = math.sqrt(np.dot(r_trial, r_trial))
                trial_norm = _max_abs(r_trial)
                if trial_merit < merit or trial_norm <= tol:
                    break
            lam *= 0.5
            if lam < min_damping:
                return LINE_SEARCH_FAILED, it + 1, norm, it + 1, 0
        for i in range(n):
            x[i] = trial[i]
        r, r_trial = r_trial, r
        norm, merit = trial_norm, trial_merit
    history[maxiter] = norm
    return (CONVERGED if norm <= tol else LIMIT), maxiter, norm, maxiter + 1, 0


def supports(x0, prm, smoothing) -> bool:
    """Whether :func:`solve` applies: the box kernel's conditions and a surface built into the kernels."""
    from ...model.free_surface import condition
    from . import box as box_module

    return condition(prm).compiled and box_module.supports(x0, prm, smoothing)


#: The kernel records the residual history in an array of maxiter + 1
#: entries allocated up front; above this many iterations the Python loop
#: (whose list grows as needed) is used instead.
MAX_ITERATIONS = 100_000


def solve(x0, grid, prm, tol, maxiter, max_step, min_damping, backend=""):
    """:func:`chutecli.numerics.newton.newton` on the box equations, compiled.

    Returns a :class:`~chutecli.numerics.newton.NewtonResult` with the same
    fields and messages, or None — the caller then runs the Python loop —
    when ``maxiter`` exceeds :data:`MAX_ITERATIONS` or the kernel met a
    complex division by zero (a state at the edge of the physical range;
    numba raises there where numpy gives inf/nan).  ``backend`` goes into
    the result as it is (the caller's label for this loop).
    """
    from ..newton import NewtonResult
    from . import box as box_module
    from .physics import params

    x0 = np.ascontiguousarray(x0, dtype=float)
    box_module._check_size(x0, grid)
    n = x0.size
    if int(maxiter) > MAX_ITERATIONS:
        return None
    limits = np.full(n, np.inf) if max_step is None else np.ascontiguousarray(max_step, dtype=float)
    if not limits.flags.writeable:
        limits = limits.copy()  # numba types a read-only array apart (another compiled signature)
    if limits.shape != (n,):
        raise ValueError(f"max_step has shape {limits.shape}; the state has {n} unknowns")
    x = np.empty(n)
    history = np.empty(int(maxiter) + 1)
    try:
        outcome, iterations, norm, n_hist, info = newton_box(
            x0, grid.h, grid.cell_weight, params(prm), float(tol), int(maxiter), limits,
            float(min_damping), x, history)
    except ZeroDivisionError:
        return None
    norm = float(norm)
    if outcome == START_NOT_FINITE:
        x = np.array(x0, dtype=float)
    return NewtonResult(x, outcome == CONVERGED, norm, int(iterations), _message(outcome, norm, info),
                        history[:n_hist].tolist(), backend)


def _message(outcome, norm, info):
    """The message :func:`chutecli.numerics.newton.newton` gives for the same outcome."""
    return {
        CONVERGED: "converged",
        LIMIT: "iteration limit reached",
        START_NOT_FINITE: "residual is not finite at the starting guess",
        SINGULAR: f"singular Jacobian (singular band matrix (zero pivot in column {info}))",
        STEP_NOT_FINITE: "Newton step is not finite",
        LINE_SEARCH_FAILED: f"line search failed (residual {norm:.3e} not reduced)",
    }[outcome]


@jit(inline="always")
def _block_sum(a, lo, n):
    # numpy's pairwise_sum for n <= 128: in order below 8, else eight accumulators
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - n % 8
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@jit
def _pairwise_sum(a, lo, n):
    """a[lo:lo + n].sum() with numpy's own pairwise summation (the same bits): the sums of
    :func:`refine_box` are then the very numbers Solution.holdup and .flow_rate give.

    numpy halves blocks of more than 128 (the first half a multiple of 8 long) and adds the two
    halves' sums; here the same tree is walked with an explicit stack, because numba's disk cache
    does not reload a self-recursive function safely (it crashed the process that loaded it).
    """
    if n <= 128:
        return _block_sum(a, lo, n)
    f_lo = np.empty(128, dtype=np.int64)
    f_n = np.empty(128, dtype=np.int64)
    f_phase = np.zeros(128, dtype=np.int64)
    vals = np.empty(128)
    nv = 0
    top = 0
    f_lo[0], f_n[0] = lo, n
    while top >= 0:
        l_, m_ = f_lo[top], f_n[top]
        if m_ <= 128:
            vals[nv] = _block_sum(a, l_, m_)
            nv += 1
            top -= 1
            continue
        n2 = m_ // 2
        n2 -= n2 % 8
        if f_phase[top] == 0:        # the first half
            f_phase[top] = 1
            top += 1
            f_lo[top], f_n[top], f_phase[top] = l_, n2, 0
        elif f_phase[top] == 1:      # the second half
            f_phase[top] = 2
            top += 1
            f_lo[top], f_n[top], f_phase[top] = l_ + n2, m_ - n2, 0
        else:                        # their sum
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
            top -= 1
    return vals[0]


@jit
def refine_box(x0, Y0, Ys, starts, P, holdup_factor, flow_factor, tol, maxiter, min_damping,
               states, q, outcome, iterations, norms, infos, histories, n_hist):
    """The state ``x0`` (on the nodes ``Y0``) carried through the grids ``Ys[starts[k]:starts[k + 1]]``.

    On each grid: the state of the grid before linearly interpolated in u*, ln T*, G, z, with Σ from
    the equation of state (:func:`chutecli.numerics.steady.interpolate_state`; taken as it is when
    the grid is the same), then :func:`newton_box`; the iterate goes to ``states[5 starts[k]:5 starts[k + 1]]``
    and ``q[k]`` gets m_T* = A ∫ν dY, ṁ* = A^{3/2} (sinθ)^½ ∫ν u* dY (trapezium rule, as
    :class:`chutecli.solution.Solution`, term for term and summed as numpy sums; the caller passes the
    factors A and A^{3/2} (sinθ)^½) and
    u*_slip = u*(0) (3.13).  A force-balance surface only: no tail above Y = 1.  Stops after the first
    grid that does not converge; returns the number of grids tried.

    Why: a Richardson pair at the paper's N is two Newton solves of ~0.3 ms each, and the Python
    around them (interpolation, state assembly, dispatch, functionals) cost as much again (issue 15).
    """
    K = starts.size - 1
    Yp = Y0
    xp = x0
    for k in range(K):
        a, b = starts[k], starts[k + 1]
        Y = Ys[a:b]
        N = b - a
        x_in = np.empty(5 * N)
        same = Y.size == Yp.size
        if same:
            for j in range(N):
                if Y[j] != Yp[j]:
                    same = False
                    break
        if same:
            for i in range(5 * N):
                x_in[i] = xp[i]
        else:
            for f in (0, 1, 2, 4):
                vals = np.interp(Y, Yp, xp[f::5])
                for j in range(N):
                    x_in[5 * j + f] = vals[j]
            for j in range(N):
                n_ = eq.volume_fraction_from_logit(x_in[5 * j + 4], P.nu0)
                g0 = c.radial_distribution(n_, P.nu0)
                x_in[5 * j + 3] = eq.normal_stress(n_, math.exp(x_in[5 * j + 1]), P, g0)
        h = np.empty(N - 1)
        for j in range(N - 1):
            h[j] = Y[j + 1] - Y[j]
        w = h / (h.sum() / h.size)
        limits = np.empty(5 * N)
        for j in range(N):
            limits[5 * j] = np.inf
            limits[5 * j + 1] = 4.0
            limits[5 * j + 2] = np.inf
            limits[5 * j + 3] = np.inf
            limits[5 * j + 4] = 3.0
        x = states[5 * a:5 * b]
        out, it, norm, nh, info = newton_box(x_in, h, w, P, tol, maxiter, limits, min_damping, x, histories[k])
        outcome[k], iterations[k], norms[k], infos[k], n_hist[k] = out, it, norm, info, nh
        if out == START_NOT_FINITE:
            for i in range(5 * N):
                x[i] = x_in[i]
        if out != CONVERGED:
            return k + 1
        t0 = np.empty(N - 1)
        t1 = np.empty(N - 1)
        nu_prev = eq.volume_fraction_from_logit(x[4], P.nu0)
        for j in range(N - 1):
            nu_next = eq.volume_fraction_from_logit(x[5 * (j + 1) + 4], P.nu0)
            t0[j] = h[j] * (nu_next + nu_prev) / 2.0
            t1[j] = h[j] * (nu_next * x[5 * (j + 1)] + nu_prev * x[5 * j]) / 2.0
            nu_prev = nu_next
        q[k, 0] = holdup_factor * _pairwise_sum(t0, 0, N - 1)
        q[k, 1] = flow_factor * _pairwise_sum(t1, 0, N - 1)
        q[k, 2] = x[0]
        Yp = Y
        xp = x
    return K


def refine(x0, grid0, targets, prm, tol, maxiter, min_damping, backend=""):
    """:func:`refine_box` for :func:`chutecli.numerics.steady.refine`: a list of NewtonResult (one per grid
    tried) and the (k, 3) array of m_T*, ṁ*, u*_slip on each converged grid; None (the caller runs the
    Python loop) where :func:`solve` would hand back.  The force-balance surface only (no tail)."""
    from ..newton import NewtonResult
    from .physics import params

    if int(maxiter) > MAX_ITERATIONS:
        return None
    from .box import _check_size

    # fresh writable arrays: numba types a read-only array apart (another signature, compiled on first use)
    x0 = np.array(x0, dtype=float)
    _check_size(x0, grid0)
    K = len(targets)
    sizes = [t.n_points for t in targets]
    starts = np.zeros(K + 1, dtype=np.int64)
    starts[1:] = np.cumsum(sizes)
    Ys = np.concatenate([t.Y for t in targets]).astype(float, copy=False)
    states = np.empty(5 * int(starts[-1]))
    q = np.full((K, 3), np.nan)
    outcome = np.zeros(K, dtype=np.int64)
    iterations = np.zeros(K, dtype=np.int64)
    infos = np.zeros(K, dtype=np.int64)
    n_hist = np.zeros(K, dtype=np.int64)
    norms = np.zeros(K)
    histories = np.empty((K, int(maxiter) + 1))
    A = float(prm.A)
    try:
        tried = refine_box(x0, np.array(grid0.Y, dtype=float), Ys, starts, params(prm), A,
                           float(prm.A**1.5 * np.sqrt(prm.sin_theta)), float(tol), int(maxiter),
                           float(min_damping), states, q, outcome, iterations, norms, infos, histories, n_hist)
    except ZeroDivisionError:
        return None
    results = []
    for k in range(int(tried)):
        norm = float(norms[k])
        results.append(NewtonResult(states[5 * starts[k]:5 * starts[k + 1]], bool(outcome[k] == CONVERGED), norm,
                                    int(iterations[k]), _message(int(outcome[k]), norm, int(infos[k])),
                                    histories[k, :n_hist[k]].tolist(), backend))
    return results, q[:int(tried)]


# ---------------------------------------------------------------------------
# The continuation's corrector, compiled
# ---------------------------------------------------------------------------

@jit(inline="always")
def _eliminate(lu, piv, v, delta, cx, f, g, out):
    """Keller's block elimination of [[F_x, F_p], [c_xᵀ, c_p]] (out, y) = (f, g), v = F_x⁻¹ F_p,
    delta = c_p − c_x·v (as :meth:`chutecli.numerics.continuation._Bordered._eliminate`); returns y."""
    n = f.size
    for i in range(n):
        out[i] = f[i]
    band_solve(lu, LOWER, UPPER, piv, out)
    y = (g - np.dot(cx, out)) / delta
    for i in range(n):
        out[i] = out[i] - y * v[i]
    return y


@jit(inline="always")
def _bordered_solve(ab, Fp, lu, piv, v, delta, cx, cp, f, g, out, work, r1):
    """(out, y) solving the bordered system with one step of iterative refinement on the whole
    system (:meth:`chutecli.numerics.continuation._Bordered.solve`, step for step); returns y."""
    n = f.size
    y = _eliminate(lu, piv, v, delta, cx, f, g, out)
    band_matvec(ab, LOWER, UPPER, out, r1)
    for i in range(n):
        r1[i] = f[i] - r1[i] - Fp[i] * y
    r2 = g - np.dot(cx, out) - cp * y
    dy = _eliminate(lu, piv, v, delta, cx, r1, r2, work)
    for i in range(n):
        out[i] = out[i] + work[i]
    return y + dy


@jit
def bordered_box(x0, p0, tx, tp, wx, pw, ds, xs, ps, h, w, P, tol, maxiter, want_tangent, x, tangent):
    """Newton on the bordered system F(x, p) = 0, ⟨(ẋ, ṗ), (x − x0, p − p0)⟩_w = ds from (xs, ps):
    :meth:`chutecli.numerics.continuation.Continuation.correct`, step for step, on the box
    equations (force-balance surface, exact kink) with the depth A = e^p in the kernel.

    The iterate goes to ``x``; with ``want_tangent``, ``tangent[:n]``, ``tangent[n]`` get the
    solution of the last iteration's bordered matrix for the right-hand side (0, 1), what
    :meth:`~chutecli.numerics.continuation.Continuation.step_from` makes the new tangent of
    (unnormalised).  Returns (outcome, iterations, p): CONVERGED, LIMIT (corrector_maxiter
    reached, or a non-finite residual, Jacobian or step: the Python corrector returns None on
    each), or SINGULAR (a zero pivot or a zero Schur complement: the Python corrector then
    falls back to a sparse LU, so the caller runs it).
    """
    n = x0.size
    F = np.empty(n)
    ab = np.empty((2 * UPPER + 1, n))
    Fp = np.empty(n)
    lu = np.empty((n, 2 * LOWER + UPPER + 1)).T  # Fortran order, as BandLU allocates it
    piv = np.empty(n, dtype=np.int64)
    cx = np.empty(n)
    v = np.empty(n)
    f = np.empty(n)
    dx = np.empty(n)
    work = np.empty(n)
    r1 = np.empty(n)
    no2 = np.empty((0, 0))
    no1 = np.empty(0)
    for i in range(n):
        x[i] = xs[i]
        cx[i] = wx[i] * tx[i]
    p = ps
    cp = pw * tp
    delta = 1.0
    for it in range(maxiter + 1):
        Pi = with_depth(P, math.exp(p))
        # at the start the Jacobian's call below gives the residual too (no convergence test before a step)
        if it > 0:
            box(x, h, w, Pi, False, F, no2, no1)
        else:
            box(x, h, w, Pi, True, F, ab, Fp)
        g = 0.0
        for i in range(n):
            g += cx[i] * (x[i] - x0[i])
        g = g + cp * (p - p0) - ds
        if not _all_finite(F):
            return LIMIT, it, p
        if it > 0 and _max_abs(F) <= tol and abs(g) <= tol:
            if want_tangent:
                for i in range(n):
                    f[i] = 0.0
                tangent[n] = _bordered_solve(ab, Fp, lu, piv, v, delta, cx, cp, f, 1.0, dx, work, r1)
                for i in range(n):
                    tangent[i] = dx[i]
            return CONVERGED, it, p
        if it == maxiter:
            return LIMIT, it, p
        if it > 0:
            box(x, h, w, Pi, True, F, ab, Fp)
        if not (_all_finite(F) and _all_finite(Fp)):
            return LIMIT, it, p
        for j in range(n):
            for r in range(2 * UPPER + 1):
                if not math.isfinite(ab[r, j]):
                    return LIMIT, it, p
        if band_factor(ab, LOWER, UPPER, lu, piv) != 0:
            return SINGULAR, it, p
        for i in range(n):
            v[i] = Fp[i]
        band_solve(lu, LOWER, UPPER, piv, v)
        delta = cp - np.dot(cx, v)
        if not math.isfinite(delta) or delta == 0.0:
            return SINGULAR, it, p
        for i in range(n):
            f[i] = -F[i]
        dp = _bordered_solve(ab, Fp, lu, piv, v, delta, cx, cp, f, -g, dx, work, r1)
        if not (_all_finite(dx) and math.isfinite(dp)):
            return LIMIT, it, p
        for i in range(n):
            x[i] = x[i] + dx[i]
        p = p + dp
    return LIMIT, maxiter, p


def bordered_correct(x0, p0, tx, tp, weights, parameter_weight, ds, start, grid, prm, tol, maxiter,
                     want_tangent=False):
    """:func:`bordered_box` for a continuation corrector on the box equations of ``grid`` with the
    parameters ``prm`` (any depth: p = ln A is the unknown).  ``start`` = (x, p) or None (the
    predictor (x0, p0) + ds (ẋ, ṗ)).  Returns (x, p, iterations, (ṫ_x, ṫ_p) or None) when it
    converged, None when the corrector failed as the Python one would (iteration limit, a
    non-finite value), NotImplemented where the Python corrector must run (its sparse-LU
    fallback for an exactly singular band; a complex division by zero in the kernel)."""
    from .box import _check_size
    from .physics import params

    x0 = np.ascontiguousarray(x0, dtype=float)
    _check_size(x0, grid)
    n = x0.size
    if start is None:
        xs, ps = x0 + ds * tx, p0 + ds * tp
    else:
        xs, ps = start
    x = np.empty(n)
    tangent = np.empty(n + 1)
    try:
        outcome, iterations, p = bordered_box(
            x0, float(p0), np.ascontiguousarray(tx, dtype=float), float(tp),
            np.ascontiguousarray(weights, dtype=float), float(parameter_weight), float(ds),
            np.ascontiguousarray(xs, dtype=float), float(ps), grid.h, grid.cell_weight, params(prm),
            float(tol), int(maxiter), bool(want_tangent), x, tangent)
    except ZeroDivisionError:
        return NotImplemented
    if outcome == SINGULAR:
        return NotImplemented
    if outcome != CONVERGED:
        return None
    return x, float(p), int(iterations), ((tangent[:n], float(tangent[n])) if want_tangent else None)
