"""The RK4 scan on numba's thread pool (compiled/scan.py: rk4_scan_threads).

The threaded kernel runs the serial kernel's per-trajectory code on a
different order of trajectories, so every result must be the serial one bit
for bit: mismatch, paths, NaN pattern, with and without kept paths, for
batched depths and for scan sizes that do not fill the last block.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
from dataclasses import replace

import numpy as np
import pytest

from chutecli.numerics import compiled, shooting
from kernel_support import kernels, needs_numba, scan_threads

pytestmark = needs_numba

LNT = np.linspace(-60.0, 12.0, 145)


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
@pytest.mark.parametrize("M", [145, 33, 32])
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
    from chutecli.numerics.compiled.scan import BLOCK

    prm = smooth_case.flow_parameters()
    with kernels(True), scan_threads(2):
        shooting.scan(prm, np.linspace(-5.0, 5.0, 2 * BLOCK - 1))
    assert threaded_calls == []


def test_no_threads_without_the_kernels():
    with kernels(False), scan_threads(None):
        assert compiled.scan_threads() == 1


@pytest.mark.parametrize("M, threads", [(145, 2), (32, 2), (33, 2), (1450, 3), (128, 4), (40, 8)])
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


def test_scans_from_several_threads_at_once(smooth_case, threaded_calls, monkeypatch):
    """numba's workqueue pool aborts the process on concurrent launches: the kernel wrapper lets
    one thread use the pool and the others the serial kernel.  All results equal the serial scan."""
    from chutecli.numerics.compiled import scan

    prm = smooth_case.flow_parameters()
    with kernels(True):
        with scan_threads(1):
            ref = shooting.scan(prm, LNT, return_paths=True)
        serial_calls = []
        serial = scan.rk4_scan
        started = threading.Barrier(4)

        def counted(*args):
            serial_calls.append(args[0].shape[1])
            return serial(*args)

        monkeypatch.setattr(scan, "rk4_scan", counted)
        results, errors = [], []

        def work():
            try:
                started.wait()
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
    # every scan ran one of the two kernels (which one depends on timing)
    assert len(threaded_calls) + len(serial_calls) == 12 and threaded_calls


def _run_python(code, **env):
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         env={**os.environ, "CHUTECLI_KERNELS": "numba", **env}, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork")
@pytest.mark.parametrize("layer", [None, "omp", "workqueue"])
def test_a_forked_child_scans_on_one_thread(layer):
    """After the parent ran threaded scans, a child made by os.fork (as multiprocessing's "fork"
    pools do) must not use numba's pool: GNU OpenMP kills such a child.  It scans serially and
    gets the parent's answer."""
    code = """
        import os
        import chutecli
        from chutecli.numerics import compiled
        case = chutecli.default_case()
        ref = chutecli.solve(case).flow_rate
        pid = os.fork()
        if pid == 0:
            ok = compiled.scan_threads() == 1 and chutecli.solve(case).flow_rate == ref
            os._exit(0 if ok else 3)
        _, status = os.waitpid(pid, 0)
        print("child", os.waitstatus_to_exitcode(status))
    """
    env = {} if layer is None else {"NUMBA_THREADING_LAYER": layer}
    out = _run_python(code, **env)
    assert out.stdout.split()[-2:] == ["child", "0"], out.stdout + out.stderr


def test_the_pool_gets_at_most_the_scans_threads():
    """set_scan_threads(2) with numba's pool at 4 threads: the scan runs on 2, and the caller's
    own thread count is restored after it."""
    code = """
        import numba, numpy as np
        from chutecli.case import default_case
        from chutecli.numerics import compiled, shooting
        from chutecli.numerics.compiled import scan
        seen, kernel = [], scan.rk4_scan_threads
        def spy(*a):
            seen.append(numba.get_num_threads())
            return kernel(*a)
        scan.rk4_scan_threads = spy
        compiled.set_scan_threads(2)
        shooting.scan(default_case().flow_parameters(), np.linspace(-60, 12, 145))
        print(seen, numba.get_num_threads())
    """
    out = _run_python(code, NUMBA_NUM_THREADS="4")
    assert out.stdout.split("\n")[-2] == "[2] 4", out.stdout


def _tbb_missing():
    try:
        import tbb  # noqa: F401
    except ImportError:
        return True
    return False


@pytest.mark.skipif(not _tbb_missing(), reason="TBB is installed")
def test_a_threading_layer_that_does_not_load_leaves_the_scan_serial():
    code = """
        import warnings
        import chutecli
        from chutecli.numerics import compiled
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            q = chutecli.solve(chutecli.default_case()).flow_rate
        compiled.set_scan_threads(1)
        q1 = chutecli.solve(chutecli.default_case()).flow_rate
        print(q == q1, sum("thread pool is unavailable" in str(x.message) for x in w))
    """
    out = _run_python(code, NUMBA_THREADING_LAYER="tbb")
    assert out.stdout.split()[-2:] == ["True", "1"], out.stdout + out.stderr


def test_chutecli_scan_threads_keeps_numba_untouched():
    """CHUTECLI_SCAN_THREADS=1: serial scans, and numba's pool (a process-wide thing) never starts."""
    code = """
        import chutecli
        from numba.np.ufunc import parallel
        from chutecli.numerics import compiled
        chutecli.solve(chutecli.default_case())
        print(compiled.scan_threads(), parallel._is_initialized)
    """
    out = _run_python(code, CHUTECLI_SCAN_THREADS="1")
    assert out.stdout.split()[-2:] == ["1", "False"], out.stdout
    out = _run_python("import chutecli.numerics.compiled as c; print(c.scan_threads() >= 1)",
                      CHUTECLI_SCAN_THREADS="two")
    assert "CHUTECLI_SCAN_THREADS='two' is not a whole number" in out.stderr


def test_fixed_thread_count_wins_over_numbas():
    with scan_threads(1):
        assert compiled.scan_threads() == 1
    with scan_threads(3):
        assert compiled.scan_threads() == 3
    with scan_threads(0):
        assert compiled.scan_threads() == 1
