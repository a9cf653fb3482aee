"""The paper's Picard scheme (chutecli/numerics/picard.py, docs/model.md §7) against Newton.

Why the two discrete solutions differ.  Both solvers solve the equations of
docs/model.md §4 on the same N equally spaced points, but they discretise them
differently: Newton's box scheme (numerics/discretisation.py) applies the
midpoint rule to a first-order system in (u*, ln T*, G = F/T*^{3/2}, Σ, z),
with geometric-mean midpoint temperatures and the locking kink integrated
exactly per cell; the paper's scheme applies the trapezium rule to the
momentum balances and (3.12) at the nodes (max(0, ·) taken node-wise), and
second-order central differences with arithmetic-mean conductivities to the
second-order form of (3.3), with half-cell flux balances at the boundaries.
Each is second order, so their fixed points differ by O(h²): the difference
shrinks about fourfold when N − 1 doubles, and it is of the size of Newton's own
discretisation error |q_81 − q_161|·4/3 (Richardson).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.model import constitutive as c
from chutecli.model import equations as eq
from chutecli.numerics import discretisation as disc
from chutecli.numerics import picard as pc
from chutecli.numerics.steady import DiscreteProblem
from chutecli.solution import solution_from_state

CASES = {
    "smooth-16-5": ("cases/jnj1990-smooth.toml", 16.0, 5.0),
    "smooth-16-20": ("cases/jnj1990-smooth.toml", 16.0, 20.0),
    "rough-19-10": ("cases/jnj1990-rough.toml", 19.0, 10.0),
}
TIGHT = 1e-10        # "run much longer": Picard's stopping rule with tol 1e-10
LONG_MAXITER = 200_000


def quantities(prm, Y, nu, u):
    """(m_T*, ṁ*) by the trapezium rule, docs/model.md §6."""
    return np.array([prm.A * np.trapezoid(nu, Y),
                     prm.A ** 1.5 * np.sqrt(prm.sin_theta) * np.trapezoid(nu * u, Y)])


def newton_q(sol):
    return np.array([sol.holdup, sol.flow_rate])


def run_picard(prm, n, guess_sol, tol, maxiter=LONG_MAXITER):
    """Picard from a perturbed Newton solution (T* × 1.2, u* × 0.9)."""
    grid = disc.Grid.uniform(n)
    u0 = np.interp(grid.Y, guess_sol.Y, guess_sol.u_star) * 0.9
    T0 = np.interp(grid.Y, guess_sol.Y, guess_sol.T_star) * 1.2
    t = time.perf_counter()
    res = pc.picard_solve(prm, grid, u0, T0, tol=tol, maxiter=maxiter)
    return res, time.perf_counter() - t, grid


@pytest.fixture(scope="module")
def runs():
    """Newton at N = 41, 81, 161 and Picard (tol 1e-4 and 1e-10) for each case."""
    out = {}
    for name, (path, theta, hd) in CASES.items():
        # plain n-point Newton solves (numerics.richardson = false): the two schemes on the same grid
        case = apply_overrides(chutecli.load_case(path), ["numerics.richardson=false"])
        n81 = chutecli.solve(case, theta_deg=theta, H_over_d=hd, grid_points=81, start="loose")
        # Warm starts keep the same solution branch on the other grids.
        n41 = chutecli.solve(case, theta_deg=theta, H_over_d=hd, grid_points=41, initial=n81)
        n161 = chutecli.solve(case, theta_deg=theta, H_over_d=hd, grid_points=161, initial=n81)
        prm = n81.parameters
        p81, t81, g81 = run_picard(prm, 81, n81, pc.PICARD_DEFAULTS["tol"], pc.PICARD_DEFAULTS["maxiter"])
        p81_tight, t81_tight, _ = run_picard(prm, 81, n81, TIGHT)
        p41_tight, _, g41 = run_picard(prm, 41, n41, TIGHT)
        out[name] = dict(prm=prm, n41=n41, n81=n81, n161=n161, p81=p81, t81=t81,
                         p81_tight=p81_tight, t81_tight=t81_tight, p41_tight=p41_tight, g81=g81, g41=g41)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_picard_agrees_with_newton_within_discretisation_error(runs, name):
    r = runs[name]
    prm, g81 = r["prm"], r["g81"]
    p, pt = r["p81"], r["p81_tight"]
    assert p.converged, p.message
    assert pt.converged, pt.message
    q_p = quantities(prm, g81.Y, p.nu, p.u)
    q_pt = quantities(prm, g81.Y, pt.nu, pt.u)
    q_n81, q_n161, q_n41 = newton_q(r["n81"]), newton_q(r["n161"]), newton_q(r["n41"])
    disc = np.abs(q_n81 - q_n161) * 4.0 / 3.0          # Newton's error at N = 81 (Richardson)
    stop = np.abs(q_p - q_pt)                          # error left by the 1e-4 stopping rule
    bound = np.maximum(3.0 * disc, stop)
    diff = np.abs(q_p - q_n81)
    diff_fixed = np.abs(q_pt - q_n81)                  # Picard's fixed point vs Newton
    # Shrinking with N: the fixed-point difference at N = 41 over that at N = 81.
    q_p41 = quantities(prm, r["g41"].Y, r["p41_tight"].nu, r["p41_tight"].u)
    ratio = np.abs(q_p41 - q_n41) / diff_fixed
    print(f"\n[{name}] Picard N=81: {p.iterations} iterations, {r['t81']:.2f} s (tol 1e-4); "
          f"{pt.iterations} iterations, {r['t81_tight']:.2f} s (tol 1e-10)")
    for k, label in enumerate(("m_T*", "mdot*")):
        print(f"  {label}: Picard(1e-4) {q_p[k]:.8f}  Picard(1e-10) {q_pt[k]:.8f}  Newton81 {q_n81[k]:.8f}  "
              f"Newton161 {q_n161[k]:.8f}\n"
              f"        |P-N81| {diff[k]:.3e}  |P(1e-10)-N81| {diff_fixed[k]:.3e}  Newton disc. err {disc[k]:.3e}  "
              f"stop err {stop[k]:.3e}  bound {bound[k]:.3e}  N41/N81 ratio of |P-N| {ratio[k]:.3f}")
    assert np.all(diff <= bound)
    # Stronger: Picard's fixed point is within 3× Newton's discretisation error.
    assert np.all(diff_fixed <= 3.0 * disc)
    # Different second-order discretisations: the difference shrinks ≈ 4× per halving of h.
    assert np.all((ratio > 3.5) & (ratio < 4.6))


@pytest.mark.parametrize("name", list(CASES))
def test_picard_state_is_a_valid_newton_state(runs, name):
    """picard_state → Solution works, and Newton started there converges to Newton's solution."""
    r = runs[name]
    prm, g81, pt = r["prm"], r["g81"], r["p81_tight"]
    x = pc.picard_state(pt, prm)
    sol = solution_from_state(x, g81, prm, case_name=name, start="picard", converged=pt.converged,
                              residual_norm=float("nan"), iterations=pt.iterations)
    np.testing.assert_allclose([sol.holdup, sol.flow_rate], quantities(prm, g81.Y, pt.nu, pt.u), rtol=1e-13)
    problem = DiscreteProblem(prm, g81)
    newton_residual = float(np.max(np.abs(problem.residual(x))))
    res = problem.solve(x)
    step = float(np.max(np.abs(res.x - r["n81"].state)))
    print(f"\n[{name}] Newton residual at the Picard state {newton_residual:.3e} (O(h²)); "
          f"Newton from there: {res.iterations} iterations, max |x - x_newton| {step:.2e}")
    assert res.converged and res.iterations <= 6
    assert step < 1e-8


def test_stopping_rule_stops_away_from_fixed_point(runs):
    """An under-relaxed contraction stops early: the 1e-4 rule leaves errors ≫ 1e-4.

    For a linear contraction of factor ρ the distance to the fixed point is
    about change·ρ/(1−ρ); with ω = 0.2, ρ ≈ 0.94–0.97 here, i.e. 15–30× the
    last change.
    """
    worst = 0.0
    for name, r in runs.items():
        prm, g81 = r["prm"], r["g81"]
        p, pt = r["p81"], r["p81_tight"]
        q_p = quantities(prm, g81.Y, p.nu, p.u)
        q_pt = quantities(prm, g81.Y, pt.nu, pt.u)
        rel = np.abs(q_p - q_pt) / np.abs(q_pt)
        h = np.asarray(pt.history)
        rho = (h[-1] / h[-51]) ** (1.0 / 50.0)
        dT = np.max(np.abs(p.T - pt.T) / pt.T)
        print(f"\n[{name}] tol 1e-4: m_T* {q_p[0]:.8f} mdot* {q_p[1]:.8f}; tol 1e-10: m_T* {q_pt[0]:.8f} "
              f"mdot* {q_pt[1]:.8f}; relative differences {rel[0]:.2e}, {rel[1]:.2e}; "
              f"max rel. T* error {dT:.2e}; asymptotic contraction ρ ≈ {rho:.4f} "
              f"(predicted error ≈ {1e-4 * rho / (1 - rho):.1e})")
        worst = max(worst, float(rel.max()))
    # Measured: up to ≈ 1.4e-3 (rough 19°, H/d = 10), i.e. > 10× the 1e-4 the rule suggests.
    assert worst > 5e-4


def test_fixed_point_satisfies_the_papers_discrete_equations(runs):
    """At the tol-1e-10 iterate: (a) one more unrelaxed step changes nothing, and
    (b) the paper's discrete equations, re-stated here with the model functions
    (not the solver's frozen coefficients), hold to rounding + the distance left."""
    for name, r in runs.items():
        prm, grid, pt = r["prm"], r["g81"], r["p81_tight"]
        h = float(grid.Y[1] - grid.Y[0])
        u_sol, T_sol, _, _ = pc.picard_update(prm, grid, pt.u, pt.T, pt.nu)
        step = max(np.max(np.abs(u_sol - pt.u)) / np.max(np.abs(pt.u)), np.max(np.abs(T_sol - pt.T) / pt.T))

        u, T, nu, S = pt.u, pt.T, pt.nu, pt.Sigma
        A = prm.A
        res = {}
        res["state (3.11)"] = np.abs(eq.normal_stress(nu, T, prm) / S - 1.0)
        res["trapezium Σ"] = np.abs(S[:-1] - S[1:] - 0.5 * A * h * (nu[:-1] + nu[1:])) / S[:-1]
        res["top (3.7)"] = np.abs(S[-1] / eq.surface_normal_stress(nu[-1], prm) - 1.0)
        dudy = eq.velocity_gradient(S, nu, T, prm)
        res["(3.12)"] = np.abs(np.diff(u) - 0.5 * h * (dudy[1:] + dudy[:-1])) / np.max(np.abs(u))
        res["slip (3.13)"] = np.abs(u[0] - eq.slip_velocity(nu[0], T[0], prm)) / np.max(np.abs(u))
        k = c.conductivity_function(nu, prm.eta, prm.nu0) * np.sqrt(T)
        F_mid = 0.5 * (k[1:] + k[:-1]) * np.diff(T) / h
        src = T ** 1.5 * eq.scaled_energy_source(S, nu, T, prm)     # dissipation − production
        src_abs = T ** 1.5 * (np.abs(eq.scaled_energy_source(S, nu, T, prm)) + 2 * A * A *
                              c.dissipation_function(nu, prm.eta, prm.nu0))
        F0 = T[0] ** 1.5 * eq.base_scaled_energy_flux(nu[0], T[0], u[0], prm)
        rows = np.concatenate([[F_mid[0] - F0 - 0.5 * h * src[0]],
                               np.diff(F_mid) - h * src[1:-1],
                               [-F_mid[-1] - 0.5 * h * src[-1]]])
        scale = np.concatenate([[abs(F_mid[0]) + abs(F0)], np.abs(F_mid[1:]) + np.abs(F_mid[:-1]), [abs(F_mid[-1])]])
        scale = scale + h * src_abs
        res["energy (3.3),(3.5),(3.6)"] = np.abs(rows) / scale
        worst = {kk: float(np.max(v)) for kk, v in res.items()}
        print(f"\n[{name}] unrelaxed step {step:.2e}; residuals "
              + ", ".join(f"{kk} {v:.1e}" for kk, v in worst.items()))
        assert step < 1e-9
        assert max(worst.values()) < 1e-8


def test_momentum_march_matches_node_by_node_march(runs):
    """The vectorised Newton solve of the trapezium march equals the sequential one."""
    r = runs["smooth-16-20"]
    prm, pt = r["prm"], r["p81_tight"]
    h = 1.0 / 80
    nu, S, fallback = pc.momentum_march(pt.T * 1.1, prm, h)           # cold start
    nu_top = float(eq.surface_volume_fraction(pt.T[-1] * 1.1, prm))
    nu_seq = pc._march_sequential(pt.T * 1.1, prm, h, nu_top, float(eq.surface_normal_stress(nu_top, prm)))
    assert not fallback
    np.testing.assert_allclose(nu, nu_seq, rtol=1e-11)
    np.testing.assert_allclose(prm.A * np.trapezoid(nu, np.linspace(0, 1, 81)), S[0] - S[-1], rtol=1e-13)


@pytest.mark.parametrize("bad", ["nan_T", "inf_u", "negative_T"])
def test_bad_guess_is_reported_not_converged(bad):
    case = chutecli.load_case("cases/jnj1990-smooth.toml").with_flow(theta_deg=16.0, H_over_d=5.0)
    prm = case.flow_parameters()
    grid = disc.Grid.uniform(81)
    u0 = np.linspace(0.8, 3.1, 81)
    T0 = np.full(81, 0.6)
    if bad == "nan_T":
        T0[10] = np.nan
    elif bad == "inf_u":
        u0[3] = np.inf
    else:
        T0[5] = -1.0
    res = pc.picard_solve(prm, grid, u0, T0)
    print(f"\n[{bad}] {res.message}")
    assert not res.converged
    assert res.iterations == 0
    assert res.message


def test_maxiter_and_callback_stop_without_convergence(runs):
    r = runs["rough-19-10"]
    prm, g81, n81 = r["prm"], r["g81"], r["n81"]
    res = pc.picard_solve(prm, g81, n81.u_star * 0.9, n81.T_star * 1.2, maxiter=5)
    assert not res.converged and res.iterations == 5 and len(res.history) == 5
    assert "not converged" in res.message
    seen = []
    res = pc.picard_solve(prm, g81, n81.u_star * 0.9, n81.T_star * 1.2,
                          callback=lambda k, u, T, change: seen.append(change) or k >= 3)
    assert not res.converged and res.iterations == 3 and seen == res.history
    assert "callback" in res.message
