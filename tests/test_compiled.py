"""The compiled assembly kernels against the numpy assembly.

The pointwise physics has one text, run on both backends by the tests of
tests/test_backends.py (the ``backend`` fixture); here the assembly: the box
residual, its analytic Jacobian and ∂F/∂ ln A (against the complex-step
Jacobian of the numpy residual, an independent evaluation), the banded LU
(against LAPACK through scipy), and whole solves.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_banded

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import banded, compiled
from chutecli.numerics import discretisation as disc
from chutecli.numerics.steady import interpolate_state
from kernel_support import kernels, needs_numba

pytestmark = needs_numba


def _states(case, theta, H, n):
    """Every converged solution at (θ, H/d), and each one perturbed (a non-zero residual)."""
    sols = chutecli.find_solutions(case, theta_deg=theta, H_over_d=H, grid_points=n)
    assert sols, "no solution to test at"
    rng = np.random.default_rng(3)
    out = []
    for sol in sols:
        grid = disc.Grid(np.asarray(sol.Y, float))
        out.append((sol.parameters, sol.state, grid))
        out.append((sol.parameters, sol.state * (1.0 + 1e-3 * rng.standard_normal(sol.state.size)), grid))
    return out


CASES = [("smooth", [], 16.0, 20.0), ("smooth", ["model.f4=true"], 16.0, 10.0),
         ("rough", [], 19.0, 10.0), ("rough", ["model.kinetic_pressure=false"], 19.0, 5.0),
         ("smooth", ['model.free_surface="asymptotic"'], 16.0, 10.0)]


@pytest.mark.parametrize("base, overrides, theta, H", CASES)
def test_box_kernel_matches_numpy_residual_and_jacobian(smooth_case, rough_case, base, overrides, theta, H):
    case = smooth_case if base == "smooth" else rough_case
    case = apply_overrides(case, overrides) if overrides else case
    states = _states(case, theta, H, 41)
    for grid in (None, disc.Grid.uniform(41), disc.Grid.top_clustered(41, 1e-4)):
        for prm, x0, own in states:
            # on the solution's own grid, and carried to a uniform and a top-clustered one
            x = x0 if grid is None else interpolate_state(x0, own, grid, prm)
            g = own if grid is None else grid
            with kernels(False):
                F_ref = disc.residual(x, g, prm)
                _, ab_ref, Fp_ref = disc.residual_and_jacobian(x, g, prm)
            with kernels(True):
                F = disc.residual(x, g, prm)
                F2, ab, Fp = disc.residual_and_jacobian(x, g, prm)
            scale = np.max(np.abs(F_ref)) + 1e-300
            np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-12 * max(scale, 1.0))
            # the top rows of a numpy condition: real evaluation vs the real part of the complex step
            np.testing.assert_allclose(F, F2, rtol=0, atol=1e-14 * max(scale, 1.0))
            # entrywise, relative to each row's largest entry
            J_ref = disc.banded_jacobian(g.n_points).to_dense(ab_ref)
            J = disc.banded_jacobian(g.n_points).to_dense(ab)
            row_scale = np.max(np.abs(J_ref), axis=1, keepdims=True)
            assert np.max(np.abs(J - J_ref) / row_scale) < 1e-11
            np.testing.assert_allclose(Fp, Fp_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(Fp_ref)))
            # nothing is written outside the band's pattern
            outside = np.ones_like(ab, dtype=bool)
            pat = disc.banded_jacobian(g.n_points)
            outside[pat.band_rows, pat.cols] = False
            assert np.all(ab[outside] == 0.0)


def test_box_kernel_is_skipped_where_it_does_not_apply(smooth_case):
    from chutecli.numerics.compiled import box

    sol = chutecli.solve(smooth_case, grid_points=21)
    prm, x = sol.parameters, sol.state
    assert box.supports(x, prm, 0.0)
    assert not box.supports(x, prm, 1e-3)                               # rounded locking kink
    assert not box.supports(x + 0j, prm, 0.0)                           # complex step
    assert not box.supports(np.stack([x, x]), prm, 0.0)                 # batch
    assert not box.supports(x, prm.at_depth(np.array([10.0, 20.0])), 0.0)  # batch of depths
    asym = apply_overrides(smooth_case, ["model.free_surface=\"asymptotic\""]).flow_parameters()
    assert box.supports(x, asym, 0.0)  # its two top rows come from the numpy condition


def test_band_lu_matches_lapack():
    rng = np.random.default_rng(7)
    for n, kl, ku in [(405, 6, 6), (61, 2, 3), (5, 6, 6), (40, 0, 1), (40, 1, 1)]:
        ab = rng.standard_normal((kl + ku + 1, n))
        b = rng.standard_normal(n)
        ref = solve_banded((kl, ku), ab, b)
        dense = np.zeros((n, n))
        for i in range(n):
            for j in range(max(0, i - kl), min(n, i + ku + 1)):
                dense[i, j] = ab[ku + i - j, j]
        for on in (True, False):
            with kernels(on):
                lu = banded.BandLU(ab, kl, ku)
                assert lu.info == 0
                x = lu.solve(b)
                np.testing.assert_allclose(x, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
                np.testing.assert_allclose(banded.matvec(ab, kl, ku, ref), dense @ ref, rtol=1e-12, atol=1e-12)
    # a zero pivot is reported as LAPACK does (1-based column), and solve() raises
    ab = np.zeros((13, 20))
    ab[6] = 1.0
    ab[6, 5] = 0.0
    for on in (True, False):
        with kernels(on):
            assert banded.BandLU(ab, 6, 6).info == 6
            with pytest.raises(np.linalg.LinAlgError):
                banded.solve(ab, (6, 6), np.ones(20))


@pytest.mark.parametrize("base, theta, H", [("smooth", 16.0, 20.0), ("rough", 19.0, 10.0)])
def test_solutions_are_the_same_with_and_without_kernels(smooth_case, rough_case, base, theta, H):
    case = smooth_case if base == "smooth" else rough_case
    found = {}
    for on in (False, True):
        with kernels(on):
            found[on] = chutecli.find_solutions(case, theta_deg=theta, H_over_d=H, grid_points=81)
    assert len(found[True]) == len(found[False]) >= 1
    for a, b in zip(found[False], found[True]):
        assert a.converged and b.converged
        assert b.holdup == pytest.approx(a.holdup, rel=1e-10)
        assert b.flow_rate == pytest.approx(a.flow_rate, rel=1e-10)
        np.testing.assert_allclose(b.state, a.state, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("base, theta, H, ln_T_top", [("smooth", 18.0, 40.0, 1.8262595609), ("rough", 19.0, 10.0, -2.0),
                                                     ("rough", 19.0, 60.0, -20.0)])
def test_adaptive_shooting_is_the_same_with_and_without_kernels(smooth_case, rough_case, base, theta, H, ln_T_top):
    from chutecli.numerics import shooting

    case = smooth_case if base == "smooth" else rough_case
    prm = case.flow_parameters(theta_deg=theta, H_over_d=H)
    shots = {}
    for on in (False, True):
        with kernels(on):
            shots[on] = shooting.shoot(prm, ln_T_top)
    if shots[False] is None:
        assert shots[True] is None
        return
    a, b = shots[False], shots[True]
    # LSODA is deterministic: the same right-hand side values give the same steps
    assert b.solution.nfev == a.solution.nfev
    for name in ("mismatch", "slip_velocity", "holdup", "flow_rate"):
        assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-12, abs=1e-300), name
    Y = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(np.array(b.at(Y)), np.array(a.at(Y)), rtol=1e-12, atol=1e-14)


def test_every_compiled_function_is_stamped_with_the_digest_of_its_sources():
    """numba keys its cache on each function's own file, but a cached kernel has its callees (the
    model's functions, compiled by compiled/physics.py) compiled into it.  compiled.jit stamps every
    cache entry with the digest of all the source files compiled code comes from, so an edit of any
    of them makes the whole cache stale: each compiled function must come from one of those files."""
    from pathlib import Path

    from chutecli.numerics.compiled import band, box, newton, physics, scan  # noqa: F401  (all of them)

    files = {p.resolve() for p in compiled.source_files()}
    assert len(compiled.dispatchers) > 30
    for d in compiled.dispatchers:
        assert Path(d.py_func.__code__.co_filename).resolve() in files, d.py_func.__qualname__
        assert d._cache._cache_file._source_stamp == ("chutecli", compiled.sources_digest())
    # the model's own functions are compiled, not copies of them
    from chutecli.model import equations

    assert physics.eq.slip_velocity.py_func.__code__ is equations.slip_velocity.__code__


def test_kernel_refuses_a_state_that_does_not_fit_the_grid(smooth_case):
    sol = chutecli.solve(smooth_case, grid_points=21)
    with kernels(True):
        for grid in (disc.Grid.uniform(41), disc.Grid.uniform(11)):
            with pytest.raises(ValueError):
                disc.residual(sol.state, grid, sol.parameters)
            with pytest.raises(ValueError):
                disc.residual_and_jacobian(sol.state, grid, sol.parameters)


def test_kernel_gives_non_finite_values_where_numpy_does(smooth_case):
    """At the edge of the physical range (ν(0) = ν0 in floating point) both paths give non-finite
    values; the kernel must not raise (Newton's line search relies on seeing them)."""
    sol = chutecli.solve(apply_overrides(smooth_case, ["numerics.richardson=false"]), grid_points=21)
    x = sol.state.copy()
    x[4] = 40.0  # z = logit ν at the base
    for on in (False, True):
        with kernels(on):
            F, ab, Fp = disc.residual_and_jacobian(x, disc.Grid.uniform(21), sol.parameters)
            assert not (np.all(np.isfinite(F)) and np.all(np.isfinite(ab)))


def test_workers_follow_the_parents_kernel_setting():
    old = compiled.wanted()
    old_threads = compiled.set_scan_threads(None)
    try:
        compiled.one_thread_per_process(False)
        assert not compiled.enabled()
        compiled.one_thread_per_process(True)
        assert compiled.enabled()
        assert compiled.scan_threads() == 1
    finally:
        compiled.set_enabled(old)
        compiled.set_scan_threads(old_threads)


def test_a_numba_that_fails_to_import_falls_back_to_numpy(tmp_path):
    """A numba that is installed but cannot be imported (e.g. built for another numpy)."""
    import subprocess
    import sys

    fake = tmp_path / "numba"
    fake.mkdir()
    (fake / "__init__.py").write_text('raise ImportError("Numba needs NumPy 1.0 or less")\n')
    code = ("import warnings, chutecli\n"
            "from chutecli.numerics import compiled\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    sol = chutecli.solve(chutecli.default_case(), grid_points=41)\n"
            "print(compiled.enabled(), sol.converged, any('numpy path' in str(x.message) for x in w))\n")
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path), "CHUTECLI_KERNELS": "numba"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True"]
