"""numerics/newton.py: damped Newton on small banded systems with known roots."""

from __future__ import annotations

import numpy as np

from chutecli.numerics.newton import newton


def _diagonal_system(target):
    """F(x) = x² − target (componentwise): root √target, Jacobian diag(2x) in band storage (0, 0)."""
    def residual(x):
        return x * x - target

    def evaluate(x):
        return residual(x), (2.0 * x)[None, :]
    return residual, evaluate


def test_newton_reaches_the_root_quadratically():
    target = np.array([2.0, 3.0, 10.0])
    residual, evaluate = _diagonal_system(target)
    res = newton(np.array([1.0, 1.0, 1.0]), evaluate, residual, (0, 0), tol=1e-14)
    assert res.converged and res.message == "converged"
    np.testing.assert_allclose(res.x, np.sqrt(target), rtol=1e-15)
    h = res.history
    # quadratic convergence: each residual about the square of the last (times a constant) near the root
    ratios = [np.log(h[k + 1]) / np.log(h[k]) for k in range(len(h) - 3, len(h) - 1) if 0 < h[k] < 1e-2]
    assert ratios and all(r > 1.6 for r in ratios), h


def test_a_coupled_tridiagonal_system():
    """F_i = 2x_i − x_{i−1} − x_{i+1} + x_i³ − 1: a discrete nonlinear Poisson problem, checked by its residual."""
    n = 12

    def residual(x):
        xm = np.concatenate([[0.0], x[:-1]])
        xp = np.concatenate([x[1:], [0.0]])
        return 2 * x - xm - xp + x ** 3 - 1.0

    def evaluate(x):
        ab = np.zeros((3, n))
        ab[0, 1:] = -1.0          # super-diagonal
        ab[1] = 2.0 + 3 * x ** 2  # diagonal
        ab[2, :-1] = -1.0         # sub-diagonal
        return residual(x), ab
    res = newton(np.zeros(n), evaluate, residual, (1, 1), tol=1e-13)
    assert res.converged
    assert np.max(np.abs(residual(res.x))) <= 1e-13
    np.testing.assert_allclose(res.x, res.x[::-1], rtol=1e-12)  # the problem is symmetric


def test_an_unconverged_iterate_is_never_reported_as_converged():
    residual, evaluate = _diagonal_system(np.array([-1.0]))  # x² = −1 has no real root
    res = newton(np.array([0.5]), evaluate, residual, (0, 0), maxiter=30)
    assert not res.converged and res.residual_norm > 0.5


def test_a_non_finite_start_is_refused():
    residual, evaluate = _diagonal_system(np.array([2.0]))
    res = newton(np.array([np.nan]), evaluate, residual, (0, 0))
    assert not res.converged and "not finite" in res.message
