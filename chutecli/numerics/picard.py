"""The paper's own numerical method: under-relaxed Picard iteration (docs/model.md §7).

Johnson, Nott & Jackson (1990, §3) integrate the momentum balances to
(3.11)–(3.12), guess u*(Y) and T*(Y), get ν from (3.11), linearise, discretise
on N = 81 equally spaced points by finite differences and the trapezium rule,
solve "the 2N linear equations" for the new (u*, T*), relax
(new = 0.8 old + 0.2 solution) and stop when every change is below 0.01 % of
the value.  This module is that scheme, written independently of the Newton
box scheme in :mod:`chutecli.numerics.discretisation` (it shares only the local
model functions of :mod:`chutecli.model`), so that it can serve as the
baseline the Newton solver is measured against.

One iteration, from the current (u, T) on Y_i = i h, i = 0 … N−1:

1. **Momentum, integrated (ν and Σ from the old T).**  At the top,
   ν(1) is the non-zero root of (3.11) with (3.7)–(3.8)
   (:func:`~chutecli.model.equations.surface_volume_fraction`) and
   Σ(1) = (π/6)(ν(1)/ν0)^{2/3}.  Downwards, the trapezium rule
   Σ_i = Σ_{i+1} + A h (ν_i + ν_{i+1})/2 with the equation of state
   f1(ν_i) T_i + N_f*(ν_i) = Σ_i.  Each step is a scalar implicit equation
   for ν_i; all of them together are an upper-bidiagonal nonlinear system
   E_i = S(ν_i, T_i) − A h ν_i/2 − [S(ν_{i+1}, T_{i+1}) + A h ν_{i+1}/2] = 0
   (S the left side of (3.11)), solved for z = ln(ν/(ν0−ν)) by Newton's method,
   vectorised over the nodes and warm-started from the previous iterate's ν
   (one or two steps once the Picard iteration settles).  Should that fail, a
   node-by-node bracketed march is the fallback.  Σ is then the trapezium sum
   of ν from the top, so A·trapz(ν) = Σ(0) − Σ(1) exactly.

2. **Linearise and solve the 2N equations.**  Frozen at the old iterate:
   ν, Σ, f2, f3, f5, T^½ and the collisional shear τ_c = max(0, Σ − N_f* sinφ/B)
   (locking exactly as (3.12) says: τ_c = 0, du*/dY = 0, no production where
   Σ < N_f* sinφ/B).

   * T (N equations, (3.3) with f4 = 0): d/dY(k dT/dY) + P − A² f5 T_old^½ T = 0,
     k = f3 T_old^½, P = A² B² τ_c²/(f2 T_old^½) = A B f2 T_old^½ (du*/dY)².
     Central differences with k at cell midpoints (the average of the two
     nodes).  The boundary rows are the same flux balance on the half cells
     [0, h/2] and [1 − h/2, 1], with the flux at the wall given by (3.5),
     k dT/dY(0) = T_old^½ (π ν g0/ν0)(A C (√3/4) T − A² B D u_old*²/(2√3))
     (f3 f6 and f3 f7 written out; T^½ and u* frozen, the A C f6 T term linear
     in the new T), and by (3.6), k dT/dY(1) = 0.  This is the ghost-point form
     of the Neumann conditions generalised to variable k (for constant k it is
     identical to eliminating a ghost node with a central difference); it is
     second-order accurate, keeps the matrix tridiagonal, and makes the
     discrete energy balance exactly the trapezium rule:
     F(1) − F(0) = trapz(dissipation − production).  The matrix is a
     diagonally dominant M-matrix with a non-negative right side, so the new
     T is positive.
   * u (N equations, (3.12) and (3.13)): u_{i+1} − u_i = h (g_i + g_{i+1})/2,
     g = (A B)^½ τ_c/(f2 T_old^½) (trapezium rule), and the slip condition
     u_0 = B^½ [f1 T + N_f* (tanθ − tanδ)/tanθ]/(A^½ D f2 f8 T_old^½), linear
     in the new T_0 (u_0 = 0 where the bracket, evaluated at the old T, is
     negative: the layer does not slide).

   The 2N × 2N matrix is block lower triangular: the T rows do not involve the
   new u (production and wall slip work use the frozen shear and u_old), and the
   u rows involve the new T only through u_0.  Solving the tridiagonal T block
   (:func:`chutecli.numerics.banded.solve`, the banded LU that Newton uses too)
   and then the bidiagonal u block by forward substitution (a cumulative sum)
   is therefore exactly Gaussian elimination of the full 2N system, in O(N) work.

3. **Relax**: new = (1 − ω) old + ω solution, ω = 0.2 (the paper's 0.8/0.2).

4. **Stop** when every change between successive iterates is below ``tol``
   (0.01 % = 1e-4) of the value: max_i |Δu_i|/max(|u_i|, u_floor) < tol and
   max_i |ΔT_i|/T_i < tol, with u_floor = 1e-8 max_j |u_j| + 1e-300 guarding
   the points where u* is exactly zero (a layer that does not slide); also
   stop at ``maxiter`` or on non-finite values.  "Change" is the relaxed change
   new − old = ω (solution − old), the difference of successive iterates, as
   the paper states it.  For an under-relaxed contraction with factor ρ close
   to 1 the distance to the fixed point is about change·ρ/(1 − ρ), so the rule
   can stop well before the iterate is within 0.01 % of the fixed point.

The fixed point of the iteration is the solution of the paper's discrete
equations; it differs from the Newton box scheme's discrete solution by the
two schemes' O(h²) discretisation errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..model import constitutive as c
from ..model import equations as eq
from ..model.parameters import FlowParameters
from . import banded
from . import discretisation as disc

PICARD_DEFAULTS = {"relaxation": 0.2, "tol": 1e-4, "maxiter": 20000}

#: Relative floor on |u*| in the stopping rule (points where u* = 0 exactly).
U_FLOOR = 1e-8

_SQRT3 = math.sqrt(3.0)


@dataclass
class PicardResult:
    """Outcome of :func:`picard_solve`.

    Attributes
    ----------
    u, T : ndarray
        Last iterate u*(Y_i), T*(Y_i); also :attr:`u_star`, :attr:`T_star` (as on Solution).
    nu, Sigma : ndarray
        ν and Σ from the momentum march (step 1) at the last iterate's T.
    converged : bool
        True when the stopping rule was met (every relative change < tol).
    iterations : int
        Picard iterations taken.
    max_change : float
        Max relative change of u and T in the last iteration.
    history : list of float
        Max relative change in each iteration.
    message : str
        Why the iteration stopped.
    """

    u: np.ndarray
    T: np.ndarray
    nu: np.ndarray
    Sigma: np.ndarray
    converged: bool
    iterations: int
    max_change: float
    history: list = field(default_factory=list)
    message: str = ""

    @property
    def u_star(self) -> np.ndarray:
        """u* = u/(g d)^½ at the nodes, (3.9) (the field :attr:`u`)."""
        return self.u

    @property
    def T_star(self) -> np.ndarray:
        """T* = T/(g d) at the nodes, (3.9) (the field :attr:`T`)."""
        return self.T


# ---------------------------------------------------------------------------
# Step 1: momentum balance integrated with the trapezium rule, ν from (3.11)
# ---------------------------------------------------------------------------

def _eos_and_slope(z, T, prm):
    """S(ν, T) = f1 T + N_f*, dS/dz and ν for z = ln(ν/(ν0−ν))."""
    nu = eq.volume_fraction_from_logit(z, prm.nu0)
    S = eq.normal_stress(nu, T, prm)
    dS = eq.pressure_derivative(nu, prm) * T + eq.friction_derivative(nu, prm)
    dnu = nu * (1.0 - nu / prm.nu0)
    return nu, S, dS, dnu


def _march_sequential(T, prm, h, nu_top, sigma_top):
    """Node-by-node fallback: Σ_i = Σ_{i+1} + A h (ν_i + ν_{i+1})/2, one bracketed root per node."""
    n = T.size
    nu = np.empty(n)
    nu[-1] = nu_top
    r_above = sigma_top + 0.5 * prm.A * h * nu_top
    for i in range(n - 2, -1, -1):
        Ti = T[i:i + 1]

        def fun(z, Ti=Ti, r=r_above):
            """(f, df/dz) of the node's momentum balance in z = logit ν."""
            v = eq.volume_fraction_from_logit(z, prm.nu0)
            _, _, dS, dnu = _eos_and_slope(z, Ti, prm)
            return eq.normal_stress(v, Ti, prm) - 0.5 * prm.A * h * v - r, (dS - 0.5 * prm.A * h) * dnu

        zi = eq._solve_monotone_in_logit(fun, (1,), iterations=200)
        nu[i] = eq.volume_fraction_from_logit(zi, prm.nu0)[0]
        r_above = eq.normal_stress(nu[i:i + 1], Ti, prm)[0] + 0.5 * prm.A * h * nu[i]
    return nu


def momentum_march(T, prm: FlowParameters, h: float, nu_guess=None, tol=1e-13, maxiter=50):
    """ν(Y_i) and Σ(Y_i) from T by (3.7)–(3.8), (3.11) and the trapezium rule.

    Returns (ν, Σ, used_fallback).  ``nu_guess`` (e.g. the previous Picard
    iterate's ν) warm-starts the vectorised Newton solve.
    """
    T = np.asarray(T, float)
    n = T.size
    Ah2 = 0.5 * prm.A * h
    nu_top = float(eq.surface_volume_fraction(T[-1], prm))
    sigma_top = float(eq.surface_normal_stress(nu_top, prm))
    if nu_guess is None or not np.all(np.isfinite(nu_guess)):
        # A couple of whole-profile fixed-point sweeps give a starting guess.
        nu_guess = np.full(n, nu_top)
        for _ in range(3):
            sig = sigma_top + np.concatenate([np.cumsum((Ah2 * (nu_guess[1:] + nu_guess[:-1]))[::-1])[::-1], [0.0]])
            nu_guess = eq.volume_fraction(sig, T, prm)
    nu_guess = np.clip(nu_guess, 1e-14 * prm.nu0, prm.nu0 * (1.0 - 1e-14))
    z = eq.logit_from_volume_fraction(np.asarray(nu_guess, float), prm.nu0)
    z[-1] = eq.logit_from_volume_fraction(nu_top, prm.nu0)
    r_top = sigma_top + Ah2 * nu_top
    ok = False
    with np.errstate(all="ignore"):
        for _ in range(maxiter):
            nu, S, dS, dnu = _eos_and_slope(z[:-1], T[:-1], prm)
            above = np.concatenate([S[1:] + Ah2 * nu[1:], [r_top]])
            E = S - Ah2 * nu - above
            scale = S + above
            if not np.all(np.isfinite(E)):
                break
            if np.max(np.abs(E) / scale) < tol:
                ok = True
                break
            ab = np.zeros((2, n - 1))
            ab[1] = (dS - Ah2) * dnu
            ab[0, 1:] = -(dS[1:] + Ah2) * dnu[1:]
            if np.any(ab[1] <= 0.0):
                break  # the implicit step is not locally monotone: use the bracketed march
            dz = banded.solve(ab, (0, 1), -E)
            big = np.max(np.abs(dz))
            if big > 2.0:
                dz *= 2.0 / big
            z[:-1] += dz
    if ok:
        nu_all = np.concatenate([nu, [nu_top]])
        fallback = False
    else:
        nu_all = _march_sequential(T, prm, h, nu_top, sigma_top)
        fallback = True
    Sigma = sigma_top + np.concatenate([np.cumsum((Ah2 * (nu_all[1:] + nu_all[:-1]))[::-1])[::-1], [0.0]])
    return nu_all, Sigma, fallback


# ---------------------------------------------------------------------------
# Step 2: the linearised 2N equations
# ---------------------------------------------------------------------------

@dataclass
class _Frozen:
    """Coefficients frozen at the old iterate (step 2)."""

    nu: np.ndarray
    Sigma: np.ndarray
    sqrtT: np.ndarray
    tau: np.ndarray      # collisional shear over B, max(0, Σ − N_f* sinφ/B)
    dudy: np.ndarray     # (A B)^½ τ_c/(f2 T_old^½) at the nodes
    prod: np.ndarray     # P = A² B² τ_c²/(f2 T_old^½)
    diss: np.ndarray     # A² f5 T_old^½ (times the new T)
    k_mid: np.ndarray    # f3 T_old^½ averaged to the cell midpoints
    wall_a: float        # F(0) = T_old^½ (wall_a T_0 − wall_b u_0²)
    wall_b: float
    slip_a: float        # u_0 = slip_a T_0 + slip_b  (0 if the layer does not slide)
    slip_b: float


def _freeze(u, T, nu, Sigma, prm: FlowParameters) -> _Frozen:
    A, B = prm.A, prm.B
    g0 = c.radial_distribution(nu, prm.nu0)
    f2 = c.viscosity_function(nu, prm.eta, prm.nu0, prm.alpha, g0)
    f3 = c.conductivity_function(nu, prm.eta, prm.nu0, g0)
    f5 = c.dissipation_function(nu, prm.eta, prm.nu0, g0)
    sT = np.sqrt(T)
    tau = np.maximum(0.0, eq.lock_margin(Sigma, nu, prm))
    dudy = eq.velocity_gradient_from_shear(tau, nu, T, prm, f2)
    prod = A * A * B * B * tau * tau / (f2 * sT)
    diss = A * A * f5 * sT
    k = f3 * sT
    k_mid = 0.5 * (k[1:] + k[:-1])
    # Base (3.5): f3 f6 = π√3 ν g0/(4ν0), f3 f7 = π ν g0/(2√3 ν0).
    kw = math.pi * nu[0] * g0[0] / prm.nu0
    wall_a = kw * A * prm.C * _SQRT3 / 4.0
    wall_b = kw * A * A * B * prm.D / (2.0 * _SQRT3)
    # Slip (3.13), f2 f8 = π ν g0/(2√3 ν0); linear in the new T_0.
    f1 = eq.pressure(nu[0], prm, g0[0])
    nf = eq.friction(nu[0], prm)
    cs = math.sqrt(B / A) / (prm.D * math.pi * nu[0] * g0[0] / (2.0 * _SQRT3 * prm.nu0) * sT[0])
    wall_term = nf * (B - prm.tan_delta) / B
    if f1 * T[0] + wall_term > 0.0:
        slip_a, slip_b = cs * f1, cs * wall_term
    else:
        slip_a = slip_b = 0.0
    return _Frozen(nu, Sigma, sT, tau, dudy, prod, diss, k_mid, float(wall_a), float(wall_b),
                   float(slip_a), float(slip_b))


def _solve_linear(fr: _Frozen, u_old, h):
    """Solve the linearised 2N equations: tridiagonal T block, then the u block."""
    n = fr.nu.size
    w = np.full(n, h)
    w[0] = w[-1] = 0.5 * h
    kh = fr.k_mid / h
    ab = np.zeros((3, n))
    diag = w * fr.diss
    diag[:-1] += kh
    diag[1:] += kh
    diag[0] += fr.sqrtT[0] * fr.wall_a
    ab[1] = diag
    ab[0, 1:] = -kh
    ab[2, :-1] = -kh
    rhs = w * fr.prod
    rhs[0] += fr.sqrtT[0] * fr.wall_b * u_old[0] ** 2
    T_new = banded.solve(ab, (1, 1), rhs)
    u0 = fr.slip_a * T_new[0] + fr.slip_b
    g = fr.dudy
    u_new = u0 + np.concatenate([[0.0], np.cumsum(0.5 * h * (g[1:] + g[:-1]))])
    return u_new, T_new


def picard_update(prm: FlowParameters, grid: disc.Grid, u, T, nu_guess=None):
    """One unrelaxed Picard step: the solution (u, T) of the linearised 2N equations at (u, T).

    Returns (u_solution, T_solution, ν, Σ), with ν, Σ from the momentum march at T.
    """
    h = _uniform_spacing(grid)
    nu, Sigma, _ = momentum_march(T, prm, h, nu_guess)
    fr = _freeze(u, T, nu, Sigma, prm)
    u_sol, T_sol = _solve_linear(fr, u, h)
    return u_sol, T_sol, nu, Sigma


def _uniform_spacing(grid: disc.Grid) -> float:
    h = np.diff(grid.Y)
    if not np.allclose(h, h[0], rtol=1e-10, atol=0.0):
        raise ValueError("the paper's scheme uses equally spaced points: pass Grid.uniform(N)")
    return float(h[0])


def _relative_change(new, old, floor):
    return float(np.max(np.abs(new - old) / np.maximum(np.abs(new), floor)))


def picard_solve(prm: FlowParameters, grid: disc.Grid, u0, T0, relaxation=PICARD_DEFAULTS["relaxation"],
                 tol=PICARD_DEFAULTS["tol"], maxiter=PICARD_DEFAULTS["maxiter"],
                 callback: Callable | None = None) -> PicardResult:
    """The paper's under-relaxed Picard iteration (docs/model.md §7) from (u0, T0).

    Parameters
    ----------
    prm : FlowParameters
        Dimensionless groups; the force-balance free surface (3.6)–(3.8) and
        f4 = 0 are used (the paper's computations).
    grid : Grid
        Equally spaced nodes (the paper uses N = 81).
    u0, T0 : array_like
        Starting guess for u*(Y_i), T*(Y_i).
    relaxation : float
        ω in new = (1 − ω) old + ω solution (paper: 0.2).
    tol : float
        Stop when every relative change of u* and T* in one iteration is below
        tol (paper: 0.01 % = 1e-4).  See the module docstring for the floor on |u*|.
    maxiter : int
        Give up after this many iterations.
    callback : callable, optional
        ``callback(iteration, u, T, max_change)`` after every iteration; a
        true return value stops the iteration (reported as not converged).

    Returns
    -------
    PicardResult
    """
    if prm.include_f4:
        raise ValueError("the paper's scheme is for f4 = 0 (its computations); use Newton for f4")
    h = _uniform_spacing(grid)
    u = np.array(u0, float, copy=True)
    T = np.array(T0, float, copy=True)
    n = grid.n_points
    nan = np.full(n, np.nan)
    if u.shape != (n,) or T.shape != (n,):
        raise ValueError(f"u0 and T0 must have shape ({n},), got {u.shape} and {T.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(T))):
        return PicardResult(u, T, nan, nan, False, 0, float("nan"), [], "non-finite initial guess")
    if np.any(T <= 0.0):
        return PicardResult(u, T, nan, nan, False, 0, float("nan"), [],
                            "initial guess has T* <= 0 (T* must be positive)")
    history: list[float] = []
    nu = None
    Sigma = nan
    change = float("nan")
    message = f"not converged in {maxiter} iterations"
    converged = False
    it = 0
    with np.errstate(all="ignore"):
        for it in range(1, maxiter + 1):
            nu, Sigma, _ = momentum_march(T, prm, h, nu)
            fr = _freeze(u, T, nu, Sigma, prm)
            u_sol, T_sol = _solve_linear(fr, u, h)
            u_new = (1.0 - relaxation) * u + relaxation * u_sol
            T_new = (1.0 - relaxation) * T + relaxation * T_sol
            if not (np.all(np.isfinite(u_new)) and np.all(np.isfinite(T_new))) or np.any(T_new <= 0.0):
                message = f"non-finite or non-positive iterate at iteration {it}"
                history.append(float("nan"))
                change = float("nan")
                break
            u_floor = U_FLOOR * float(np.max(np.abs(u_new))) + 1e-300
            change = max(_relative_change(u_new, u, u_floor), _relative_change(T_new, T, 0.0))
            history.append(change)
            u, T = u_new, T_new
            if change < tol:
                converged = True
                message = f"converged: max relative change {change:.3e} < {tol:g} after {it} iterations"
                break
            if callback is not None and callback(it, u, T, change):
                message = f"stopped by callback at iteration {it}"
                break
    if converged or np.all(np.isfinite(T)):
        # ν, Σ consistent with the returned T.
        nu, Sigma, _ = momentum_march(T, prm, h, nu)
    return PicardResult(u=u, T=T, nu=nu, Sigma=Sigma, converged=converged, iterations=it,
                        max_change=change, history=history, message=message)


def picard_state(result: PicardResult, prm: FlowParameters) -> np.ndarray:
    """Newton-layout state ``disc.join(u, lnT, G, Σ, z)`` of a Picard result.

    G = F/T*^{3/2} with F = f3 T*^½ dT*/dY (f4 = 0) at the nodes, obtained
    from the discrete energy balance of the Picard scheme: F(0) from (3.5)
    (:func:`~chutecli.model.equations.base_scaled_energy_flux`) plus the
    trapezium integral of dissipation − production
    (:func:`~chutecli.model.equations.scaled_energy_source_from_shear`).  At the
    fixed point this F vanishes at the top (3.6) and its cell averages are the
    scheme's midpoint fluxes k (T_{i+1} − T_i)/h.  ``z = ln(ν/(ν0−ν))``.
    Pass the result to :func:`chutecli.solution.solution_from_state` (with the
    same uniform grid) to use it like a Newton solution.
    """
    u, T, nu, Sigma = (np.asarray(a, float) for a in (result.u, result.T, result.nu, result.Sigma))
    n = T.size
    Y = np.linspace(0.0, 1.0, n)
    tau = np.maximum(0.0, eq.lock_margin(Sigma, nu, prm))
    T32 = T ** 1.5
    source = T32 * eq.scaled_energy_source_from_shear(tau * tau, nu, T, prm)
    F0 = T32[0] * eq.base_scaled_energy_flux(nu[0], T[0], u[0], prm)
    F = F0 + np.concatenate([[0.0], np.cumsum(0.5 * np.diff(Y) * (source[1:] + source[:-1]))])
    G = F / T32
    z = eq.logit_from_volume_fraction(nu, prm.nu0)
    return disc.join(u, np.log(T), G, Sigma, z)
