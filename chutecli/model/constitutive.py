"""Dimensionless constitutive functions of the frictional–collisional model.

Every function here is a pure function of the solids volume fraction ``nu`` (and
of the material constants), taken from table 1 of Johnson, Nott & Jackson (1990)
as corrected in docs/model.md §3.  They accept real or complex numpy arrays: the
solver differentiates the residual by the complex-step method, so nothing here
may branch on the imaginary part (comparisons use ``.real``).

One text, two backends: the functions are plain arithmetic plus the few
operations of :mod:`chutecli.model.ops`, and
:mod:`chutecli.numerics.compiled.physics` compiles these same functions with
numba for scalars (the compiled kernels call them; no second copy exists).
Keep them that way: no ``np.where``, ``np.iscomplexobj`` or other array-only
calls here, only ``ops``, ``np.sqrt``/``np.exp``/``np.log`` and arithmetic, and
pass every optional argument when one of them calls another.

The dimensional quantities they stand for (docs/model.md §3, paper (2.12)–(2.18)):

======================  ===================================  =======================
quantity                dimensional form                     dimensionless function
======================  ===================================  =======================
collisional pressure    p_c = ρp T f1(ν)                     f1
collisional viscosity   μ = ρp d T^½ f2(ν)                   f2
conductivity (∇T)       κ = ρp d T^½ f3(ν)                   f3
conductivity (∇ν)       λ = ρp d T^{3/2} f4(ν)               f4
dissipation rate        Γ = ρp T^{3/2} f5(ν) / d             f5
wall dissipation        𝒟 = (1−e_w²) ρp T^{3/2} f3 f6           f6 = π√3 ν g0/(4ν0 f3)
wall slip work          u_sl S_c = φ′ ρp T^½ u_sl² f3 f7      f7 = π ν g0/(2√3 ν0 f3)
wall collisional shear  S_c = φ′ ρp T^½ u_sl f2 f8            f8 = π ν g0/(2√3 ν0 f2)
frictional pressure     N_f = Fr (ν−ν_min)^p/(ν0−ν)^n        N_f* = N_f/(ρp g d cosθ)
======================  ===================================  =======================

References
----------
.. [1] P. C. Johnson, P. Nott & R. Jackson, "Frictional–collisional equations of
   motion for particulate flows and their application to chutes",
   J. Fluid Mech. 210 (1990) 501–535.
.. [2] C. K. K. Lun, S. B. Savage, D. J. Jeffrey & N. Chepurniy, J. Fluid Mech.
   140 (1984) 223–256.
"""

from __future__ import annotations

import numpy as np

from . import ops

SQRT_PI = float(np.sqrt(np.pi))
SQRT_3 = float(np.sqrt(3.0))


def radial_distribution(nu, nu0):
    """Radial distribution function at contact, g0 [dimensionless].

    Parameters
    ----------
    nu : array_like
        Solids volume fraction ν, 0 ≤ ν < ν0 [dimensionless].
    nu0 : float
        Volume fraction at random close packing ν0 [dimensionless].

    Notes
    -----
    Paper (2.16): g0(ν) = 1 / (1 − (ν/ν0)^⅓).  Diverges at ν = ν0.
    """
    return 1.0 / (1.0 - ops.cbrt(nu / nu0))


def radial_distribution_derivative(nu, nu0, g0=None):
    """dg0/dν [dimensionless], from (2.16): g0² (ν/ν0)^(−2/3) / (3 ν0)."""
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    r = ops.cbrt(nu / nu0)
    return g0 * g0 / (3.0 * nu0 * r * r)


def pressure_function(nu, eta, nu0, kinetic_pressure=True, g0=None):
    """f1: collisional (and kinetic) pressure, p_c = ρp T f1(ν).

    Parameters
    ----------
    nu : array_like
        Solids volume fraction ν [dimensionless].
    eta : float
        η = (1 + e_p)/2 [dimensionless].
    nu0 : float
        Random close packing ν0 [dimensionless].
    kinetic_pressure : bool
        True: full theory, f1 = ν [1 + 4ην g0].  False: the paper's "p_k = 0"
        variant, f1 = 4ην² g0 (the streaming, kinetic part of the pressure
        dropped).

    Notes
    -----
    Table 1 of [1]; docs/model.md §3.
    """
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    collisional = 4.0 * eta * nu * nu * g0
    if kinetic_pressure:
        return nu + collisional
    return collisional


def viscosity_function(nu, eta, nu0, alpha, g0=None):
    """f2: collisional viscosity, μ = ρp d T^½ f2(ν).

    f2 = ⅓(2+α)(5√π/96) { [1 + (8/5)ην g0][1 + (8/5)η(3η−2)ν g0] / (η(2−η) g0)
                           + 768 η ν² g0 / (25π) }

    Notes
    -----
    Table 1 of [1] with the factor 8/5 re-derived from (2.12) (the available
    text shows 8/8); docs/model.md §3.  ``alpha`` is the anisotropy constant α.
    ``g0`` may be passed when already computed (it is the costly part).
    """
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    bracket = (1.0 + 1.6 * eta * nu * g0) * (1.0 + 1.6 * eta * (3.0 * eta - 2.0) * nu * g0)
    bracket = bracket / (eta * (2.0 - eta) * g0) + 768.0 * eta * nu * nu * g0 / (25.0 * np.pi)
    return (2.0 + alpha) / 3.0 * (5.0 * SQRT_PI / 96.0) * bracket


def _conductivity_prefactor(eta):
    return 25.0 * SQRT_PI / (16.0 * eta * (41.0 - 33.0 * eta))


def conductivity_function(nu, eta, nu0, g0=None):
    """f3: pseudo-thermal conductivity, κ = ρp d T^½ f3(ν).

    f3 = 25√π/(16η(41−33η)) { [1/g0 + (12/5)ην][1 + (12/5)η²(4η−3)ν g0]
                               + 64(41−33η)η²ν² g0/(25π) }

    Notes
    -----
    Table 1 of [1]; docs/model.md §3.
    """
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    bracket = (1.0 / g0 + 2.4 * eta * nu) * (1.0 + 2.4 * eta * eta * (4.0 * eta - 3.0) * nu * g0)
    bracket = bracket + 64.0 * (41.0 - 33.0 * eta) * eta * eta * nu * nu * g0 / (25.0 * np.pi)
    return _conductivity_prefactor(eta) * bracket


def density_gradient_conductivity_function(nu, eta, nu0, g0=None, dg0=None):
    """f4: flux of pseudo-thermal energy driven by ∇ν, λ = ρp d T^{3/2} f4(ν).

    f4 = 25√π/(16η(41−33η)) [1/(ν g0) + (12/5)η] (12/5)η(2η−1)(η−1) d(ν² g0)/dν

    Negative for η < 1 (the "unphysical sign" noted by the paper). Finite as
    ν → 0 because d(ν² g0)/dν ~ 2ν.

    Notes
    -----
    Table 1 of [1]; docs/model.md §3.  The paper sets f4 = 0 in most computations.
    """
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    if dg0 is None:
        dg0 = radial_distribution_derivative(nu, nu0, g0)
    d_nu2g0 = 2.0 * nu * g0 + nu * nu * dg0
    return (
        _conductivity_prefactor(eta)
        * (1.0 / (nu * g0) + 2.4 * eta)
        * 2.4 * eta * (2.0 * eta - 1.0) * (eta - 1.0)
        * d_nu2g0
    )


def dissipation_function(nu, eta, nu0, g0=None):
    """f5: rate of collisional dissipation, Γ = ρp T^{3/2} f5(ν) / d.

    f5 = (48/√π) η (1−η) ν² g0.  Table 1 of [1].
    """
    if g0 is None:
        g0 = radial_distribution(nu, nu0)
    return 48.0 / SQRT_PI * eta * (1.0 - eta) * nu * nu * g0


def wall_dissipation_function(nu, eta, nu0):
    """f6 = π√3 ν g0 / (4 ν0 f3): dissipation at the base, (2.6) over κ.

    In (3.5) the term A C f6 T* is 𝒟/(κ T) made dimensionless, with
    𝒟 = (π√3/4)(1 − e_w²)(ν/ν0) ρp g0 T^{3/2}.
    """
    g0 = radial_distribution(nu, nu0)
    return np.pi * SQRT_3 * nu * g0 / (4.0 * nu0 * conductivity_function(nu, eta, nu0))


def wall_slip_work_function(nu, eta, nu0):
    """f7 = π ν g0 / (2√3 ν0 f3): slip work at the base, u_sl S_c over κ."""
    g0 = radial_distribution(nu, nu0)
    return np.pi * nu * g0 / (2.0 * SQRT_3 * nu0 * conductivity_function(nu, eta, nu0))


def wall_shear_function(nu, eta, nu0, alpha):
    """f8 = π ν g0 / (2√3 ν0 f2): collisional wall shear (2.4) over μ."""
    g0 = radial_distribution(nu, nu0)
    return np.pi * nu * g0 / (2.0 * SQRT_3 * nu0 * viscosity_function(nu, eta, nu0, alpha))


def frictional_normal_stress(nu, fr, nu_min, nu0, n, p):
    """Frictional normal stress N_f (2.18), in the units of ``fr``.

    N_f(ν) = Fr (ν − ν_min)^p / (ν0 − ν)^n  for ν > ν_min, else 0.

    Parameters
    ----------
    nu : array_like
        Solids volume fraction ν [dimensionless], ν < ν0.
    fr : float
        Fr, dimensional [g/(cm·s²)] or already divided by ρp g d cosθ for N_f*.
    nu_min, nu0 : float
        Volume fraction at which friction begins, and at random close packing.
    n, p : float
        Exponents of (2.18).
    """
    excess = nu - nu_min
    on = ops.positive(excess)
    # Off the frictional range both powers are taken of 1 (cheap, and harmless
    # to a complex step), because ops.where evaluates both of its branches.
    safe = ops.where(on, excess, 1.0)
    gap = ops.where(on, nu0 - nu, 1.0)
    return ops.where(on, fr * ops.power(safe, p) / ops.power(gap, n), 0.0 * nu)


# Low-density limits used by the asymptotic free surface (docs/model.md §4).
def viscosity_dilute_limit(eta, alpha):
    """β = lim_{ν→0} f2 = ⅓(2+α)(5√π/96)/(η(2−η))."""
    return (2.0 + alpha) / 3.0 * (5.0 * SQRT_PI / 96.0) / (eta * (2.0 - eta))


def conductivity_dilute_limit(eta):
    """γ = lim_{ν→0} f3 = 25√π/(16η(41−33η))."""
    return _conductivity_prefactor(eta)


def dissipation_dilute_limit(eta):
    """ω = lim_{ν→0} f5/ν² = 48η(1−η)/√π."""
    return 48.0 * eta * (1.0 - eta) / SQRT_PI
