"""Integrated balances of converged solutions, in dimensional (CGS) form.

The solver works in dimensionless variables and discretises with the box
scheme.  Here the converged profiles are turned back into CGS quantities and
the balances are evaluated with the test's own kinetic theory
(tests/reference_theory.py), its own derivatives (np.gradient) and its own
quadrature (Simpson's rule), so they close only to discretisation error: the
imbalance must be small and fall like h² (≥ 3× per halving of h).

- y-momentum: σ_yy(0) = p_c + N_f at the base equals the weight of the layer
  ρp g cosθ ∫ν dy plus the top-layer load (π/6)(ν(H)/ν0)^{2/3} ρp g d cosθ.
- x-momentum: the wall shear S_c + N_f tanδ (Johnson–Jackson, (2.4)) equals
  ρp g sinθ ∫ν dy + tanθ × top-layer load; and pointwise in the sheared part,
  μ du/dy + N_f sinφ equals the driving shear stress above that height.
- pseudo-thermal energy: ∫(μ (du/dy)² − Γ) dy, bulk production minus
  dissipation, equals 𝒟 − u_sl S_c, the net flux conducted into the base
  (zero flux at the surface); and κ dT/dy at the base equals 𝒟 − u_sl S_c (2.5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson

import chutecli
from reference_theory import (  # noqa: E402
    BASES,
    D_CM,
    E_P,
    G,
    NU0,
    RHO_P,
    SIN_PHI,
    gamma_diss_ref,
    kappa_ref,
    mu_ref,
    n_f_ref,
    p_c_ref,
    wall_dissipation_ref,
    wall_shear_ref,
)

ETA = 0.5 * (1.0 + E_P)
GRIDS = (161, 321)


class Dimensional:
    """A converged Solution in CGS units."""

    def __init__(self, sol, base):
        self.sol = sol
        th = math.radians(sol.theta_deg)
        self.sin, self.cos, self.tan = math.sin(th), math.cos(th), math.tan(th)
        self.H = sol.H_over_d * D_CM
        self.y = sol.Y * self.H
        self.nu = sol.nu
        self.T = sol.T_star * G * D_CM * self.cos
        self.u = sol.u_star * math.sqrt(G * self.H * self.sin)
        b = BASES[base]
        self.tan_delta = math.tan(math.radians(b["delta_deg"]))
        self.e_w, self.phi_w = b["e_w"], b["phi_w"]
        self.kinetic = sol.model["kinetic_pressure"]

    def weight(self):
        return RHO_P * G * simpson(self.nu, x=self.y)

    def top_load(self):
        return (np.pi / 6.0) * (self.nu[-1] / NU0) ** (2.0 / 3.0) * RHO_P * G * D_CM * self.cos

    def base_normal_stress(self):
        return p_c_ref(self.nu[0], self.T[0], ETA, self.kinetic) + n_f_ref(self.nu[0])

    def base_shear_stress(self):
        return wall_shear_ref(self.nu[0], self.T[0], self.u[0], self.phi_w) + n_f_ref(self.nu[0]) * self.tan_delta

    def shear_rate(self):
        return np.gradient(self.u, self.y, edge_order=2)

    def production(self):
        return mu_ref(self.nu, self.T, ETA) * self.shear_rate() ** 2

    def dissipation(self):
        return gamma_diss_ref(self.nu, self.T, ETA)

    def net_flux_into_base(self):
        """𝒟 − u_sl S_c: wall dissipation minus slip work, (2.5)–(2.6)."""
        slip_work = self.u[0] * wall_shear_ref(self.nu[0], self.T[0], self.u[0], self.phi_w)
        return wall_dissipation_ref(self.nu[0], self.T[0], self.e_w) - slip_work, slip_work


def solutions(case, theta, hd, start):
    coarse = chutecli.solve(case, theta_deg=theta, H_over_d=hd, start=start, grid_points=GRIDS[0])
    fine = chutecli.solve(case, theta_deg=theta, H_over_d=hd, grid_points=GRIDS[1], initial=coarse)
    return coarse, fine


CASES = [
    ("smooth", 16.0, 20.0, "loose"),  # block on a shear layer
    ("sandpaper", 19.0, 10.0, "loose"),  # loose, collisional
    ("smooth", 13.0, 10.0, "loose"),  # fully locked sliding block
]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}-{c[1]:g}deg-hd{c[2]:g}")
def pair(request, smooth_case, rough_case):
    base, theta, hd, start = request.param
    case = smooth_case if base == "smooth" else rough_case
    coarse, fine = solutions(case, theta, hd, start)
    return Dimensional(coarse, base), Dimensional(fine, base)


def check_second_order(label, coarse_err, fine_err, bound):
    print(f"{label}: relative imbalance {coarse_err:.3e} (N={GRIDS[0]}) → {fine_err:.3e} (N={GRIDS[1]}), "
          f"ratio {coarse_err / max(fine_err, 1e-300):.2f}")
    assert fine_err < bound
    # Falls like h²; an imbalance already at round-off need not fall further.
    assert fine_err < coarse_err / 3.0 or fine_err < 1e-10


def test_normal_momentum_balance(pair):
    errs = []
    for d in pair:
        lhs = d.base_normal_stress()
        rhs = d.cos * d.weight() + d.top_load()
        errs.append(abs(lhs - rhs) / rhs)
    check_second_order("y-momentum", *errs, bound=1e-4)


def test_shear_momentum_balance_at_the_wall(pair):
    errs = []
    for d in pair:
        lhs = d.base_shear_stress()
        rhs = d.sin * d.weight() + d.tan * d.top_load()
        errs.append(abs(lhs - rhs) / rhs)
    check_second_order("x-momentum (wall)", *errs, bound=1e-4)


def test_shear_stress_profile_in_the_sheared_part(pair):
    """(3.12) pointwise: μ du/dy + N_f sinφ = driving shear where the grains shear."""
    errs = []
    for d in pair:
        # driving shear at each height: weight of what lies above, plus the top layer
        above = np.array([simpson(d.nu[i:], x=d.y[i:]) if i < len(d.y) - 2 else 0.0 for i in range(len(d.y))])
        driving = RHO_P * G * d.sin * above + d.tan * d.top_load()
        resisting = mu_ref(d.nu, d.T, ETA) * d.shear_rate() + n_f_ref(d.nu) * SIN_PHI
        margin = d.sol.lock_margin
        sheared = margin > 0.2 * np.max(margin, initial=0.0)  # away from lock points, where du/dy has a kink
        sheared[[0, -1, -2]] = False
        if not np.any(sheared):
            pytest.skip("no sheared region (sliding block)")
        errs.append(np.max(np.abs(resisting[sheared] - driving[sheared]) / driving[sheared]))
    check_second_order("x-momentum (profile)", *errs, bound=2e-3)


def test_pseudo_thermal_energy_balance(pair):
    errs = []
    for d in pair:
        bulk = simpson(d.production() - d.dissipation(), x=d.y)
        into_base, slip_work = d.net_flux_into_base()
        scale = simpson(d.production() + d.dissipation(), x=d.y) + slip_work + abs(into_base)
        errs.append(abs(bulk - into_base) / scale)
    check_second_order("energy", *errs, bound=1e-3)


def test_conduction_into_the_base_equals_dissipation_minus_slip_work(pair):
    """(2.5) in dimensional form: κ dT/dy = 𝒟 − u_sl S_c at y = 0 (f4 = 0)."""
    errs = []
    for d in pair:
        y, T = d.y, d.T
        dTdy = (-3.0 * T[0] + 4.0 * T[1] - T[2]) / (y[2] - y[0])  # second-order one-sided
        conducted = kappa_ref(d.nu[0], T[0], ETA) * dTdy
        into_base, slip_work = d.net_flux_into_base()
        errs.append(abs(conducted - into_base) / (abs(into_base) + slip_work))
    check_second_order("base energy flux", *errs, bound=1e-3)
