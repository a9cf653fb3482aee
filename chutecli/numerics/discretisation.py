"""Second-order box discretisation of the chute equations (docs/model.md §4).

Unknowns at each of N grid nodes Y_0 = 0 < … < Y_{N−1} = 1 (five per node,
interleaved so that the Jacobian is banded):

====  =========  ==========================================================
idx   symbol     meaning
====  =========  ==========================================================
0     u*         velocity / (g H sinθ)^½
1     ln T*      log of the grain temperature (T* spans many decades)
2     G          F / T*^{3/2}, F = f3 T*^½ T*′ + f4 T*^{3/2} ν′ the upward
                 conductive flux (minus the flux of pseudo-thermal energy)
3     Σ          total normal stress / (ρp g d cosθ) = shear stress / B
4     z          ln(ν/(ν0 − ν)), so that ν stays inside (0, ν0)
====  =========  ==========================================================

Equations.  At every node the equation of state (3.11) in log form,
ln(f1 T* + N_f*) = ln Σ (ν is algebraic).  On every cell [Y_i, Y_{i+1}] the
midpoint ("box") rule applied to the first-order system

    Σ′ = −A ν                                          (vertical momentum)
    u*′ = (A B)^½ max(0, Σ − N_f* sinφ/B)/(f2 T*^½)    (3.12)
    f3 (ln T*)′ + f4 ν′ = G                            (definition of F)
    G′ = A² f5 − A² B² τ_c²/(f2 T*²) − (3/2) G (ln T*)′  (3.3) divided by T*^{3/2}

with midpoint values taken as averages of the node values (geometric mean for
T*).  The rule is second-order accurate for smooth solutions.  Boundary
conditions: slip (3.13) and the energy balance (3.5) at Y = 0; zero flux
(3.6) and the top-layer force balance (3.7)–(3.8) at Y = 1.

Locking.  The collisional shear τ_c = max(0, x), x = Σ − N_f* sinφ/B, has a
kink where the material locks.  With ``lock_smoothing = 0`` (the default) x
is taken linear across each cell and max(0, x) and max(0, x)² are averaged
over the cell exactly (:func:`chutecli.model.equations.cell_positive_part_moments`).
That keeps the error smooth in h as the lock point moves through the grid
(clean second-order convergence, also of ṁ*), and the residual is C¹, so
Newton's method converges quadratically.  A positive ``lock_smoothing`` ε
instead rounds the kink, ½(x + √(x² + (ε f1 T*)²)), and evaluates it at the
cell midpoint; ``tests/test_solver.py`` shows that results approach the
exact-kink ones as ε → 0, i.e. that the answer does not depend on how the
kink is treated.

The holdup m_T* = A ∫ν dY by the trapezium rule equals Σ(0) − Σ(1) exactly,
because the Σ equation uses the same average of ν.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from ..model import constitutive as c
from ..model import equations as eq
from ..model import free_surface
from ..model.parameters import FlowParameters
from . import compiled

U, LNT, FLUX, SIGMA, LOGIT = range(5)
NFIELDS = 5
#: Lower and upper bandwidths of the Jacobian with the row ordering below.
BANDWIDTH = (6, 6)
FIELD_NAMES = ("u_star", "ln_T_star", "G", "Sigma_star", "z")


@dataclass(frozen=True)
class Grid:
    """Nodes 0 = Y_0 < Y_1 < … < Y_{N−1} = 1 [dimensionless height y/H]."""

    Y: np.ndarray

    @property
    def y_over_H(self) -> np.ndarray:
        """Y = y/H at the nodes (the field :attr:`Y`)."""
        return self.Y

    @classmethod
    def uniform(cls, n_points: int) -> "Grid":
        if n_points < 3:
            raise ValueError(f"a grid needs at least 3 points, got {n_points}")
        n = int(n_points)
        # np.linspace(0, 1, n)'s own arithmetic (k · (1/(n − 1)), the last node set to 1), the same
        # bits without its generic set-up, which costs more than a compiled Newton step at small N
        Y = np.arange(n, dtype=float)
        Y *= 1.0 / (n - 1)
        Y[-1] = 1.0
        return cls(Y)

    @classmethod
    def top_clustered(cls, n_uniform: int, h_top: float, ratio: float = 1.15) -> "Grid":
        """Uniform spacing 1/(n_uniform − 1), refined geometrically towards Y = 1.

        Cells start at ``h_top`` at the top and grow by ``ratio`` until they
        reach the uniform spacing (the rest of the depth is uniform), so the
        grid has n_uniform points plus the few dozen of the cluster.  Used
        under the asymptotic free surface, where a cold top makes ν rise from
        ν⁰ to near packing within ~T∞*/A below the matching height.
        """
        h_u = 1.0 / (int(n_uniform) - 1)
        if not 0.0 < h_top < h_u:
            return cls.uniform(n_uniform)
        k = int(np.floor(np.log(h_u / h_top) / np.log(ratio))) + 1
        cluster = h_top * ratio ** np.arange(k)
        rest = 1.0 - cluster.sum()
        m = max(int(np.round(rest / h_u)), 2)
        cells = np.concatenate([np.full(m, rest / m), cluster[::-1]])
        Y = np.concatenate([[0.0], np.cumsum(cells)])
        Y[-1] = 1.0
        return cls(Y)

    @property
    def n_points(self) -> int:
        return self.Y.size

    @cached_property
    def h(self) -> np.ndarray:
        return np.diff(self.Y)

    @cached_property
    def cell_weight(self) -> np.ndarray:
        """h/h̄ per cell: scales the cell equations so that round-off in a very
        small cell (a grid clustered at the top) does not set a residual floor."""
        h = self.h
        # h.sum() / h.size is np.mean's own arithmetic (pairwise sum, one division) without its
        # dispatch, which costs more than the sum at the paper's N
        return h / (h.sum() / h.size)

    def __hash__(self):
        return hash((self.Y.size, float(self.Y[1]), float(self.Y[-2])))

    def __eq__(self, other):
        return isinstance(other, Grid) and np.array_equal(self.Y, other.Y)


def split(x):
    """View a state vector (…, 5N) as the five fields, each (…, N)."""
    X = x.reshape(x.shape[:-1] + (-1, NFIELDS))
    return tuple(X[..., k] for k in range(NFIELDS))


def join(u, lnT, G, Sigma, z):
    """The state vector (…, 5N) of the five fields (each (…, N), or broadcastable to it)."""
    fields = (u, lnT, G, Sigma, z)
    first = fields[0]
    if (type(first) is np.ndarray and first.ndim == 1
            and all(type(f) is np.ndarray and f.shape == first.shape for f in fields)):
        # one real or complex state (every Newton start and interpolation): interleave directly;
        # np.stack of broadcast arrays costs more than the copy at the paper's N
        x = np.empty(5 * first.size, dtype=np.result_type(*fields))
        for k, f in enumerate(fields):
            x[k::NFIELDS] = f
        return x
    X = np.stack(np.broadcast_arrays(*fields), axis=-1)
    return X.reshape(X.shape[:-2] + (-1,))


def _node_terms(z, lnT, prm):
    """ν, T*, g0, f1·T* and N_f at the nodes from the state's logit z and ln T*: what the residual and
    the chain-rule Jacobian both start from."""
    nu = eq.volume_fraction_from_logit(z, prm.nu0)
    T = np.exp(lnT)
    g0 = c.radial_distribution(nu, prm.nu0)
    return nu, T, g0, eq.pressure(nu, prm, g0) * T, eq.friction(nu, prm)


def residual(x, grid: Grid, prm: FlowParameters, smoothing: float = 0.0):
    """Scaled residual of the discrete equations, shape (…, 5N).

    Row order (which makes the Jacobian banded with bandwidths (6, 6)):
    [slip (3.13), base energy (3.5)], then for each cell i:
    [state equation at node i, Σ, u*, ln T*, G equations of cell i], then
    [state equation at node N−1, the two free-surface conditions at Y = 1].
    Each row is scaled to be O(1): the Σ equation by 1/A, the flux equation
    by 1/A and the energy equation by 1/A²; on a non-uniform grid the cell
    equations are also weighted by h/h̄ (:attr:`Grid.cell_weight`).

    ``prm.A`` may be an array with one depth per leading batch row (used to
    differentiate with respect to the depth in the same vectorised call).

    A single real state under the default model options goes to the compiled
    kernel (:mod:`chutecli.numerics.compiled.box`), which evaluates the same
    rows; everything else (complex steps, batches, other options) is numpy.
    """
    kernel = _kernel(x, prm, smoothing)
    if kernel is not None:
        return kernel.residual(x, grid, prm)
    u, lnT, G, Sigma, z = split(x)
    if np.ndim(prm.A):
        prm_node = prm.at_depth(np.asarray(prm.A))
        prm_cell = prm.at_depth(np.asarray(prm.A)[..., None])
    else:
        prm_node = prm_cell = prm
    A = prm_cell.A
    h = grid.h
    nu, T, g0, f1T, nf = _node_terms(z, lnT, prm)

    state = np.log(f1T + nf) - np.log(Sigma)

    def mid(a):
        return 0.5 * (a[..., :-1] + a[..., 1:])

    def diff(a):
        return a[..., 1:] - a[..., :-1]

    nu_m, lnT_m, G_m, Sigma_m = mid(nu), mid(lnT), mid(G), mid(Sigma)
    T_m = np.exp(lnT_m)
    g0_m = c.radial_distribution(nu_m, prm.nu0)
    dlnT = diff(lnT) / h
    f2_m = c.viscosity_function(nu_m, prm.eta, prm.nu0, prm.alpha, g0_m)
    f3_m = c.conductivity_function(nu_m, prm.eta, prm.nu0, g0_m)
    f5_m = c.dissipation_function(nu_m, prm.eta, prm.nu0, g0_m)

    r_sigma = diff(Sigma) / (A * h) + nu_m
    if smoothing == 0.0:
        x_lock = Sigma - nf * prm.friction_ratio
        tau_m, tau_sq_m = eq.cell_positive_part_moments(x_lock[..., :-1], x_lock[..., 1:])
    else:
        x_m = eq.lock_margin(Sigma_m, nu_m, prm)
        tau_m = eq.smooth_positive_part(x_m, eq.pressure(nu_m, prm, g0_m) * T_m, smoothing)
        tau_sq_m = tau_m * tau_m
    r_u = diff(u) / h - eq.velocity_gradient_from_shear(tau_m, nu_m, T_m, prm_cell, f2_m)
    flux = f3_m * dlnT - G_m
    if prm.include_f4:
        f4_m = c.density_gradient_conductivity_function(nu_m, prm.eta, prm.nu0)
        flux = flux + f4_m * diff(nu) / h
    r_lnT = flux / A
    r_G = (diff(G) / h - eq.scaled_energy_source_from_shear(tau_sq_m, nu_m, T_m, prm_cell, f2_m, f5_m)
           + 1.5 * G_m * dlnT) / (A * A)

    A0 = prm_node.A
    nu_b, T_b, g0_b = nu[..., 0], T[..., 0], g0[..., 0]
    r_slip = u[..., 0] - eq.slip_velocity(nu_b, T_b, prm_node, smoothing, g0_b)
    r_base = (G[..., 0] - eq.base_scaled_energy_flux(nu_b, T_b, u[..., 0], prm_node, g0_b)) / (A0 * A0)
    r_top_flux, r_top_stress = free_surface.condition(prm).top_residuals(
        nu[..., -1], T[..., -1], G[..., -1], Sigma[..., -1], prm_node)

    out = np.empty(x.shape, dtype=np.result_type(x, r_u, r_slip))
    body = out[..., 2:-3].reshape(x.shape[:-1] + (-1, NFIELDS))
    w = grid.cell_weight
    body[..., 0] = state[..., :-1]
    body[..., 1] = r_sigma * w
    body[..., 2] = r_u * w
    body[..., 3] = r_lnT * w
    body[..., 4] = r_G * w
    out[..., 0] = r_slip
    out[..., 1] = r_base
    out[..., -3] = state[..., -1]
    out[..., -2] = r_top_flux
    out[..., -1] = r_top_stress
    return out


def _kernel(x, prm, smoothing):
    """The compiled box kernel if it is on and covers this call, else None."""
    if not compiled.enabled():
        return None
    from .compiled import box

    return box if box.supports(x, prm, smoothing) else None


_DEPTH_STEP = 1e-30


def residual_and_jacobian(x, grid: Grid, prm: FlowParameters, smoothing: float = 0.0, depth_derivative=True):
    """(F, ∂F/∂x in LAPACK band storage, ∂F/∂ ln A) at a real state ``x``.

    From the compiled kernel's analytic Jacobian where it applies; otherwise
    by complex steps of :func:`residual`, all in one vectorised call: rows
    0–9 perturb x (the colouring of :class:`BandedJacobian`) and, if
    ``depth_derivative``, row 10 perturbs ln A alone (the depth is then an
    array, one value per row).  Without it the numpy path returns None for
    ∂F/∂ ln A.
    """
    kernel = _kernel(x, prm, smoothing)
    if kernel is not None:
        return kernel.residual_and_jacobian(x, grid, prm)
    if not depth_derivative and chain_rule_applies(x, prm, smoothing):
        return residual(x, grid, prm, smoothing), chain_rule_jacobian(x, grid, prm), None
    jac = banded_jacobian(grid.n_points)
    seed = jac.seed
    if not depth_derivative:
        F, ab = jac.evaluate(x, lambda X: residual(X, grid, prm, smoothing))
        return F, ab, None
    X = np.empty((seed.shape[0] + 1, x.size), dtype=complex)
    X[:-1] = x[None, :] + 1j * jac.STEP * seed
    X[-1] = x
    A = np.full(X.shape[0], complex(prm.A))
    A[-1] = np.exp(np.log(float(prm.A)) + 1j * _DEPTH_STEP)
    R = residual(X, grid, prm.at_depth(A), smoothing)
    return R[0].real.copy(), jac.band(R[:-1]), R[-1].imag / _DEPTH_STEP


#: Below this many grid points the numpy path keeps the complex-step Jacobian: both are then
#: dominated by the count of numpy calls, and the chain rule makes more of them (measured side by
#: side at load ~11: 1.3× slower at N = 11, 1.2× at 21, even at 41, 1.25× faster at 81).
CHAIN_RULE_MIN_POINTS = 41


def chain_rule_applies(x, prm, smoothing) -> bool:
    """Whether :func:`chain_rule_jacobian` applies on the numpy path: one real state at a real scalar
    depth with the exact locking kink (what the compiled box covers), the kernels off for it, and
    at least :data:`CHAIN_RULE_MIN_POINTS` nodes (where it is the cheaper of the two)."""
    return (_kernel(x, prm, smoothing) is None and smoothing == 0.0 and type(x) is np.ndarray
            and x.ndim == 1 and x.dtype == np.float64 and x.size >= NFIELDS * CHAIN_RULE_MIN_POINTS
            and np.ndim(prm.A) == 0 and not np.iscomplexobj(prm.A))


_STEP = 1e-30


def chain_rule_jacobian(x, grid: Grid, prm: FlowParameters):
    """∂F/∂x of :func:`residual` in LAPACK band storage (13, 5N), by the chain rule through the local
    quantities, vectorised over nodes and cells (exact locking kink, one real state).

    The same derivation, term for term, as the compiled kernel
    (:func:`chutecli.numerics.compiled.box.box`, which documents it): the
    derivatives of the model's pointwise functions (f2, f3, f5, f4 of ν_m, the
    cell moments of the kink, the base rows (3.13), (3.5) and the free-surface
    rows) come from one complex step through each of them, the chain rule
    above them is written out.  Equal to the complex-step Jacobian of
    :class:`BandedJacobian` to round-off (tests/test_jacobian_chain_rule.py),
    at a fraction of its cost: that one pushes ten complex copies of the
    whole residual through every transcendental function, which is what the
    numpy Newton iteration spent most of its time on.
    """
    n = x.size
    N = n // NFIELDS
    u, lnT, G, Sigma, z = split(x)
    A = prm.A
    a2 = A * A
    h = grid.h
    w = grid.cell_weight
    nu, T, g0, f1T, nf = _node_terms(z, lnT, prm)
    stress = f1T + nf
    nz = nu * (1.0 - nu / prm.nu0)
    dnf = eq.friction_derivative(nu, prm, nf)
    dg0 = c.radial_distribution_derivative(nu, prm.nu0, g0)
    xl = eq.lock_margin_given_friction(Sigma, nf, prm)
    xlz = -prm.friction_ratio * dnf * nz

    ab = np.zeros((sum(BANDWIDTH) + 1, n))
    up = BANDWIDTH[1]

    def put(row_offset, col_offset, values):
        # row 2 + 5i + row_offset, column 5(i + k) + col_offset, for every cell i and k = 0, 1
        # (values (2, N − 1)); or, values (N,), column 5i + col_offset for every node i
        for k, v in enumerate(values if values.ndim == 2 else (values,)):
            start = NFIELDS * k + col_offset
            ab[up + 2 + row_offset - NFIELDS * k - col_offset, start:start + NFIELDS * v.size:NFIELDS] = v

    # equation of state at every node (row 2 + 5j, also for the top node)
    put(0, LNT, f1T / stress)
    put(0, SIGMA, -1.0 / Sigma)
    put(0, LOGIT, (eq.pressure_derivative(nu, prm, g0, dg0) * T + dnf) * nz / stress)

    # the cells; arrays (2, N − 1) hold the derivatives with respect to the cell's lower (k = 0)
    # and upper (k = 1) node
    num = 0.5 * (nu[:-1] + nu[1:])
    Tm = np.exp(0.5 * (lnT[:-1] + lnT[1:]))
    Gm = 0.5 * (G[:-1] + G[1:])
    dlnT = (lnT[1:] - lnT[:-1]) / h
    nc = num + 1j * _STEP
    g0c = c.radial_distribution(nc, prm.nu0)
    f2c = c.viscosity_function(nc, prm.eta, prm.nu0, prm.alpha, g0c)
    f3c = c.conductivity_function(nc, prm.eta, prm.nu0, g0c)
    f5c = c.dissipation_function(nc, prm.eta, prm.nu0, g0c)
    f2, df2 = f2c.real, f2c.imag / _STEP
    f3, df3 = f3c.real, f3c.imag / _STEP
    df5 = f5c.imag / _STEP
    # the cell moments of the kink, stepped in the lower node's margin (row 0) and the upper's (row 1)
    x0, x1 = xl[:-1], xl[1:]
    tc, t2c = eq.cell_positive_part_moments(np.stack([x0 + 1j * _STEP, x0 + 0j]),
                                            np.stack([x1 + 0j, x1 + 1j * _STEP]))
    tau, tau2 = tc[0].real, t2c[0].real
    tau_x, tau2_x = tc.imag / _STEP, t2c.imag / _STEP
    V = eq.velocity_gradient_from_shear(tau, num, Tm, prm, f2)
    prod = -eq.scaled_energy_source_from_shear(tau2, num, Tm, prm, f2, 0.0)
    Vt = eq.velocity_gradient_from_shear(1.0, num, Tm, prm, f2)
    q = -eq.scaled_energy_source_from_shear(1.0, num, Tm, prm, f2, 0.0) / a2
    dE_dnu = a2 * df5 + prod * df2 / f2
    sign = np.array([[-1.0], [1.0]])
    half_nz = 0.5 * np.stack([nz[:-1], nz[1:]])
    xlz_k = np.stack([xlz[:-1], xlz[1:]])
    wh = w / h
    # Σ equation: Σ′ = −A ν
    put(1, SIGMA, sign * (wh / A))
    put(1, LOGIT, half_nz * w)
    # u* equation (3.12)
    put(2, U, sign * wh)
    put(2, LNT, np.broadcast_to(0.25 * V * w, (2, N - 1)))
    Vtw = Vt * w
    put(2, SIGMA, -Vtw * tau_x)
    put(2, LOGIT, (V * df2 / f2 * w) * half_nz - Vtw * tau_x * xlz_k)
    # definition of the flux
    put(3, LNT, sign * (f3 * wh / A))
    put(3, FLUX, np.broadcast_to(-0.5 / A * w, (2, N - 1)))
    dz = df3 * dlnT * half_nz
    if prm.include_f4:
        f4c = c.density_gradient_conductivity_function(nc, prm.eta, prm.nu0, g0c)
        f4, df4 = f4c.real, f4c.imag / _STEP
        dnu = (nu[1:] - nu[:-1]) / h
        dz = dz + df4 * dnu * half_nz + sign * f4 * np.stack([nz[:-1], nz[1:]]) / h
    put(3, LOGIT, dz * (w / A))
    # energy equation (3.3) over T*^{3/2}
    wa2 = w / a2
    put(4, LNT, (-prod + sign * (1.5 * Gm / h)) * wa2)
    put(4, FLUX, (sign / h + 0.75 * dlnT) * wa2)
    qw = q * w
    put(4, SIGMA, qw * tau2_x)
    put(4, LOGIT, (-dE_dnu * wa2) * half_nz + qw * tau2_x * xlz_k)

    # base rows 0, 1 (slip (3.13), energy (3.5)): complex steps of u, ln T, G, z of node 0 at once
    cols = np.array([U, LNT, FLUX, LOGIT])
    base = np.repeat(x[None, :NFIELDS].astype(complex), cols.size, axis=0)
    base[np.arange(cols.size), cols] += 1j * _STEP
    ub, lnTb, Gb, _, zb = base.T
    nub, Tb = eq.volume_fraction_from_logit(zb, prm.nu0), np.exp(lnTb)
    g0b = c.radial_distribution(nub, prm.nu0)
    r_slip = ub - eq.slip_velocity(nub, Tb, prm, 0.0, g0b)
    r_base = (Gb - eq.base_scaled_energy_flux(nub, Tb, ub, prm, g0b)) / a2
    ab[up + 0 - cols, cols] = r_slip.imag / _STEP
    ab[up + 1 - cols, cols] = r_base.imag / _STEP

    # the two free-surface rows of any condition: complex steps of the top node's five unknowns
    top = np.repeat(x[None, -NFIELDS:].astype(complex), NFIELDS, axis=0)
    top[np.arange(NFIELDS), np.arange(NFIELDS)] += 1j * _STEP
    _, lnTt, Gt, St, zt = top.T
    r_flux, r_stress = free_surface.condition(prm).top_residuals(
        eq.volume_fraction_from_logit(zt, prm.nu0), np.exp(lnTt), Gt, St, prm)
    tcols = np.arange(n - NFIELDS, n)
    ab[up + n - 2 - tcols, tcols] = np.broadcast_to(r_flux, (NFIELDS,)).imag / _STEP
    ab[up + n - 1 - tcols, tcols] = np.broadcast_to(r_stress, (NFIELDS,)).imag / _STEP
    return ab


@lru_cache(maxsize=16)
def banded_jacobian(n_points: int) -> "BandedJacobian":
    """The (immutable) colouring and band pattern for N points, built once per N."""
    return BandedJacobian(n_points)


class BandedJacobian:
    """Complex-step Jacobian of :func:`residual` in LAPACK banded storage.

    Ten perturbation directions suffice: the five fields on even nodes and on
    odd nodes, because no equation couples two nodes of the same parity.  All
    ten are evaluated in one vectorised call of the residual.
    """

    STEP = 1e-30

    def __init__(self, n_points: int):
        n = n_points
        rows, cols = [], []
        node_cols = np.arange(NFIELDS)

        def add(row, nodes):
            for j in nodes:
                for cc in NFIELDS * j + node_cols:
                    rows.append(row)
                    cols.append(cc)

        add(0, [0])
        add(1, [0])
        for i in range(n - 1):
            base = 2 + NFIELDS * i
            add(base, [i])
            for k in range(1, 5):
                add(base + k, [i, i + 1])
        add(NFIELDS * n - 3, [n - 1])
        add(NFIELDS * n - 2, [n - 1])
        add(NFIELDS * n - 1, [n - 1])
        self.rows = np.array(rows)
        self.cols = np.array(cols)
        node = self.cols // NFIELDS
        self.colors = self.cols % NFIELDS + NFIELDS * (node % 2)
        self.size = NFIELDS * n
        lower, upper = BANDWIDTH
        self.band_rows = upper + self.rows - self.cols
        if self.band_rows.min() < 0 or self.band_rows.max() > lower + upper:
            raise AssertionError("sparsity pattern exceeds the declared bandwidth")
        all_cols = np.arange(self.size)
        all_nodes = all_cols // NFIELDS
        self.seed = np.zeros((2 * NFIELDS, self.size))
        self.seed[all_cols % NFIELDS + NFIELDS * (all_nodes % 2), all_cols] = 1.0

    def evaluate(self, x, fun):
        """Return (residual, banded Jacobian) of ``fun`` at real ``x``."""
        xc = x[None, :] + 1j * self.STEP * self.seed
        rc = fun(xc)
        return rc[0].real.copy(), self.band(rc)

    def band(self, rc):
        """Banded Jacobian from the ten complex-step evaluations ``rc[:10]``."""
        ab = np.zeros((sum(BANDWIDTH) + 1, self.size))
        ab[self.band_rows, self.cols] = rc[self.colors, self.rows].imag / self.STEP
        return ab

    def to_dense(self, ab):
        lower, upper = BANDWIDTH
        J = np.zeros((self.size, self.size))
        J[self.rows, self.cols] = ab[self.band_rows, self.cols]
        return J
