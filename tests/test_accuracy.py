"""The Richardson estimate of the discretisation error (chutecli/analysis/accuracy.py).

The estimate from N = 161 and its every-other-node grid (N = 81) is checked
against the true error of the N = 161 value, taken against N = 1281 (whose own
error is 64 times smaller for a second-order scheme, so ~1.6 % of the error
measured here).
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.analysis.accuracy import QUANTITIES, grid_error
from chutecli.api import discretisation_error
from chutecli.case import apply_overrides
from conftest import CASES

REFERENCE_N = 1281

POINTS = [("smooth", 16.0, 20.0), ("smooth", 16.0, 60.0), ("rough", 19.0, 10.0), ("rough", 19.0, 60.0),
          ("smooth", 17.0, 5.0)]


@pytest.mark.parametrize("base, theta, hd", POINTS, ids=[f"{b}-{t:g}deg-hd{h:g}" for b, t, h in POINTS])
def test_estimate_matches_the_true_error(base, theta, hd):
    case = chutecli.load_case(CASES / f"jnj1990-{base}.toml").with_flow(theta_deg=theta, H_over_d=hd)
    sol = chutecli.solve(case)
    assert sol.grid_points == 161
    est = discretisation_error(case, sol)
    assert est is not None and est.coarse_grid_points == 81
    ref = chutecli.solve(case, grid_points=REFERENCE_N)
    for q in QUANTITIES:
        true = (getattr(sol, q) - getattr(ref, q)) / getattr(sol, q)
        assert abs(true) > 1e-6, q  # a real error to estimate
        assert getattr(est, q) == pytest.approx(true, rel=0.15), q


def test_a_large_error_is_flagged_where_readme_says_it_is():
    """Thick block on a thin shear layer (smooth 16°, H/d = 60): ṁ* is ~2 % off at N = 161 and
    ~0.4 % at N = 321; the estimate says so at both."""
    case = chutecli.load_case(CASES / "jnj1990-smooth.toml").with_flow(theta_deg=16.0, H_over_d=60.0)
    e161 = discretisation_error(case, chutecli.solve(case)).flow_rate
    e321 = discretisation_error(case, chutecli.solve(case, grid_points=321)).flow_rate
    assert 0.015 < e161 < 0.025
    assert 0.003 < e321 < 0.006
    assert e161 / e321 == pytest.approx(4.0, rel=0.25)  # second order


def test_the_coarse_solve_uses_the_case_smoothing(smooth_case):
    """With lock smoothing the coarse solve must solve the smoothed equations too, else the
    estimate measures the smoothing, not the grid."""
    case = apply_overrides(smooth_case, ["numerics.lock_smoothing=1e-2"])
    sol = chutecli.solve(case)
    est = discretisation_error(case, sol)
    ref = chutecli.solve(case, grid_points=REFERENCE_N)
    true = (sol.flow_rate - ref.flow_rate) / sol.flow_rate
    assert est.flow_rate == pytest.approx(true, rel=0.15)
    exact_kink = grid_error(sol)  # default options: no smoothing
    assert exact_kink is None or abs(exact_kink.flow_rate - true) > 10 * abs(est.flow_rate - true)


def test_no_estimate_without_a_nested_grid_or_a_state(smooth_case):
    from dataclasses import replace

    assert grid_error(chutecli.solve(smooth_case, grid_points=160)) is None
    assert grid_error(replace(chutecli.solve(smooth_case, grid_points=41), state=None)) is None


def test_as_dict_names_every_quantity(smooth_case):
    d = grid_error(chutecli.solve(smooth_case, grid_points=41)).as_dict()
    assert d["grid_points"] == 41 and d["coarse_grid_points"] == 21
    assert all(np.isfinite(d[q]) for q in QUANTITIES)


def test_no_estimate_for_picard_solutions(smooth_case):
    case = apply_overrides(smooth_case, ["numerics.method=picard", "numerics.grid_points=81"])
    assert discretisation_error(case, chutecli.solve(case)) is None
