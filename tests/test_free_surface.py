"""The asymptotic free surface (paper §5, docs/model.md §4 "alternative").

Matching at the height H to the low-density asymptote (5.4)–(5.6) instead of
imposing a sharp surface.  Checks: validation, the exact tail integrals,
how well the asymptote solves the full equations, the matching-height
invariance, grid convergence on the top-clustered grids, the three profile
shapes along the smooth 16° curve, and the comparison with the force-balance
curves.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad

import chutecli
from chutecli.case import CaseError, apply_overrides
from chutecli.model import constitutive as c
from chutecli.model import equations as eq
from chutecli.model.free_surface import Asymptotic
from chutecli.tracing import sweep_inclination

ASYMPTOTIC = ["model.free_surface=asymptotic"]


@pytest.fixture(scope="module")
def asym(smooth_case):
    """Plain n-point solves (numerics.richardson = false): these tests study the grids themselves."""
    return apply_overrides(smooth_case, ASYMPTOTIC + ["numerics.richardson=false"])


@pytest.mark.parametrize("extra, key", [(["model.kinetic_pressure=false"], "kinetic_pressure"),
                                        (["model.f4=true"], "f4")])
def test_asymptotic_surface_needs_the_full_theory(smooth_case, extra, key):
    with pytest.raises(CaseError, match="asymptotic.*needs the full theory") as err:
        apply_overrides(smooth_case, ASYMPTOTIC + extra)
    assert "\n" not in str(err.value) and "model.free_surface" in str(err.value)


@pytest.mark.parametrize("value", ["0", "0.06", "-1e-3"])
def test_matching_volume_fraction_is_validated(smooth_case, value):
    with pytest.raises(CaseError, match="matching_volume_fraction"):
        apply_overrides(smooth_case, ASYMPTOTIC + [f"model.matching_volume_fraction={value}"])


def test_tail_totals_are_the_exact_integrals_of_the_asymptote(asym):
    """m_T* and ṁ* add A∫₁^∞ν dY and A^{3/2}(sinθ)^½∫₁^∞νu* dY of (5.4)–(5.5):
    compared here with adaptive quadrature of the tail profile."""
    prm = asym.with_flow(H_over_d=10.0).flow_parameters()
    surface = Asymptotic()
    nu1, T1, u1 = prm.matching_volume_fraction, 0.6, 2.5

    def tail(Y):
        return surface.tail_profile(np.array([Y]), nu1, T1, u1, prm)

    mass = quad(lambda Y: tail(Y)["nu"][0], 1.0, np.inf)[0]
    flow = quad(lambda Y: tail(Y)["nu"][0] * tail(Y)["u_star"][0], 1.0, np.inf)[0]
    assert surface.tail_holdup(nu1, T1, prm) == pytest.approx(prm.A * mass, rel=1e-9)
    assert surface.tail_flow_rate(nu1, T1, u1, prm) == pytest.approx(
        prm.A**1.5 * np.sqrt(prm.sin_theta) * flow, rel=1e-9)


def test_the_asymptote_solves_the_full_equations_to_leading_order(asym):
    """Residuals of the full (3.11), (3.12), (3.3) on the tail profile, as ν⁰ → 0.

    docs/model.md says they decrease like ν⁰².  Measured: (3.11) as ν⁰^2.0 and (3.3)
    as ν⁰^2.3, but (3.12) only as ν⁰^{4/3}.  Derivation: g0 = 1/(1 − (ν/ν0)^⅓),
    so f2 = β(1 − (ν/ν0)^⅓ + …) and f3 = γ(1 − (ν/ν0)^⅓ + …): the asymptote,
    built with the limits β and γ, is wrong in its shear stress (size ν⁰) by a
    relative (ν⁰/ν0)^⅓, leaving ν⁰^{4/3}; in (3.3) the same correction of the
    O(ν⁰²) conduction gives ν⁰^{7/3}.  (3.11) has no cube root at leading order.
    """
    prm0 = asym.with_flow(H_over_d=10.0).flow_parameters()
    surface = Asymptotic()
    rows = []
    nus = [4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4]
    for nu0 in nus:
        prm = replace(prm0, matching_volume_fraction=nu0)
        A, B = prm.A, prm.B
        _, gamma, kappa = surface._limits(prm)
        T_inf, u_inf = 0.5, 3.0
        T1 = T_inf + nu0**2 * T_inf**3 * kappa / (4 * gamma)
        u1 = u_inf - surface._K(T_inf, prm)
        Y = 1 + np.linspace(0, 8, 4001) * T_inf / A
        tp = surface.tail_profile(Y, nu0, T1, u1, prm)
        nu, u, T = tp["nu"], tp["u_star"], tp["T_star"]
        Sigma = nu0 * T_inf * np.exp(-A * (Y - 1) / T_inf)  # A∫_Y^∞ ν dY′ of (5.4)
        du, dT = np.gradient(u, Y), np.gradient(T, Y)
        f2 = c.viscosity_function(nu, prm.eta, prm.nu0, prm.alpha)
        f3 = c.conductivity_function(nu, prm.eta, prm.nu0)
        f5 = c.dissipation_function(nu, prm.eta, prm.nu0)
        r_state = eq.normal_stress(nu, T, prm) - Sigma
        r_shear = f2 * np.sqrt(T) * du / np.sqrt(A * B) - Sigma
        r_energy = np.gradient(f3 * np.sqrt(T) * dT, Y) + A * B * f2 * np.sqrt(T) * du**2 - A**2 * f5 * T**1.5
        inner = slice(50, -50)  # one-sided differences at the ends
        rows.append([np.max(np.abs(r[inner])) for r in (r_state, r_shear, r_energy)])
    slopes = np.polyfit(np.log(nus), np.log(np.array(rows)), 1)[0]
    print("residual slopes in ν⁰ for (3.11), (3.12), (3.3):", np.round(slopes, 3))
    assert slopes[0] == pytest.approx(2.0, abs=0.1)
    assert slopes[1] == pytest.approx(4.0 / 3.0, abs=0.1)
    assert slopes[2] > 2.0


def _shifted(case, A1, n, shift_efolds=1.0):
    s1 = chutecli.solve(case, H_over_d=A1, grid_points=n)
    A2 = A1 + shift_efolds * s1.T_infinity
    nu2 = case.model.matching_volume_fraction * np.exp(-(A2 - A1) / s1.T_infinity)  # ν⁰ e^{A/T∞} fixed
    s2 = chutecli.solve(apply_overrides(case, [f"model.matching_volume_fraction={nu2}"]), H_over_d=A2, grid_points=n)
    return s1, s2


def test_matching_height_invariance_for_a_sharp_surface(asym):
    """Smooth 16°, H/d = 20 (cold top, T∞* ≈ 1e-4): moving the matching height up
    by one e-folding length with ν⁰ e^{H g cosθ/T∞} fixed changes m_T*, ṁ*
    and the profile by far less than the discretisation error."""
    s1, s2 = _shifted(asym, 20.0, 161)
    fine = chutecli.solve(asym, H_over_d=20.0, grid_points=321)
    for name in ("holdup", "flow_rate"):
        change = abs(getattr(s2, name) - getattr(s1, name))
        discretisation = abs(getattr(fine, name) - getattr(s1, name))
        print(name, f"change {change:.2e}, discretisation error ~{discretisation:.2e}")
        assert change < 0.01 * discretisation
    nu2 = np.interp(s1.y_over_d, s2.y_over_d, s2.nu)
    below = s1.y_over_d < s1.H_over_d - 0.01  # the surface layer is 1e-4 d: grids differ there
    assert np.max(np.abs(nu2[below] - s1.nu[below])) < 1e-5


def test_matching_height_invariance_for_a_diffuse_layer_is_limited_by_the_asymptote(asym):
    """Smooth 16°, H/d = 6 (hot, diffuse top, T∞* ≈ 0.45): the change is ~1e-3
    relative, independent of the grid (it is not discretisation error) and
    falls with ν⁰ (≈ ν⁰^1.2): between the two matching heights the
    linearised asymptote replaces the full equations, with the O(ν⁰^{4/3})
    error shown above."""
    changes = {}
    for nu0 in (4e-3, 1e-3, 2.5e-4):
        case = apply_overrides(asym, [f"model.matching_volume_fraction={nu0}"])
        s1, s2 = _shifted(case, 6.0, 161)
        changes[nu0] = abs(s2.holdup - s1.holdup) / s1.holdup
    s1, s2 = _shifted(asym, 6.0, 321)
    grid_check = abs(s2.holdup - s1.holdup) / s1.holdup
    print("relative change of m_T* by ν⁰:", changes, "on N = 321:", grid_check)
    assert changes[1e-3] < 2e-3
    assert grid_check == pytest.approx(changes[1e-3], rel=0.2)
    slope = np.polyfit(np.log(list(changes)), np.log(list(changes.values())), 1)[0]
    assert 0.9 < slope < 1.5


def test_asymptotic_solutions_converge_at_second_order_on_clustered_grids(asym):
    """H/d = 20 (a sharp surface 1e-4 d thick at the matching height): grids
    clustered at the top, every cell halving with N − 1."""
    grids = (81, 161, 321, 641)
    sols = [chutecli.solve(asym, H_over_d=20.0, grid_points=grids[0])]
    for n in grids[1:]:
        sols.append(chutecli.solve(asym, H_over_d=20.0, grid_points=n, initial=sols[-1]))
    assert sols[-1].grid_points > grids[-1]  # the cluster adds points at the top
    for name in ("holdup", "flow_rate"):
        v = np.array([getattr(s, name) for s in sols])
        d = np.abs(np.diff(v))
        order = np.polyfit(np.log(1.0 / (np.array(grids[:-1]) - 1)), np.log(d), 1)[0]
        print(name, v, "order", round(order, 3))
        assert order == pytest.approx(2.0, abs=0.2)


def test_three_profile_shapes_along_the_smooth_16_curve(asym):
    """Paper §5: diffuse at low ṁ*, a dense sublayer under a diffuse layer at
    intermediate ṁ*, a sharp surface at high ṁ*.  Criteria: 'dense' is ν ≥ ν_min
    (friction active); 'fall' is the height over which ν drops from 90 % to
    10 % of its maximum."""
    low = chutecli.solve(asym, H_over_d=4.0)
    mid = chutecli.solve(asym, H_over_d=12.4, start="loose")
    high = chutecli.solve(asym, H_over_d=20.0)
    assert low.flow_rate < mid.flow_rate < high.flow_rate
    # diffuse: no dense part, ν falls monotonically from the base, over half the depth
    assert low.dense_thickness_d == 0.0
    assert np.all(np.diff(low.nu) <= 1e-12) and low.surface_sharpness_d > 0.5 * low.H_over_d
    # dense sublayer (several diameters) under a diffuse layer (fall over ≥ 1 d)
    assert mid.dense_thickness_d > 3.0 and mid.surface_sharpness_d > 1.0
    assert mid.dense_thickness_d < 0.8 * mid.H_over_d
    # sharp surface: dense to the top, ν falls within a fraction of a diameter
    assert high.dense_thickness_d > 0.95 * high.H_over_d and high.surface_sharpness_d < 0.5
    print({s.H_over_d: (round(s.flow_rate, 3), round(s.dense_thickness_d, 2), round(s.surface_sharpness_d, 3))
           for s in (low, mid, high)})


def _mdot_at(points, m):
    df = pd.DataFrame(points)
    out = []
    for _, g in df[df.stable].groupby("branch"):
        g = g.sort_values("m_T_star")
        if g.m_T_star.min() <= m <= g.m_T_star.max():
            out.append(float(np.interp(m, g.m_T_star, g.mdot_star)))
    return out


def test_smooth_16_curve_differs_little_from_the_full_force_balance_one(smooth_case, asym):
    """Measured at equal hold-up on stable branches (H/d 1–25, N = 81): the
    asymptotic curve is within 4 % of the full-theory force-balance curve
    away from the fold, and 1.5–2.6× above the p_k = 0 one; its fold sits
    ~10 % higher in ṁ* (jumps at ṁ* ≈ 20.5 and 16.7 against 18.6 and 15.2)."""
    runs = {name: sweep_inclination(c, 16.0, (1.0, 25.0), 81, seed_depths=(1.0, 10.0, 25.0))
            for name, c in (("asym", asym), ("full", smooth_case),
                            ("pk0", apply_overrides(smooth_case, ["model.kinetic_pressure=false"])))}
    for m in (1.0, 3.0, 12.0):
        a, f, p = (_mdot_at(runs[k].points, m) for k in ("asym", "full", "pk0"))
        assert len(a) == len(f) == len(p) == 1
        print(f"m_T* = {m}: mdot* asymptotic {a[0]:.3f}, full {f[0]:.3f}, p_k=0 {p[0]:.3f}")
        assert abs(a[0] - f[0]) < 0.04 * f[0]
        assert 1.4 < a[0] / p[0] < 2.8
    peak = {k: max(j["mdot_star"] for j in runs[k].jumps if j["kind"] == "feed increase") for k in ("asym", "full")}
    assert 1.05 < peak["asym"] / peak["full"] < 1.15
