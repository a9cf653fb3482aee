"""The compiled Newton loop (chutecli/numerics/compiled/newton.py) against the Python loop it mirrors.

Both run the same kernels for the residual, the Jacobian and the banded LU;
the loops around them must then produce the same numbers: the same iterates
bit for bit, the same residual history, iteration count and message, on
every outcome the Python loop has.
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import shooting
from chutecli.numerics import discretisation as disc
from chutecli.numerics.newton import NEWTON_DEFAULTS, newton
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles
from kernel_support import kernels, needs_numba


@pytest.fixture
def smooth_case(smooth_case):
    """Plain n-point solves (numerics.richardson = false): these tests use the state on the grid asked for."""
    return apply_overrides(smooth_case, ["numerics.richardson=false"])

pytestmark = needs_numba


def python_loop(problem, x0, min_damping=NEWTON_DEFAULTS["min_damping"]):
    """The reference: the Python loop of numerics/newton.py on the same problem (kernels on)."""
    return newton(x0, problem.evaluate, problem.residual, disc.BANDWIDTH, tol=problem.options.tol,
                  maxiter=problem.options.maxiter, max_step=problem._max_step, min_damping=min_damping)


def compiled_loop(problem, x0, min_damping=NEWTON_DEFAULTS["min_damping"]):
    from chutecli.numerics.compiled import newton as cn

    assert cn.supports(x0, problem.prm, problem.options.lock_smoothing)
    return cn.solve(x0, problem.grid, problem.prm, problem.options.tol, problem.options.maxiter,
                    problem._max_step, min_damping)


def assert_same(a, b):
    assert a.message == b.message
    assert a.converged == b.converged
    assert a.iterations == b.iterations
    assert a.residual_norm == b.residual_norm
    assert a.history == b.history
    np.testing.assert_array_equal(a.x, b.x)


def scan_guesses(prm, grid):
    """Every profile the surface-temperature scan brackets (the guesses chutecli.api starts from)."""
    lnT, mismatch, paths = shooting.refined_scan(prm, np.linspace(*shooting.LN_T_TOP_RANGE, 145))
    return [state_from_profiles(prm, u, lt, G, z)
            for _, z, lt, G, u in shooting.bracket_profiles(prm, lnT, mismatch, paths, grid.Y)]


CASES = [
    ("smooth", [], 16.0, 5.0),
    ("smooth", [], 16.0, 20.0),
    ("rough", [], 19.0, 20.0),
    ("rough", [], 19.0, 5.0),
    ("smooth", ["model.f4=true"], 16.0, 10.0),
    ("smooth", ["model.kinetic_pressure=false"], 16.0, 10.0),
]


@pytest.mark.parametrize("base,overrides,theta,hd", CASES)
@pytest.mark.parametrize("grid_kind", ["uniform", "stretched"])
def test_same_iterates_from_the_scan_guesses(smooth_case, rough_case, base, overrides, theta, hd, grid_kind):
    case = smooth_case if base == "smooth" else rough_case
    case = apply_overrides(case, overrides) if overrides else case
    prm = case.flow_parameters(theta, hd)
    grid = disc.Grid.uniform(81) if grid_kind == "uniform" else disc.Grid(np.linspace(0.0, 1.0, 81) ** 1.3)
    problem = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-10, maxiter=40))
    guesses = scan_guesses(prm, grid)
    assert guesses
    outcomes = set()
    with kernels(True):
        for x0 in guesses:
            ref = python_loop(problem, x0)
            got = compiled_loop(problem, x0)
            assert_same(got, ref)
            assert_same(problem.solve(x0), ref)  # and DiscreteProblem.solve takes the compiled loop
            outcomes.add(ref.message.split(" (")[0])
    # rough 19° at H/d = 20 also has a guess that damps through all 40 steps (iteration limit)
    assert "converged" in outcomes


def test_every_outcome_matches(smooth_case):
    """Converged, iteration limit, failed line search, non-finite start: the same result either way."""
    sol = chutecli.solve(smooth_case, grid_points=41)
    prm, grid = sol.parameters, disc.Grid.uniform(41)
    far = sol.state.copy()
    far[1::5] += 3.0       # ln T* three units off everywhere
    far[4::5] -= 2.0
    nan_start = sol.state.copy()
    nan_start[7] = np.nan
    runs = [
        (NewtonOptions(tol=1e-10, maxiter=60), sol.state * (1 + 1e-3), NEWTON_DEFAULTS["min_damping"]),
        (NewtonOptions(tol=0.0, maxiter=2), sol.state * (1 + 1e-3), NEWTON_DEFAULTS["min_damping"]),
        (NewtonOptions(tol=1e-10, maxiter=60), far, 1.0),          # only λ = 1 allowed
        (NewtonOptions(tol=1e-10, maxiter=60), far, NEWTON_DEFAULTS["min_damping"]),
        (NewtonOptions(tol=1e-10, maxiter=60), nan_start, NEWTON_DEFAULTS["min_damping"]),
    ]
    seen = set()
    with kernels(True):
        for options, x0, min_damping in runs:
            problem = DiscreteProblem(prm, grid, options)
            ref = python_loop(problem, x0, min_damping)
            assert_same(compiled_loop(problem, x0, min_damping), ref)
            seen.add(ref.message.split(" (")[0])
    assert {"converged", "iteration limit reached", "line search failed",
            "residual is not finite at the starting guess"} <= seen


def test_a_state_at_the_edge_falls_back_to_the_python_loop(smooth_case):
    """numba raises on a complex division by zero where numpy gives inf/nan: the compiled loop
    then hands the solve back to the Python loop, so DiscreteProblem.solve still matches it."""
    sol = chutecli.solve(smooth_case, grid_points=21)
    x0 = sol.state.copy()
    x0[4] = 40.0  # z = logit ν at the base: ν(0) = ν0 in floating point
    problem = DiscreteProblem(sol.parameters, disc.Grid.uniform(21))
    with kernels(True):
        ref = python_loop(problem, x0)
        assert_same(problem.solve(x0), ref)
    assert not ref.converged


def test_other_free_surfaces_use_the_python_loop(smooth_case, monkeypatch):
    from chutecli.numerics.compiled import newton as cn

    case = apply_overrides(smooth_case, ["model.free_surface=asymptotic"])
    sol = chutecli.solve(case, grid_points=41)
    assert not cn.supports(sol.state, sol.parameters, 0.0)

    def boom(*a, **k):
        raise AssertionError("the compiled loop must not run for this surface")

    monkeypatch.setattr(cn, "solve", boom)
    with kernels(True):
        assert DiscreteProblem(sol.parameters, disc.Grid(sol.Y)).solve(sol.state).converged


def test_kernels_off_never_calls_the_compiled_loop(smooth_case, monkeypatch):
    from chutecli.numerics.compiled import newton as cn

    def boom(*a, **k):
        raise AssertionError("kernels are off")

    monkeypatch.setattr(cn, "solve", boom)
    with kernels(False):
        assert chutecli.solve(smooth_case, grid_points=41).converged


def test_huge_iteration_limits_and_bad_step_limits(smooth_case):
    """A "practically unlimited" maxiter runs the Python loop (the kernel would allocate the whole
    history up front); step limits of the wrong length are refused instead of read past their end."""
    from chutecli.numerics.compiled import newton as cn

    sol = chutecli.solve(smooth_case, grid_points=21)
    grid, x0 = disc.Grid.uniform(21), sol.state * (1 + 1e-3)
    with kernels(True):
        assert cn.solve(x0, grid, sol.parameters, 1e-10, cn.MAX_ITERATIONS + 1, None, 1 / 1024) is None
        big = DiscreteProblem(sol.parameters, grid, NewtonOptions(maxiter=10**12))
        assert_same(big.solve(x0), python_loop(big, x0))
        with pytest.raises(ValueError, match="max_step"):
            cn.solve(x0, grid, sol.parameters, 1e-10, 60, np.ones(5), 1 / 1024)
