"""Damped Newton iteration on a banded system.

The iteration is kept small and explicit: :func:`newton_step` takes one step
(so that continuation can own its own loop), :func:`newton` repeats it with a
backtracking line search until the scaled residual is below ``tol``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import banded

NEWTON_DEFAULTS = {"tol": 1e-10, "maxiter": 60, "max_step": None, "min_damping": 1.0 / 1024}


@dataclass
class NewtonResult:
    """Outcome of :func:`newton`.

    Attributes
    ----------
    x : ndarray
        Last iterate.
    converged : bool
        True when max |residual| ≤ tol.
    residual_norm : float
        max |residual| at ``x`` (rows are scaled to O(1)).
    iterations : int
        Newton steps taken.
    message : str
        Why the iteration stopped.
    history : list of float
        Residual norm before each step.
    backend : str
        Which loop ran, set by :meth:`chutecli.numerics.steady.DiscreteProblem.solve`:
        "compiled", or "numpy (why the compiled loop did not apply)".
    """

    x: np.ndarray
    converged: bool
    residual_norm: float
    iterations: int
    message: str
    history: list = field(default_factory=list)
    backend: str = ""


def newton_step(x, evaluate, bandwidth, max_step=None):
    """Full Newton correction at ``x``: returns (residual, dx).

    ``evaluate(x)`` returns the residual and its banded Jacobian.  ``max_step``
    (array of per-unknown limits, or None) shortens the step uniformly so that
    no unknown moves more than its limit.
    """
    r, ab = evaluate(x)
    dx = banded.solve(ab, bandwidth, -r)
    if max_step is not None:
        ratio = np.max(np.abs(dx) / max_step)
        if ratio > 1.0:
            dx = dx / ratio
    return r, dx


def newton(
    x0,
    evaluate: Callable,
    residual: Callable,
    bandwidth,
    tol=NEWTON_DEFAULTS["tol"],
    maxiter=NEWTON_DEFAULTS["maxiter"],
    max_step=NEWTON_DEFAULTS["max_step"],
    min_damping=NEWTON_DEFAULTS["min_damping"],
) -> NewtonResult:
    """Newton's method with backtracking on the 2-norm of the residual.

    Converged means max |residual| ≤ ``tol`` (rows are scaled to O(1)).  A step
    is accepted at the first damping λ = 1, ½, ¼, … for which the residual
    2-norm decreases; when none down to ``min_damping`` does, the iteration
    stops and reports failure (it never returns an unconverged iterate as
    converged).
    """
    x = np.array(x0, dtype=float)
    history = []
    with np.errstate(all="ignore"):
        r0 = residual(x)
    if not np.all(np.isfinite(r0)):
        return NewtonResult(x, False, np.inf, 0, "residual is not finite at the starting guess", history)
    norm = float(np.max(np.abs(r0)))
    merit = float(np.linalg.norm(r0))
    for it in range(maxiter):
        history.append(norm)
        if norm <= tol:
            return NewtonResult(x, True, norm, it, "converged", history)
        try:
            _, dx = newton_step(x, evaluate, bandwidth, max_step)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return NewtonResult(x, False, norm, it, f"singular Jacobian ({exc})", history)
        if not np.all(np.isfinite(dx)):
            return NewtonResult(x, False, norm, it, "Newton step is not finite", history)
        lam = 1.0
        while True:
            trial = x + lam * dx
            with np.errstate(all="ignore"):
                r = residual(trial)
            if np.all(np.isfinite(r)):
                trial_merit = float(np.linalg.norm(r))
                trial_norm = float(np.max(np.abs(r)))
                if trial_merit < merit or trial_norm <= tol:
                    break
            lam *= 0.5
            if lam < min_damping:
                return NewtonResult(
                    x, False, norm, it + 1, f"line search failed (residual {norm:.3e} not reduced)", history
                )
        x, norm, merit = trial, trial_norm, trial_merit
    history.append(norm)
    converged = norm <= tol
    return NewtonResult(x, converged, norm, maxiter, "converged" if converged else "iteration limit reached", history)
