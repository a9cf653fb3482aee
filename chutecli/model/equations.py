"""The equations of fully developed chute flow, docs/model.md §4, as local functions.

Each function evaluates one term of the dimensionless equations (3.3), (3.5),
(3.7), (3.11)–(3.13) at given local values.  They are pure, vectorised and
complex-step safe; the discretisation in :mod:`chutecli.numerics.discretisation`
assembles them into residuals, and the shooting integrator in
:mod:`chutecli.numerics.shooting` into an ODE right-hand side, so both solve the
same equations.

Notation: Σ is the total normal stress (= total shear stress / B) in units of
ρp g d cosθ; T is T* = T/(g d cosθ); u is u* = u/(g H sinθ)^½; Y = y/H.

Locking (docs/model.md §4) is expressed through :func:`smooth_positive_part`: the
collisional shear stress (over B) is max(0, Σ − N_f* sinφ/B).

One text, two backends (see :mod:`chutecli.model.constitutive`): the pointwise
functions here are compiled as they are by
:mod:`chutecli.numerics.compiled.physics`, which passes for ``prm`` a named
tuple with the attributes of :class:`FlowParameters` they read.  Only
:func:`volume_fraction`, :func:`surface_volume_fraction`, their vectorised
root finder and :func:`logit_from_volume_fraction` are numpy-only.
"""

from __future__ import annotations

import numpy as np

from . import constitutive as c
from . import ops
from .parameters import FlowParameters

#: Weight of the top monolayer per unit area, over ρp g d cosθ, at ν = ν0 (3.7).
SURFACE_LAYER_COEFFICIENT = float(np.pi / 6.0)


def smooth_positive_part(x, scale, smoothing):
    """max(0, x), optionally smoothed: ½(x + √(x² + (ε·scale)²)).

    With ``smoothing`` ε = 0 this is the exact positive part, and its complex
    step derivative is the generalised (semi-smooth Newton) derivative: 1 where
    x > 0, 0 where x < 0.  With ε > 0 the kink is rounded over a width
    ε·scale; the rounded function exceeds max(0, x) by at most ε·scale/2 and
    by ε²scale²/(4|x|) away from the kink.
    """
    if smoothing == 0.0:
        return ops.where(ops.positive(x), x, 0.0 * x)
    w = smoothing * scale
    return 0.5 * (x + np.sqrt(x * x + w * w))


def pressure(nu, prm: FlowParameters, g0=None):
    """f1(ν) of the chosen variant (full theory or p_k = 0)."""
    return c.pressure_function(nu, prm.eta, prm.nu0, prm.kinetic_pressure, g0)


def pressure_derivative(nu, prm: FlowParameters, g0=None, dg0=None):
    """df1/dν (``g0``, ``dg0`` = g0 and dg0/dν at ν, if already known)."""
    if g0 is None:
        g0 = c.radial_distribution(nu, prm.nu0)
    if dg0 is None:
        dg0 = c.radial_distribution_derivative(nu, prm.nu0, g0)
    d_coll = 4.0 * prm.eta * (2.0 * nu * g0 + nu * nu * dg0)
    if prm.kinetic_pressure:
        return 1.0 + d_coll
    return d_coll


def friction(nu, prm: FlowParameters):
    """N_f*(ν) = N_f/(ρp g d cosθ), (2.18) made dimensionless."""
    return c.frictional_normal_stress(nu, prm.fr_star, prm.nu_min, prm.nu0, prm.n, prm.p)


def friction_derivative(nu, prm: FlowParameters, nf=None):
    """dN_f*/dν (``nf`` = N_f*(ν), if already known)."""
    if nf is None:
        nf = friction(nu, prm)
    excess = nu - prm.nu_min
    safe = ops.where(ops.positive(excess), excess, 1.0)
    return nf * (prm.p / safe + prm.n / (prm.nu0 - nu))


def normal_stress(nu, T, prm: FlowParameters, g0=None):
    """Total normal stress f1(ν) T* + N_f*(ν), the left side of (3.11)."""
    return pressure(nu, prm, g0) * T + friction(nu, prm)


def collisional_shear(Sigma, nu, T, prm: FlowParameters, smoothing=0.0):
    """Collisional shear stress over B: max(0, Σ − N_f* sinφ/B)  (3.12).

    Zero where the frictional shear the grains can carry exceeds the driving
    stress: there the material is locked (du*/dY = 0).  ``smoothing`` rounds
    the kink over a width proportional to the collisional pressure f1 T*, so
    that a locked layer whose T* is 1e-8 of its value at the base is not given
    spurious shear production by the rounding.
    """
    x = lock_margin(Sigma, nu, prm)
    return smooth_positive_part(x, pressure(nu, prm, None) * T, smoothing)


def velocity_gradient_from_shear(tau_c, nu, T, prm: FlowParameters, f2=None):
    """du*/dY = (A B)^½ τ_c / (f2 T*^½), given the collisional shear τ_c (over B)."""
    if f2 is None:
        f2 = c.viscosity_function(nu, prm.eta, prm.nu0, prm.alpha, None)
    return np.sqrt(prm.A * prm.B) * tau_c / (f2 * np.sqrt(T))


def velocity_gradient(Sigma, nu, T, prm: FlowParameters, smoothing=0.0):
    """du*/dY from (3.12): (A B)^½ max(0, Σ − N_f* sinφ/B) / (f2 T*^½)."""
    tau_c = collisional_shear(Sigma, nu, T, prm, smoothing)
    return velocity_gradient_from_shear(tau_c, nu, T, prm, None)


def scaled_energy_source_from_shear(tau_c_squared, nu, T, prm: FlowParameters, f2=None, f5=None):
    """(dissipation − production)/T*^{3/2} given τ_c² (τ_c the collisional shear over B)."""
    if f2 is None:
        f2 = c.viscosity_function(nu, prm.eta, prm.nu0, prm.alpha, None)
    if f5 is None:
        f5 = c.dissipation_function(nu, prm.eta, prm.nu0, None)
    A2 = prm.A * prm.A
    return A2 * f5 - A2 * prm.B * prm.B * tau_c_squared / (f2 * T * T)


def scaled_energy_source(Sigma, nu, T, prm: FlowParameters, smoothing=0.0):
    """(dissipation − production) / T*^{3/2} from (3.3).

    dF/dY = A² f5 T*^{3/2} − A B f2 T*^½ (du*/dY)², with F the upward-positive
    flux F = f3 T*^½ dT*/dY + f4 T*^{3/2} dν/dY (minus the pseudo-thermal
    energy flux).  Using (3.12), the production is A² B² τ_c² / (f2 T*^½).
    """
    tau_c = collisional_shear(Sigma, nu, T, prm, smoothing)
    return scaled_energy_source_from_shear(tau_c * tau_c, nu, T, prm, None, None)


def cell_positive_part_moments(x0, x1):
    """Cell averages of max(0, x) and max(0, x)² for x linear between x0 and x1.

    Used to integrate the locking kink exactly over a grid cell: where the
    lock point falls inside a cell, a midpoint evaluation of max(0, x) makes
    an error that jumps as the point crosses the midpoint, so the global error
    is O(h²) but erratic in h.  The exact cell averages are

    ====================  ====================  ==========================
    signs                 ⟨max(0, x)⟩           ⟨max(0, x)²⟩
    ====================  ====================  ==========================
    x0, x1 > 0            (x0 + x1)/2           (x0² + x0 x1 + x1²)/3
    one positive, x₊      x₊²/(2(x₊ − x₋))      x₊³/(3(x₊ − x₋))
    both ≤ 0              0                     0
    ====================  ====================  ==========================

    and both are continuously differentiable in (x0, x1), so Newton's method
    sees a C¹ residual.
    """
    pos0 = ops.positive(x0)
    pos1 = ops.positive(x1)
    both = pos0 & pos1
    cross = pos0 != pos1
    xp = ops.where(pos1, x1, x0)
    xn = ops.where(pos1, x0, x1)
    d = ops.where(cross, xp - xn, 1.0)
    zero = 0.0 * x0
    mean = ops.where(both, 0.5 * (x0 + x1), ops.where(cross, xp * xp / (2.0 * d), zero))
    mean_sq = ops.where(both, (x0 * x0 + x0 * x1 + x1 * x1) / 3.0,
                        ops.where(cross, xp * xp * xp / (3.0 * d), zero))
    return mean, mean_sq


def lock_margin(Sigma, nu, prm: FlowParameters):
    """x = Σ − N_f* sinφ/B: the driving shear (over B) the friction cannot carry."""
    return lock_margin_given_friction(Sigma, friction(nu, prm), prm)


def lock_margin_given_friction(Sigma, nf, prm: FlowParameters):
    """x = Σ − N_f* sinφ/B with N_f* already known."""
    return Sigma - nf * prm.friction_ratio


def surface_normal_stress(nu_top, prm: FlowParameters):
    """Σ(1) = (π/6)(ν(1)/ν0)^{2/3}: weight of the top layer, (3.7)–(3.8)."""
    r = ops.cbrt(nu_top / prm.nu0)
    return SURFACE_LAYER_COEFFICIENT * r * r


def slip_velocity(nu, T, prm: FlowParameters, smoothing=0.0, g0=None):
    """u*(0) from (3.13), the Johnson–Jackson slip condition.

    u*(0) = B^½ max(0, f1 T* + N_f* (tanθ − tanδ)/tanθ) / (A^½ D f2 f8 T*^½),
    with f2 f8 = π ν g0/(2√3 ν0).  Zero (no sliding) when the bracket is
    negative: wall friction alone then holds the layer.
    """
    if g0 is None:
        g0 = c.radial_distribution(nu, prm.nu0)
    f2f8 = np.pi * nu * g0 / (2.0 * c.SQRT_3 * prm.nu0)
    f1T = pressure(nu, prm, g0) * T
    bracket = f1T + friction(nu, prm) * (prm.B - prm.tan_delta) / prm.B
    bracket = smooth_positive_part(bracket, f1T, smoothing)
    return np.sqrt(prm.B / prm.A) * bracket / (prm.D * f2f8 * np.sqrt(T))


def base_scaled_energy_flux(nu, T, u, prm: FlowParameters, g0=None):
    """F(0)/T*^{3/2} at the base from (3.5).

    F(0) = f3 T*^½ (A C f6 T* − A² B D f7 u*²); with f3 f6 = π√3 ν g0/(4ν0) and
    f3 f7 = π ν g0/(2√3 ν0) this is (π ν g0/ν0)(A C √3/4 − A² B D u*²/(2√3 T*)).
    Positive F(0) means T* rises from the base (the wall dissipates more than
    the slip work it supplies).
    """
    if g0 is None:
        g0 = c.radial_distribution(nu, prm.nu0)
    k = np.pi * nu * g0 / prm.nu0
    return k * (prm.A * prm.C * c.SQRT_3 / 4.0 - prm.A * prm.A * prm.B * prm.D * u * u / (2.0 * c.SQRT_3 * T))


def profile_derivatives(z, lnT, G, prm: FlowParameters, smoothing=0.0):
    """d/dY of (z, ln T*, G, u*) at one state: the ODE the shooting integrates downwards.

    Σ = f1 T* + N_f* is explicit, so (3.11) differentiated, Σ′ = −A ν and the
    definition of F, G = f3 (ln T*)′ + f4 ν′, are a 2×2 linear system for
    (z′, (ln T*)′); then G′ from (3.3) over T*^{3/2} and u*′ from (3.12).
    ``prm.A`` may be an array (one depth per trajectory) on the numpy backend.
    """
    nu0 = prm.nu0
    nu = volume_fraction_from_logit(z, nu0)
    T = np.exp(lnT)
    dnu_dz = nu * (1.0 - nu / nu0)
    g0 = c.radial_distribution(nu, nu0)
    dg0 = c.radial_distribution_derivative(nu, nu0, g0)
    f1T = pressure(nu, prm, g0) * T
    nf = friction(nu, prm)
    dstress_dnu = pressure_derivative(nu, prm, g0, dg0) * T + friction_derivative(nu, prm, nf)
    f3 = c.conductivity_function(nu, prm.eta, nu0, g0)
    tau_c = smooth_positive_part(lock_margin_given_friction(f1T + nf, nf, prm), f1T, smoothing)
    f4 = 0.0
    if prm.include_f4:
        f4 = c.density_gradient_conductivity_function(nu, prm.eta, nu0, g0, dg0)
    A = prm.A
    det = dnu_dz * (dstress_dnu * f3 - f1T * f4)
    dz = (-A * nu * f3 - f1T * G) / det
    dlnT = (dstress_dnu * dnu_dz * G + f4 * dnu_dz * A * nu) / det
    f2 = c.viscosity_function(nu, prm.eta, nu0, prm.alpha, g0)
    f5 = c.dissipation_function(nu, prm.eta, nu0, g0)
    dG = scaled_energy_source_from_shear(tau_c * tau_c, nu, T, prm, f2, f5) - 1.5 * G * dlnT
    du = velocity_gradient_from_shear(tau_c, nu, T, prm, f2)
    return dz, dlnT, dG, du


# ---------------------------------------------------------------------------
# Equation of state (3.11) and its inversion
# ---------------------------------------------------------------------------

def volume_fraction_from_logit(z, nu0):
    """ν = ν0 / (1 + e^{−z}): keeps every iterate inside (0, ν0)."""
    return nu0 / (1.0 + np.exp(-z))


def logit_from_volume_fraction(nu, nu0):
    return np.log(nu / (nu0 - nu))


def surface_equation(z, T_top, prm: FlowParameters):
    """(f, df/dz) with f = ln(f1 T* + N_f*) − ln((π/6)(ν/ν0)^{2/3}), ν = ν0/(1 + e^{−z}).

    Its root in z is ν(1) under the force-balance surface: (3.11) at Y = 1
    with (3.7) (:func:`surface_volume_fraction`).
    """
    nu0 = prm.nu0
    nu = volume_fraction_from_logit(z, nu0)
    g0 = c.radial_distribution(nu, nu0)
    nf = friction(nu, prm)
    stress = pressure(nu, prm, g0) * T_top + nf
    f = np.log(stress) - np.log(surface_normal_stress(nu, prm))
    dnu = nu * (1.0 - nu / nu0)
    dg0 = c.radial_distribution_derivative(nu, nu0, g0)
    dstress = pressure_derivative(nu, prm, g0, dg0) * T_top + friction_derivative(nu, prm, nf)
    return f, dstress * dnu / stress - (2.0 / 3.0) * (1.0 - nu / nu0)


def bracketed_newton_step(z, f, df, lo, hi):
    """One safeguarded Newton step for an increasing f(z): (z_new, lo, hi, converged).

    The bracket [lo, hi] shrinks to z from the side f tells; the step is
    Newton's if it stays strictly inside, bisection otherwise, so it always
    converges for a monotone function with a sign change.  ``converged``:
    the step moved z by less than 1e-13 (1 + |z|).
    """
    lo = ops.where(f < 0.0, z, lo)
    hi = ops.where(f >= 0.0, z, hi)
    z_new = z - f / df
    bad = ops.where(ops.isfinite(z_new), (z_new <= lo) | (z_new >= hi), True)
    z_new = ops.where(bad, 0.5 * (lo + hi), z_new)
    return z_new, lo, hi, abs(z_new - z) < 1e-13 * (1.0 + abs(z))


def _solve_monotone_in_logit(fun, shape, z_lo=-45.0, z_hi=30.0, iterations=80):
    """Vectorised :func:`bracketed_newton_step` for increasing fun(z) = (f, df/dz) = 0 on [z_lo, z_hi].

    Each entry stops at its first converged step; the others go on (the
    compiled surface ν(1) of :mod:`chutecli.numerics.compiled.scan` runs the
    same step per entry, with the same result).
    """
    lo = np.full(shape, z_lo)
    hi = np.full(shape, z_hi)
    z = np.zeros(shape)
    done = np.zeros(shape, dtype=bool)
    for _ in range(iterations):
        f, df = fun(z)
        with np.errstate(divide="ignore", invalid="ignore"):
            z_new, lo, hi, converged = bracketed_newton_step(z, f, df, lo, hi)
        z = np.where(done, z, z_new)
        done = done | converged
        if np.all(done):
            return z
    return z


def volume_fraction(Sigma, T, prm: FlowParameters):
    """ν solving the equation of state f1(ν) T* + N_f*(ν) = Σ, (3.11).

    The left side increases from 0 to ∞ on (0, ν0), so the root is unique.
    Solved for z = ln(ν/(ν0−ν)) in log form, which is close to linear in z at
    both ends.  Real arrays only.
    """
    Sigma, T = np.broadcast_arrays(np.asarray(Sigma, float), np.asarray(T, float))
    ln_sigma = np.log(Sigma)

    def fun(z):
        nu = volume_fraction_from_logit(z, prm.nu0)
        stress = normal_stress(nu, T, prm)
        dnu = nu * (1.0 - nu / prm.nu0)
        dstress = pressure_derivative(nu, prm) * T + friction_derivative(nu, prm)
        return np.log(stress) - ln_sigma, dstress * dnu / stress

    z = _solve_monotone_in_logit(fun, Sigma.shape)
    return volume_fraction_from_logit(z, prm.nu0)


def surface_volume_fraction(T_top, prm: FlowParameters):
    """ν(1): the non-zero root of f1(ν) T* + N_f*(ν) = (π/6)(ν/ν0)^{2/3}.

    (3.11) at Y = 1 with (3.7).  Both sides vanish at ν = 0 (a spurious root);
    divided by ν^{2/3} the left side increases and the right side is constant,
    so the non-zero root is unique.  Solved in z = ln(ν/(ν0−ν)), where ν = 0 is
    at z = −∞ and cannot be reached (:func:`surface_equation`).
    """
    T_top = np.asarray(T_top, float)
    z = _solve_monotone_in_logit(lambda z: surface_equation(z, T_top, prm), T_top.shape)
    return volume_fraction_from_logit(z, prm.nu0)
