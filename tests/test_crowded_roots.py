"""Cold starts where the roots of the surface-temperature scan crowd together (issue 14).

Under a thick locked block the surface layer hardly feels the base, so states
with different blocks have surface temperatures that differ by amounts
shrinking exponentially with the block: rough 19°, H/d = 60.  The scan
refines towards the edge of the region with no trajectory and around bends of
ln|mismatch| (numerics/shooting.py); these tests check what that separates
against independent evaluations (single shots of the same integrator, a much
finer uniform scan), and that the kernels and the numpy path refine alike.
"""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.case import apply_overrides, load_case
from chutecli.numerics import compiled, shooting
from conftest import CASES

LNT = np.linspace(*shooting.LN_T_TOP_RANGE, 145)


def _prm(overrides=(), theta=19.0, hd=60.0):
    return apply_overrides(load_case(CASES / "jnj1990-rough.toml"), list(overrides)).flow_parameters(theta, hd)


def _roots(grid, mismatch):
    """Secant estimates of the roots bracketed by a scan."""
    out = []
    for i, j in shooting.bracket_roots(grid, mismatch):
        w = mismatch[i] / (mismatch[i] - mismatch[j])
        out.append((1 - w) * grid[i] + w * grid[j])
    return np.array(out)


def test_edge_scan_separates_roots_crowding_at_an_edge():
    """Rough 19°, H/d = 60, full theory: the uniform scan brackets no root near
    ln T*(1) ≈ −0.24 (the mismatch runs from negative into a region with no
    trajectory); the refined scan brackets several there, some closer together
    than 1e-6.  Each bracket is confirmed by two independent single shots
    (the same RK4 integrator, one trajectory each) of opposite sign."""
    prm = _prm()
    plain = _roots(*shooting.refined_scan(prm, LNT, crowded=False)[:2])
    grid, mismatch, _ = shooting.refined_scan(prm, LNT)
    roots = _roots(grid, mismatch)
    near = np.sort(roots[np.abs(roots + 0.24) < 0.01])
    assert not np.any(np.abs(plain + 0.24) < 0.01)
    assert near.size >= 3
    assert np.min(np.diff(near)) < 1e-6
    for i, j in shooting.bracket_roots(grid, mismatch):
        if abs(grid[i] + 0.24) < 0.01:
            one = [float(shooting.scan(prm, np.array([grid[k]]))[0]) for k in (i, j)]
            assert one[0] * one[1] < 0


def test_bend_scan_finds_a_hidden_pair():
    """Rough 19°, p_k = 0, H/d = 60: two roots 3.7e-3 apart lie between two
    points of the uniform scan (spacing 0.5) with mismatches of one sign.  The
    bend refinement brackets them; a uniform scan 100 times finer, an
    independent evaluation, finds the same roots in that interval."""
    prm = _prm(["model.kinetic_pressure=false"])
    plain = _roots(*shooting.refined_scan(prm, LNT, crowded=False)[:2])
    grid, mismatch, _ = shooting.refined_scan(prm, LNT)
    lo, hi = -1.0, -0.5
    assert not np.any((plain > lo) & (plain < hi))
    fine = np.linspace(lo, hi, 5001)
    want = _roots(fine, shooting.scan(prm, fine))
    assert want.size == 2
    brackets = [(grid[i], grid[j]) for i, j in shooting.bracket_roots(grid, mismatch) if lo <= grid[i] and grid[j] <= hi]
    assert len(brackets) == 2
    for (a, b), r in zip(brackets, want):  # one root in each bracket, up to the fine scan's spacing
        assert a - 1e-4 <= r <= b + 1e-4, (a, b, r)


@pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("overrides", [
    # edges: the numpy path locates them in ~10 rounds of 400 vectorised steps (20 s)
    pytest.param((), marks=pytest.mark.slow),
    ("model.kinetic_pressure=false",),  # bends
], ids=["full", "p_k=0"])
def test_crowded_refinement_is_the_same_with_the_kernels(overrides):
    """The refinement decisions (edges, bends) follow the mismatch, which the
    kernel and the numpy path give alike: the same refined grid, bit for bit,
    and the same brackets."""
    prm = _prm(overrides)
    old = compiled.set_enabled(False)
    try:
        g_ref, m_ref, p_ref = shooting.refined_scan(prm, LNT)
        compiled.set_enabled(True)
        g_new, m_new, p_new = shooting.refined_scan(prm, LNT)
    finally:
        compiled.set_enabled(old)
    np.testing.assert_array_equal(g_new, g_ref)
    np.testing.assert_array_equal(np.isnan(m_new), np.isnan(m_ref))
    # Not the values to 1e-10 as in test_compiled_scan: next to an edge a
    # trajectory amplifies the round-off difference of the two paths by up to
    # ~1/EDGE_TOL (observed: 3e-3 relative in a mismatch of 1e250).  Where the
    # scan refines and what it brackets depend only on the signs, NaNs and
    # sizes of the mismatch, and those agree.
    np.testing.assert_array_equal(np.sign(m_new), np.sign(m_ref))
    assert shooting.bracket_roots(g_new, m_new) == shooting.bracket_roots(g_ref, m_ref)
    assert sorted(p_new) == sorted(p_ref)


def test_refine_root_lands_on_a_root_of_the_adaptive_shot_inside_its_bracket():
    """shooting.refine_root (what chutecli.solve and the benchmark fall back on when Newton fails from a
    scan profile): Brent on the adaptive shot's mismatch within ±local_spacing of a scan estimate.  The
    independent check is the shot itself: its mismatch vanishes there, and it changes sign across it."""
    prm = _prm(theta=19.0, hd=10.0)
    grid, mismatch, _ = shooting.refined_scan(prm, LNT)
    estimates = _roots(grid, mismatch)
    assert estimates.size >= 1
    s = float(estimates[0])
    step = shooting.local_spacing(grid, s)
    assert step == pytest.approx(np.diff(grid)[np.clip(np.searchsorted(grid, s), 1, grid.size - 1) - 1])
    shot = shooting.refine_root(prm, s, step)
    assert shot is not None and abs(shot.ln_T_top - s) <= step
    scale = np.max(np.abs(mismatch[np.isfinite(mismatch)]))
    assert abs(shot.mismatch) < 1e-6 * scale
    below, above = (shooting.shoot(prm, shot.ln_T_top + d) for d in (-1e-6, 1e-6))
    assert below.mismatch * above.mismatch < 0
    # No sign change in a bracket far from every root: no answer rather than a wrong one.
    far = float(grid[np.argmax(np.abs(np.where(np.isfinite(mismatch), mismatch, 0.0)))])
    assert shooting.refine_root(prm, far, 1e-9) is None
