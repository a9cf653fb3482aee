"""chutecli/solution.py: the derived quantities of a Solution, against independent evaluations.

Two kinds of check.  On profiles with closed-form integrals (a Solution built
from polynomials on a grid) the headline numbers must equal the exact
integrals up to the trapezium rule's O(h²).  On converged solutions they must
agree with the test's own quadrature (Simpson's rule), the test's own
kinetic theory (tests/reference_theory.py) and the normal-momentum balance
Σ(0) − Σ(1) = A ∫ν dY (Σ′ = −Aν, (3.3)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_theory import D_CM, NU0, RHO_P, SIN_PHI, G, n_f_ref
from scipy.integrate import simpson

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import discretisation as disc
from chutecli.solution import (
    REGIMES,
    Solution,
    classify_regime,
    locked_length,
    solution_from_state,
)

THETA, HD = 16.0, 20.0


def profile_solution(prm, Y, nu, u, T=None, Sigma=None):
    """A Solution holding given profiles (not a solution of the equations: a carrier for the formulas)."""
    T = np.full_like(Y, 0.5) if T is None else T
    Sigma = np.linspace(1.0, 0.1, Y.size) if Sigma is None else Sigma
    return Solution(case_name="profiles", theta_deg=math.degrees(prm.theta), H_over_d=prm.A, Y=Y, nu=nu,
                    u_star=u, T_star=T, Sigma_star=Sigma, flux_star=np.zeros_like(Y), parameters=prm,
                    start="test", converged=True, residual_norm=0.0, iterations=0)


@pytest.fixture(scope="module")
def prm(smooth_case):
    return smooth_case.flow_parameters(THETA, HD)


@pytest.fixture(scope="module")
def converged(smooth_case):
    """Smooth 16°, H/d = 20: a block on a shear layer, on N = 81 and (warm) N = 161."""
    coarse = chutecli.solve(smooth_case, theta_deg=THETA, H_over_d=HD, grid_points=81)
    fine = chutecli.solve(smooth_case, theta_deg=THETA, H_over_d=HD, grid_points=161, initial=coarse)
    return coarse, fine


# --- profiles with closed-form integrals ---------------------------------------------------------------

@pytest.mark.parametrize("grid", ["uniform", "random"])
def test_holdup_and_flow_rate_are_the_scaled_integrals(prm, grid):
    """ν = 0.3 + 0.2Y², u* = 1 + Y: ∫ν dY = 11/30, ∫νu* dY = 17/30 exactly, so
    m_T* = A·11/30 and ṁ* = A^{3/2}(sinθ)^½·17/30 (docs/model.md §6), to the
    trapezium rule's error h²/12·max|f″| < 1e-7 on these grids (uniform or not)."""
    rng = np.random.default_rng(3)
    Y = np.linspace(0.0, 1.0, 2001) if grid == "uniform" else \
        np.concatenate([[0.0], np.sort(rng.uniform(0.0, 1.0, 4000)), [1.0]])
    nu, u = 0.3 + 0.2 * Y**2, 1.0 + Y
    sol = profile_solution(prm, Y, nu, u)
    h = np.max(np.diff(Y))
    bound = h**2 / 12 * 2.0  # |f''| ≤ 1.6 for ν u*
    assert sol.holdup == pytest.approx(HD * 11 / 30, abs=HD * bound)
    assert sol.flow_rate == pytest.approx(HD**1.5 * math.sqrt(math.sin(math.radians(THETA))) * 17 / 30,
                                          abs=HD**1.5 * bound)
    assert sol.nu_mean == pytest.approx(11 / 30, abs=bound)
    assert (sol.slip_velocity, sol.nu_base, sol.nu_top) == (1.0, 0.3, pytest.approx(0.5))
    assert sol.grid_points == Y.size


def test_profiles_in_user_units_follow_from_the_scalings(prm):
    """u* = u/(g H sinθ)^½ and T* = T/(g d cosθ) (docs/model.md §3): with g and d of the
    reference theory, u/(g d)^½ and T/(g d) recomputed from the dimensional u and T."""
    Y = np.linspace(0.0, 1.0, 11)
    u_star, T_star = 1.0 + Y, 0.2 + Y**2
    sol = profile_solution(prm, Y, 0.4 + 0 * Y, u_star, T=T_star)
    th = math.radians(THETA)
    H = HD * D_CM
    u_cm_s = u_star * math.sqrt(G * H * math.sin(th))
    T_cm2_s2 = T_star * G * D_CM * math.cos(th)
    np.testing.assert_allclose(sol.u_over_sqrt_gd, u_cm_s / math.sqrt(G * D_CM), rtol=1e-13)
    np.testing.assert_allclose(sol.T_over_gd, T_cm2_s2 / (G * D_CM), rtol=1e-13)
    np.testing.assert_allclose(sol.y_over_d, Y * H / D_CM, rtol=1e-13)
    assert sol.ln_T_top == pytest.approx(math.log(1.2))


def test_surface_sharpness_and_dense_thickness_of_a_linear_profile(prm):
    """ν = 0.6(1 − Y) + 0.001, a force-balance surface (no tail): ν falls to 90 % of its
    maximum 0.601 at Y = 0.0601/0.6 and to 10 % at Y = 0.5409/0.6, both exact for the
    piecewise-linear interpolant; ν ≥ ν_min = 0.5 for Y ≤ 0.101/0.6, counted in whole cells."""
    Y = np.linspace(0.0, 1.0, 1001)
    sol = profile_solution(prm, Y, 0.6 * (1.0 - Y) + 0.001, 1.0 + 0 * Y)
    assert sol.tail() is None and math.isnan(sol.T_infinity) and not sol.has_tail
    assert sol.surface_sharpness_d == pytest.approx(HD * (0.5409 - 0.0601) / 0.6, rel=1e-9)
    assert abs(sol.dense_thickness_d - HD * 0.101 / 0.6) <= HD * 1e-3 + 1e-12  # one cell


def test_locked_length_of_linear_and_quadratic_margins():
    """The length of [0, 1] where the piecewise-linear interpolant is ≤ 0: exact for a
    linear margin, within O(h²) of the root spacing 0.5 for (Y − ¼)(Y − ¾)."""
    Y = np.linspace(0.0, 1.0, 7)
    assert locked_length(Y - 0.3, Y) == pytest.approx(0.3, abs=1e-15)
    assert locked_length(0.3 - Y, Y) == pytest.approx(0.7, abs=1e-15)
    assert locked_length(np.ones(7), Y) == 0.0 and locked_length(-np.ones(7), Y) == pytest.approx(1.0)
    fine = np.linspace(0.0, 1.0, 401)
    assert locked_length((fine - 0.25) * (fine - 0.75), fine) == pytest.approx(0.5, abs=1e-5)


@pytest.mark.parametrize("locked, share, regime", [
    (1.0, 0.9, REGIMES[3]), (0.999, 0.1, REGIMES[3]), (0.5, 0.2, REGIMES[2]), (1e-9, 0.0, REGIMES[2]),
    (0.0, 0.51, REGIMES[1]), (0.0, 0.5, REGIMES[0]), (0.0, 0.0, REGIMES[0]),
])
def test_regimes_from_the_locked_fraction_and_frictional_share(locked, share, regime):
    """docs/model.md §9: a sliding block from 99.9 % locked, a block on a shear layer when any part is
    locked, dense when friction carries more than half the normal stress, else loose."""
    assert classify_regime(locked, share) == regime


# --- converged solutions ---------------------------------------------------------------------------------

def test_holdup_is_the_weight_the_base_carries(converged):
    """Σ′ = −Aν (3.3) with Σ(1) = (π/6)(ν(1)/ν0)^{2/3} (3.7)–(3.8): Σ(0) − Σ(1) is the holdup, to the
    discretisation error; the gap falls like h² (≥ 3× from N = 81 to 161)."""
    gaps = []
    for sol in converged:
        assert sol.Sigma_star[-1] == pytest.approx(math.pi / 6 * (sol.nu_top / NU0) ** (2 / 3), rel=1e-8)
        gaps.append(abs(sol.Sigma_star[0] - sol.Sigma_star[-1] - sol.holdup) / sol.holdup)
    assert gaps[1] < 1e-4 and (gaps[1] < gaps[0] / 3 or gaps[1] < 1e-10), gaps


def test_totals_agree_with_simpsons_rule_on_the_profile(converged):
    """An independent quadrature of the same profile: Simpson's rule differs from the trapezium
    rule by O(h²), so the relative gap is small and falls ≥ 3× per halving of h."""
    gaps = {"holdup": [], "flow_rate": []}
    for sol in converged:
        A, s = sol.H_over_d, math.sqrt(sol.parameters.sin_theta)
        gaps["holdup"].append(abs(A * simpson(sol.nu, x=sol.Y) / sol.holdup - 1))
        gaps["flow_rate"].append(abs(A**1.5 * s * simpson(sol.nu * sol.u_star, x=sol.Y) / sol.flow_rate - 1))
    for name, (g81, g161) in gaps.items():
        assert g161 < 1e-3 and (g161 < g81 / 3 or g161 < 1e-10), (name, g81, g161)


def test_stresses_and_locking_from_the_reference_theory(converged):
    """N_f* = N_f/(ρp g d cosθ) from the test's own (2.18); the lock margin Σ − N_f* sinφ/tanθ; the shear
    B Σ split into a collisional part B max(0, margin) and the frictional rest; the locked fraction of the
    interpolated margin measured on a grid 100× finer."""
    sol = converged[1]
    th = math.radians(sol.theta_deg)
    nf = n_f_ref(sol.nu) / (RHO_P * G * D_CM * math.cos(th))
    np.testing.assert_allclose(sol.frictional_normal_stress, nf, rtol=1e-12, atol=1e-300)
    margin = sol.Sigma_star - nf * SIN_PHI / math.tan(th)
    np.testing.assert_allclose(sol.lock_margin, margin, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.shear_stress, math.tan(th) * sol.Sigma_star, rtol=1e-14)
    np.testing.assert_allclose(sol.collisional_shear_stress, math.tan(th) * np.maximum(margin, 0.0),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.frictional_shear_stress + sol.collisional_shear_stress, sol.shear_stress,
                               rtol=1e-14)
    assert np.all(sol.collisional_shear_stress[sol.locked] == 0.0)
    fine = np.linspace(0.0, 1.0, 100 * sol.grid_points)
    assert sol.locked_fraction == pytest.approx(np.mean(np.interp(fine, sol.Y, margin) <= 0.0), abs=1e-3)
    assert 0.0 < sol.locked_fraction < 0.999 and sol.regime == "block on shear layer"
    share = simpson(nf, x=sol.Y) / simpson(sol.Sigma_star, x=sol.Y)
    assert sol.frictional_share == pytest.approx(share, rel=1e-3)


def test_headline_reports_the_properties(converged):
    sol = converged[0]
    head = sol.headline()
    for key, value in {"m_T_star": sol.holdup, "mdot_star": sol.flow_rate, "u_slip_star": sol.slip_velocity,
                       "nu_mean": sol.nu_mean, "nu_base": sol.nu_base, "nu_top": sol.nu_top,
                       "locked_fraction": sol.locked_fraction, "regime": sol.regime,
                       "surface_sharpness_d": sol.surface_sharpness_d,
                       "dense_thickness_d": sol.dense_thickness_d}.items():
        same_nan = isinstance(value, float) and math.isnan(value) and math.isnan(head[key])  # not resolved
        assert head[key] == value or same_nan, key
    assert not any("infinity" in k for k in head)  # a sharp surface has no tail


def test_solution_from_state_reads_the_five_fields(prm):
    """The state holds (u*, ln T*, G, Σ, z) per node, z = ln(ν/(ν0 − ν)) and G = F/T*^{3/2}."""
    Y = np.linspace(0.0, 1.0, 9)
    u, lnT, Gs, Sigma, z = 1 + Y, -1 + Y, 0.1 * Y, 2 - Y, 0.5 - 3 * Y
    sol = solution_from_state(disc.join(u, lnT, Gs, Sigma, z), disc.Grid(Y), prm, case_name="x", start="test",
                              converged=True, residual_norm=0.0, iterations=0)
    np.testing.assert_allclose(sol.nu, NU0 * np.exp(z) / (1 + np.exp(z)), rtol=1e-14)
    np.testing.assert_allclose(sol.T_star, np.exp(lnT), rtol=1e-14)
    np.testing.assert_allclose(sol.flux_star, Gs * np.exp(lnT) ** 1.5, rtol=1e-14)
    np.testing.assert_array_equal(sol.u_star, u)
    np.testing.assert_array_equal(sol.Sigma_star, Sigma)
    assert sol.H_over_d == prm.A and sol.theta_deg == pytest.approx(THETA)


def test_asymptotic_totals_add_the_tail_profile(smooth_case):
    """Under the asymptotic surface m_T* and ṁ* include the layer above the matching height: the
    difference from the layer's own trapezium integral equals the trapezium integral of the tail profile
    Solution.tail() returns (ν ∝ e^{−s} over s = (y − H)/(d T∞*), fine enough for 1e-4)."""
    # one grid: the totals are that grid's own (not Richardson-extrapolated), so the trapezium rules compare
    case = apply_overrides(smooth_case, ["model.free_surface=asymptotic", "numerics.richardson=false"])
    # H/d = 10: a loose flow with a thick tail (T∞* ≈ 0.54 d; 1e-4 d under the block at H/d = 20)
    sol = chutecli.solve(case, theta_deg=THETA, H_over_d=10.0, grid_points=81)
    assert sol.has_tail
    tail = sol.tail(nu_end=1e-14, points=4000)
    Y = np.concatenate([[1.0], tail["Y"]])
    nu = np.concatenate([[sol.nu_top], tail["nu"]])
    u = np.concatenate([[sol.u_star[-1]], tail["u_star"]])
    A, s = sol.H_over_d, math.sqrt(sol.parameters.sin_theta)
    assert sol.holdup - A * np.trapezoid(sol.nu, sol.Y) == pytest.approx(A * np.trapezoid(nu, Y), rel=1e-4)
    assert sol.flow_rate - A**1.5 * s * np.trapezoid(sol.nu * sol.u_star, sol.Y) == pytest.approx(
        A**1.5 * s * np.trapezoid(nu * u, Y), rel=1e-4)
    # e-folding: ν falls by e over T∞* diameters above the matching height
    y = tail["y_over_d"] - A
    k = np.searchsorted(y, sol.T_infinity)
    assert np.interp(sol.T_infinity, y, np.log(tail["nu"])) == pytest.approx(math.log(sol.nu_top) - 1, abs=1e-6)
    assert sol.tail_efolding_d == sol.T_infinity > 0 and 0 < k < y.size
