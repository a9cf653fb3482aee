"""The discrete system: Jacobian, banded structure, Newton's convergence rate, on both backends.

With ``backend`` = "compiled" the residual and its analytic Jacobian come from the box kernel
and the Newton loop is the compiled one; with "numpy", the numpy residual, its complex-step
Jacobian and the Python loop.
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import discretisation as disc
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions


def perturbed_state(sol, seed=0, scale=1e-2):
    rng = np.random.default_rng(seed)
    x = sol.state.copy()
    return x * (1.0 + scale * rng.standard_normal(x.size))


@pytest.mark.parametrize("overrides, smoothing", [([], 0.0), (["model.f4=true"], 0.0),
                                                  (["model.kinetic_pressure=false"], 1e-3)])
def test_banded_complex_step_jacobian_matches_finite_differences(smooth_case, overrides, smoothing, backend):
    case = apply_overrides(smooth_case, list(overrides) + ["numerics.richardson=false"])
    sol = chutecli.solve(case, grid_points=21)
    prm = case.flow_parameters()
    problem = DiscreteProblem(prm, disc.Grid.uniform(21), NewtonOptions(lock_smoothing=smoothing))
    x = perturbed_state(sol)
    r, ab = problem.evaluate(x)
    J = problem.jacobian.to_dense(ab)
    # central differences, column by column (dense, independent of the colouring)
    J_fd = np.empty_like(J)
    for k in range(x.size):
        h = 1e-6 * max(1.0, abs(x[k]))
        e = np.zeros_like(x)
        e[k] = h
        J_fd[:, k] = (problem.residual(x + e) - problem.residual(x - e)) / (2 * h)
    # the real part of the complex evaluation is the residual (to round-off)
    np.testing.assert_allclose(r, problem.residual(x), rtol=0, atol=1e-13 * np.max(np.abs(r)))
    assert np.max(np.abs(J - J_fd)) < 1e-5 * np.max(np.abs(J))
    # nothing outside the declared band
    lower, upper = disc.BANDWIDTH
    i, j = np.nonzero(np.abs(J_fd) > 1e-10 * np.max(np.abs(J_fd)))
    assert np.all(i - j <= lower) and np.all(j - i <= upper)


def test_newton_converges_quadratically(rough_case, backend):
    sol = chutecli.solve(apply_overrides(rough_case, ["numerics.richardson=false"]), grid_points=161)
    prm = rough_case.flow_parameters()
    # tol 1e-12: ten times the residual's round-off floor here (1.1-1.2e-13), so that when the
    # iteration stops does not depend on the round-off of the starting state
    problem = DiscreteProblem(prm, disc.Grid.uniform(161), NewtonOptions(tol=1e-12))
    result = problem.solve(perturbed_state(sol, scale=3e-3))
    h = np.array(result.history)
    print("residual history:", ", ".join(f"{v:.2e}" for v in h))
    assert result.iterations <= 6
    # each step squares the error: r_{k+1} ≤ C r_k², with C = O(1..100)
    late = h[1:][h[:-1] < 1e-2]
    prev = h[:-1][h[:-1] < 1e-2]
    assert np.all(late[:-1] <= 100.0 * prev[:-1] ** 2 + 1e-12)  # 1e-12: the round-off floor


def test_uniform_grid_is_numpy_linspace():
    # Grid.uniform builds the nodes without np.linspace's set-up: the same numbers, bit for bit
    for n in (3, 4, 21, 81, 161, 321, 641, 1281, 2561, 10241):
        np.testing.assert_array_equal(disc.Grid.uniform(n).Y, np.linspace(0.0, 1.0, n))
