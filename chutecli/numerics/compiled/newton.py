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
from .band import solve as band_solve
from .box import UPPER, box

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
    message = {
        CONVERGED: "converged",
        LIMIT: "iteration limit reached",
        START_NOT_FINITE: "residual is not finite at the starting guess",
        SINGULAR: f"singular Jacobian (singular band matrix (zero pivot in column {info}))",
        STEP_NOT_FINITE: "Newton step is not finite",
        LINE_SEARCH_FAILED: f"line search failed (residual {norm:.3e} not reduced)",
    }[outcome]
    if outcome == START_NOT_FINITE:
        x = np.array(x0, dtype=float)
    return NewtonResult(x, outcome == CONVERGED, norm, int(iterations), message,
                        history[:n_hist].tolist(), backend)
