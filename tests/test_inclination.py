"""chutecli/analysis/inclination.py: the states of the traced curves at one depth or one feed.

Checked against independent evaluations: the scan's own solutions on the
same grid, and the functionals of each located state recomputed from its
profile.  (Moved from tests/test_tracing.py with the functions.)
"""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.analysis import inclination

N = 41
HD = (5.0, 15.0)


@pytest.fixture(scope="module")
def at_depth(smooth_case):
    """Smooth 16°, H/d = 10, traced over H/d 5–15 on N = 41."""
    return inclination.states_at_depth(smooth_case, 16.0, 10.0, HD, N)


def test_states_at_a_depth_include_every_state_the_scan_finds(smooth_case, at_depth):
    """The located states solve the traced equations at H/d = 10, are distinct, and include each state the
    surface-temperature scan converges on the same (uniform) grid — the same discrete equations, so the
    same numbers to the solver's tolerance."""
    assert at_depth
    for st in at_depth:
        assert st.solution.H_over_d == pytest.approx(10.0, rel=1e-12)
        assert st.solution.residual_norm <= smooth_case.numerics.tolerance
    q = sorted(st.solution.flow_rate for st in at_depth)
    assert min(np.diff(q), default=1.0) > 1e-6 * q[-1]
    scanned = chutecli.find_solutions(smooth_case, theta_deg=16.0, H_over_d=10.0, grid_points=N)
    for s in scanned:
        assert min(abs(s.flow_rate - v) for v in q) <= 1e-7 * s.flow_rate, (s.flow_rate, q)


def test_states_at_a_feed_carry_that_feed(smooth_case, at_depth):
    """Each state located at the feed ṁ* of a state found at H/d = 10 carries that ṁ* (recomputed from its
    profile by the Solution), and one of them is that state, at H/d = 10."""
    target = at_depth[0].solution.flow_rate
    states = inclination.states_at_feed(smooth_case, 16.0, target, HD, N)
    assert states
    for st in states:
        assert st.solution.flow_rate == pytest.approx(target, rel=1e-8)
        assert HD[0] * (1 - 1e-9) <= st.solution.H_over_d <= HD[1] * (1 + 1e-9)
    assert any(abs(st.solution.H_over_d - 10.0) < 1e-6 for st in states)
    assert [st.solution.H_over_d for st in states] == sorted(st.solution.H_over_d for st in states)
