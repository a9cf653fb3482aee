"""Grid convergence of the banded Newton solver (on both backends), and agreement with shooting.

The box scheme (chutecli/numerics/discretisation.py) is second order, with
the locking kink integrated exactly per cell.  Each study converges one
solution on the coarsest grid and carries it to finer grids by
interpolation, so every grid resolves the same solution.  The observed order
is the slope of log|q_N − q_2N| against log h, fitted with np.polyfit.
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.numerics import shooting

GRIDS = (41, 81, 161, 321)
EXPECTED_ORDER = 2.0


def refinement(case, theta, hd, grids, start="loose"):
    """Plain n-point solves (numerics.richardson = false): the order of the box scheme itself."""
    case = apply_overrides(case, ["numerics.richardson=false"])
    sols = [chutecli.solve(case, theta_deg=theta, H_over_d=hd, start=start, grid_points=grids[0])]
    for n in grids[1:]:
        sols.append(chutecli.solve(case, theta_deg=theta, H_over_d=hd, grid_points=n, initial=sols[-1]))
    return sols


def observed_order(grids, values):
    h = 1.0 / (np.asarray(grids[:-1], float) - 1.0)
    diffs = np.abs(np.diff(values))
    return np.polyfit(np.log(h), np.log(diffs), 1)[0], diffs


def report(label, grids, sols):
    lines = [f"{label}", f"{'N':>6} {'m_T*':>16} {'mdot*':>16} {'u_slip*':>14} {'nu(0)':>10} {'nu(1)':>10}"]
    for n, s in zip(grids, sols):
        lines.append(f"{n:6d} {s.holdup:16.10f} {s.flow_rate:16.10f} {s.slip_velocity:14.10f} "
                     f"{s.nu_base:10.6f} {s.nu_top:10.6f}")
    orders = {}
    for name in ("holdup", "flow_rate", "slip_velocity"):
        p, d = observed_order(grids, [getattr(s, name) for s in sols])
        orders[name] = p
        lines.append(f"  {name}: differences {', '.join(f'{x:.2e}' for x in d)}; observed order {p:.3f}")
    print("\n".join(lines))
    return orders


@pytest.mark.parametrize(
    "which, theta, hd, start",
    [
        ("smooth", 16.0, 20.0, "loose"),  # the only solution found there: block on a shear layer
        ("rough", 19.0, 10.0, "loose"),   # the loose, collisional one of three solutions
    ],
)
def test_second_order_grid_convergence(which, theta, hd, start, smooth_case, rough_case, backend):
    case = smooth_case if which == "smooth" else rough_case
    sols = refinement(case, theta, hd, GRIDS, start)
    # Same solution on every grid: ln T*(1) converges, it does not jump.
    steps = np.abs(np.diff([s.ln_T_top for s in sols]))
    assert np.all(steps[1:] < steps[:-1]), f"refinement switched solution: ln T*(1) steps {steps}"
    orders = report(f"{which} {theta}°, H/d = {hd}, start = {start}: {sols[-1].regime}", GRIDS, sols)
    for name in ("holdup", "flow_rate"):
        assert abs(orders[name] - EXPECTED_ORDER) < 0.1, f"{name}: observed order {orders[name]:.3f}"


def test_dense_rough_solution_converges_once_its_shear_layer_is_resolved(rough_case):
    """Rough 19°, H/d = 10, dense start: a sliding block on a basal shear layer
    only ~0.09 d thick.  It is resolved from N ≈ 161 on (cell 0.0625 d), and
    from there the order is two; on coarser grids the layer is inside one cell."""
    grids = (161, 321, 641, 1281)
    sols = refinement(rough_case, 19.0, 10.0, grids, start="dense")
    assert sols[-1].locked_fraction > 0.99
    orders = report("rough 19°, H/d = 10, start = dense", grids, sols)
    assert abs(orders["holdup"] - EXPECTED_ORDER) < 0.1
    assert abs(orders["flow_rate"] - EXPECTED_ORDER) < 0.25


def richardson(coarse, fine, order=EXPECTED_ORDER):
    return fine + (fine - coarse) / (2.0**order - 1.0)


@pytest.mark.parametrize("which, theta, hd, start", [("smooth", 16.0, 20.0, "loose"), ("rough", 19.0, 10.0, "loose")])
def test_newton_agrees_with_adaptive_shooting(which, theta, hd, start, smooth_case, rough_case):
    """Two independent solvers: Newton on the grid (Richardson-extrapolated)
    and the adaptive ODE integrator from the surface (its own root in ln T*(1),
    its own quadratures of ν and ν u*)."""
    case = (smooth_case if which == "smooth" else rough_case).with_flow(theta_deg=theta, H_over_d=hd)
    coarse, fine = refinement(case, theta, hd, (641, 1281), start)
    prm = case.flow_parameters()
    shots = shooting.find_roots(prm)
    shot = min(shots, key=lambda s: abs(s.ln_T_top - fine.ln_T_top))
    for name in ("holdup", "flow_rate", "slip_velocity"):  # the same names on Solution and ShotProfile
        shot_value = getattr(shot, name)
        extrapolated = richardson(getattr(coarse, name), getattr(fine, name))
        print(f"{which} {name}: Newton (Richardson 641/1281) {extrapolated:.10f}, shooting {shot_value:.10f}")
        assert extrapolated == pytest.approx(shot_value, rel=1e-6)
    assert fine.ln_T_top == pytest.approx(shot.ln_T_top, abs=1e-3)
