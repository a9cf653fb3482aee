"""The compiled RK4 surface scan (chutecli/numerics/compiled/scan.py) against the numpy path.

``shooting.scan`` runs the numba kernel when ``compiled.enabled()`` and the
vectorised numpy loop otherwise; both must give the same mismatch (to
round-off; in practice bit for bit), the same NaN pattern (trajectories that
leave the physical range), the same paths and hence the same brackets.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from chutecli.numerics import compiled, shooting

pytestmark = pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba not installed")

#: A coarse scan keeps the numpy reference fast; it still crosses every regime
#: (frozen NaN gaps, locked and dilute tops, several roots).
LNT = np.linspace(-60.0, 12.0, 41)


def _both(fn):
    """fn() with the kernels off (numpy) and on; the old setting restored."""
    old = compiled.set_enabled(False)
    try:
        ref = fn()
        compiled.set_enabled(True)
        assert compiled.enabled()
        new = fn()
    finally:
        compiled.set_enabled(old)
    return ref, new


def _assert_same(ref, new, rtol=1e-10):
    ref, new = np.asarray(ref), np.asarray(new)
    assert ref.shape == new.shape
    np.testing.assert_array_equal(np.isnan(new), np.isnan(ref))
    np.testing.assert_allclose(new, ref, rtol=rtol, atol=0.0, equal_nan=True)


CASES = [
    # (case, theta [deg], H/d, changes to FlowParameters, lock smoothing)
    ("smooth", 16.0, 20.0, {}, 0.0),
    ("smooth", 15.0, 5.0, {"include_f4": True}, 0.0),
    ("smooth", 17.0, 30.0, {}, 1e-3),
    ("rough", 19.0, 60.0, {}, 0.0),                   # seven brackets
    ("rough", 22.0, 60.0, {"kinetic_pressure": False, "include_f4": True}, 0.0),
    ("rough", 19.0, 2.0, {"kinetic_pressure": False}, 1e-3),
    ("smooth", 16.0, 20.0, {"free_surface": "asymptotic"}, 0.0),
    ("rough", 19.0, 60.0, {"free_surface": "asymptotic", "include_f4": True}, 1e-3),
]


def _params(request, which, theta, hd, changes):
    case = request.getfixturevalue(f"{which}_case")
    return replace(case.flow_parameters(theta, hd), **changes)


@pytest.mark.parametrize("which, theta, hd, changes, smoothing", CASES,
                         ids=[f"{c[0]}-{c[1]:g}deg-hd{c[2]:g}-{'-'.join(f'{k}={v}' for k, v in c[3].items()) or 'default'}"
                              f"-eps{c[4]:g}" for c in CASES])
def test_scan_kernel_matches_numpy(request, which, theta, hd, changes, smoothing):
    prm = _params(request, which, theta, hd, changes)
    (m_ref, p_ref), (m_new, p_new) = _both(
        lambda: shooting.scan(prm, LNT, smoothing=smoothing, return_paths=True))
    _assert_same(m_ref, m_new)
    _assert_same(p_ref, p_new)
    assert p_new.shape == (shooting.scan_heights(prm).size, 4, LNT.size)
    assert shooting.bracket_roots(LNT, m_new) == shooting.bracket_roots(LNT, m_ref)
    # Without paths the kernel gives the same mismatch.
    compiled_old = compiled.set_enabled(True)
    try:
        np.testing.assert_array_equal(shooting.scan(prm, LNT, smoothing=smoothing), m_new)
    finally:
        compiled.set_enabled(compiled_old)


def test_asymptotic_heights_are_graded(smooth_case):
    """The asymptotic case above really runs the kernel on non-uniform steps."""
    steps = -np.diff(shooting.scan_heights(replace(smooth_case.flow_parameters(), free_surface="asymptotic")))
    assert steps[0] == pytest.approx(shooting.FIRST_STEP) and steps.max() / steps.min() > 1e10


def test_batched_depths_match_numpy(smooth_case):
    """One batch with A per trajectory, as refined_scan_depths makes it, then the refined scans."""
    prm = smooth_case.flow_parameters()
    depths = np.array([1.0, 6.0, 30.0])
    batch = replace(prm, A=np.repeat(depths, LNT.size))
    lnT = np.tile(LNT, depths.size)
    (m_ref, p_ref), (m_new, p_new) = _both(lambda: shooting.scan(batch, lnT, return_paths=True))
    _assert_same(m_ref, m_new)
    _assert_same(p_ref, p_new)
    # Each depth's slice of the batch is that depth's own scan.
    compiled_old = compiled.set_enabled(True)
    try:
        for i, A in enumerate(depths):
            sl = slice(i * LNT.size, (i + 1) * LNT.size)
            np.testing.assert_array_equal(shooting.scan(prm.with_depth(A), LNT), m_new[sl])
    finally:
        compiled.set_enabled(compiled_old)

    ref, new = _both(lambda: shooting.refined_scan_depths(prm, depths, LNT))
    for (g_ref, mm_ref, pp_ref), (g_new, mm_new, pp_new) in zip(ref, new, strict=True):
        np.testing.assert_array_equal(g_new, g_ref)
        _assert_same(mm_ref, mm_new)
        assert pp_new.keys() == pp_ref.keys()
        for i in pp_ref:
            _assert_same(pp_ref[i], pp_new[i])
        assert shooting.bracket_roots(g_new, mm_new) == shooting.bracket_roots(g_ref, mm_ref)


@pytest.mark.parametrize("kernels,paths_bytes_max", [(True, 0), (True, 2**40), (False, 0)],
                         ids=["kernels-integrate-again", "kernels-keep-paths", "numpy"])
def test_bracket_columns_are_the_batch_paths(smooth_case, kernels, paths_bytes_max, monkeypatch):
    """The paths refined_scan_depths keeps (only those next to a sign change) are bitwise the ones a
    batched scan keeping every path gives: with the kernels they are integrated again from the
    batch's own surface states (each trajectory is independent of the others), without them they
    are taken from the one pass.  (Which of the two a compiled scan does depends on its size,
    shooting.PATHS_BYTES_MAX: both are run here.)"""
    monkeypatch.setattr(shooting, "PATHS_BYTES_MAX", paths_bytes_max)
    prm = smooth_case.flow_parameters()
    depths = np.array([1.0, 6.0, 30.0])
    batch = replace(prm, A=np.repeat(depths, LNT.size))
    old = compiled.set_enabled(kernels)
    try:
        m_all, p_all = shooting.scan(batch, np.tile(LNT, depths.size), return_paths=True)
        scans = shooting.refined_scan_depths(prm, depths, LNT, levels=0, crowded=False)
    finally:
        compiled.set_enabled(old)
    n_brackets = 0
    for i, (g, mm, cols) in enumerate(scans):
        sl = slice(i * LNT.size, (i + 1) * LNT.size)
        np.testing.assert_array_equal(mm, m_all[sl])
        pairs = shooting.bracket_roots(g, mm)
        assert sorted(cols) == sorted({k for pair in pairs for k in pair})
        for k, path in cols.items():
            np.testing.assert_array_equal(path, p_all[:, :, sl][:, :, k])
        n_brackets += len(pairs)
    assert n_brackets > 0


def test_scalar_surface_temperature(smooth_case):
    """A 0-d ln T*(1) comes back 0-d, as from the numpy path."""
    prm = smooth_case.flow_parameters()
    (m_ref, p_ref), (m_new, p_new) = _both(lambda: shooting.scan(prm, -3.0, n_steps=50, return_paths=True))
    assert np.shape(m_new) == np.shape(m_ref) == ()
    assert p_new.shape == p_ref.shape == (51, 4)
    _assert_same(m_ref, m_new)
    _assert_same(p_ref, p_new)


@pytest.mark.parametrize("free_surface", ["force-balance", "asymptotic"])
def test_bad_trajectories_stay_nan(smooth_case, free_surface):
    """Once a trajectory leaves the physical range every later state is NaN."""
    prm = replace(smooth_case.flow_parameters(22.0, 20.0), free_surface=free_surface)
    compiled_old = compiled.set_enabled(True)
    try:
        m, paths = shooting.scan(prm, LNT, return_paths=True)
    finally:
        compiled.set_enabled(compiled_old)
    bad = np.isnan(paths).any(axis=1)                    # (steps + 1, M)
    assert bad.any() and np.isnan(m[bad[-1]]).all()
    assert (np.isnan(paths).all(axis=1) == bad).all()     # all four components at once
    assert (np.diff(bad.astype(int), axis=0) >= 0).all()  # never recovers
