"""chutecli/api.py: argument checking, solve and find_solutions, as a user of the API sees them.

Argument errors: every bad argument is refused with the error class the
developer guide gives (ArgumentError a ValueError, ArgumentTypeError a
TypeError, CaseError for a value the case schema refuses), in one line that
names the function and the argument.  The checks of tests/test_reliability.py
(section 8: grid_points 0 / 41.7 / "41" / True, start "" / "middle", an unknown
scan key, θ = 95, initial = "warm", wrong types of θ and H/d) are not repeated.

Solutions: the states find_solutions returns are checked against independent
evaluations — the discrete residual evaluated by the numpy code
(``discretisation.residual``) and the sign changes of the shooting residual on
a uniform scan much finer than the solver's — and solve's ``start`` and
``initial`` against find_solutions and a cold solve.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import chutecli
from chutecli import (
    api,  # attributes looked up in each test: a function moved by a refactor fails only its tests
)
from chutecli.case import apply_overrides
from chutecli.errors import (
    ArgumentError,
    ArgumentTypeError,
    CaseError,
    ChuteError,
    SolverError,
)
from chutecli.numerics import discretisation as disc
from chutecli.numerics import shooting

N = 81


# --- argument checking ---------------------------------------------------------------------------------

BAD = [
    # (kwargs, error class, the start of the message after "<function>: ")
    ({"H_over_d": "x"}, ArgumentTypeError, "H_over_d: expected a number or None, got str 'x'"),
    ({"H_over_d": 0}, CaseError, "H_over_d: must be in (0, "),
    ({"H_over_d": -1.0}, CaseError, "H_over_d: must be in (0, "),
    ({"H_over_d": float("nan")}, CaseError, "H_over_d: expected a finite number"),
    ({"theta_deg": float("inf")}, CaseError, "theta_deg: expected a finite number"),
    ({"theta_deg": 0.0}, CaseError, "theta_deg: must be in (0, 90)"),
    ({"theta_deg": 1 + 2j}, ArgumentTypeError, "theta_deg: expected a number or None, got complex"),
    ({"grid_points": 20002}, ArgumentError, "grid_points: must be in [3, 20001], got 20002"),
    ({"grid_points": 2}, ArgumentError, "grid_points: must be in [3, 20001], got 2"),
    ({"grid_points": np.float64(41.0)}, ArgumentTypeError, "grid_points: expected an integer or None"),
    ({"scan": [1, 2]}, ArgumentTypeError, "scan: expected a dict, got list"),
    ({"scan": {3: 1}}, ArgumentError, "scan: unknown key(s) 3"),
    ({"scan": {"n_scan": 1}}, ArgumentError, "scan: n_scan: expected an integer in [2, 100000], got 1"),
    ({"scan": {"n_scan": True}}, ArgumentError, "scan: n_scan: expected an integer"),
    ({"scan": {"n_steps": 100_001}}, ArgumentError, "scan: n_steps: expected an integer in [2, 100000]"),
    ({"scan": {"lnT_range": (1.0,)}}, ArgumentError, "scan: lnT_range: expected (low, high), got (1.0,)"),
    ({"scan": {"lnT_range": "ab"}}, ArgumentError, "scan: lnT_range: expected (low, high)"),
    ({"scan": {"lnT_range": (2.0, 1.0)}}, ArgumentError, "scan: lnT_range: expected -100 <= low < high <= 100"),
    ({"scan": {"lnT_range": (-5.0, -5.0)}}, ArgumentError, "scan: lnT_range: expected -100 <= low < high"),
]
SOLVE_ONLY = [
    ({"start": "Loose"}, ArgumentError, "start: must be one of 'loose', 'dense' or None, got 'Loose'"),
    ({"start": 1}, ArgumentError, "start: must be one of"),
    ({"initial": {"Y": [0, 1]}}, ArgumentTypeError, "initial: expected a Solution or None, got dict"),
]


def _ids(cases):
    return [f"{next(iter(k))}={next(iter(k.values()))!r}" for k, _, _ in cases]


def _check_refusal(call, error, text, function):
    with pytest.raises(ChuteError) as info:
        call()
    exc = info.value
    assert type(exc) is error, f"{type(exc).__name__}: {exc}"
    assert isinstance(exc, TypeError if error is ArgumentTypeError else ValueError)
    message = str(exc)
    assert "\n" not in message
    assert message.startswith(f"{function}: {text}"), message


@pytest.mark.parametrize("kwargs, error, text", BAD + SOLVE_ONLY, ids=_ids(BAD + SOLVE_ONLY))
def test_checked_arguments_names_the_bad_argument(smooth_case, kwargs, error, text):
    _check_refusal(lambda: api.checked_arguments("solve", smooth_case, **kwargs), error, text, "solve")


@pytest.mark.parametrize("kwargs, error, text", BAD[:3] + BAD[7:9] + BAD[11:13], ids=_ids(BAD[:3] + BAD[7:9] + BAD[11:13]))
@pytest.mark.parametrize("function", ["solve", "find_solutions"])
def test_solve_and_find_solutions_refuse_as_checked_arguments_does(smooth_case, function, kwargs, error, text):
    """The public functions check first and name themselves (a bad argument never starts a scan)."""
    _check_refusal(lambda: getattr(chutecli, function)(smooth_case, **kwargs), error, text, function)


def test_a_float_scan_count_is_refused_naming_the_key(smooth_case):
    """A float for an integer count: grid_points gives an ArgumentTypeError, the scan counts an
    ArgumentError (today's behaviour; both are ChuteErrors naming the key)."""
    with pytest.raises((ArgumentError, ArgumentTypeError), match=r"^solve: scan: n_steps: expected an integer"):
        api.checked_arguments("solve", smooth_case, scan={"n_steps": 2.5})


def test_checked_arguments_returns_the_case_at_the_requested_flow(smooth_case):
    case = api.checked_arguments("solve", smooth_case, theta_deg=17, H_over_d=12.5, grid_points=41, start="dense",
                             scan={"n_scan": 50, "lnT_range": (-10, 5)})
    assert (case.flow.theta_deg, case.flow.H_over_d) == (17.0, 12.5)
    assert case.material == smooth_case.material and case.numerics == smooth_case.numerics
    assert api.checked_arguments("solve", smooth_case).flow == smooth_case.flow  # None keeps the case's flow


def test_model_options_are_the_case_model_section(smooth_case):
    case = apply_overrides(smooth_case, ["model.kinetic_pressure=false"])
    options = api.model_options(case)
    assert options["kinetic_pressure"] is False and options["f4"] is False
    assert options["free_surface"] == "force-balance"
    assert set(options) == set(case.to_dict()["model"]) - {"preset"}


@pytest.mark.parametrize("theta, says", [(12.0, "wall friction angle δ = 12.3°"), (16.0, None),
                                         (26.0, "tan θ = 0.488 exceeds sin φ = 0.477")])
def test_no_steady_state_hint_compares_with_the_friction_angles(smooth_case, theta, says):
    """Smooth base: δ = 12.3°, sin φ = sin 28.5° = 0.4772 (table 2), so θ ≤ 12.3° is held by wall friction
    and tan θ > 0.4772 (θ > 25.51°) cannot lock; in between there is nothing to say."""
    hint = api.no_steady_state_hint(smooth_case.flow_parameters(theta, 10.0))
    assert (hint == "") if says is None else (says in hint), hint
    assert math.degrees(math.atan(math.sin(math.radians(28.5)))) == pytest.approx(25.51, abs=0.01)


# --- solutions -----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def rough_states(rough_case):
    """Rough 19°, H/d = 10: three states at one depth (docs/model.md §9)."""
    return rough_case, chutecli.find_solutions(rough_case, theta_deg=19.0, H_over_d=10.0, grid_points=N)


def test_find_solutions_returns_distinct_converged_states(rough_states):
    case, sols = rough_states
    assert len(sols) >= 2
    means = [s.nu_mean for s in sols]
    assert means == sorted(means, reverse=True)
    lnT = sorted(s.ln_T_top for s in sols)
    assert min(np.diff(lnT)) > 1e-3, lnT
    for s in sols:
        assert s.converged and s.start == "scan" and s.grid_points == N
        assert (s.theta_deg, s.H_over_d) == (pytest.approx(19.0), 10.0)
        # the discrete equations, evaluated by the numpy residual (not the compiled Newton that solved them)
        r = disc.residual(s.state, disc.Grid(s.Y), s.parameters, case.numerics.lock_smoothing)
        assert np.max(np.abs(r)) <= case.numerics.tolerance


def test_find_solutions_finds_every_root_of_a_fine_uniform_scan(rough_states):
    """The shooting residual (3.5) changes sign once per state.  A uniform scan 40 times finer than the
    solver's 145 points, with no refinement, brackets the same number of roots, and each state's
    ln T*(1) lies within the discretisation error (N = 81) of one of them."""
    _, sols = rough_states
    prm = sols[0].parameters
    fine = np.linspace(*shooting.LN_T_TOP_RANGE, 40 * 145)
    m = shooting.scan(prm, fine)
    roots = np.array([0.5 * (fine[i] + fine[j]) for i, j in shooting.bracket_roots(fine, m)])
    assert len(roots) == len(sols), (roots, [s.ln_T_top for s in sols])
    for s in sols:
        assert np.min(np.abs(roots - s.ln_T_top)) < 0.05, (s.ln_T_top, roots)


def test_start_picks_the_loosest_or_densest_state(rough_states):
    case, sols = rough_states
    case = apply_overrides(case, ["numerics.richardson=false"])  # find_solutions' own grid, not extrapolated
    for start, want in (("loose", sols[-1]), ("dense", sols[0])):
        got = chutecli.solve(case, theta_deg=19.0, H_over_d=10.0, grid_points=N, start=start)
        assert got.start == start and got.n_solutions_found == len(sols)
        assert got.flow_rate == pytest.approx(want.flow_rate, rel=1e-9)
        assert got.ln_T_top == pytest.approx(want.ln_T_top, abs=1e-9)
    # no start: the case's numerics.start
    dense_case = case.replace(**{"numerics.start": "dense"})
    got = chutecli.solve(dense_case, theta_deg=19.0, H_over_d=10.0, grid_points=N)
    assert got.start == "dense" and got.flow_rate == pytest.approx(sols[0].flow_rate, rel=1e-9)


def test_a_warm_start_converges_to_the_cold_solution(smooth_case):
    """initial= carries a coarse solution to a finer grid without a scan: the same state as a cold
    solve on that grid (one smooth 16° state at H/d = 20), recorded as "warm"."""
    smooth_case = apply_overrides(smooth_case, ["numerics.richardson=false"])  # one grid, N points
    coarse = chutecli.solve(smooth_case, grid_points=41)
    warm = chutecli.solve(smooth_case, grid_points=N, initial=coarse)
    cold = chutecli.solve(smooth_case, grid_points=N)
    assert warm.start == "warm" and warm.n_solutions_found == 0 and warm.grid_points == N
    assert warm.flow_rate == pytest.approx(cold.flow_rate, rel=1e-8)
    assert warm.holdup == pytest.approx(cold.holdup, rel=1e-8)
    # from a neighbouring depth: the same state as a cold solve there
    near = chutecli.solve(smooth_case, H_over_d=20.5, grid_points=N, initial=cold)
    assert near.H_over_d == 20.5
    assert near.flow_rate == pytest.approx(chutecli.solve(smooth_case, H_over_d=20.5, grid_points=N).flow_rate,
                                           rel=1e-8)


def test_solve_records_the_case_and_its_model(smooth_case):
    sol = chutecli.solve(smooth_case, grid_points=41)
    assert sol.case_name == smooth_case.name and sol.model == api.model_options(smooth_case)
    assert (sol.theta_deg, sol.H_over_d) == (pytest.approx(smooth_case.flow.theta_deg), smooth_case.flow.H_over_d)


def test_no_state_is_a_solver_error_with_the_reason(smooth_case):
    """Smooth 12° is below δ = 12.3°: no root, a SolverError (a RuntimeError) that says why."""
    with pytest.raises(SolverError) as info:
        chutecli.solve(smooth_case, theta_deg=12.0, H_over_d=10.0, grid_points=41)
    assert isinstance(info.value, RuntimeError) and "wall friction angle" in str(info.value)
    assert chutecli.find_solutions(smooth_case, theta_deg=12.0, H_over_d=10.0, grid_points=41) == []


def test_find_solutions_at_depths_agrees_with_one_depth_at_a_time(rough_case):
    depths = [5.0, 10.0]
    batch = api.find_solutions_at_depths(rough_case, depths, theta_deg=19.0, grid_points=41)
    assert sorted(batch) == depths
    for A in depths:
        one = chutecli.find_solutions(rough_case, theta_deg=19.0, H_over_d=A, grid_points=41)
        assert [s.flow_rate for s in batch[A]] == pytest.approx([s.flow_rate for s in one], rel=1e-8)


def test_solve_does_not_change_the_case(smooth_case):
    before = replace(smooth_case)
    chutecli.solve(smooth_case, theta_deg=17.0, H_over_d=8.0, grid_points=41)
    assert smooth_case == before
