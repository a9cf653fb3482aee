"""The RK4 scan on numba's thread pool (compiled/scan.py: rk4_scan_threads).

The threaded kernel runs the serial kernel's per-trajectory code on a
different order of trajectories, so every result must be the serial one bit
for bit: mismatch, paths, NaN pattern, with and without kept paths, for
batched depths and for scan sizes that do not fill the last block.
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
import pytest

from chutecli.numerics import compiled, shooting
from kernel_support import kernels, needs_numba

pytestmark = needs_numba

LNT = np.linspace(-60.0, 12.0, 145)


@contextmanager
def scan_threads(n):
    old = compiled.set_scan_threads(n)
    try:
        yield
    finally:
        compiled.set_scan_threads(old)


@pytest.fixture
def threaded_calls(monkeypatch):
    """Counts the calls of the threaded kernel (so a test knows it ran, not the serial fallback)."""
    from chutecli.numerics.compiled import scan

    calls = []
    kernel = scan.rk4_scan_threads

    def counted(*args):
        calls.append(args[0].shape[1])
        return kernel(*args)

    monkeypatch.setattr(scan, "rk4_scan_threads", counted)
    return calls


def _serial_and_threaded(fn):
    with kernels(True):
        with scan_threads(1):
            ref = fn()
        with scan_threads(2):
            new = fn()
    return ref, new


def _assert_identical(ref, new):
    for a, b in zip(ref, new, strict=True):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a))  # NaN == NaN here


@pytest.mark.parametrize("theta, hd, free_surface, smoothing", [
    (16.0, 20.0, "force-balance", 0.0),
    (22.0, 20.0, "force-balance", 0.0),   # trajectories that leave the range (NaN from a step on)
    (17.0, 30.0, "force-balance", 1e-3),
    (16.0, 20.0, "asymptotic", 0.0),      # graded steps
])
@pytest.mark.parametrize("M", [145, 17, 16])
def test_threaded_scan_is_the_serial_scan(smooth_case, threaded_calls, theta, hd, free_surface, smoothing, M):
    prm = replace(smooth_case.flow_parameters(theta, hd), free_surface=free_surface)
    lnT = np.linspace(-60.0, 12.0, M)
    ref, new = _serial_and_threaded(lambda: shooting.scan(prm, lnT, smoothing=smoothing, return_paths=True))
    _assert_identical(ref, new)
    ref_m, new_m = _serial_and_threaded(lambda: shooting.scan(prm, lnT, smoothing=smoothing))
    np.testing.assert_array_equal(new_m, ref_m)
    np.testing.assert_array_equal(new_m, new[0])
    assert threaded_calls == [M, M]
    if theta == 22.0:
        assert np.isnan(new_m).any() and np.isfinite(new_m).any()


def test_threaded_batched_scan_is_the_serial_scan(smooth_case, threaded_calls):
    """One batch with a depth per trajectory (the sweep's seed scan), and the refined scans from it."""
    prm = smooth_case.flow_parameters()
    depths = np.array([1.0, 6.0, 30.0])
    batch = replace(prm, A=np.repeat(depths, LNT.size))
    ref, new = _serial_and_threaded(lambda: shooting.scan(batch, np.tile(LNT, depths.size), return_paths=True))
    _assert_identical(ref, new)
    ref, new = _serial_and_threaded(lambda: shooting.refined_scan_depths(prm, depths, LNT))
    for (g0, m0, p0), (g1, m1, p1) in zip(ref, new, strict=True):
        np.testing.assert_array_equal(g1, g0)
        np.testing.assert_array_equal(m1, m0)
        assert p1.keys() == p0.keys()
        for k in p0:
            np.testing.assert_array_equal(p1[k], p0[k])
    assert threaded_calls and max(threaded_calls) == depths.size * LNT.size


def test_small_scans_stay_serial(smooth_case, threaded_calls):
    """Fewer than two blocks of trajectories are not worth a launch of the pool."""
    prm = smooth_case.flow_parameters()
    with kernels(True), scan_threads(2):
        shooting.scan(prm, np.linspace(-5.0, 5.0, 15))
    assert threaded_calls == []


@pytest.mark.parametrize("M, threads", [(145, 2), (16, 2), (17, 2), (1450, 3), (64, 4)])
def test_thread_order_deals_whole_blocks_evenly(M, threads):
    from chutecli.numerics.compiled.scan import BLOCK, thread_order

    order = thread_order(M, threads)
    assert order.dtype == np.int64
    np.testing.assert_array_equal(np.sort(order), np.arange(M))
    # numba gives thread t the k's of its contiguous share; the shares' trajectories are the
    # blocks b with b % threads == t, so no two threads write into the same block (cache line).
    shares = np.array_split(order, threads)
    blocks = [set(s // BLOCK) for s in shares]
    for i in range(threads):
        for j in range(i + 1, threads):
            assert len(blocks[i] & blocks[j]) <= 1  # only the split point may cut a block
    sizes = [s.size for s in shares]
    assert max(sizes) - min(sizes) <= 1


def test_scans_from_several_threads_at_once(smooth_case):
    """numba's workqueue pool aborts the process on concurrent launches: the kernel wrapper lets
    one thread use the pool and the others the serial kernel.  All results equal the serial scan."""
    prm = smooth_case.flow_parameters()
    with kernels(True):
        with scan_threads(1):
            ref = shooting.scan(prm, LNT, return_paths=True)
        results, errors = [], []

        def work():
            try:
                for _ in range(3):
                    results.append(shooting.scan(prm, LNT, return_paths=True))
            except Exception as exc:  # noqa: BLE001  (reported below)
                errors.append(exc)

        with scan_threads(2):
            threads = [threading.Thread(target=work) for _ in range(4)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
    assert not errors
    assert len(results) == 12
    for r in results:
        _assert_identical(ref, r)


@pytest.mark.skipif("NUMBA_THREADING_LAYER" in os.environ, reason="the user chose numba's threading layer")
def test_numbas_pool_is_fork_safe():
    """The layer numba starts when the scan first asks for threads is never GNU OpenMP, which a
    forked child cannot use (the package forks its --jobs workers)."""
    import numba

    with kernels(True), scan_threads(None):
        assert compiled.scan_threads() >= 1
    assert numba.threading_layer() in ("tbb", "workqueue")


def test_fixed_thread_count_wins_over_numbas():
    with scan_threads(1):
        assert compiled.scan_threads() == 1
    with scan_threads(3):
        assert compiled.scan_threads() == 3
    with scan_threads(0):
        assert compiled.scan_threads() == 1
