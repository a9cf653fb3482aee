"""Conditions at the top of the computed layer (docs/model.md §4).

A free-surface condition is one object here and one value of the case key
``model.free_surface``.  It supplies:

- ``top_residuals(nu, T, G, Sigma, prm)``: the two conditions at Y = 1
  (scaled to O(1); complex-safe; G = F/T*^{3/2});
- ``surface_values(T, prm)``: ν(1) and G(1) given T*(1), for shooting down
  from the surface;
- ``tail_holdup``, ``tail_flow_rate``, ``tail_profile``: what lies above
  Y = 1 (nothing for a sharp surface).

``force-balance`` (default): a sharp surface whose top layer of particles is
held by the stress beneath it, (2.10)–(2.11), (3.6)–(3.8).

``asymptotic``: no surface; at the matching height H the solution is joined
to the exponential low-density asymptote (5.4)–(5.6) of the paper's §5, with
the kinetic pressure kept and f4 = 0, ν(1) = ν⁰ and the asymptote's
temperature gradient.
"""

from __future__ import annotations

import numpy as np

from . import constitutive as c
from . import equations as eq
from .parameters import FlowParameters


class ForceBalance:
    """Sharp surface: zero energy flux (3.6) and the top-layer load (3.7)–(3.8)."""

    name = "force-balance"

    def top_residuals(self, nu, T, G, Sigma, prm: FlowParameters):
        return G / prm.A, np.log(Sigma) - np.log(eq.surface_normal_stress(nu, prm))

    def surface_values(self, T_top, prm: FlowParameters):
        nu1 = eq.surface_volume_fraction(T_top, prm)
        return nu1, np.zeros_like(nu1)

    def tail_holdup(self, nu, T, prm):
        return 0.0

    def tail_flow_rate(self, nu, T, u, prm):
        return 0.0

    def tail_profile(self, Y, nu, T, u, prm):
        return None


class Asymptotic:
    """Matching at Y = 1 to the low-density asymptote (5.4)–(5.6).

    With s = A (Y − 1)/T∞*, for Y ≥ 1:
      ν = ν⁰ e^{−s},  u* = u∞* − K e^{−s},  T* = T∞* + ν⁰² T∞*³ κ e^{−2s}/(4γ),
    K = B^½ T∞*^{3/2} ν⁰/(β A^½), κ = ω − B²/β, and β, γ, ω the ν → 0 limits of
    f2, f3, f5/ν².  At Y = 1 the matching conditions are ν(1) = ν⁰ (so Σ(1) =
    f1(ν⁰) T*(1) by (3.11)) and dT*/dY(1) = −A ν⁰² T∞*² κ/(2γ), with T∞* from
    (5.6) at Y = 1.
    """

    name = "asymptotic"

    @staticmethod
    def _limits(prm: FlowParameters):
        beta = c.viscosity_dilute_limit(prm.eta, prm.alpha)
        gamma = c.conductivity_dilute_limit(prm.eta)
        omega = c.dissipation_dilute_limit(prm.eta)
        return beta, gamma, omega - prm.B**2 / beta

    def temperature_at_infinity(self, T1, prm: FlowParameters):
        """T∞* from T*(1) = T∞* + ν⁰² T∞*³ κ/(4γ), (5.6) at Y = 1 (Newton, complex-safe)."""
        _, gamma, kappa = self._limits(prm)
        a = prm.matching_volume_fraction**2 * kappa / (4.0 * gamma)
        Tinf = T1 / (1.0 + a * T1 * T1)
        for _ in range(6):
            Tinf = Tinf - (Tinf + a * Tinf**3 - T1) / (1.0 + 3.0 * a * Tinf**2)
        return Tinf

    def matching_gradient(self, T1, prm: FlowParameters):
        """dT*/dY at Y = 1 from the asymptote: −A ν⁰² T∞*² κ/(2γ)."""
        _, gamma, kappa = self._limits(prm)
        Tinf = self.temperature_at_infinity(T1, prm)
        return -prm.A * prm.matching_volume_fraction**2 * Tinf**2 * kappa / (2.0 * gamma)

    def top_residuals(self, nu, T, G, Sigma, prm: FlowParameters):
        f3 = c.conductivity_function(nu, prm.eta, prm.nu0)
        G_tail = f3 * self.matching_gradient(T, prm) / T  # F/T^{3/2} with F = f3 T^½ T′ (f4 = 0)
        return (G - G_tail) / prm.A, np.log(nu) - np.log(prm.matching_volume_fraction)

    def surface_values(self, T_top, prm: FlowParameters):
        T_top = np.asarray(T_top, float)
        nu1 = np.full_like(T_top, prm.matching_volume_fraction)
        f3 = c.conductivity_function(nu1, prm.eta, prm.nu0)
        return nu1, f3 * self.matching_gradient(T_top, prm) / T_top

    def _K(self, Tinf, prm):
        beta, _, _ = self._limits(prm)
        return np.sqrt(prm.B) * Tinf**1.5 * prm.matching_volume_fraction / (beta * np.sqrt(prm.A))

    def tail_holdup(self, nu, T, prm):
        """A ∫₁^∞ ν dY = ν⁰ T∞*."""
        return prm.matching_volume_fraction * self.temperature_at_infinity(T, prm)

    def tail_flow_rate(self, nu, T, u, prm):
        """A^{3/2} (sinθ)^½ ∫₁^∞ ν u* dY = A^{3/2} (sinθ)^½ ν⁰ (T∞*/A)(u∞* − K/2)."""
        Tinf = self.temperature_at_infinity(T, prm)
        K = self._K(Tinf, prm)
        u_inf = u + K
        return prm.A**1.5 * np.sqrt(prm.sin_theta) * prm.matching_volume_fraction * Tinf / prm.A * (u_inf - 0.5 * K)

    def tail_profile(self, Y, nu, T, u, prm):
        """(ν, u*, T*) of the asymptote at heights Y ≥ 1, and (T∞*, u∞*)."""
        _, gamma, kappa = self._limits(prm)
        Tinf = self.temperature_at_infinity(T, prm)
        K = self._K(Tinf, prm)
        s = prm.A * (np.asarray(Y) - 1.0) / Tinf
        nu0 = prm.matching_volume_fraction
        return {
            "nu": nu0 * np.exp(-s),
            "u_star": u + K - K * np.exp(-s),
            "T_star": Tinf + nu0**2 * Tinf**3 * kappa * np.exp(-2.0 * s) / (4.0 * gamma),
            "T_infinity": Tinf,
            "u_infinity": u + K,
        }


FREE_SURFACES = {cond.name: cond for cond in (ForceBalance(), Asymptotic())}


def condition(prm: FlowParameters):
    """The free-surface condition object the parameters ask for."""
    return FREE_SURFACES[prm.free_surface]
