"""The box residual of :mod:`chutecli.numerics.discretisation` with its analytic Jacobian.

One pass over the nodes and cells gives the residual F (same rows, order and
scaling as :func:`~chutecli.numerics.discretisation.residual`), the banded
Jacobian ∂F/∂x in LAPACK storage and ∂F/∂(ln A) — the derivative with respect
to the continuation parameter p = ln(H/d) of :mod:`chutecli.numerics.family`.

The derivative is the chain rule through the few local quantities the
equations are made of (docs/model.md §4): at each node ν(z), T* = e^{ln T*},
f1, N_f* and the lock margin x = Σ − N_f* sinφ/B; at each cell midpoint
f2, f3, f5 (and f4) of ν_m, T_m and the cell moments ⟨max(0, x)⟩,
⟨max(0, x)²⟩.  Every one of those is the model's own function, compiled
(:mod:`.physics`): this file holds only the assembly.  Their derivatives come
from a complex step through them (one complex evaluation each, exact to
round-off), as do the base rows (3.13), (3.5) and their depth derivative, so
no derivative of the physics is typed by hand; the chain rule above them is
written out below and checked against the complex-step Jacobian of the numpy
residual in ``tests/test_compiled.py``.

Supported: the exact locking kink (``lock_smoothing = 0``), either f1
variant, with or without f4, and every free-surface condition — the
force-balance rows are compiled, any other condition's two rows come from
its numpy ``top_residuals`` (:func:`_top_rows`).  A rounded kink uses the
numpy path.
"""

from __future__ import annotations

import math

import numpy as np

from ...model import free_surface
from ._jit import jit
from .physics import c, eq, params, with_depth

UPPER = 6  # upper bandwidth of the Jacobian (discretisation.BANDWIDTH)
STEP = 1e-30


@jit
def _bottom(u, lnT, G, z, P):
    """Rows 0 and 1: slip (3.13) and the base energy balance (3.5); and u*(0)."""
    nu = eq.volume_fraction_from_logit(z, P.nu0)
    T = np.exp(lnT)
    g0 = c.radial_distribution(nu, P.nu0)
    slip = eq.slip_velocity(nu, T, P, 0.0, g0)
    r_base = (G - eq.base_scaled_energy_flux(nu, T, u, P, g0)) / (P.A * P.A)
    return u - slip, r_base, slip


@jit
def box(x, h, w, P, jac, F, ab, Fp):
    """Fill F (5N); if ``jac``, also ab (13, 5N) = ∂F/∂x in band storage and Fp = ∂F/∂ ln A."""
    N = x.size // 5
    nu0 = P.nu0
    eta = P.eta
    alpha = P.alpha
    a_ = P.A
    a2 = a_ * a_
    with_f4 = P.include_f4
    if jac:
        ab[:, :] = 0.0
    nu = np.empty(N)
    nuz = np.empty(N)
    xl = np.empty(N)
    xlz = np.empty(N)
    for j in range(N):
        c5 = 5 * j
        lnT, Sg, z = x[c5 + 1], x[c5 + 3], x[c5 + 4]
        n_ = eq.volume_fraction_from_logit(z, nu0)
        T = math.exp(lnT)
        g0 = c.radial_distribution(n_, nu0)
        f1T = eq.pressure(n_, P, g0) * T
        nf = eq.friction(n_, P)
        stress = f1T + nf
        row = 2 + 5 * j if j < N - 1 else 5 * N - 3
        F[row] = math.log(stress) - math.log(Sg)
        nu[j] = n_
        xl[j] = eq.lock_margin_given_friction(Sg, nf, P)
        if jac:
            nz = n_ * (1.0 - n_ / nu0)
            dnf = eq.friction_derivative(n_, P, nf)
            dg0 = c.radial_distribution_derivative(n_, nu0, g0)
            nuz[j] = nz
            xlz[j] = -P.friction_ratio * dnf * nz
            ab[UPPER + row - (c5 + 1), c5 + 1] = f1T / stress
            ab[UPPER + row - (c5 + 3), c5 + 3] = -1.0 / Sg
            ab[UPPER + row - (c5 + 4), c5 + 4] = (eq.pressure_derivative(n_, P, g0, dg0) * T + dnf) * nz / stress
            Fp[row] = 0.0

    for i in range(N - 1):
        ca = 5 * i
        cb = ca + 5
        rs = 2 + 5 * i
        hi = h[i]
        wi = w[i]
        u0, lnT0, G0, S0 = x[ca], x[ca + 1], x[ca + 2], x[ca + 3]
        u1, lnT1, G1, S1 = x[cb], x[cb + 1], x[cb + 2], x[cb + 3]
        num = 0.5 * (nu[i] + nu[i + 1])
        lnTm = 0.5 * (lnT0 + lnT1)
        Tm = math.exp(lnTm)
        Gm = 0.5 * (G0 + G1)
        dlnT = (lnT1 - lnT0) / hi
        dnu = (nu[i + 1] - nu[i]) / hi
        if jac:
            nc = complex(num, STEP)
            g0c = c.radial_distribution(nc, nu0)
            f2c = c.viscosity_function(nc, eta, nu0, alpha, g0c)
            f3c = c.conductivity_function(nc, eta, nu0, g0c)
            f5c = c.dissipation_function(nc, eta, nu0, g0c)
            f2, df2 = f2c.real, f2c.imag / STEP
            f3, df3 = f3c.real, f3c.imag / STEP
            f5, df5 = f5c.real, f5c.imag / STEP
            if with_f4:
                f4c = c.density_gradient_conductivity_function(
                    nc, eta, nu0, g0c, c.radial_distribution_derivative(nc, nu0, g0c))
                f4, df4 = f4c.real, f4c.imag / STEP
            else:
                f4, df4 = 0.0, 0.0
        else:
            g0 = c.radial_distribution(num, nu0)
            f2 = c.viscosity_function(num, eta, nu0, alpha, g0)
            f3 = c.conductivity_function(num, eta, nu0, g0)
            f5 = c.dissipation_function(num, eta, nu0, g0)
            f4 = 0.0
            if with_f4:
                f4 = c.density_gradient_conductivity_function(num, eta, nu0, g0,
                                                              c.radial_distribution_derivative(num, nu0, g0))
        tau, tau2 = eq.cell_positive_part_moments(xl[i], xl[i + 1])
        V = eq.velocity_gradient_from_shear(tau, num, Tm, P, f2)
        flux = f3 * dlnT - Gm
        if with_f4:
            flux = flux + f4 * dnu
        source = eq.scaled_energy_source_from_shear(tau2, num, Tm, P, f2, f5)
        dGh = (G1 - G0) / hi
        F[rs + 1] = ((S1 - S0) / (a_ * hi) + num) * wi
        F[rs + 2] = ((u1 - u0) / hi - V) * wi
        F[rs + 3] = flux / a_ * wi
        F[rs + 4] = (dGh - source + 1.5 * Gm * dlnT) / a2 * wi
        if not jac:
            continue
        t0c, t20c = eq.cell_positive_part_moments(complex(xl[i], STEP), complex(xl[i + 1], 0.0))
        t1c, t21c = eq.cell_positive_part_moments(complex(xl[i], 0.0), complex(xl[i + 1], STEP))
        tau_x = (t0c.imag / STEP, t1c.imag / STEP)
        tau2_x = (t20c.imag / STEP, t21c.imag / STEP)
        # the shear production A² B² ⟨τ²⟩/(f2 T*²), and per unit ⟨τ⟩ and A²⟨τ²⟩ (all linear in them)
        prod = -eq.scaled_energy_source_from_shear(tau2, num, Tm, P, f2, 0.0)
        Vt = eq.velocity_gradient_from_shear(1.0, num, Tm, P, f2)
        q = -eq.scaled_energy_source_from_shear(1.0, num, Tm, P, f2, 0.0) / a2
        dE_dnu = a2 * df5 + prod * df2 / f2
        for k in range(2):
            ck = ca + 5 * k
            sign = 1.0 if k == 1 else -1.0
            half_nz = 0.5 * nuz[i + k]
            # Σ equation: Σ′ = −A ν
            ab[UPPER + rs + 1 - (ck + 3), ck + 3] = sign * wi / (a_ * hi)
            ab[UPPER + rs + 1 - (ck + 4), ck + 4] = half_nz * wi
            # u* equation (3.12)
            ab[UPPER + rs + 2 - ck, ck] = sign * wi / hi
            ab[UPPER + rs + 2 - (ck + 1), ck + 1] = 0.25 * V * wi
            ab[UPPER + rs + 2 - (ck + 3), ck + 3] = -Vt * tau_x[k] * wi
            ab[UPPER + rs + 2 - (ck + 4), ck + 4] = (V * df2 / f2 * half_nz - Vt * tau_x[k] * xlz[i + k]) * wi
            # definition of the flux
            ab[UPPER + rs + 3 - (ck + 1), ck + 1] = sign * f3 / (hi * a_) * wi
            ab[UPPER + rs + 3 - (ck + 2), ck + 2] = -0.5 / a_ * wi
            dz = df3 * dlnT * half_nz
            if with_f4:
                dz += df4 * dnu * half_nz + sign * f4 * nuz[i + k] / hi
            ab[UPPER + rs + 3 - (ck + 4), ck + 4] = dz / a_ * wi
            # energy equation (3.3) over T*^{3/2}
            ab[UPPER + rs + 4 - (ck + 1), ck + 1] = (-prod + sign * 1.5 * Gm / hi) / a2 * wi
            ab[UPPER + rs + 4 - (ck + 2), ck + 2] = (sign / hi + 0.75 * dlnT) / a2 * wi
            ab[UPPER + rs + 4 - (ck + 3), ck + 3] = q * tau2_x[k] * wi
            ab[UPPER + rs + 4 - (ck + 4), ck + 4] = (-dE_dnu * half_nz / a2 + q * tau2_x[k] * xlz[i + k]) * wi
        Fp[rs + 1] = -(S1 - S0) / (a_ * hi) * wi
        Fp[rs + 2] = -0.5 * V * wi
        Fp[rs + 3] = -flux / a_ * wi
        Fp[rs + 4] = -2.0 * (dGh + 1.5 * Gm * dlnT) / a2 * wi

    # base: slip (3.13) and energy (3.5)
    u, lnT, G, z = x[0], x[1], x[2], x[4]
    r_slip, r_base, _ = _bottom(u, lnT, G, z, P)
    F[0] = r_slip
    F[1] = r_base
    if jac:
        for col in (0, 1, 2, 4):
            du = complex(u, STEP) if col == 0 else complex(u, 0.0)
            dl = complex(lnT, STEP) if col == 1 else complex(lnT, 0.0)
            dg = complex(G, STEP) if col == 2 else complex(G, 0.0)
            dzz = complex(z, STEP) if col == 4 else complex(z, 0.0)
            rc0, rc1, _ = _bottom(du, dl, dg, dzz, P)
            ab[UPPER + 0 - col, col] = rc0.imag / STEP
            ab[UPPER + 1 - col, col] = rc1.imag / STEP
        # ∂/∂ ln A: a complex step of the depth, A e^{i h}
        rp0, rp1, _ = _bottom(complex(u, 0.0), complex(lnT, 0.0), complex(G, 0.0), complex(z, 0.0),
                              with_depth(P, a_ * np.exp(complex(0.0, STEP))))
        Fp[0] = rp0.imag / STEP
        Fp[1] = rp1.imag / STEP

    # free surface (force balance): zero flux (3.6) and the top-layer load (3.7)-(3.8)
    c5 = 5 * (N - 1)
    G, Sg = x[c5 + 2], x[c5 + 3]
    F[5 * N - 2] = G / a_
    F[5 * N - 1] = math.log(Sg) - math.log(eq.surface_normal_stress(nu[N - 1], P))
    if jac:
        ab[UPPER + 5 * N - 2 - (c5 + 2), c5 + 2] = 1.0 / a_
        ab[UPPER + 5 * N - 1 - (c5 + 3), c5 + 3] = 1.0 / Sg
        # d ln Σ(1)/dz = (2/3) d ln ν/dz: Σ(1) ∝ ν^{2/3}
        ab[UPPER + 5 * N - 1 - (c5 + 4), c5 + 4] = -(2.0 / 3.0) * (1.0 - nu[N - 1] / nu0)
        Fp[5 * N - 2] = -G / a_
        Fp[5 * N - 1] = 0.0


@jit
def node_normal_stress(z, lnT, P, Sigma):
    """Σ = f1(ν) T* + N_f*(ν) at nodes from z and ln T* (the left side of (3.11)), into ``Sigma``:
    what :func:`chutecli.numerics.steady.state_from_profiles` needs for every state it builds."""
    for j in range(z.size):
        n_ = eq.volume_fraction_from_logit(z[j], P.nu0)
        g0 = c.radial_distribution(n_, P.nu0)
        Sigma[j] = eq.normal_stress(n_, math.exp(lnT[j]), P, g0)


_REAL_SCALARS = (float, int, np.floating, np.integer)


def supports(x, prm, smoothing) -> bool:
    """Whether the kernel applies: one real state, a real scalar depth, the exact locking kink.

    Called before every residual, so it sticks to cheap type tests.
    """
    return (smoothing == 0.0 and type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64
            and isinstance(prm.A, _REAL_SCALARS))


def _check_size(x, grid):
    # the kernel indexes by the grid: a state of another size would be read out of bounds
    if x.size != 5 * grid.n_points:
        raise ValueError(f"state of size {x.size} does not fit a grid of {grid.n_points} points (5 unknowns each)")


def residual(x, grid, prm):
    _check_size(x, grid)
    F = np.empty(x.size)
    box(x, grid.h, grid.cell_weight, params(prm), False, F, _EMPTY2, _EMPTY1)
    if not free_surface.condition(prm).compiled:  # rows the kernel does not have built in
        F[-2:] = _top_rows(x, prm, jacobian=False)
    return F


def residual_and_jacobian(x, grid, prm):
    """(F, ∂F/∂x in band storage (13, 5N), ∂F/∂ ln A)."""
    n = x.size
    F = np.empty(n)
    ab = np.empty((2 * UPPER + 1, n))
    Fp = np.empty(n)
    _check_size(x, grid)
    try:
        box(x, grid.h, grid.cell_weight, params(prm), True, F, ab, Fp)
    except ZeroDivisionError:
        # numba's complex division raises where numpy gives inf/nan (a state at
        # the edge of the physical range): report it as numpy would, non-finite
        F[:] = ab[:] = Fp[:] = np.nan
        return F, ab, Fp
    if not free_surface.condition(prm).compiled:  # rows the kernel does not have built in
        r, dr_dx, dr_dp = _top_rows(x, prm, jacobian=True)
        F[-2:] = r
        Fp[-2:] = dr_dp
        cols = np.arange(n - 5, n)
        for k, row in enumerate((n - 2, n - 1)):
            ab[UPPER + row - cols, cols] = dr_dx[k]
    return F, ab, Fp


def _top_rows(x, prm, jacobian):
    """The two free-surface rows of any condition in :mod:`chutecli.model.free_surface`.

    The kernel has the force-balance rows built in; any other condition is
    evaluated from its numpy ``top_residuals`` — one node, so the cost is a
    few dozen small numpy calls — with its derivatives with respect to the
    top node's five unknowns and ln A by complex steps in one vectorised
    call.  A new condition thus needs no kernel code.
    """
    from ...model.equations import volume_fraction_from_logit

    top = x[-5:]
    cond = free_surface.condition(prm)
    if not jacobian:
        _, lnT, G, Sg, z = top
        r = cond.top_residuals(volume_fraction_from_logit(z, prm.nu0), np.exp(lnT), G, Sg, prm)
        return np.array([float(np.real(r[0])), float(np.real(r[1]))])
    X = np.repeat(top[None, :].astype(complex), 6, axis=0)
    X[np.arange(5), np.arange(5)] += 1j * STEP
    A = np.full(6, complex(prm.A))
    A[5] = np.exp(np.log(float(prm.A)) + 1j * STEP)
    _, lnT, G, Sg, z = X.T
    r0, r1 = cond.top_residuals(volume_fraction_from_logit(z, prm.nu0), np.exp(lnT), G, Sg, prm.at_depth(A))
    R = np.stack([np.broadcast_to(r0, (6,)), np.broadcast_to(r1, (6,))])
    return R[:, 5].real.copy(), R[:, :5].imag / STEP, R[:, 5].imag / STEP


_EMPTY1 = np.empty(0)
_EMPTY2 = np.empty((0, 0))
