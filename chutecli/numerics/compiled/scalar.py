"""Scalar mirrors of the constitutive functions, compiled by numba.

Each function here is the one-value form of its namesake in
:mod:`chutecli.model.constitutive` / :mod:`chutecli.model.equations` (the
reference, documented there with its equation number; docs/model.md §3–§4).  They
are generic in the number type: called with float64 they give the value, with
complex128 at ν + i·h the complex step gives dν-derivatives to round-off.
``tests/test_compiled.py`` checks every one against the numpy reference.

Parameters travel as one float64 array, laid out by :func:`pack`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ...model.parameters import FlowParameters
from . import jit

# Layout of the parameter vector (see pack).
A, B, ETA, NU0, ALPHA, FR, NU_MIN, N_EXP, P_EXP, FRATIO, C_WALL, D_SPEC, TAN_DELTA, KINETIC, WITH_F4, SIN_THETA = \
    range(16)
N_PARAMS = 16

SQRT_PI = math.sqrt(math.pi)
SQRT_3 = math.sqrt(3.0)
THIRD = 1.0 / 3.0


@lru_cache(maxsize=256)
def pack(prm: FlowParameters) -> np.ndarray:
    """The parameters the kernels need, as a float64 vector (A must be a real scalar).

    Cached per (frozen, hashable) parameter set; the vector is read-only.
    """
    P = np.empty(N_PARAMS)
    P[A] = float(prm.A)
    P[B] = prm.B
    P[ETA] = prm.eta
    P[NU0] = prm.nu0
    P[ALPHA] = prm.alpha
    P[FR] = prm.fr_star
    P[NU_MIN] = prm.nu_min
    P[N_EXP] = prm.n
    P[P_EXP] = prm.p
    P[FRATIO] = prm.friction_ratio
    P[C_WALL] = prm.C
    P[D_SPEC] = prm.D
    P[TAN_DELTA] = prm.tan_delta
    P[KINETIC] = 1.0 if prm.kinetic_pressure else 0.0
    P[WITH_F4] = 1.0 if prm.include_f4 else 0.0
    P[SIN_THETA] = prm.sin_theta
    P.flags.writeable = False
    return P


@jit(inline="always")
def radial_distribution(nu, nu0):
    """g0 = 1/(1 − (ν/ν0)^⅓), (2.16)."""
    return 1.0 / (1.0 - (nu / nu0) ** THIRD)


@jit(inline="always")
def radial_distribution_derivative(nu, nu0):
    """dg0/dν = g0² (ν/ν0)^(−2/3)/(3ν0)."""
    g0 = radial_distribution(nu, nu0)
    r = (nu / nu0) ** THIRD
    return g0 * g0 / (3.0 * nu0 * r * r)


@jit(inline="always")
def pressure(nu, g0, P):
    """f1 (full theory or p_k = 0), table 1."""
    coll = 4.0 * P[ETA] * nu * nu * g0
    if P[KINETIC] != 0.0:
        return nu + coll
    return coll


@jit(inline="always")
def pressure_derivative(nu, P):
    """df1/dν."""
    g0 = radial_distribution(nu, P[NU0])
    dg0 = radial_distribution_derivative(nu, P[NU0])
    d_coll = 4.0 * P[ETA] * (2.0 * nu * g0 + nu * nu * dg0)
    if P[KINETIC] != 0.0:
        return 1.0 + d_coll
    return d_coll


@jit(inline="always")
def viscosity(nu, g0, P):
    """f2, table 1 with the factor 8/5 (docs/model.md §3)."""
    eta = P[ETA]
    br = (1.0 + 1.6 * eta * nu * g0) * (1.0 + 1.6 * eta * (3.0 * eta - 2.0) * nu * g0)
    br = br / (eta * (2.0 - eta) * g0) + 768.0 * eta * nu * nu * g0 / (25.0 * math.pi)
    return (2.0 + P[ALPHA]) / 3.0 * (5.0 * SQRT_PI / 96.0) * br


@jit(inline="always")
def conductivity(nu, g0, P):
    """f3, table 1."""
    eta = P[ETA]
    br = (1.0 / g0 + 2.4 * eta * nu) * (1.0 + 2.4 * eta * eta * (4.0 * eta - 3.0) * nu * g0)
    br = br + 64.0 * (41.0 - 33.0 * eta) * eta * eta * nu * nu * g0 / (25.0 * math.pi)
    return 25.0 * SQRT_PI / (16.0 * eta * (41.0 - 33.0 * eta)) * br


@jit(inline="always")
def density_gradient_conductivity(nu, P):
    """f4, table 1 (the paper's default drops it)."""
    eta, nu0 = P[ETA], P[NU0]
    g0 = radial_distribution(nu, nu0)
    dg0 = radial_distribution_derivative(nu, nu0)
    d_nu2g0 = 2.0 * nu * g0 + nu * nu * dg0
    pref = 25.0 * SQRT_PI / (16.0 * eta * (41.0 - 33.0 * eta))
    return pref * (1.0 / (nu * g0) + 2.4 * eta) * 2.4 * eta * (2.0 * eta - 1.0) * (eta - 1.0) * d_nu2g0


@jit(inline="always")
def dissipation(nu, g0, P):
    """f5 = (48/√π) η(1−η) ν² g0, table 1."""
    eta = P[ETA]
    return 48.0 / SQRT_PI * eta * (1.0 - eta) * nu * nu * g0


@jit(inline="always")
def friction(nu, P):
    """N_f* = Fr* (ν − ν_min)^p/(ν0 − ν)^n for ν > ν_min, else 0, (2.18)."""
    excess = nu - P[NU_MIN]
    if excess.real > 0.0:
        return P[FR] * excess ** P[P_EXP] / (P[NU0] - nu) ** P[N_EXP]
    return 0.0 * nu


@jit(inline="always")
def friction_derivative(nu, nf, P):
    """dN_f*/dν given N_f*."""
    excess = nu - P[NU_MIN]
    if excess.real > 0.0:
        return nf * (P[P_EXP] / excess + P[N_EXP] / (P[NU0] - nu))
    return 0.0 * nu


@jit(inline="always")
def positive_part(x, scale, smoothing):
    """max(0, x), or ½(x + √(x² + (ε·scale)²)) for ε > 0."""
    if smoothing == 0.0:
        if x.real > 0.0:
            return x
        return 0.0 * x
    w = smoothing * scale
    return 0.5 * (x + np.sqrt(x * x + w * w))


@jit(inline="always")
def volume_fraction_from_logit(z, nu0):
    """ν = ν0/(1 + e^{−z})."""
    return nu0 / (1.0 + np.exp(-z))


@jit(inline="always")
def slip_velocity(nu, T, g0, P):
    """u*(0) from (3.13) with the exact positive part."""
    f2f8 = math.pi * nu * g0 / (2.0 * SQRT_3 * P[NU0])
    f1T = pressure(nu, g0, P) * T
    br = f1T + friction(nu, P) * (P[B] - P[TAN_DELTA]) / P[B]
    br = positive_part(br, f1T, 0.0)
    return np.sqrt(P[B] / P[A]) * br / (P[D_SPEC] * f2f8 * np.sqrt(T))


@jit(inline="always")
def base_scaled_energy_flux(nu, T, u, g0, P):
    """F(0)/T*^{3/2} from (3.5)."""
    k = math.pi * nu * g0 / P[NU0]
    a = P[A]
    return k * (a * P[C_WALL] * SQRT_3 / 4.0 - a * a * P[B] * P[D_SPEC] * u * u / (2.0 * SQRT_3 * T))


# Real-only forms used by the RK4 scan (compiled/scan.py).  ``radial_distribution``
# above takes (ν/ν0)^⅓ with a power so that it also accepts complex steps; for
# real ν the numpy reference uses np.cbrt, which differs from pow(x, 1/3) in the
# last bit.  These use np.cbrt, so a real kernel built on them reproduces the
# numpy arithmetic bit for bit; g0 and dg0/dν are computed once and passed on.
@jit(inline="always")
def radial_distribution_real(nu, nu0):
    """(g0, dg0/dν) for real ν: g0 = 1/(1 − r), dg0/dν = g0²/(3ν0 r²), r = ∛(ν/ν0) (np.cbrt, as in numpy)."""
    r = np.cbrt(nu / nu0)
    g0 = 1.0 / (1.0 - r)
    return g0, g0 * g0 / (3.0 * nu0 * r * r)


@jit(inline="always")
def pressure_derivative_g(nu, g0, dg0, P):
    """df1/dν given g0 and dg0/dν."""
    d_coll = 4.0 * P[ETA] * (2.0 * nu * g0 + nu * nu * dg0)
    if P[KINETIC] != 0.0:
        return 1.0 + d_coll
    return d_coll


@jit(inline="always")
def density_gradient_conductivity_g(nu, g0, dg0, P):
    """f4 given g0 and dg0/dν (table 1)."""
    eta = P[ETA]
    d_nu2g0 = 2.0 * nu * g0 + nu * nu * dg0
    pref = 25.0 * SQRT_PI / (16.0 * eta * (41.0 - 33.0 * eta))
    return pref * (1.0 / (nu * g0) + 2.4 * eta) * 2.4 * eta * (2.0 * eta - 1.0) * (eta - 1.0) * d_nu2g0


@jit(inline="always")
def numpy_power(x, e):
    """x**e for real x and a scalar exponent, as numpy computes ``array ** e``.

    numpy replaces the exponents 2, 0.5 and −1 by x·x, √x and 1/x (exact or
    correctly rounded), where pow() can be off by one in the last bit."""
    if e == 2.0:
        return x * x
    if e == 0.5:
        return np.sqrt(x)
    if e == -1.0:
        return 1.0 / x
    return x ** e


@jit(inline="always")
def friction_real(nu, P):
    """N_f* as :func:`friction`, real ν only, with numpy's powers (:func:`numpy_power`)."""
    excess = nu - P[NU_MIN]
    if excess > 0.0:
        return P[FR] * numpy_power(excess, P[P_EXP]) / numpy_power(P[NU0] - nu, P[N_EXP])
    return 0.0 * nu
