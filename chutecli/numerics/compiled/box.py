"""The box residual of :mod:`chutecli.numerics.discretisation` with its analytic Jacobian.

One pass over the nodes and cells gives the residual F (same rows, order and
scaling as :func:`~chutecli.numerics.discretisation.residual`), the banded
Jacobian ∂F/∂x in LAPACK storage and ∂F/∂(ln A) — the derivative with respect
to the continuation parameter p = ln(H/d) of :mod:`chutecli.numerics.family`.

The derivative is the chain rule through the few local quantities the
equations are made of (docs/model.md §4): at each node ν(z), T* = e^{ln T*},
f1, N_f* and the lock margin x = Σ − N_f* sinφ/B; at each cell midpoint
f2, f3, f5 (and f4) of ν_m, T_m and the cell moments ⟨max(0, x)⟩,
⟨max(0, x)²⟩.  The ν-derivatives of the constitutive functions and of the
moments come from a complex step on the scalar function (one complex
evaluation each, exact to round-off), so no derivative of table 1 is typed
by hand; the chain rule above them is written out below and checked against
the complex-step Jacobian of the numpy residual in ``tests/test_compiled.py``.

Supported: the exact locking kink (``lock_smoothing = 0``), either f1
variant, with or without f4, and every free-surface condition — the
force-balance rows are compiled, any other condition's two rows come from
its numpy ``top_residuals`` (:func:`_top_rows`).  A rounded kink uses the
numpy path.
"""

from __future__ import annotations

import math

import numpy as np

from . import jit
from . import scalar as s
from .scalar import A, B, FRATIO, NU0, WITH_F4

UPPER = 6  # upper bandwidth of the Jacobian (discretisation.BANDWIDTH)
STEP = 1e-30
SURFACE_LAYER = math.pi / 6.0


@jit(inline="always")
def _moments(x0, x1):
    """Cell averages of max(0, x), max(0, x)² for x linear (equations.cell_positive_part_moments)."""
    pos0 = x0.real > 0.0
    pos1 = x1.real > 0.0
    if pos0 and pos1:
        return 0.5 * (x0 + x1), (x0 * x0 + x0 * x1 + x1 * x1) / 3.0
    if pos0 != pos1:
        if pos1:
            xp, xn = x1, x0
        else:
            xp, xn = x0, x1
        d = xp - xn
        return xp * xp / (2.0 * d), xp * xp * xp / (3.0 * d)
    return 0.0 * x0, 0.0 * x0


@jit(inline="always")
def _bottom(u, lnT, G, z, P):
    """Rows 0 and 1: slip (3.13) and the base energy balance (3.5)."""
    nu = s.volume_fraction_from_logit(z, P[NU0])
    T = np.exp(lnT)
    g0 = s.radial_distribution(nu, P[NU0])
    slip = s.slip_velocity(nu, T, g0, P)
    r_base = (G - s.base_scaled_energy_flux(nu, T, u, g0, P)) / (P[A] * P[A])
    return u - slip, r_base, slip


@jit
def box(x, h, w, P, jac, F, ab, Fp):
    """Fill F (5N); if ``jac``, also ab (13, 5N) = ∂F/∂x in band storage and Fp = ∂F/∂ ln A."""
    N = x.size // 5
    nu0 = P[NU0]
    a_ = P[A]
    b_ = P[B]
    fratio = P[FRATIO]
    a2 = a_ * a_
    b2 = b_ * b_
    sab = math.sqrt(a_ * b_)
    with_f4 = P[WITH_F4] != 0.0
    if jac:
        ab[:, :] = 0.0
    nu = np.empty(N)
    nuz = np.empty(N)
    xl = np.empty(N)
    xlz = np.empty(N)
    for j in range(N):
        c = 5 * j
        lnT, Sg, z = x[c + 1], x[c + 3], x[c + 4]
        n_ = s.volume_fraction_from_logit(z, nu0)
        T = math.exp(lnT)
        g0 = s.radial_distribution(n_, nu0)
        f1T = s.pressure(n_, g0, P) * T
        nf = s.friction(n_, P)
        stress = f1T + nf
        row = 2 + 5 * j if j < N - 1 else 5 * N - 3
        F[row] = math.log(stress) - math.log(Sg)
        nu[j] = n_
        xl[j] = Sg - nf * fratio
        if jac:
            nz = n_ * (1.0 - n_ / nu0)
            dnf = s.friction_derivative(n_, nf, P)
            nuz[j] = nz
            xlz[j] = -fratio * dnf * nz
            ab[UPPER + row - (c + 1), c + 1] = f1T / stress
            ab[UPPER + row - (c + 3), c + 3] = -1.0 / Sg
            ab[UPPER + row - (c + 4), c + 4] = (s.pressure_derivative(n_, P) * T + dnf) * nz / stress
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
            g0c = s.radial_distribution(nc, nu0)
            f2c = s.viscosity(nc, g0c, P)
            f3c = s.conductivity(nc, g0c, P)
            f5c = s.dissipation(nc, g0c, P)
            f2, df2 = f2c.real, f2c.imag / STEP
            f3, df3 = f3c.real, f3c.imag / STEP
            f5, df5 = f5c.real, f5c.imag / STEP
            if with_f4:
                f4c = s.density_gradient_conductivity(nc, P)
                f4, df4 = f4c.real, f4c.imag / STEP
            else:
                f4, df4 = 0.0, 0.0
        else:
            g0 = s.radial_distribution(num, nu0)
            f2 = s.viscosity(num, g0, P)
            f3 = s.conductivity(num, g0, P)
            f5 = s.dissipation(num, g0, P)
            f4 = s.density_gradient_conductivity(num, P) if with_f4 else 0.0
        tau, tau2 = _moments(xl[i], xl[i + 1])
        sqT = math.sqrt(Tm)
        V = sab * tau / (f2 * sqT)
        flux = f3 * dlnT - Gm
        if with_f4:
            flux = flux + f4 * dnu
        prod = a2 * b2 * tau2 / (f2 * Tm * Tm)
        dGh = (G1 - G0) / hi
        F[rs + 1] = ((S1 - S0) / (a_ * hi) + num) * wi
        F[rs + 2] = ((u1 - u0) / hi - V) * wi
        F[rs + 3] = flux / a_ * wi
        F[rs + 4] = (dGh - (a2 * f5 - prod) + 1.5 * Gm * dlnT) / a2 * wi
        if not jac:
            continue
        t0c, t20c = _moments(complex(xl[i], STEP), complex(xl[i + 1], 0.0))
        t1c, t21c = _moments(complex(xl[i], 0.0), complex(xl[i + 1], STEP))
        tau_x = (t0c.imag / STEP, t1c.imag / STEP)
        tau2_x = (t20c.imag / STEP, t21c.imag / STEP)
        Vt = sab / (f2 * sqT)
        q = b2 / (f2 * Tm * Tm)
        dE_dnu = a2 * df5 + prod * df2 / f2
        for k in range(2):
            c = ca + 5 * k
            sign = 1.0 if k == 1 else -1.0
            half_nz = 0.5 * nuz[i + k]
            # Σ equation: Σ′ = −A ν
            ab[UPPER + rs + 1 - (c + 3), c + 3] = sign * wi / (a_ * hi)
            ab[UPPER + rs + 1 - (c + 4), c + 4] = half_nz * wi
            # u* equation (3.12)
            ab[UPPER + rs + 2 - c, c] = sign * wi / hi
            ab[UPPER + rs + 2 - (c + 1), c + 1] = 0.25 * V * wi
            ab[UPPER + rs + 2 - (c + 3), c + 3] = -Vt * tau_x[k] * wi
            ab[UPPER + rs + 2 - (c + 4), c + 4] = (V * df2 / f2 * half_nz - Vt * tau_x[k] * xlz[i + k]) * wi
            # definition of the flux
            ab[UPPER + rs + 3 - (c + 1), c + 1] = sign * f3 / (hi * a_) * wi
            ab[UPPER + rs + 3 - (c + 2), c + 2] = -0.5 / a_ * wi
            dz = df3 * dlnT * half_nz
            if with_f4:
                dz += df4 * dnu * half_nz + sign * f4 * nuz[i + k] / hi
            ab[UPPER + rs + 3 - (c + 4), c + 4] = dz / a_ * wi
            # energy equation (3.3) over T*^{3/2}
            ab[UPPER + rs + 4 - (c + 1), c + 1] = (-prod + sign * 1.5 * Gm / hi) / a2 * wi
            ab[UPPER + rs + 4 - (c + 2), c + 2] = (sign / hi + 0.75 * dlnT) / a2 * wi
            ab[UPPER + rs + 4 - (c + 3), c + 3] = q * tau2_x[k] * wi
            ab[UPPER + rs + 4 - (c + 4), c + 4] = (-dE_dnu * half_nz / a2 + q * tau2_x[k] * xlz[i + k]) * wi
        Fp[rs + 1] = -(S1 - S0) / (a_ * hi) * wi
        Fp[rs + 2] = -0.5 * V * wi
        Fp[rs + 3] = -flux / a_ * wi
        Fp[rs + 4] = -2.0 * (dGh + 1.5 * Gm * dlnT) / a2 * wi

    # base: slip (3.13) and energy (3.5)
    u, lnT, G, z = x[0], x[1], x[2], x[4]
    r_slip, r_base, slip = _bottom(u, lnT, G, z, P)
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
        nu_b = nu[0]
        k_b = math.pi * nu_b * s.radial_distribution(nu_b, nu0) / nu0
        Fp[0] = 0.5 * slip
        Fp[1] = -2.0 * G / a2 + k_b * P[s.C_WALL] * s.SQRT_3 / (4.0 * a_)

    # free surface (force balance): zero flux (3.6) and the top-layer load (3.7)-(3.8)
    c = 5 * (N - 1)
    G, Sg = x[c + 2], x[c + 3]
    r = (nu[N - 1] / nu0) ** (1.0 / 3.0)
    F[5 * N - 2] = G / a_
    F[5 * N - 1] = math.log(Sg) - math.log(SURFACE_LAYER * r * r)
    if jac:
        ab[UPPER + 5 * N - 2 - (c + 2), c + 2] = 1.0 / a_
        ab[UPPER + 5 * N - 1 - (c + 3), c + 3] = 1.0 / Sg
        ab[UPPER + 5 * N - 1 - (c + 4), c + 4] = -(2.0 / 3.0) * (1.0 - nu[N - 1] / nu0)
        Fp[5 * N - 2] = -G / a_
        Fp[5 * N - 1] = 0.0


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
    box(x, grid.h, grid.cell_weight, s.pack(prm), False, F, _EMPTY2, _EMPTY1)
    if prm.free_surface != "force-balance":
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
        box(x, grid.h, grid.cell_weight, s.pack(prm), True, F, ab, Fp)
    except ZeroDivisionError:
        # numba's complex division raises where numpy gives inf/nan (a state at
        # the edge of the physical range): report it as numpy would, non-finite
        F[:] = ab[:] = Fp[:] = np.nan
        return F, ab, Fp
    if prm.free_surface != "force-balance":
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
    from ...model import free_surface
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


#: Scalar functions are inlined into the kernel, and numba keys its on-disk cache
#: on this file alone: this digest of scalar.py (checked by tests/test_compiled.py)
#: makes this file change, and so the cache go stale, whenever scalar.py does.
SCALAR_SOURCE_SHA256 = "d1c4085dcc59bf9934ff0f5a927b777a30ba8a113a1486c4bcde235dd65bfd17"

_EMPTY1 = np.empty(0)
_EMPTY2 = np.empty((0, 0))
