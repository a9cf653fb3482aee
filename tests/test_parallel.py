"""Worker processes (chutecli.parallel) and the sweep's CSV writer.

The point of both is the memory of a parallel sweep (issue 6): workers fork
from a server that has loaded everything once, and the coordinating process
writes its CSV files without pandas.  Memory itself is measured by
``benchmarks/run.py`` (section 5), not asserted here.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from chutecli.numerics import compiled
from chutecli.output.sweep_files import CURVE_COLUMNS, JUMP_COLUMNS, write_rows_csv
from chutecli.model.free_surface import FREE_SURFACES, FreeSurface, register
from chutecli.parallel import executor, process_pool, registered_conditions

needs_forkserver = pytest.mark.skipif(
    not (sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods()),
    reason="workers are forked from a fork server on Linux only (spawned elsewhere)")


def _report():
    """What a worker finds before it has done any work."""
    from chutecli.numerics.compiled import band, box, newton, scan

    kernels = (box.box, band.factor, band.solve, newton.newton_box, scan.rk4_scan, scan.shooting_rhs)
    from numba.np.ufunc import parallel as numba_parallel

    loaded = all(len(k.signatures) > 0 for k in kernels)
    return {"ppid": os.getppid(), "numba": "numba" in sys.modules, "kernels_loaded": loaded,
            "wanted": compiled.wanted(), "enabled": compiled.enabled(),
            "scan_threads": compiled.scan_threads(), "numba_pool": numba_parallel._is_initialized}


@needs_forkserver
def test_workers_start_with_the_kernels_loaded():
    """Forked from the preloaded server: numba imported and the kernels a sweep calls from
    Python compiled or loaded before the worker's first task, and not by the caller's own fork."""
    if not compiled.HAVE_NUMBA:
        pytest.skip("numba not installed")
    old = compiled.set_enabled(True)
    try:
        with process_pool(2) as pool:
            reports = [f.result() for f in [pool.submit(_report) for _ in range(2)]]
    finally:
        compiled.set_enabled(old)
    for r in reports:
        assert r["ppid"] != os.getpid()  # the fork server's child, not ours
        assert r["numba"] and r["kernels_loaded"]
        assert r["wanted"] and r["enabled"]
        # one process per core: each scans on one thread, and neither the server nor the worker
        # started numba's thread pool (a fork server running threads would fork unsafely)
        assert r["scan_threads"] == 1 and not r["numba_pool"]


def test_workers_take_the_callers_kernel_setting():
    old = compiled.set_enabled(False)
    try:
        with process_pool(1) as pool:
            r = pool.submit(_report).result()
    finally:
        compiled.set_enabled(old)
    assert not r["wanted"] and not r["enabled"]


def test_the_preload_module_loads_the_kernels_in_a_fresh_process():
    """The fork server ignores errors in its preload; check here that the preload really works."""
    if not compiled.HAVE_NUMBA:
        pytest.skip("numba not installed")
    code = ("import chutecli.worker_preload\n"
            "from chutecli.numerics.compiled import band, box, newton, scan\n"
            "print(*(len(k.signatures) for k in (box.box, band.factor, band.solve, newton.newton_box,\n"
            "                                   scan.rk4_scan, scan.shooting_rhs)))\n")
    env = {**os.environ, "CHUTECLI_KERNELS": "numba"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert all(int(k) >= 1 for k in out.stdout.split()), out.stdout


ROWS = [
    {"theta_deg": 16.0, "branch": 0, "s": -7.275957614183426e-13, "H_over_d": 0.999999999999277,
     "m_T_star": 0.2353916955784313, "mdot_star": 1e-300, "nu_mean": np.float64(0.5), "u_slip_star": np.inf,
     "locked_fraction": 0.0, "regime": "loose, collisional", "stable": True, "curve": 0, "point": "boundary"},
    {"theta_deg": 16.5, "branch": np.int64(3), "s": 12.0, "H_over_d": 60.0, "m_T_star": 123456789.123,
     "mdot_star": -np.inf, "nu_mean": np.nan, "u_slip_star": 2.5e-7, "locked_fraction": 1.0,
     "regime": 'a "quoted" word', "stable": np.bool_(False), "curve": 1, "point": "event:flow_rate"},
]


def test_csv_writer_writes_what_pandas_writes(tmp_path):
    """Byte for byte as ``DataFrame.to_csv(index=False, float_format="%.10g")``, which wrote these
    files before: NaN as an empty field, ±inf, integral floats without ".0", numpy scalars, quoting."""
    ours, theirs = tmp_path / "ours.csv", tmp_path / "pandas.csv"
    write_rows_csv(ours, ROWS, CURVE_COLUMNS)
    pd.DataFrame(ROWS, columns=CURVE_COLUMNS).to_csv(theirs, index=False, float_format="%.10g", lineterminator="\n")
    assert ours.read_bytes() == theirs.read_bytes()


def test_csv_writer_with_no_rows_and_missing_keys(tmp_path):
    ours, theirs = tmp_path / "ours.csv", tmp_path / "pandas.csv"
    write_rows_csv(ours, [], JUMP_COLUMNS)
    pd.DataFrame([], columns=JUMP_COLUMNS).to_csv(theirs, index=False, float_format="%.10g", lineterminator="\n")
    assert ours.read_bytes() == theirs.read_bytes()
    rows = [{"theta_deg": 15.0, "kind": "feed increase", "mdot_star": 3.0}]  # the rest missing: NaN
    write_rows_csv(ours, rows, JUMP_COLUMNS)
    pd.DataFrame(rows, columns=JUMP_COLUMNS).to_csv(theirs, index=False, float_format="%.10g", lineterminator="\n")
    assert ours.read_bytes() == theirs.read_bytes()


class _TopOnly(FreeSurface):
    """A condition registered by a caller (its physics is never run here: only its registration is)."""

    name = "test-only-registered-in-the-caller"

    def top_residuals(self, nu, T, G, Sigma, prm):
        raise NotImplementedError

    def surface_values(self, T_top, prm):
        raise NotImplementedError


def _registered_names():
    from chutecli.model.free_surface import FREE_SURFACES

    return sorted(FREE_SURFACES)


@pytest.fixture
def caller_condition():
    cond = register(_TopOnly())
    yield cond
    del FREE_SURFACES[cond.name]


def test_a_condition_registered_by_the_caller_is_registered_in_the_workers(caller_condition):
    """A case naming it would otherwise fail in every worker with an unknown model.free_surface."""
    assert registered_conditions() == (caller_condition,)
    with executor(2) as ex:
        seen = dict(ex.map_unordered(_registered_names, [()] * 4))
    assert len(seen) == 4 and all(caller_condition.name in names for names in seen.values())


def test_a_condition_defined_in_main_is_named_in_a_warning(caller_condition, monkeypatch):
    monkeypatch.setattr(_TopOnly, "__module__", "__main__")
    with pytest.warns(RuntimeWarning, match="defined in __main__ and cannot reach worker processes"):
        assert registered_conditions() == ()
