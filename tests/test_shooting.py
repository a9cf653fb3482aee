"""chutecli/numerics/shooting.py: the surface conditions, the base residual, the scans and the shots.

Checked against independent evaluations: the boundary conditions in the
paper's dimensional form written with the test's own kinetic theory
(tests/reference_theory.py); the normal-momentum balance Σ(0) − Σ(1) = A∫ν dY
and the adaptive shot's integrated totals against Simpson's rule on its dense
output; the refined scan against a uniform scan 40 times finer; and each root
of :func:`find_roots` against single shots on either side of it.  The crowded
roots next to a region with no trajectory (rough 19°, H/d = 60) are in
tests/test_crowded_roots.py; the compiled and numpy paths are compared in
tests/test_compiled_scan.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_theory import (
    BASES,
    E_P,
    NU0,
    Scales,
    make_prm,
    n_f_ref,
    p_c_ref,
    wall_dissipation_ref,
    wall_shear_ref,
)
from scipy.integrate import simpson

from chutecli.case import apply_overrides
from chutecli.numerics import shooting

ETA = 0.5 * (1.0 + E_P)
LNT = np.linspace(*shooting.LN_T_TOP_RANGE, 145)


@pytest.fixture(scope="module")
def smooth16():
    """Smooth base, 16°, H = 2 cm (A = 20): one state (tests/integration/test_convergence.py)."""
    return make_prm("smooth", 16.0, 2.0), Scales(16.0, 2.0)


@pytest.fixture(scope="module")
def rough19(rough_case):
    """Rough 19°, H/d = 10: three states (a dense block, an intermediate and a loose flow)."""
    return rough_case.flow_parameters(19.0, 10.0)


def _nu(z, prm):
    return prm.nu0 * np.exp(z) / (1.0 + np.exp(z))


# --- boundary conditions -----------------------------------------------------------------------------

def test_surface_state_satisfies_the_dimensional_force_balance(smooth16):
    """Force-balance surface: at ν(1), T(1) the total normal stress p_c + N_f equals the weight of the top
    layer (π/6)(ν/ν0)^{2/3} ρp g d cosθ (3.7)–(3.8); no energy flux (3.6); velocity relative to the surface."""
    prm, sc = smooth16
    lnT = np.array([-20.0, -3.0, -0.5, 0.0, 2.0, 8.0])
    z, lt, Gs, u = shooting.surface_state(lnT, prm)
    nu = _nu(z, prm)
    T_dim = np.exp(lnT) * sc.temperature
    load = math.pi / 6 * (nu / NU0) ** (2 / 3) * sc.stress
    np.testing.assert_allclose(p_c_ref(nu, T_dim, ETA) + n_f_ref(nu), load, rtol=1e-9)
    np.testing.assert_array_equal(lt, lnT)
    assert np.all(Gs == 0.0) and np.all(u == 0.0)
    assert np.all(np.diff(nu) < 0)  # a hotter surface is looser


def test_base_mismatch_is_the_dimensional_base_conditions(smooth16):
    """At Y = 0: the slip velocity from the wall shear balance S_c(u_sl) + N_f tanδ = (p_c + N_f) tanθ
    ((2.4), the layer's shear stress at the wall), and the mismatch (G − G_base)/A² with G_base from
    κ dT/dy = 𝒟 − u_sl S_c (2.5)–(2.6) scaled by ρp d (g d cosθ)^{3/2}/H and T*^{3/2}."""
    prm, sc = smooth16
    b = BASES["smooth"]
    tan_delta = math.tan(math.radians(b["delta_deg"]))
    for nu, T_star in ((0.3, 2.0), (0.52, 0.05), (0.6, 1e-3)):
        T = T_star * sc.temperature
        sigma = p_c_ref(nu, T, ETA) + n_f_ref(nu)
        S_c_per_speed = wall_shear_ref(nu, T, 1.0, b["phi_w"])  # S_c is linear in u_sl
        u_sl = (sigma * sc.tan_theta - n_f_ref(nu) * tan_delta) / S_c_per_speed
        G_base = (wall_dissipation_ref(nu, T, b["e_w"]) - u_sl * S_c_per_speed * u_sl) / sc.energy_flux / T_star**1.5
        offset = 0.7
        y0 = np.array([math.log(nu / (NU0 - nu)), math.log(T_star), G_base + offset, 0.0])
        mismatch, slip_velocity = shooting.base_mismatch(y0, prm)
        assert slip_velocity == pytest.approx(u_sl / sc.velocity, rel=1e-9)
        assert mismatch == pytest.approx(offset / prm.A**2, rel=1e-7)


def test_scan_heights(smooth_case):
    """Uniform RK4 steps from Y = 1 to 0 for a sharp surface; under the asymptotic surface the first step
    is FIRST_STEP and the steps grow (by at most ×1.1 a step) to at most 1/n_steps, still from 1 to 0."""
    sharp = shooting.scan_heights(smooth_case.flow_parameters(16.0, 20.0), 50)
    np.testing.assert_allclose(sharp, np.linspace(1.0, 0.0, 51), atol=1e-15)
    asym = apply_overrides(smooth_case, ["model.free_surface=asymptotic"]).flow_parameters(16.0, 20.0)
    Y = shooting.scan_heights(asym, 50)
    steps = -np.diff(Y)
    assert Y[0] == 1.0 and abs(Y[-1]) < 1e-12 and np.all(steps > 0)
    assert steps[0] == pytest.approx(shooting.FIRST_STEP) and steps.max() <= 1.0 / 50 + 1e-15
    # no step more than 1.1 times the one before (checked where the heights, stored as 1 − depth near
    # Y = 1, resolve a step to better than 1e-4: ulp(1) = 2.2e-16)
    big = steps[:-1] > 1e-12
    assert np.all(steps[1:][big] / steps[:-1][big] <= 1.1 * (1 + 1e-4))


def test_bracket_roots_of_a_function_with_known_roots():
    """sin x on [0, 10] changes sign at π, 2π, 3π; a NaN next to a root hides it; a non-finite run
    between two finite values of opposite sign is no bracket (the scan refines such gaps itself)."""
    x = np.linspace(0.0, 10.0, 101)
    m = np.sin(x)
    pairs = shooting.bracket_roots(x, m)
    assert [int(np.floor(k * np.pi / 0.1)) for k in (1, 2, 3)] == [i for i, _ in pairs]
    assert all(j == i + 1 and x[i] < k * np.pi < x[j] for (i, j), k in zip(pairs, (1, 2, 3)))
    m[32] = np.nan  # x = 3.2, the right neighbour of π
    assert [i for i, _ in shooting.bracket_roots(x, m)] == [62, 94]


# --- scans ------------------------------------------------------------------------------------------

def test_scan_paths_start_at_the_surface_and_end_in_the_mismatch(smooth16):
    prm, _ = smooth16
    lnT = np.array([-2.0, -0.5, 1.0])
    m, paths = shooting.scan(prm, lnT, n_steps=100, return_paths=True)
    assert paths.shape == (101, 4, 3)
    np.testing.assert_array_equal(paths[0], shooting.surface_state(lnT, prm))
    np.testing.assert_allclose(m, shooting.base_mismatch(paths[-1], prm)[0], rtol=1e-12)
    np.testing.assert_array_equal(shooting.scan(prm, lnT, n_steps=100), m)


def test_refined_scan_brackets_the_roots_of_a_much_finer_scan(rough19):
    """Rough 19°, H/d = 10: the refined scan from 145 points brackets the same roots as a uniform scan of
    5800 points, each root inside one bracket (up to the fine spacing)."""
    grid, mismatch, paths = shooting.refined_scan(rough19, LNT)
    assert np.all(np.diff(grid) > 0)
    pairs = shooting.bracket_roots(grid, mismatch)
    fine = np.linspace(*shooting.LN_T_TOP_RANGE, 40 * LNT.size)
    mf = shooting.scan(rough19, fine)
    want = [0.5 * (fine[i] + fine[j]) for i, j in shooting.bracket_roots(fine, mf)]
    assert len(pairs) == len(want) == 3, (len(pairs), want)
    h = fine[1] - fine[0]
    for (i, j), r in zip(pairs, want):
        assert grid[i] - h <= r <= grid[j] + h
    assert sorted(paths) == sorted({k for p in pairs for k in p})  # the paths kept are the brackets'


def test_refined_scan_depths_is_refined_scan_at_each_depth(rough_case):
    prm = rough_case.flow_parameters(19.0, 10.0)
    depths = [5.0, 10.0]
    batch = shooting.refined_scan_depths(prm, depths, LNT)
    for A, (grid, mismatch, _) in zip(depths, batch):
        g1, m1, _ = shooting.refined_scan(prm.with_depth(A), LNT)
        roots = [0.5 * (grid[i] + grid[j]) for i, j in shooting.bracket_roots(grid, mismatch)]
        roots1 = [0.5 * (g1[i] + g1[j]) for i, j in shooting.bracket_roots(g1, m1)]
        assert roots == pytest.approx(roots1, abs=1e-9)


def test_bracket_profiles_blend_the_bracketing_paths(rough19):
    """Each guess lies between its bracket's surface temperatures; at the base its velocity is the slip
    velocity (3.13) of its own base state, and its ln T* at Y = 1 is its ln T*(1)."""
    grid, mismatch, paths = shooting.refined_scan(rough19, LNT)
    Y = np.linspace(0.0, 1.0, 41)
    guesses = shooting.bracket_profiles(rough19, grid, mismatch, paths, Y)
    assert len(guesses) == 3
    for (i, j), (s, z, lnT, Gs, u) in zip(shooting.bracket_roots(grid, mismatch), guesses):
        assert grid[i] <= s <= grid[j]
        assert lnT[-1] == pytest.approx(s, abs=1e-12)
        _, slip_velocity = shooting.base_mismatch(np.array([z[0], lnT[0], Gs[0], 0.0]), rough19)
        assert u[0] == pytest.approx(float(slip_velocity), rel=1e-12)
        assert np.all(np.isfinite(np.concatenate([z, lnT, Gs, u])))


# --- adaptive shots -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def smooth_root(smooth16):
    prm, _ = smooth16
    roots = shooting.find_roots(prm)
    assert len(roots) == 1
    return roots[0]


def test_a_root_is_a_sign_change_of_single_shots(smooth16, smooth_root, rough19):
    """Brent's root (xtol 1e-10) with shots of opposite sign 1e-7 either side; rough 19° has three,
    ascending."""
    prm, _ = smooth16
    s = smooth_root.ln_T_top
    below, above = shooting.shoot(prm, s - 1e-7), shooting.shoot(prm, s + 1e-7)
    assert below.mismatch * above.mismatch < 0
    roots = shooting.find_roots(rough19)
    assert len(roots) == 3 and [r.ln_T_top for r in roots] == sorted(r.ln_T_top for r in roots)
    for r in roots:
        lo, hi = shooting.shoot(rough19, r.ln_T_top - 1e-7), shooting.shoot(rough19, r.ln_T_top + 1e-7)
        assert lo.mismatch * hi.mismatch < 0


def test_shot_balances_the_weight_and_integrates_its_totals(smooth16, smooth_root):
    """Along the adaptive shot: Σ = (p_c + N_f)/(ρp g d cosθ) from the reference theory falls from the
    top-layer load at Y = 1 by A∫ν dY (3.3); the totals it integrates along the way (m_T*, ṁ*) equal
    Simpson's rule on its dense output (20001 points); the slip velocity is its u*(0)."""
    prm, sc = smooth16
    shot = smooth_root
    Y = np.linspace(0.0, 1.0, 20001)
    z, lnT, _, u = shot.at(Y)
    nu, T = _nu(z, prm), np.exp(lnT) * sc.temperature
    Sigma = (p_c_ref(nu, T, ETA) + n_f_ref(nu)) / sc.stress
    holdup = prm.A * simpson(nu, x=Y)
    flow = prm.A**1.5 * math.sqrt(prm.sin_theta) * simpson(nu * u, x=Y)
    assert Sigma[-1] == pytest.approx(math.pi / 6 * (nu[-1] / NU0) ** (2 / 3), rel=1e-8)
    assert Sigma[0] - Sigma[-1] == pytest.approx(holdup, rel=1e-6)
    assert shot.holdup == pytest.approx(holdup, rel=1e-7)
    assert shot.flow_rate == pytest.approx(flow, rel=1e-7)
    assert shot.slip_velocity == pytest.approx(u[0], rel=1e-12)
    assert abs(shot.mismatch) < 1e-6 * abs(shooting.base_mismatch(np.array([z[0], lnT[0], 0.0, 0.0]), prm)[0])


def test_the_fixed_step_scan_and_the_adaptive_shot_agree_in_sign(smooth16, smooth_root):
    prm, _ = smooth16
    s = smooth_root.ln_T_top
    around = s + np.array([-0.3, -0.05, -0.01, 0.01, 0.05, 0.3])
    m = shooting.scan(prm, around)
    shots = [shooting.shoot(prm, v).mismatch for v in around]
    np.testing.assert_array_equal(np.sign(m), np.sign(shots))


def test_a_shot_that_leaves_the_physical_range_is_none(rough_case):
    """Rough 19°, H/d = 60: from ln T*(1) = 1 no trajectory reaches the base (the region with no
    trajectory of tests/test_crowded_roots.py): the scan gives NaN, and the shot None, not a number."""
    prm = rough_case.flow_parameters(19.0, 60.0)
    assert np.isnan(shooting.scan(prm, np.array([1.0]))[0])
    assert shooting.shoot(prm, 1.0, max_evaluations=2000) is None
