"""Accuracy of a solve: the default's extrapolated answer, and the grid-error estimate.

1. The default solve (numerics.richardson = true, n = 161) reports m_T*, ṁ*,
   u*_slip extrapolated from 321 and 641 points.  They are checked against the
   truth: Richardson from 1281 and 2561 points of the same grid family,
   computed here, after checking that 641/1281/2561 show order 2 (± 0.05).
   In the session that made this the default, that truth agreed with
   Richardson from 2561/5121 to ≤ 2e-8 in all twelve flows below, and the
   default was within 2.8e-6 of it (the 161-point values: up to 1.9e-2).

2. The Richardson estimate of the error of an n-point solve
   (numerics.richardson = false; chutecli/analysis/accuracy.py) from n = 161
   and a grid of the same family with 81 points is checked against the true
   error of the n = 161 values, taken against n = 1281 (whose own error is 64
   times smaller for a second-order scheme, so ~1.6 % of the error measured
   here).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import chutecli
from chutecli.analysis.accuracy import QUANTITIES, grid_error
from chutecli.analysis.accuracy import discretisation_error
from chutecli.case import apply_overrides
from chutecli.numerics import discretisation as disc
from chutecli.numerics import grids
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state
from chutecli.numerics.family import ChuteFamily
from chutecli.solution import solution_from_state
from chutecli.analysis.inclination import states_at_depth
from chutecli.tracing import TRACE_CLUSTER_RATIO, TRACE_TOP_CELL, trace_grid
from chutecli.tracing import _on_trace_grid as sweep_on_trace_grid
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


#: numerics.richardson = false: the n-point solve whose error the estimate is about.
PLAIN = "numerics.richardson=false"


def _case(base, theta, hd, overrides, richardson=False):
    case = chutecli.load_case(CASES / f"jnj1990-{base}.toml").with_flow(theta_deg=theta, H_over_d=hd)
    return apply_overrides(case, list(overrides) + ([] if richardson else [PLAIN]))


@pytest.fixture
def smooth_case(smooth_case):
    """The smooth case, solved on its n points alone (these tests are about the n-point estimate)."""
    return apply_overrides(smooth_case, [PLAIN])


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
    exact_kink = grid_error(sol, disc.Grid.uniform(81), 2.0, 161)  # default options: no smoothing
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
    assert not grid_error(replace(sol, state=None), disc.Grid.uniform(21), 2.0, 41).available
    picard = apply_overrides(smooth_case, ["numerics.method=picard", "numerics.grid_points=81"])
    est = discretisation_error(picard, chutecli.solve(picard))
    assert not est.available and "picard" in est.reason


def test_as_dict_names_every_quantity(smooth_case):
    d = discretisation_error(smooth_case, chutecli.solve(smooth_case, grid_points=41), 41).as_dict()
    assert d["grid_points"] == 41 and d["coarse_grid_points"] == 21
    assert all(np.isfinite(d[q]) for q in QUANTITIES)
    assert "reason" not in d


# ---------------------------------------------------------------------------
# states found on a traced curve (chute solve --all / --mdot): the trace's grid family
# ---------------------------------------------------------------------------


def _traced_ratios(case, theta, hd):
    """Estimate/true for every state at this H/d; the truth is the same trace at n = 1281."""
    states = states_at_depth(case, theta, hd)
    ref = states_at_depth(case, theta, hd, grid_points=REFERENCE_N)
    assert len(states) == len(ref) > 0
    out = []
    for s in states:
        est = discretisation_error(case, s.solution, traced=True)
        assert est.available, est.reason
        # pair by hold-up: two of the three states at H/d 10.3 differ by only 0.35 % in ṁ*
        r = min(ref, key=lambda r: abs(r.solution.holdup - s.solution.holdup))
        true = _true_errors(s.solution, r.solution)
        out.append({q: est.errors[q] / true[q] for q in QUANTITIES if abs(true[q]) > 1e-6})
    return out


def test_traced_states_estimate_matches_the_true_error(smooth_case):
    """Smooth 16°, H/d = 10.3, between the two folds: three states on one curve (uniform trace
    grid, n = 161 against 81). Measured 0.93-1.02."""
    ratios = _traced_ratios(smooth_case, 16.0, 10.3)
    assert len(ratios) == 3
    for r in ratios:
        assert len(r) >= 3
        assert all(0.9 <= v <= 1.25 for v in r.values()), r


@pytest.mark.slow
def test_traced_states_under_the_asymptotic_surface():
    """The trace grid's top cluster (first cell 1e-12, growth 1.15) has its coarse partner with
    both scaled as clustered_grid scales them (measured 1.006-1.026; ~70 s, a trace at n = 1281)."""
    case = _case("smooth", 16.0, 20.0, ["model.free_surface=asymptotic"])
    (r,) = _traced_ratios(case, 16.0, 20.0)
    assert len(r) == 4 and all(0.9 <= v <= 1.25 for v in r.values()), r


def _on_trace_grid(case, n):
    """A state on the trace grid, without the trace (~20 s under the asymptotic surface): the
    solve's solution re-converged on trace_grid(case, n) as the sweep does with its seeds."""
    sol = chutecli.solve(case, grid_points=n)
    family = ChuteFamily(sol.parameters, trace_grid(case, n), case.numerics.lock_smoothing)
    x = sweep_on_trace_grid(sol, family, case)
    assert x is not None
    # the sweep's helper returns the converged state only; the estimate does not read these two
    return solution_from_state(x, family.grid, sol.parameters, case_name=case.name, start="trace grid",
                               converged=True, residual_norm=float("nan"), iterations=0)


def test_a_state_on_the_asymptotic_trace_grid_is_estimated_on_its_family():
    """traced=True takes the coarse grid from the trace family; the solve family's coarse grid
    (top cell from T*(1)) would be a different discretisation. Truth: the solve at n = 1281."""
    case = _case("smooth", 16.0, 20.0, ["model.free_surface=asymptotic"])
    sol = _on_trace_grid(case, 161)
    est = discretisation_error(case, sol, traced=True)
    assert est.available, est.reason
    true = _true_errors(sol, chutecli.solve(case, grid_points=REFERENCE_N))
    for q in QUANTITIES:
        assert 0.9 <= est.errors[q] / true[q] <= 1.25, q
    other = discretisation_error(case, sol)  # as if it were a solve's solution
    assert other.errors != est.errors


def test_traced_picard_cases_still_get_an_estimate(smooth_case):
    """--all/--mdot trace with Newton whatever numerics.method, so the Picard short cut is not taken."""
    case = apply_overrides(smooth_case, ["numerics.method=picard"])
    sol = chutecli.solve(smooth_case, grid_points=41)
    assert discretisation_error(case, sol, 41, traced=True).available
    assert not discretisation_error(case, sol, 41).available


def test_the_coarse_trace_grid_is_of_the_same_family(smooth_case):
    """Every cell twice as large: the top cell and ln(growth ratio) exactly, the uniform part to
    the rounding of its cell count (0.3 % here), as in clustered_grid."""
    case = apply_overrides(smooth_case, ["model.free_surface=asymptotic"])
    fine, coarse = trace_grid(case, 161), trace_grid(case, 81, 2.0)
    hf, hc = np.diff(fine.Y), np.diff(coarse.Y)
    assert hc[0] == pytest.approx(2 * hf[0], rel=0.01)  # uniform part
    # cells of 1e-12 at Y ≈ 1 carry a round-off of ~1e-16/1e-12 in Y: compare them loosely,
    # and read the growth ratio off cells of ~1e-5
    assert hc[-1] == pytest.approx(2 * hf[-1], rel=1e-3) and hf[-1] == pytest.approx(TRACE_TOP_CELL, rel=1e-3)
    i, j = np.argmin(abs(np.log(hf / 1e-5))), np.argmin(abs(np.log(hc / 1e-5)))
    assert hf[i - 1] / hf[i] == pytest.approx(TRACE_CLUSTER_RATIO, rel=1e-8)
    assert hc[j - 1] / hc[j] == pytest.approx(TRACE_CLUSTER_RATIO**2, rel=1e-8)
    assert np.array_equal(trace_grid(smooth_case, 81, 2.0).Y, disc.Grid.uniform(81).Y)


# ---------------------------------------------------------------------------
# the default solve: m_T*, ṁ*, u*_slip extrapolated, within 1e-5 of the truth
# ---------------------------------------------------------------------------

#: The six flows of issue 15 (loose solutions), beyond POINTS.
ISSUE_15 = [("smooth", 16.0, 5.0, []), ("smooth", 16.0, 10.0, []), ("rough", 19.0, 5.0, []),
            ("rough", 19.0, 20.0, [])]  # smooth 16° H/d 20 and rough 19° H/d 10 are in POINTS
TRUTH_GRIDS = (641, 1281, 2561)
NAMES = ("holdup", "flow_rate", "slip_velocity")


def _truth(sol):
    """Richardson from 1281 and 2561 points on the family of ``sol``'s grid (clustered on its T*(1)
    under the asymptotic surface), after an order check on 641/1281/2561."""
    prm = sol.parameters
    x, grid = sol.state, disc.Grid(sol.Y)
    values = []
    for n in TRUTH_GRIDS:
        target = grids.solve_grid(prm, n, float(sol.T_star[-1]))
        if target != grid:
            result = DiscreteProblem(prm, target, NewtonOptions()).solve(interpolate_state(x, grid, target, prm))
            assert result.converged, (n, result.message)
            x, grid = result.x, target
        s = solution_from_state(x, grid, prm, case_name="", start="", converged=True, residual_norm=0.0,
                                iterations=0)
        values.append(np.array([getattr(s, k) for k in NAMES]))
    q641, q1281, q2561 = values
    order = np.log2(np.abs((q641 - q1281) / (q1281 - q2561)))
    assert np.all(np.abs(order - 2.0) < 0.05), order  # asymptotic range: the extrapolation is valid
    return grids.richardson(q2561, q1281)


def _check_default(point):
    case = _case(*point, richardson=True)
    sol = chutecli.solve(case)
    # uniform 161/321/641, or those uniform parts with the top cluster (asymptotic surface)
    assert sol.grid_points == sol.richardson["grid_points"][-1]
    assert point[3] or sol.richardson["grid_points"] == [161, 321, 641]
    truth = _truth(sol)
    got = np.array([getattr(sol, k) for k in NAMES])
    err = np.abs(got / truth - 1.0)
    assert np.all(err < 1e-5), dict(zip(NAMES, err))
    # the carried estimate is an upper estimate, not wildly so (measured 1.1-20x the true error, where that
    # is above 1e-9: below, the truth's own error ~1e-9 dominates the comparison)
    est = np.abs([sol.richardson["estimated_error"][k] for k in NAMES])
    big = err > 1e-8
    assert np.all(est[big] > 0.9 * err[big]), (est, err)
    assert np.all(est < 1e-4)
    return err


def test_the_default_solve_is_within_1e_5_of_the_truth():
    """Fast check on one flow: smooth 16°, H/d 20 (the built-in default case)."""
    _check_default(("smooth", 16.0, 20.0, []))


@pytest.mark.slow
@pytest.mark.parametrize("point", POINTS + ISSUE_15,
                         ids=[f"{b}-{t:g}deg-hd{h:g}{'-asymptotic' if o else ''}" for b, t, h, o in POINTS + ISSUE_15])
def test_every_default_solve_is_within_1e_5_of_the_truth(point):
    """Thick blocks (smooth 16° H/d 60: the 161-point ṁ* is 1.9 % off), the asymptotic surface's
    clustered grids, and the flows of issue 15."""
    _check_default(point)


def test_the_profiles_are_the_finest_grid_and_say_so():
    """Profiles of a default solve are the 641-point solution's; the three extrapolated numbers
    are distinguishable from that grid's own, which are recorded next to them."""
    case = _case("smooth", 16.0, 20.0, [], richardson=True)
    sol = chutecli.solve(case)
    plain = replace(sol, richardson=None)
    assert sol.richardson["on_profile_grid"] == {k: getattr(plain, k) for k in NAMES}
    assert sol.flow_rate != plain.flow_rate
    assert "641" in sol.grid_note and "Richardson" in sol.grid_note
    est = discretisation_error(case, sol)
    assert est.extrapolated and (est.grid_points, est.coarse_grid_points) == (641, 321)
    assert "extrapolation" in est.meaning


def test_richardson_false_is_the_n_point_solve():
    case = _case("smooth", 16.0, 20.0, [])
    sol = chutecli.solve(case)
    assert sol.richardson is None and sol.grid_points == 161
    default = chutecli.solve(_case("smooth", 16.0, 20.0, [], richardson=True))
    # the 641-point solution refined from it: its own ṁ* is 16 times closer to the extrapolation
    assert abs(default.richardson["on_profile_grid"]["flow_rate"] - default.flow_rate) == pytest.approx(
        abs(sol.flow_rate - default.flow_rate) / 16, rel=0.05)


def test_a_warm_start_is_extrapolated_too():
    case = _case("smooth", 16.0, 20.0, [], richardson=True)
    cold = chutecli.solve(case)
    warm = chutecli.solve(case, initial=cold)
    assert warm.start == "warm" and warm.richardson is not None
    assert warm.flow_rate == pytest.approx(cold.flow_rate, rel=1e-9)
