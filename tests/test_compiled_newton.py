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


def _chain(prm, x, grid, targets, options, compiled_chain):
    from chutecli.numerics import steady

    if compiled_chain:
        return steady.refine(prm, x, grid, targets, options)
    # the Python chain refine runs when the compiled one does not apply: interpolate_state, then the
    # (compiled) Newton loop, grid by grid
    results = []
    for target in targets:
        r = DiscreteProblem(prm, target, options).solve(
            x if target == grid else steady.interpolate_state(x, grid, target, prm))
        results.append(r)
        if not r.converged:
            break
        x, grid = r.x, target
    return results, None


@pytest.mark.parametrize("theta,hd", [(16.0, 10.0), (16.0, 60.0)])
def test_a_refinement_chain_in_one_call_matches_the_python_chain(smooth_case, theta, hd):
    """steady.refine's compiled chain (compiled/newton.py::refine_box): interpolation, Newton and the
    functionals of each grid in one call, the same numbers as the Python chain to round-off, and
    m_T*, ṁ*, u*_slip as Solution computes them from the states (Solution.holdup etc.)."""
    from chutecli.solution import solution_from_state

    sol = chutecli.solve(smooth_case.with_flow(theta_deg=theta, H_over_d=hd), grid_points=81)
    prm, grid = sol.parameters, disc.Grid(sol.Y)
    u, lnT, G, S, z = disc.split(sol.state)
    x0 = disc.join(1.01 * u, lnT + np.log(1.01), G, S, z)  # a start that needs Newton steps on every grid
    # uniform refinements, then a non-uniform grid of as many points (an interpolation between them)
    targets = [disc.Grid.uniform(n) for n in (21, 41, 81, 161)] + [disc.Grid.top_clustered(161, 1e-3)]
    options = NewtonOptions(tol=1e-10)
    with kernels(True):
        results, q = _chain(prm, x0, grid, targets, options, True)
        reference, none = _chain(prm, x0, grid, targets, options, False)
    assert none is None and q.shape == (len(targets), 3)
    assert len(results) == len(reference) == len(targets)
    for r, ref, target in zip(results, reference, targets):
        assert r.converged and ref.converged and r.backend == "compiled"
        assert r.iterations == ref.iterations and r.message == ref.message
        np.testing.assert_allclose(r.history, ref.history, rtol=1e-6, atol=1e-13)
        np.testing.assert_allclose(r.x, ref.x, rtol=1e-11, atol=1e-13)
    for row, r, target in zip(q, results, targets):
        s = solution_from_state(r.x, target, prm, case_name="", start="", converged=True, residual_norm=0.0,
                                iterations=0)
        # the same terms summed as numpy sums them: the same bits (nu from the same exp, the tests'
        # numpy runs without AVX-512, conftest.py)
        assert row.tolist() == [s.holdup, s.flow_rate, s.slip_velocity]


def test_the_pairwise_sum_is_numpys():
    from chutecli.numerics.compiled.newton import _pairwise_sum

    rng = np.random.default_rng(15)
    for n in [*range(1, 300), 640, 641, 1280, 2560, 5121]:
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3, n)
        assert _pairwise_sum(a, 0, n) == a.sum(), n
        assert _pairwise_sum(a, 1, n - 1) == a[1:].sum(), n


def test_a_refinement_chain_stops_at_the_first_grid_that_fails(smooth_case):
    from chutecli.numerics import steady

    sol = chutecli.solve(smooth_case, grid_points=81)
    prm, grid = sol.parameters, disc.Grid(sol.Y)
    u, lnT, G, S, z = disc.split(sol.state)
    x0 = disc.join(1.1 * u, lnT, G, S, z)
    targets = [disc.Grid.uniform(n) for n in (41, 81, 161)]
    for on in (True, False):
        with kernels(on):
            results, q = steady.refine(prm, x0, grid, targets, NewtonOptions(tol=1e-10, maxiter=1))
        assert len(results) == 1 and not results[0].converged
        assert results[0].message == "iteration limit reached" and results[0].iterations == 1
        assert (q is None) == (not on)
    with kernels(True):
        # a grid the same as the start's: Newton from the state as it is, no interpolation
        results, q = steady.refine(prm, sol.state, grid, [grid], NewtonOptions())
        direct = DiscreteProblem(prm, grid, NewtonOptions()).solve(sol.state)
    assert_same(results[0], direct)


@pytest.mark.parametrize("theta,hd", [(16.0, (5.0, 15.0)), (17.0, (1.0, 60.0))])
def test_the_compiled_corrector_is_the_python_corrector(smooth_case, theta, hd):
    """compiled.newton.bordered_correct (the sweep's extrapolation, analysis/sweep_accuracy._Corrector)
    against Continuation.correct and step_from on the same bordered system: traced points carried to
    the grid with every cell halved and re-converged on the normal plane (ds = 0, from the carried
    point), and steps of ±0.01 and 0.05 along the curve from there (with the new tangent).  Both run
    the same box and band kernels; the elimination's dot products are summed in another order, so
    the iterates agree to round-off, not bit for bit, and so do the iteration counts."""
    from chutecli.analysis import sweep_accuracy as sa
    from chutecli.numerics.continuation import Continuation
    from chutecli.tracing import TRACE_DEFAULTS, trace_inclination

    trace = trace_inclination(smooth_case, theta, hd, 161)
    level = sa.Level(smooth_case, trace.prm, 161, 321)
    assert level.cont._compiled
    python = Continuation(level.family, **{**TRACE_DEFAULTS, "tol": smooth_case.numerics.tolerance})
    checked = 0
    for c in trace.curves:
        for pt in c.points[::15]:
            x0 = sa.carry(pt.x, trace.grid, level.grid)
            t0 = sa.carry(pt.tangent_x, trace.grid, level.grid)
            w = level.family.weights(x0, pt.p)
            a, b = python.correct(x0, pt.p, t0, pt.tangent_p, 0.0, w), level.cont.correct(x0, pt.p, t0, pt.tangent_p,
                                                                                          0.0, w)
            assert (a is None) == (b is None)
            if a is None:
                continue
            assert a[2] == b[2] and b[3] is None
            np.testing.assert_allclose(b[0], a[0], rtol=1e-11, atol=1e-11)
            assert b[1] == pytest.approx(a[1], rel=1e-13, abs=1e-13)
            q = python.point(a[0], a[1], *python.tangent(a[0], a[1], (t0, pt.tangent_p)), pt.s)
            for ds in (-0.01, 0.01, 0.05):
                s1, s2 = python.step_from(q, ds), level.cont.step_from(q, ds)
                assert (s1 is None) == (s2 is None)
                if s1 is None:
                    continue
                assert s1.iterations == s2.iterations and s1.s == s2.s
                np.testing.assert_allclose(s2.x, s1.x, rtol=1e-11, atol=1e-11)
                np.testing.assert_allclose(s2.tangent_x, s1.tangent_x, rtol=1e-9, atol=1e-11)
                assert s2.tangent_p == pytest.approx(s1.tangent_p, rel=1e-9, abs=1e-12)
                for k, v in s1.values.items():
                    assert s2.values[k] == pytest.approx(v, rel=1e-11)
                checked += 1
    assert checked >= 10
