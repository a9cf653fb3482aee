"""Independent checks of the constitutive functions and local equation terms.

The code under test (``chutecli.model.constitutive``, ``chutecli.model.equations``)
works with the dimensionless functions f1…f8 of JNJ table 1 (Johnson, Nott &
Jackson, J. Fluid Mech. 210 (1990) 501–535; docs/model.md §3).  This file does NOT
re-use those formulas.  Instead it evaluates the paper's DIMENSIONAL expressions
(Lun et al. 1984 as modified by JNJ, docs/model.md §2–§4) in CGS units, as functions of
ν and the grain temperature T [cm²/s²], and makes them dimensionless by hand
with the scalings of docs/model.md §3 (3.9)–(3.10):

    Y = y/H,  u* = u/(g H sinθ)^½,  T* = T/(g d cosθ),
    stresses over ρp g d cosθ,  A = H/d,  B = tanθ,  C = 1 − e_w²,  D = φ′.

The dimensionless functions are recovered from the definitions in the table at
the top of constitutive.py (p_c = ρp T f1, μ = ρp d T^½ f2, κ = ρp d T^½ f3,
λ = ρp d T^{3/2} f4, Γ = ρp T^{3/2} f5/d, 𝒟 = (1−e_w²) ρp T^{3/2} f3 f6,
u_sl S_c = φ′ ρp T^½ u_sl² f3 f7, S_c = φ′ ρp T^½ u_sl f2 f8).

The only derivative needed, d(ν² g0)/dν in λ, is taken by complex step of the
test's own ν² g0, not by an analytic formula.

Every test runs on both backends (the ``backend`` fixture): the numpy functions
on arrays, and the same functions compiled by numba, as the kernels call them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from kernel_support import BackendProxy
from numpy.testing import assert_allclose
from reference_theory import (  # noqa: E402  (tests/ is on sys.path under pytest)
    ALPHA,
    BASES,
    CS_STEP,
    D_CM,
    E_P,
    ETAS,
    FR,
    N_EXP,
    NU0,
    NU_MIN,
    NUS,
    P_EXP,
    RHO_P,
    SIN_PHI,
    G,
    Scales,
    eta_of,
    g0_ref,
    gamma_diss_ref,
    kappa_ref,
    lambda_ref,
    make_prm,
    mu_ref,
    n_f_ref,
    p_c_ref,
    wall_dissipation_ref,
    wall_shear_ref,
)

c = BackendProxy("c")    # chutecli.model.constitutive on the backend under test
eq = BackendProxy("eq")  # chutecli.model.equations on the backend under test


@pytest.fixture(autouse=True)
def _on_each_backend(backend):
    return backend


# ---------------------------------------------------------------------------
# 0. The dimensionless groups themselves (3.9)–(3.10)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("base", list(BASES))
def test_flow_parameters_groups(base):
    b = BASES[base]
    s = Scales(16.0, 2.0)
    prm = make_prm(base)
    assert prm.A == pytest.approx(s.A, rel=1e-14)
    assert prm.B == pytest.approx(s.B, rel=1e-14)
    assert prm.eta == pytest.approx(eta_of(E_P), rel=1e-14)
    assert prm.C == pytest.approx(1.0 - b["e_w"] ** 2, rel=1e-14)
    assert prm.D == pytest.approx(b["phi_w"], rel=1e-14)
    assert prm.fr_star == pytest.approx(FR / s.stress, rel=1e-14)
    assert prm.sin_phi == pytest.approx(SIN_PHI, rel=1e-14)
    assert prm.tan_delta == pytest.approx(math.tan(math.radians(b["delta_deg"])), rel=1e-14)


# ---------------------------------------------------------------------------
# 1. f1 … f8, g0, N_f against the dimensional kinetic theory
# ---------------------------------------------------------------------------
# Two grain temperatures: the dimensionless f's must not depend on T.
TEMPS = [0.37, 370.0]  # cm²/s²
U_SL = 23.0  # cm/s, an arbitrary slip velocity (cancels in f7, f8)
RTOL = 1e-12


@pytest.mark.parametrize("base", list(BASES))
@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize("nu", NUS)
def test_constitutive_functions_match_dimensional_theory(nu, eta, base):
    b = BASES[base]
    e_w, phi_w = b["e_w"], b["phi_w"]
    for T in TEMPS:
        # f1 = p_c/(ρp T)
        assert c.pressure_function(nu, eta, NU0, True) == pytest.approx(
            p_c_ref(nu, T, eta, True) / (RHO_P * T), rel=RTOL)
        assert c.pressure_function(nu, eta, NU0, False) == pytest.approx(
            p_c_ref(nu, T, eta, False) / (RHO_P * T), rel=RTOL)
        # f2 = μ/(ρp d √T)
        f2 = mu_ref(nu, T, eta) / (RHO_P * D_CM * math.sqrt(T))
        assert c.viscosity_function(nu, eta, NU0, ALPHA) == pytest.approx(f2, rel=RTOL)
        # f3 = κ/(ρp d √T)
        f3 = kappa_ref(nu, T, eta) / (RHO_P * D_CM * math.sqrt(T))
        assert c.conductivity_function(nu, eta, NU0) == pytest.approx(f3, rel=RTOL)
        # f4 = λ/(ρp d T^{3/2})
        f4 = lambda_ref(nu, T, eta) / (RHO_P * D_CM * T**1.5)
        assert c.density_gradient_conductivity_function(nu, eta, NU0) == pytest.approx(f4, rel=RTOL)
        # f5 = Γ d/(ρp T^{3/2})
        f5 = gamma_diss_ref(nu, T, eta) * D_CM / (RHO_P * T**1.5)
        assert c.dissipation_function(nu, eta, NU0) == pytest.approx(f5, rel=RTOL)
        # f6: 𝒟 = (1−e_w²) ρp T^{3/2} f3 f6 and ρp T^{3/2} f3 = κ T/d,
        #     so f6 = 𝒟 d/((1−e_w²) κ T)
        f6 = wall_dissipation_ref(nu, T, e_w) * D_CM / ((1.0 - e_w**2) * kappa_ref(nu, T, eta) * T)
        assert c.wall_dissipation_function(nu, eta, NU0) == pytest.approx(f6, rel=RTOL)
        # f7: u_sl S_c = φ′ ρp T^½ u_sl² f3 f7 and ρp T^½ f3 = κ/d,
        #     so f7 = u_sl S_c d/(φ′ κ u_sl²)
        S_c = wall_shear_ref(nu, T, U_SL, phi_w)
        f7 = U_SL * S_c * D_CM / (phi_w * kappa_ref(nu, T, eta) * U_SL**2)
        assert c.wall_slip_work_function(nu, eta, NU0) == pytest.approx(f7, rel=RTOL)
        # f8: S_c = φ′ ρp T^½ u_sl f2 f8 and ρp T^½ f2 = μ/d,
        #     so f8 = S_c d/(φ′ μ u_sl)
        f8 = S_c * D_CM / (phi_w * mu_ref(nu, T, eta) * U_SL)
        assert c.wall_shear_function(nu, eta, NU0, ALPHA) == pytest.approx(f8, rel=RTOL)
    # g0 (2.16)
    assert c.radial_distribution(nu, NU0) == pytest.approx(float(g0_ref(nu)), rel=RTOL)


@pytest.mark.parametrize("theta_deg", [15.0, 16.0, 20.0])
@pytest.mark.parametrize("nu", NUS + [NU_MIN, 0.5 + 1e-9])
def test_frictional_normal_stress(nu, theta_deg):
    s = Scales(theta_deg)
    expected = float(n_f_ref(nu))
    # Dimensional (2.18) in dyn/cm²
    got = float(c.frictional_normal_stress(nu, FR, NU_MIN, NU0, N_EXP, P_EXP))
    assert got == pytest.approx(expected, rel=RTOL, abs=0.0)
    # N_f* = N_f/(ρp g d cosθ)
    prm = make_prm(theta_deg=theta_deg)
    assert float(eq.friction(nu, prm)) == pytest.approx(expected / s.stress, rel=RTOL, abs=0.0)
    if nu <= NU_MIN:
        assert got == 0.0


def test_radial_distribution_derivative_matches_complex_step():
    # dg0/dν of the implementation against complex step of the test's own g0.
    nu = np.array([1e-6, 0.001, 0.1, 0.3, 0.5, 0.6, 0.64, 0.649])
    z = nu + 1j * CS_STEP
    expected = np.imag(g0_ref(z)) / CS_STEP
    assert_allclose(c.radial_distribution_derivative(nu, NU0), expected, rtol=1e-12)


def test_vectorised_arrays_match_scalars():
    nu = np.array(NUS)
    for eta in ETAS:
        T = 5.0
        assert_allclose(c.viscosity_function(nu, eta, NU0, ALPHA),
                        mu_ref(nu, T, eta) / (RHO_P * D_CM * math.sqrt(T)), rtol=RTOL)
        assert_allclose(c.density_gradient_conductivity_function(nu, eta, NU0),
                        lambda_ref(nu, T, eta) / (RHO_P * D_CM * T**1.5), rtol=RTOL)
    assert_allclose(c.frictional_normal_stress(nu, FR, NU_MIN, NU0, N_EXP, P_EXP), n_f_ref(nu),
                    rtol=RTOL, atol=0.0)


# ---------------------------------------------------------------------------
# 2. Dilute limits ν → 0 (docs/model.md §4)
# ---------------------------------------------------------------------------
def beta_own(eta):
    # μ/(ρp d √T) with g0 → 1 and every ν-term → 0: bracket → 1/(η(2−η)).
    return (2.0 + ALPHA) / 3.0 * 5.0 * math.sqrt(math.pi) / 96.0 / (eta * (2.0 - eta))


def gamma_own(eta):
    # κ/(ρp d √T) with 1/g0 → 1 and every ν-term → 0: bracket → 1.
    return 25.0 * math.sqrt(math.pi) / (16.0 * eta * (41.0 - 33.0 * eta))


def omega_own(eta):
    # Γ d/(ρp T^{3/2} ν²) with g0 → 1.
    return 48.0 * eta * (1.0 - eta) / math.sqrt(math.pi)


def f4_limit_own(eta):
    # (1/(ν g0)) d(ν²g0)/dν = 2 + ν g0'/g0 → 2, so f4 → γ (12/5)η(2η−1)(η−1)·2.
    return gamma_own(eta) * 2.0 * 2.4 * eta * (2.0 * eta - 1.0) * (eta - 1.0)


@pytest.mark.parametrize("eta", ETAS)
def test_dilute_limit_constants(eta):
    assert c.viscosity_dilute_limit(eta, ALPHA) == pytest.approx(beta_own(eta), rel=1e-14)
    assert c.conductivity_dilute_limit(eta) == pytest.approx(gamma_own(eta), rel=1e-14)
    assert c.dissipation_dilute_limit(eta) == pytest.approx(omega_own(eta), rel=1e-14)


@pytest.mark.parametrize("eta", ETAS)
def test_functions_approach_dilute_limits(eta):
    beta, gamma, omega, f4lim = beta_own(eta), gamma_own(eta), omega_own(eta), f4_limit_own(eta)
    # The corrections are O((ν/ν0)^⅓) (from g0 = 1 + r + …, r = (ν/ν0)^⅓), so at
    # ν = 1e-36 they are ~1e-12.
    tiny = 1e-36
    assert c.viscosity_function(tiny, eta, NU0, ALPHA) == pytest.approx(beta, rel=1e-11)
    assert c.conductivity_function(tiny, eta, NU0) == pytest.approx(gamma, rel=1e-11)
    assert c.dissipation_function(tiny, eta, NU0) / tiny**2 == pytest.approx(omega, rel=1e-11)
    f4_tiny = c.density_gradient_conductivity_function(tiny, eta, NU0)
    assert np.isfinite(f4_tiny)
    assert f4_tiny == pytest.approx(f4lim, rel=1e-11)
    # ... and the approach is at the O(r) rate, not slower.
    for nu in [1e-12, 1e-9, 1e-6, 1e-3]:
        r = (nu / NU0) ** (1.0 / 3.0)
        assert abs(c.viscosity_function(nu, eta, NU0, ALPHA) / beta - 1.0) <= 2.0 * r
        assert abs(c.conductivity_function(nu, eta, NU0) / gamma - 1.0) <= 2.0 * r
        assert abs(c.dissipation_function(nu, eta, NU0) / nu**2 / omega - 1.0) <= 2.0 * r
        f4 = c.density_gradient_conductivity_function(nu, eta, NU0)
        assert np.isfinite(f4) and abs(f4 / f4lim - 1.0) <= 2.0 * r


# ---------------------------------------------------------------------------
# 3. Equation-level checks in dimensional form
#    (glass beads, d = 0.1 cm, ρp = 2.9, θ = 16°, H = 2 cm)
# ---------------------------------------------------------------------------
# (ν, T [cm²/s²]) states: loose/fast, moderate, near ν_min, frictional, dense/cold.
STATES = [(0.02, 400.0), (0.15, 80.0), (0.35, 20.0), (0.48, 3.0), (0.53, 1.0),
          (0.58, 0.05), (0.62, 1e-3), (0.645, 1e-6)]
KP = [True, False]


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("base", list(BASES))
@pytest.mark.parametrize("nu,T", STATES)
def test_normal_stress_dimensional(nu, T, base, kinetic):
    # (3.11): σ_yy = p_c + N_f, over ρp g d cosθ.
    s = Scales()
    prm = make_prm(base, kinetic_pressure=kinetic)
    got = eq.normal_stress(nu, T / s.temperature, prm) * s.stress
    expected = p_c_ref(nu, T, prm.eta, kinetic) + float(n_f_ref(nu))
    assert got == pytest.approx(expected, rel=RTOL)


def shear_rate_dimensional(Sigma, nu, T, eta, s):
    """(3.12) dimensionally: τ = B Σ ρp g d cosθ = μ du/dy + N_f sinφ (locked: du/dy = 0)."""
    tau = s.tan_theta * Sigma * s.stress
    tau_c = max(0.0, tau - float(n_f_ref(nu)) * SIN_PHI)
    return tau_c / mu_ref(nu, T, eta), tau_c


def sigma_values(nu, T, eta, kinetic, s):
    """Σ's around the locking threshold Σ_lock = N_f* sinφ/B, plus the consistent Σ of (3.11)."""
    sig_lock = float(n_f_ref(nu)) * SIN_PHI / s.tan_theta / s.stress
    consistent = (p_c_ref(nu, T, eta, kinetic) + float(n_f_ref(nu))) / s.stress
    if sig_lock > 0.0:
        return [0.3 * sig_lock, 0.999 * sig_lock, 1.001 * sig_lock, 3.0 * sig_lock, consistent]
    return [1e-3, 0.1, 1.0, 30.0, consistent]


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize("nu,T", STATES)
def test_velocity_gradient_dimensional(nu, T, eta, kinetic):
    s = Scales()
    prm = make_prm(e_p=2.0 * eta - 1.0, kinetic_pressure=kinetic)
    Ts = T / s.temperature
    for Sigma in sigma_values(nu, T, eta, kinetic, s):
        dudy, tau_c = shear_rate_dimensional(Sigma, nu, T, eta, s)
        expected = dudy * s.H / s.velocity  # du*/dY = (du/dy) H/(gH sinθ)^½
        got = float(eq.velocity_gradient(Sigma, nu, Ts, prm))
        assert got == pytest.approx(expected, rel=1e-12, abs=0.0)
        if tau_c == 0.0:
            assert got == 0.0


def test_velocity_gradient_locked_and_flowing_cases_exist():
    # Consistent states: loose ν flows, dense cold ν is locked (sinφ > tanθ).
    s = Scales()
    prm = make_prm()
    eta = prm.eta
    for nu, T, locked in [(0.15, 80.0, False), (0.62, 1e-3, True), (0.645, 1e-6, True)]:
        sigma_yy = p_c_ref(nu, T, eta) + float(n_f_ref(nu))
        Sigma = sigma_yy / s.stress
        dudy, tau_c = shear_rate_dimensional(Sigma, nu, T, eta, s)
        assert (tau_c == 0.0) == locked
        got = float(eq.velocity_gradient(Sigma, nu, T / s.temperature, prm))
        if locked:
            assert s.tan_theta * sigma_yy < float(n_f_ref(nu)) * SIN_PHI
            assert got == 0.0
        else:
            assert got > 0.0
            assert got == pytest.approx(dudy * s.H / s.velocity, rel=1e-12)


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize("nu,T", STATES)
def test_scaled_energy_source_dimensional(nu, T, eta, kinetic):
    # (3.3): production − dissipation = τ_c du/dy − Γ, over ρp d (g d cosθ)^{3/2}/H²,
    # divided by T*^{3/2}, is −scaled_energy_source.
    s = Scales()
    prm = make_prm(e_p=2.0 * eta - 1.0, kinetic_pressure=kinetic)
    Ts = T / s.temperature
    for Sigma in sigma_values(nu, T, eta, kinetic, s):
        dudy, tau_c = shear_rate_dimensional(Sigma, nu, T, eta, s)
        mu = mu_ref(nu, T, eta)
        production = (mu * dudy) * dudy  # τ_c du/dy with τ_c = μ du/dy
        assert production == pytest.approx(tau_c * dudy, rel=1e-13)
        dissipation = gamma_diss_ref(nu, T, eta)
        expected = -(production - dissipation) / s.energy_source / Ts**1.5
        magnitude = (production + dissipation) / s.energy_source / Ts**1.5
        got = float(eq.scaled_energy_source(Sigma, nu, Ts, prm))
        assert got == pytest.approx(expected, rel=1e-11, abs=1e-12 * magnitude)


def slip_dimensional(nu, T, eta, kinetic, base, s):
    """(3.13) from the wall balance tanθ σ_yy = S_c(u_sl) + N_f tanδ; returns (u_sl, bracket)."""
    b = BASES[base]
    tan_delta = math.tan(math.radians(b["delta_deg"]))
    nf = float(n_f_ref(nu))
    sigma_yy = p_c_ref(nu, T, eta, kinetic) + nf
    bracket = s.tan_theta * sigma_yy - nf * tan_delta  # what S_c must carry
    per_unit_u = wall_shear_ref(nu, T, 1.0, b["phi_w"])  # S_c is linear in u_sl
    u_sl = max(0.0, bracket) / per_unit_u
    if bracket > 0.0:
        assert wall_shear_ref(nu, T, u_sl, b["phi_w"]) + nf * tan_delta == pytest.approx(
            s.tan_theta * sigma_yy, rel=1e-13)
    return u_sl, bracket


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("base", list(BASES))
@pytest.mark.parametrize("nu,T", STATES)
def test_slip_velocity_dimensional(nu, T, base, kinetic):
    s = Scales()
    prm = make_prm(base, kinetic_pressure=kinetic)
    u_sl, bracket = slip_dimensional(nu, T, prm.eta, kinetic, base, s)
    assert bracket > 0.0  # θ = 16° > δ on both bases: always slides
    got = float(eq.slip_velocity(nu, T / s.temperature, prm))
    assert got == pytest.approx(u_sl / s.velocity, rel=1e-12)


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("nu,T", [(0.58, 0.05), (0.62, 1e-3), (0.6, 0.01)])
def test_slip_velocity_zero_when_wall_friction_holds(nu, T, kinetic):
    # θ = 12° < δ = 12.3° (smooth base) with dense friction: tanθ σ_yy < N_f tanδ.
    s = Scales(theta_deg=12.0)
    prm = make_prm("smooth", theta_deg=12.0, kinetic_pressure=kinetic)
    assert prm.tan_delta > prm.B
    u_sl, bracket = slip_dimensional(nu, T, prm.eta, kinetic, "smooth", s)
    assert bracket < 0.0 and u_sl == 0.0
    assert float(eq.slip_velocity(nu, T / s.temperature, prm)) == 0.0


@pytest.mark.parametrize("u_star", [0.0, 0.05, 0.5, 3.0])
@pytest.mark.parametrize("base", list(BASES))
@pytest.mark.parametrize("nu,T", STATES)
def test_base_energy_flux_dimensional(nu, T, base, u_star):
    # (2.5)/(3.5) with f4 = 0: κ dT/dy = 𝒟 − u_sl S_c at y = 0.
    b = BASES[base]
    s = Scales()
    prm = make_prm(base)
    eta = prm.eta
    Ts = T / s.temperature
    u_sl = u_star * s.velocity
    kappa = kappa_ref(nu, T, eta)
    D_w = wall_dissipation_ref(nu, T, b["e_w"])
    slip_work = u_sl * wall_shear_ref(nu, T, u_sl, b["phi_w"])
    dTdy = (D_w - slip_work) / kappa
    dTs_dY = dTdy * s.H / s.temperature  # T* = T/(g d cosθ), Y = y/H
    f3 = kappa / (RHO_P * D_CM * math.sqrt(T))
    F0 = f3 * math.sqrt(Ts) * dTs_dY
    # consistency of the hand scaling: F = κ dT/dy over ρp d (g d cosθ)^{3/2}/H
    assert F0 == pytest.approx(kappa * dTdy / s.energy_flux, rel=1e-13)
    expected = F0 / Ts**1.5
    magnitude = (D_w + slip_work) / s.energy_flux / Ts**1.5
    got = float(eq.base_scaled_energy_flux(nu, Ts, u_star, prm))
    assert got == pytest.approx(expected, rel=1e-11, abs=1e-12 * magnitude)


@pytest.mark.parametrize("theta_deg", [15.0, 16.0, 20.0])
@pytest.mark.parametrize("nu", NUS + [NU0])
def test_surface_normal_stress_top_monolayer(nu, theta_deg):
    # (3.7)–(3.8): weight per unit area of the top monolayer.  Particles per unit
    # area ≈ (ν/ν0)^{2/3}/d² (one per d² at close packing), each of weight
    # (π/6) d³ ρp g cosθ normal to the base.  docs/model.md §4 notes that the text's
    # exponents are garbled (1/6 and a factor ½π); the form re-derived from
    # (2.10)–(2.11) is Σ_top = (π/6)(ν/ν0)^{2/3}, which is what this checks.
    s = Scales(theta_deg)
    th = math.radians(theta_deg)
    per_area = (nu / NU0) ** (2.0 / 3.0) / D_CM**2
    weight = per_area * (math.pi / 6.0) * D_CM**3 * RHO_P * G * math.cos(th)
    prm = make_prm(theta_deg=theta_deg)
    assert float(eq.surface_normal_stress(nu, prm)) == pytest.approx(weight / s.stress, rel=RTOL)


# --- (3.11) inverted: volume_fraction and surface_volume_fraction -------------
T_STARS = [1e-10, 1e-6, 1e-3, 0.1, 1.0, 10.0, 100.0]


def sigma_own(nu, Ts, eta, kinetic, s):
    """(p_c + N_f)/(ρp g d cosθ) at T = T* g d cosθ, from the dimensional theory."""
    T = Ts * s.temperature
    return (p_c_ref(nu, T, eta, kinetic) + n_f_ref(nu)) / s.stress


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("base", list(BASES))
def test_volume_fraction_round_trip(base, kinetic):
    s = Scales()
    prm = make_prm(base, kinetic_pressure=kinetic)
    nu = np.concatenate([np.geomspace(1e-4, 0.45, 12), np.linspace(0.46, 0.649, 16)])
    for Ts in T_STARS:
        Sigma = sigma_own(nu, Ts, prm.eta, kinetic, s)
        back = eq.volume_fraction(Sigma, np.full_like(nu, Ts), prm)
        assert_allclose(back, nu, rtol=1e-10)


@pytest.mark.parametrize("kinetic", KP)
def test_volume_fraction_solves_equation_of_state(kinetic):
    # Given Σ, the returned ν satisfies (3.11) as evaluated by the test's own theory.
    s = Scales()
    prm = make_prm(kinetic_pressure=kinetic)
    Sigma = np.geomspace(1e-12, 1e4, 17)
    for Ts in T_STARS:
        nu = eq.volume_fraction(Sigma, Ts, prm)
        assert np.all((nu > 0.0) & (nu < NU0))
        assert_allclose(sigma_own(nu, Ts, prm.eta, kinetic, s), Sigma, rtol=1e-9)


@pytest.mark.parametrize("kinetic", KP)
@pytest.mark.parametrize("base", list(BASES))
def test_surface_volume_fraction_nonzero_root(base, kinetic):
    s = Scales()
    prm = make_prm(base, kinetic_pressure=kinetic)
    Ts = np.array(T_STARS)
    nu = eq.surface_volume_fraction(Ts, prm)
    assert np.all((nu > 0.0) & (nu < NU0))
    rhs = (np.pi / 6.0) * (nu / NU0) ** (2.0 / 3.0)
    assert_allclose(sigma_own(nu, Ts, prm.eta, kinetic, s), rhs, rtol=1e-10)
    # A genuine crossing, not the spurious ν = 0 root: (3.11) minus (3.7), over
    # ν^{2/3}, changes sign from negative to positive across the returned ν.
    def h(x):
        return (sigma_own(x, Ts, prm.eta, kinetic, s) - (np.pi / 6.0) * (x / NU0) ** (2.0 / 3.0)) / x ** (2.0 / 3.0)
    assert np.all(h(nu * (1.0 - 1e-6)) < 0.0)
    assert np.all(h(nu + 1e-6 * (NU0 - nu)) > 0.0)
    # denser surface for colder grains
    assert np.all(np.diff(nu) < 0.0)


# ---------------------------------------------------------------------------
# 4. Complex-step safety
# ---------------------------------------------------------------------------
_PRM_CS = make_prm("sandpaper")
_PRM_CS_PK0 = make_prm("sandpaper", kinetic_pressure=False)

CS_FUNCTIONS = {
    "g0": lambda x: c.radial_distribution(x, NU0),
    "dg0": lambda x: c.radial_distribution_derivative(x, NU0),
    "f1": lambda x: c.pressure_function(x, ETAS[0], NU0, True),
    "f1_pk0": lambda x: c.pressure_function(x, ETAS[1], NU0, False),
    "f2": lambda x: c.viscosity_function(x, ETAS[0], NU0, ALPHA),
    "f3": lambda x: c.conductivity_function(x, ETAS[1], NU0),
    "f4": lambda x: c.density_gradient_conductivity_function(x, ETAS[0], NU0),
    "f4_alt": lambda x: c.density_gradient_conductivity_function(x, ETAS[1], NU0),
    "f5": lambda x: c.dissipation_function(x, ETAS[0], NU0),
    "f6": lambda x: c.wall_dissipation_function(x, ETAS[0], NU0),
    "f7": lambda x: c.wall_slip_work_function(x, ETAS[1], NU0),
    "f8": lambda x: c.wall_shear_function(x, ETAS[0], NU0, ALPHA),
    "N_f": lambda x: c.frictional_normal_stress(x, FR, NU_MIN, NU0, N_EXP, P_EXP),
    # equation-level terms, as functions of ν at fixed other arguments
    "normal_stress": lambda x: eq.normal_stress(x, 0.3, _PRM_CS),
    "normal_stress_pk0": lambda x: eq.normal_stress(x, 0.3, _PRM_CS_PK0),
    "velocity_gradient": lambda x: eq.velocity_gradient(50.0, x, 0.3, _PRM_CS),
    "scaled_energy_source": lambda x: eq.scaled_energy_source(50.0, x, 0.3, _PRM_CS),
    "slip_velocity": lambda x: eq.slip_velocity(x, 0.3, _PRM_CS),
    "base_scaled_energy_flux": lambda x: eq.base_scaled_energy_flux(x, 0.3, 0.4, _PRM_CS),
    "surface_normal_stress": lambda x: eq.surface_normal_stress(x, _PRM_CS),
}
# ν on both sides of ν_min (N_f switches on), dilute and nearly close-packed.
CS_NUS = [0.001, 0.05, 0.2, 0.45, 0.499, 0.501, 0.55, 0.6, 0.64]


@pytest.mark.parametrize("name", list(CS_FUNCTIONS))
def test_complex_step_matches_finite_difference(name):
    fun = CS_FUNCTIONS[name]
    for nu in CS_NUS:
        # distance to the nearest non-smooth point (ν = 0, ν0, and ν_min for N_f)
        dist = min(nu, NU0 - nu, abs(nu - NU_MIN))
        h = 1e-5 * dist
        value = complex(fun(nu + 0j))
        cs_val = fun(nu + 1j * CS_STEP)
        assert np.iscomplexobj(cs_val)
        assert float(np.real(cs_val)) == pytest.approx(value.real, rel=1e-14, abs=0.0)
        assert value.imag == 0.0
        cs = float(np.imag(cs_val)) / CS_STEP
        fd = (float(np.real(fun(nu + h))) - float(np.real(fun(nu - h)))) / (2.0 * h)
        scale = abs(value.real) / dist  # natural size of a derivative here
        assert cs == pytest.approx(fd, rel=1e-6, abs=1e-9 * scale), (name, nu)
        if name == "N_f" and nu < NU_MIN:
            assert cs == 0.0 and fd == 0.0
