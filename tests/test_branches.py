"""analysis/branches.py: branches, stability, jumps and hysteresis on hand-made curves with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.analysis.branches import (find_jumps, multiplicity_intervals, split_curve, stability_from_slopes)
from chutecli.numerics.continuation import Point


def _curve(m, q, extrema=()):
    """Points of a curve (hold-up m, flow rate q) parametrised by s = index; ``extrema`` marks fold indices."""
    m, q = np.asarray(m, float), np.asarray(q, float)
    dm, dq = np.gradient(m), np.gradient(q)
    pts = []
    for i in range(len(m)):
        kind = "event:flow_rate" if i in extrema else "regular"
        pts.append(Point(x=np.zeros(1), p=float(np.log(1.0 + m[i])), tangent_x=np.zeros(1), tangent_p=1.0,
                         s=float(i), values={"holdup": m[i], "flow_rate": q[i], "parameter": float(np.log(1 + m[i]))},
                         slopes={"holdup": dm[i], "flow_rate": dq[i], "parameter": 1.0}, kind=kind))
    return pts


def test_stability_is_the_sign_of_dmdot_dm():
    assert stability_from_slopes(1.0, 2.0) and stability_from_slopes(-1.0, -2.0)
    assert not stability_from_slopes(-1.0, 2.0)


def test_an_s_shaped_curve_has_three_branches_two_jumps_and_one_hysteresis_interval():
    # q = x³ − 3x + 10 with x = m − 2: a maximum at x = −1 (q = 12), a minimum at x = 1 (q = 8); the outer
    # branches run on past the feeds that the other extremum reaches, so that a feed 1 % beyond has a state
    m = np.linspace(-0.5, 4.5, 501)
    x = m - 2.0
    q = x ** 3 - 3 * x + 10.0
    i_max, i_min = int(np.argmin(np.abs(x + 1))), int(np.argmin(np.abs(x - 1)))
    branches = split_curve(_curve(m, q, extrema=(i_max, i_min)), 0)
    assert [b.stable for b in branches] == [True, False, True]
    # two stable states carry every feed between the minimum (8) and the maximum (12) of q
    (lo, hi, count), = multiplicity_intervals(branches)
    assert count == 2
    assert lo == pytest.approx(8.0, abs=1e-3) and hi == pytest.approx(12.0, abs=1e-3)
    jumps = {j.kind: j for j in find_jumps(branches, overshoot=0.01)}
    up, down = jumps["feed increase"], jumps["feed decrease"]
    # at the maximum q = 12 (x = −1) the feed lands on the other stable branch: x³ − 3x = 2 → x = 2
    assert up.mdot_star == pytest.approx(12.0, abs=1e-3)
    assert up.m_T_star_to == pytest.approx(4.0, abs=1e-2)
    # at the minimum q = 8 (x = 1): x³ − 3x = −2 → x = −2, i.e. m = 0
    assert down.mdot_star == pytest.approx(8.0, abs=1e-3)
    assert down.m_T_star_to == pytest.approx(0.0, abs=1e-2)
    # the front speed is the chord of the two states at a feed 1 % beyond: positive (down the chute)
    assert up.front_speed > 0 and down.front_speed > 0


def test_a_monotone_curve_is_one_stable_branch_without_jumps():
    m = np.linspace(1.0, 5.0, 50)
    branches = split_curve(_curve(m, m ** 1.5), 0)
    assert len(branches) == 1 and branches[0].stable
    assert find_jumps(branches) == [] and multiplicity_intervals(branches) == []
