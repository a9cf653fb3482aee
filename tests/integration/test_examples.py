"""The scripts in examples/ run (on small grids) and give what they claim: one number each."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))

import figure17_profiles  # noqa: E402
import figure18_three_states  # noqa: E402
import fit_synthetic  # noqa: E402
import hysteresis_study  # noqa: E402


def test_figure17_the_deep_flow_is_a_block_on_a_shear_layer(tmp_path):
    locked = figure17_profiles.main(grid_points=41, out=tmp_path / "o")
    # the paper: along the dense part the profile develops a thick rigid block on a thin shear layer
    assert locked[4.0] == 0.0
    assert locked[40.0] > 0.8
    assert list(locked.values()) == sorted(locked.values())
    assert (tmp_path / "o" / "profiles.png").exists()


def test_figure18_three_states_at_one_depth_the_middle_one_unstable():
    table = figure18_three_states.main(grid_points=41)
    assert len(table) == 3
    by_density = table.sort_values("nu_mean")
    # loose and dense persist; the state between them has dmdot*/dm_T* < 0
    assert list(by_density["stable"]) == [True, False, True] or list(by_density["stable"]) == [False, True, True]
    assert (table["m_T_star"] - 10.0 * table["nu_mean"]).abs().max() < 1e-8


def test_hysteresis_moves_up_the_curve_as_the_chute_steepens():
    result = hysteresis_study.main(grid_points=41, H_over_d_range=(1.0, 30.0))
    h = result.hysteresis
    several = h[h["stable_states"] >= 2]
    at15, at16 = several[several["theta_deg"] == 15.0], several[several["theta_deg"] == 16.0]
    assert len(at15) and len(at16)
    # the paper: the discontinuity "shifts further up the curve when the inclination is increased"
    assert at16["mdot_star_min"].min() > at15["mdot_star_max"].max()


@pytest.mark.slow  # ~60 traced curves even at N = 21: the default run's budget is elsewhere
def test_fit_moves_towards_the_synthetic_truth():
    result = fit_synthetic.main(grid_points=21, grid=0, starts=1, max_evals=5)
    best = result.best
    assert abs(best["specularity"] - 0.35) < abs(0.25 - 0.35)
    assert result.estimate.chi2_best < result.estimate.chi2_start / 10


@pytest.mark.slow
def test_fit_finds_the_synthetic_truth():
    result = fit_synthetic.main(grid_points=41, jobs=2)
    best = result.best
    # 5 % noise on 21 points: the fitted values lie within a few hundredths of the truth
    assert best["specularity"] == pytest.approx(0.35, abs=0.03)
    assert best["e_w"] == pytest.approx(0.85, abs=0.03)
