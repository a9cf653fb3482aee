"""chutecli/tracing.py: the helpers of the sweep engine (the states it locates at a depth or a feed are
tested in tests/test_inclination.py, with chutecli/analysis/inclination.py).

The engine itself (traced curves against the paper's findings, goldens, the
traced points solving the equations) is tested in tests/integration/test_sweep.py and
tests/test_completeness.py.  Here: the state distance, the crossing count
and the coverage gaps on synthetic curves with known answers.
"""

from __future__ import annotations

import numpy as np
import pytest

from chutecli import tracing
from chutecli.numerics import discretisation as disc
from chutecli.numerics.continuation import Point

def _state(u=0.0, lnT=0.0, G=0.0, Sigma=0.0, z=0.0, n=5):
    one = np.ones(n)
    return disc.join(u * one, lnT * one, G * one, Sigma * one, z * one)


def _curve(ps, x=None):
    """A Curve through p = ln(H/d) values ``ps`` (distinct states unless ``x`` is given)."""
    pts = [Point(x=_state(u=float(k)) if x is None else x, p=float(p), tangent_x=np.zeros(25), tangent_p=1.0,
                 s=float(k)) for k, p in enumerate(ps)]
    return tracing.Curve(points=pts, events=[], end_reasons=("test", "test"), seed_H_over_d=float(np.exp(ps[0])))


def test_state_distance_is_the_largest_relative_field_difference():
    """Field by field: |Δ| / (1 + largest |value| of that field in either state), so a difference of 0.1
    in Σ ≈ 40 (H/d-sized) counts 40 times less than the same difference in u*."""
    a = _state(u=1.0, lnT=-2.0, G=3.0, Sigma=40.0, z=1.0)
    assert tracing.state_distance(a, a) == 0.0
    du = _state(u=1.1, lnT=-2.0, G=3.0, Sigma=40.0, z=1.0)
    dS = _state(u=1.0, lnT=-2.0, G=3.0, Sigma=40.1, z=1.0)
    assert tracing.state_distance(a, du) == pytest.approx(0.1 / 2.1, rel=1e-12)
    assert tracing.state_distance(a, dS) == pytest.approx(0.1 / 41.1, rel=1e-12)
    assert tracing.state_distance(du, a) == tracing.state_distance(a, du)


def test_crossing_count_counts_each_crossing_of_a_depth():
    """p = 0, 0.5, 1.5, 1.2, 0.8, 2.0 crosses p = 1 three times (up, down past a fold, up again); a
    point within P_TOL of the level counts once, however often the same state appears there."""
    assert tracing.crossing_count(_curve([0.0, 0.5, 1.5, 1.2, 0.8, 2.0]), 1.0) == 3
    assert tracing.crossing_count(_curve([0.0, 0.5]), 1.0) == 0
    assert tracing.crossing_count(_curve([0.0, 1.0, 2.0]), 1.0) == 1  # a traced point at the level
    same = _state(u=0.3)
    assert tracing.crossing_count(_curve([1.0, 1.0], x=same), 1.0) == 1  # a seed on the boundary, start and end


def test_coverage_gaps_are_the_depths_no_curve_reaches():
    a, b = _curve(np.log([1.0, 3.0])), _curve(np.log([5.0, 10.0]))
    assert tracing.coverage_gaps([a, b], 1.0, 20.0) == [(pytest.approx(3.0), pytest.approx(5.0)),
                                                 (pytest.approx(10.0), 20.0)]
    c = _curve(np.log([2.0, 20.0]))
    assert tracing.coverage_gaps([a, c], 1.0, 20.0) == []
    assert tracing.coverage_gaps([], 1.0, 20.0) == [(1.0, 20.0)]
