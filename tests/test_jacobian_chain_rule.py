"""The numpy path's chain-rule Jacobian against the complex-step Jacobian of the whole residual.

:func:`chutecli.numerics.discretisation.chain_rule_jacobian` writes the chain rule out above the
model's pointwise functions (as the compiled box kernel does) instead of pushing ten complex
copies of the state through the residual; the two are the same matrix to round-off, for every
model option and free-surface condition it serves.  The complex-step Jacobian is itself checked
against central differences in tests/test_discretisation.py.
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import compiled
from chutecli.numerics import discretisation as disc
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions


def numpy_path():
    was = compiled.enabled()
    compiled.set_enabled(False)
    return was


@pytest.mark.parametrize("which, theta, hd, overrides", [
    ("smooth", 16.0, 10.0, []),
    ("smooth", 16.0, 10.0, ["model.f4=true"]),
    ("smooth", 16.0, 10.0, ["model.kinetic_pressure=false"]),
    ("smooth", 16.0, 20.0, ["model.free_surface=asymptotic"]),
    ("rough", 19.0, 20.0, []),  # a locked layer at the base: the kink's cell moments matter
])
def test_chain_rule_equals_complex_step(smooth_case, rough_case, which, theta, hd, overrides):
    case = (smooth_case if which == "smooth" else rough_case).with_flow(theta_deg=theta, H_over_d=hd)
    case = apply_overrides(case, overrides + ["numerics.richardson=false"])
    sol = chutecli.solve(case, grid_points=41)
    prm, grid = sol.parameters, disc.Grid(sol.Y)
    was = numpy_path()
    try:
        rng = np.random.default_rng(1)
        for x in (sol.state, sol.state * (1.0 + 1e-2 * rng.standard_normal(sol.state.size))):
            assert disc.chain_rule_applies(x, prm, 0.0)
            ab = disc.chain_rule_jacobian(x, grid, prm)
            _, ab_cs = disc.banded_jacobian(grid.n_points).evaluate(x, lambda X: disc.residual(X, grid, prm))
            # entrywise, relative to the largest entry of the column (columns are O(1) apart in scale)
            scale = np.max(np.abs(ab_cs), axis=0)
            assert np.max(np.abs(ab - ab_cs) / scale) < 1e-12
            # the same band pattern: nothing where the complex step has exact zeros
            assert np.all(ab[ab_cs == 0.0] == 0.0)
    finally:
        compiled.set_enabled(was)


def test_chain_rule_serves_only_what_it_covers(smooth_case):
    prm = smooth_case.flow_parameters()
    n = disc.CHAIN_RULE_MIN_POINTS
    x = np.ones(5 * n)
    was = numpy_path()
    try:
        assert disc.chain_rule_applies(x, prm, 0.0)
        assert not disc.chain_rule_applies(np.ones(5 * (n - 1)), prm, 0.0)  # small N: the complex step is cheaper
        assert not disc.chain_rule_applies(x, prm, 1e-3)  # a rounded kink: evaluated at the midpoint
        assert not disc.chain_rule_applies(x + 0j, prm, 0.0)
        assert not disc.chain_rule_applies(np.ones((2, 5 * n)), prm, 0.0)
        assert not disc.chain_rule_applies(x, prm.at_depth(np.array([10.0, 11.0])), 0.0)
    finally:
        compiled.set_enabled(was)


def test_evaluate_reuses_the_residual_of_the_accepted_step(smooth_case):
    """Newton evaluates F at the trial it accepts, then (F, J) there: the second F is not recomputed,
    and is the residual itself; at any other state both are computed afresh."""
    sol = chutecli.solve(apply_overrides(smooth_case, ["numerics.richardson=false"]), grid_points=41)
    prm, grid = sol.parameters, disc.Grid(sol.Y)
    was = numpy_path()
    try:
        problem = DiscreteProblem(prm, grid, NewtonOptions())
        x = sol.state * 1.001
        y = sol.state * 0.999
        F = problem.residual(x)
        F2, ab = problem.evaluate(x.copy())
        assert F2 is F
        np.testing.assert_array_equal(ab, disc.chain_rule_jacobian(x, grid, prm))
        Fy, _ = problem.evaluate(y)
        np.testing.assert_array_equal(Fy, disc.residual(y, grid, prm))
        x[0] += 1.0  # the caller's array changed after the residual: not the state it was taken at
        F3, _ = problem.evaluate(x)
        np.testing.assert_array_equal(F3, disc.residual(x, grid, prm))
    finally:
        compiled.set_enabled(was)


def test_numpy_newton_matches_compiled(rough_case):
    """The numpy loop (chain-rule Jacobian) and the compiled loop reach the same state to round-off."""
    sol = chutecli.solve(apply_overrides(rough_case, ["numerics.richardson=false"]), grid_points=81)
    prm, grid = sol.parameters, disc.Grid(sol.Y)
    x0 = sol.state * (1.0 + 3e-3 * np.random.default_rng(2).standard_normal(sol.state.size))
    compiled_result = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-11)).solve(x0)
    was = numpy_path()
    try:
        numpy_result = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-11)).solve(x0)
    finally:
        compiled.set_enabled(was)
    assert numpy_result.backend.startswith("numpy") and compiled_result.backend == "compiled"
    assert numpy_result.converged and compiled_result.converged
    assert numpy_result.iterations == compiled_result.iterations
    np.testing.assert_allclose(numpy_result.x, compiled_result.x, rtol=1e-10, atol=1e-12)
