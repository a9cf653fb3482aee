"""Conditions at the top of the computed layer (docs/model.md §4).

A free-surface condition is one :class:`FreeSurface` object here and one
entry of :data:`FREE_SURFACES` (name → object; :func:`register` adds one).
The registry is the single source: the case key ``model.free_surface``
accepts its names and checks each one's :attr:`~FreeSurface.requires`, and
every solver asks the object, never its name.  A condition supplies

- the physics: ``top_residuals`` (the two rows at Y = 1), ``surface_values``
  (ν(1), G(1) from T*(1), to shoot down from the surface), and what lies
  above Y = 1 (``has_tail``, ``tail_holdup``, ``tail_flow_rate``,
  ``tail_heights``, ``tail_profile``, ``headline``);
- hints: ``thin_top_layer`` and ``top_scale_d`` (the grid and the scan
  resolve a thin layer below Y = 1), ``requires`` (model options it needs),
  ``compiled`` (the compiled kernels implement it; otherwise the solver
  takes the numpy Newton loop and says so in its result), ``picard`` (the
  paper's Picard scheme implements it).

``force-balance`` (default): a sharp surface whose top layer of particles is
held by the stress beneath it, (2.10)–(2.11), (3.6)–(3.8).

``asymptotic``: no surface; at the matching height H the solution is joined
to the exponential low-density asymptote (5.4)–(5.6) of the paper's §5, with
the kinetic pressure kept and f4 = 0, ν(1) = ν⁰ and the asymptote's
temperature gradient.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from . import constitutive as c
from . import equations as eq
from .parameters import FlowParameters


class FreeSurface(ABC):
    """What the solvers need to know about a condition at Y = 1.

    The defaults describe a sharp surface with nothing above it, no
    requirements, no compiled kernel and no Picard scheme; a condition
    overrides what differs.  Arrays may be complex (complex-step Jacobians)
    and carry leading batch axes; ``prm.A`` may be an array of depths.
    """

    #: The value of the case key ``model.free_surface``.
    name: str = ""

    #: [model] case keys and the values this condition needs (a value it
    #: forbids is a required opposite), checked when a case is read.
    requires: Mapping[str, Any] = MappingProxyType({})

    #: (what the requirement is called, why), for the case error.
    requires_why: tuple[str, str] = ("", "")

    #: Something lies above Y = 1: the tail_* methods are not zero/None.
    has_tail: bool = False

    #: Grid hint: a cold top can put a layer far thinner than a uniform cell
    #: just below Y = 1 (of height :meth:`top_scale_d`).  The solver then
    #: clusters its grid at the top, the scan grades its RK4 steps there and
    #: re-shoots the scan points where explicit RK4 failed with the stiff
    #: integrator.
    thin_top_layer: bool = False

    #: The compiled kernels (:mod:`chutecli.numerics.compiled`) have this
    #: condition built in: its top rows, ν(1) and the whole Newton loop.
    #: Otherwise the box kernel takes the two top rows from
    #: :meth:`top_residuals` and Newton runs the numpy loop, which its result
    #: records (``NewtonResult.backend``).
    compiled: bool = False

    #: The paper's Picard scheme (:mod:`chutecli.numerics.picard`) implements it.
    picard: bool = False

    @abstractmethod
    def top_residuals(self, nu, T, G, Sigma, prm: FlowParameters):
        """The two conditions at Y = 1 (energy-flux row, stress row), scaled to O(1); G = F/T*^{3/2}."""

    @abstractmethod
    def surface_values(self, T_top, prm: FlowParameters):
        """(ν(1), G(1)) given T*(1): the start of a shot down from the surface."""

    def tail_holdup(self, nu, T, prm):
        """A ∫₁^∞ ν dY, from the state at Y = 1 (0 for a sharp surface)."""
        return 0.0

    def tail_flow_rate(self, nu, T, u, prm):
        """A^{3/2} (sinθ)^½ ∫₁^∞ ν u* dY, from the state at Y = 1 (0 for a sharp surface)."""
        return 0.0

    def tail_heights(self, T_top, prm, nu_end, points):
        """Heights Y > 1 at which to draw the tail up to ν = ``nu_end`` (None for a sharp surface)."""
        return None

    def tail_profile(self, Y, nu, T, u, prm):
        """(ν, u*, T*) above Y = 1 at heights ``Y`` as a dict (None for a sharp surface)."""
        return None

    def top_scale_d(self, T_top, prm):
        """Height [particle diameters] of the thin layer below Y = 1 (only with :attr:`thin_top_layer`)."""
        raise NotImplementedError(f"free surface {self.name!r} has no thin top layer")

    def headline(self, sol) -> dict:
        """Numbers of this condition a solution's summary reports first (e.g. what H/d means)."""
        return {}

    def unmet_requirements(self, options: Mapping[str, Any]) -> str | None:
        """Why [model] ``options`` (case keys → values) do not suit this condition, or None."""
        if all(options[k] == v for k, v in self.requires.items()):
            return None
        what, why = self.requires_why
        wanted = ", ".join(f"{k} = {str(v).lower() if isinstance(v, bool) else v}" for k, v in self.requires.items())
        return f"{self.name!r} needs {what} ({wanted}): {why}"


class ForceBalance(FreeSurface):
    """Sharp surface: zero energy flux (3.6) and the top-layer load (3.7)–(3.8)."""

    name = "force-balance"
    compiled = True
    picard = True

    def top_residuals(self, nu, T, G, Sigma, prm: FlowParameters):
        return G / prm.A, np.log(Sigma) - np.log(eq.surface_normal_stress(nu, prm))

    def surface_values(self, T_top, prm: FlowParameters):
        nu1 = eq.surface_volume_fraction(T_top, prm)
        return nu1, np.zeros_like(nu1)



class Asymptotic(FreeSurface):
    """Matching at Y = 1 to the low-density asymptote (5.4)–(5.6).

    With s = A (Y − 1)/T∞*, for Y ≥ 1:
      ν = ν⁰ e^{−s},  u* = u∞* − K e^{−s},  T* = T∞* + ν⁰² T∞*³ κ e^{−2s}/(4γ),
    K = B^½ T∞*^{3/2} ν⁰/(β A^½), κ = ω − B²/β, and β, γ, ω the ν → 0 limits of
    f2, f3, f5/ν².  At Y = 1 the matching conditions are ν(1) = ν⁰ (so Σ(1) =
    f1(ν⁰) T*(1) by (3.11)) and dT*/dY(1) = −A ν⁰² T∞*² κ/(2γ), with T∞* from
    (5.6) at Y = 1.
    """

    name = "asymptotic"
    # The exponential tail (5.4)–(5.6) exists only with the kinetic pressure
    # (with p_k = 0 the stress falls as ν², not ν, and there is no tail), and
    # the paper derived it with f4 = 0.
    requires = MappingProxyType({"kinetic_pressure": True, "f4": False})
    requires_why = ("the full theory", "the exponential low-density tail (5.4)-(5.6) exists only with the "
                    "kinetic pressure and was derived with f4 = 0")
    has_tail = True
    thin_top_layer = True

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

    def top_scale_d(self, T_top, prm):
        """T∞*: the tail's e-folding height in diameters (in Y, T∞*/A); ν rises to packing within a few."""
        return self.temperature_at_infinity(T_top, prm)

    def tail_heights(self, T_top, prm, nu_end, points):
        """``points`` − 1 heights above Y = 1, evenly spaced in s, up to ν = ``nu_end``."""
        Tinf = float(np.real(self.temperature_at_infinity(T_top, prm)))
        s_end = np.log(prm.matching_volume_fraction / nu_end)
        return 1.0 + np.linspace(0.0, s_end, points)[1:] * Tinf / prm.A

    def headline(self, sol) -> dict:
        return {
            "H_over_d_is": "the matching height of the asymptotic free surface (totals include the tail)",
            "matching_volume_fraction": sol.parameters.matching_volume_fraction,
            "T_infinity_star": sol.T_infinity,
            "u_infinity_star": sol.u_infinity,
            "tail_efolding_height_d": sol.tail_efolding_d,
        }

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


#: The registry, name → condition: the one list of valid ``model.free_surface`` values.
FREE_SURFACES: dict[str, FreeSurface] = {cond.name: cond for cond in (ForceBalance(), Asymptotic())}
#: The names of the conditions the package itself defines (the others were :func:`register`-ed).
BUILTIN_FREE_SURFACES = frozenset(FREE_SURFACES)


def register(cond: FreeSurface) -> FreeSurface:
    """Add a condition to :data:`FREE_SURFACES` (its name becomes a valid ``model.free_surface``)."""
    if not isinstance(cond, FreeSurface) or not cond.name:
        raise TypeError(f"register: expected a named FreeSurface, got {cond!r}")
    if cond.name in FREE_SURFACES:
        raise ValueError(f"register: a free surface {cond.name!r} is already registered")
    FREE_SURFACES[cond.name] = cond
    return cond


def condition(prm: FlowParameters) -> FreeSurface:
    """The free-surface condition object the parameters ask for."""
    return FREE_SURFACES[prm.free_surface]


class _Requirements(Mapping):
    """name → the [model] options that condition needs (:attr:`FreeSurface.requires`), read through
    :data:`FREE_SURFACES`."""

    def __getitem__(self, name):
        return FREE_SURFACES[name].requires

    def __iter__(self):
        return iter(FREE_SURFACES)

    def __len__(self):
        return len(FREE_SURFACES)


#: Every registered condition's requirements, live.
FREE_SURFACE_REQUIREMENTS: Mapping[str, Mapping[str, Any]] = _Requirements()
