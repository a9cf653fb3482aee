"""The Richardson estimate of the discretisation error (chutecli/analysis/accuracy.py).

The estimate from n = 161 and a grid of the same family with 81 points is
checked against the true error of the n = 161 values, taken against n = 1281
(whose own error is 64 times smaller for a second-order scheme, so ~1.6 % of
the error measured here).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import chutecli
from chutecli.analysis.accuracy import QUANTITIES, grid_error
from chutecli.api import discretisation_error
from chutecli.case import apply_overrides
from chutecli.numerics import discretisation as ds
from conftest import CASES

REFERENCE_N = 1281

POINTS = [
    ("smooth", 16.0, 20.0, []), ("smooth", 16.0, 60.0, []), ("rough", 19.0, 10.0, []), ("rough", 19.0, 60.0, []),
    ("smooth", 17.0, 5.0, []),
    # clustered grids under the asymptotic surface, of even and of odd point count
    ("smooth", 16.0, 20.0, ["model.free_surface=asymptotic"]),
    ("smooth", 16.0, 30.0, ["model.free_surface=asymptotic"]),
    ("smooth", 16.0, 45.0, ["model.free_surface=asymptotic"]),
]


def _case(base, theta, hd, overrides):
    case = chutecli.load_case(CASES / f"jnj1990-{base}.toml").with_flow(theta_deg=theta, H_over_d=hd)
    return apply_overrides(case, overrides) if overrides else case


def _true_errors(sol, ref):
    return {q: (value(sol) - value(ref)) / value(sol) for q, value in QUANTITIES.items()}


@pytest.mark.parametrize("base, theta, hd, overrides", POINTS,
                         ids=[f"{b}-{t:g}deg-hd{h:g}{'-asymptotic' if o else ''}" for b, t, h, o in POINTS])
def test_estimate_matches_the_true_error(base, theta, hd, overrides):
    case = _case(base, theta, hd, overrides)
    sol = chutecli.solve(case)
    est = discretisation_error(case, sol)
    assert est.available, est.reason
    assert (est.grid_points, est.coarse_grid_points) == (161, 81)
    true = _true_errors(sol, chutecli.solve(case, grid_points=REFERENCE_N))
    for q in QUANTITIES:
        assert abs(true[q]) > 1e-6, q  # a real error to estimate
        # measured 1.015-1.20: the estimate errs on the high side, most (20 %) for T*(1) of rough
        # 19° at H/d 60, whose thin shear layer is not yet in the asymptotic range at n = 81
        assert 0.9 <= est.errors[q] / true[q] <= 1.25, q


def test_clustered_grids_of_both_parities_are_covered():
    """The asymptotic cases above include clustered grids with an odd and an even point count
    (the coarse grid is built from the family, not taken as every other node)."""
    parities = {chutecli.solve(_case(*p)).grid_points % 2 for p in POINTS if p[3]}
    assert parities == {0, 1}


def test_even_uniform_grids_get_an_estimate(smooth_case):
    """n = 160: the coarse grid (80 points) is not nested; r = 159/79 enters the factor."""
    sol = chutecli.solve(smooth_case, grid_points=160)
    est = discretisation_error(smooth_case, sol, 160)
    true = _true_errors(sol, chutecli.solve(smooth_case, grid_points=REFERENCE_N))
    assert est.coarse_grid_points == 80
    assert est.errors["mdot_star"] == pytest.approx(true["mdot_star"], rel=0.15)


def test_a_large_error_is_flagged_where_readme_says_it_is():
    """Thick block on a thin shear layer (smooth 16°, H/d = 60): ṁ* is ~2 % off at n = 161 and
    ~0.4 % at n = 321; the estimate says so at both."""
    case = _case("smooth", 16.0, 60.0, [])
    e161 = discretisation_error(case, chutecli.solve(case)).errors["mdot_star"]
    e321 = discretisation_error(case, chutecli.solve(case, grid_points=321), 321).errors["mdot_star"]
    assert 0.015 < e161 < 0.025
    assert 0.003 < e321 < 0.006
    assert e161 / e321 == pytest.approx(4.0, rel=0.25)  # second order


def test_the_coarse_solve_uses_the_case_smoothing(smooth_case):
    """With lock smoothing the coarse solve must solve the smoothed equations too, else the
    estimate measures the smoothing, not the grid."""
    case = apply_overrides(smooth_case, ["numerics.lock_smoothing=1e-2"])
    sol = chutecli.solve(case)
    est = discretisation_error(case, sol)
    true = _true_errors(sol, chutecli.solve(case, grid_points=REFERENCE_N))["mdot_star"]
    assert est.errors["mdot_star"] == pytest.approx(true, rel=0.15)
    exact_kink = grid_error(sol, ds.Grid.uniform(81), 2.0, 161)  # default options: no smoothing
    assert not exact_kink.available or \
        abs(exact_kink.errors["mdot_star"] - true) > 10 * abs(est.errors["mdot_star"] - true)


def test_near_a_fold_the_estimate_says_it_is_unavailable(smooth_case):
    """Smooth 16° just below the fold at H/d ≈ 10.0, dense start, n = 41: the 21-point grid has no
    solution nearby, so there is no estimate, and the reason is given (found by review)."""
    case = smooth_case.with_flow(H_over_d=9.98)
    sol = chutecli.solve(case, start="dense", grid_points=41)
    est = discretisation_error(case, sol, 41)
    assert not est.available
    assert "did not converge" in est.reason and est.worst() is None
    assert est.as_dict()["reason"] == est.reason and est.as_dict()["mdot_star"] is None


def test_no_estimate_without_a_state_or_for_picard(smooth_case):
    sol = chutecli.solve(smooth_case, grid_points=41)
    assert not grid_error(replace(sol, state=None), ds.Grid.uniform(21), 2.0, 41).available
    picard = apply_overrides(smooth_case, ["numerics.method=picard", "numerics.grid_points=81"])
    est = discretisation_error(picard, chutecli.solve(picard))
    assert not est.available and "picard" in est.reason


def test_as_dict_names_every_quantity(smooth_case):
    d = discretisation_error(smooth_case, chutecli.solve(smooth_case, grid_points=41), 41).as_dict()
    assert d["grid_points"] == 41 and d["coarse_grid_points"] == 21
    assert all(np.isfinite(d[q]) for q in QUANTITIES)
    assert "reason" not in d
