"""Parallel work on a real dask.distributed cluster: the same results as locally, retries, progress.

No mocks of the engine: a ``distributed.LocalCluster`` of worker processes, and
a scheduler and a worker started with the ``dask`` command line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import chutecli
from chutecli.parallel import DaskExecutor
from cli_support import SMOOTH, invoke

distributed = pytest.importorskip("distributed")

ARGS = dict(theta_deg=[15.5, 16.0], H_over_d_range=(8.0, 12.0), grid_points=41)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as c:
        yield c


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("local")
    chutecli.sweep(chutecli.load_case(SMOOTH), **ARGS).to_files(folder, plot=False)
    return folder


def _csv_bytes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*.csv"))}


def test_a_sweep_on_a_local_cluster_gives_the_local_files(cluster, local_sweep, tmp_path):
    steps = []
    result = chutecli.sweep(chutecli.load_case(SMOOTH), **ARGS, scheduler=cluster.scheduler_address,
                            progress=steps.append)
    result.to_files(tmp_path, plot=False)
    assert _csv_bytes(tmp_path) == _csv_bytes(local_sweep)
    counted = [(s.done, s.total) for s in steps if getattr(s, "done", None) is not None]
    assert counted[-1] == (2, 2) and any("on the cluster" in s for s in steps)


def test_chute_sweep_with_scheduler_writes_the_same_files(cluster, local_sweep, tmp_path):
    result = invoke(["sweep", SMOOTH, "--theta", "15.5,16", "--hd", "8:12", "-n", "41", "--no-plot",
                     "--scheduler", cluster.scheduler_address, "--out", tmp_path / "o"])
    assert result.exit_code == 0, result.stderr
    assert _csv_bytes(tmp_path / "o") == _csv_bytes(local_sweep)


@pytest.mark.slow
def test_the_case_or_the_environment_can_name_the_scheduler(cluster, monkeypatch, tmp_path):
    case = chutecli.load_case(SMOOTH).replace(**{"parallel.scheduler": cluster.scheduler_address})
    steps = []
    chutecli.sweep(case, theta_deg=16.0, H_over_d_range=(9.0, 10.0), grid_points=21, progress=steps.append)
    assert any("on the cluster" in s for s in steps)
    monkeypatch.setenv("CHUTECLI_SCHEDULER", cluster.scheduler_address)
    steps.clear()
    chutecli.sweep(chutecli.load_case(SMOOTH), theta_deg=16.0, H_over_d_range=(9.0, 10.0), grid_points=21,
                   progress=steps.append)
    assert any("on the cluster" in s for s in steps)


def _die_once(marker: str, value: int) -> int:
    """Kill the worker process running this the first time; return ``value`` the second time."""
    if not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)
    return value


def test_a_task_whose_worker_dies_is_run_again(cluster, tmp_path):
    marker = str(tmp_path / "died")
    with DaskExecutor(cluster.scheduler_address, retries=3) as ex:
        results = dict(ex.map_unordered(_die_once, [(marker, 7)]))
    assert results == {0: 7}
    assert Path(marker).exists()  # the first attempt did kill its worker


@pytest.mark.slow  # waits out the connection timeout (10 s)
def test_an_unreachable_scheduler_is_one_line(tmp_path):
    result = invoke(["sweep", SMOOTH, "--theta", "16", "--hd", "9:10", "-n", "21", "--no-plot",
                     "--scheduler", "tcp://127.0.0.1:9", "--out", tmp_path / "o"])
    assert result.exit_code == 2
    assert "cannot connect" in result.stderr and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_scheduler_and_a_worker_from_the_dask_command_line(local_sweep, tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--dashboard-address", ":0", "--scheduler-file", str(scheduler_file)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       "1", "--nthreads", "1", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
        result = invoke(["sweep", SMOOTH, "--theta", "15.5,16", "--hd", "8:12", "-n", "41", "--no-plot",
                         "--scheduler", address, "--out", tmp_path / "o"])
        assert result.exit_code == 0, result.stderr
        assert _csv_bytes(tmp_path / "o") == _csv_bytes(local_sweep)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def test_a_condition_registered_by_the_caller_reaches_the_cluster_workers(cluster):
    """As for local workers (test_parallel): the caller's registrations travel with each task."""
    from test_parallel import _registered_names, _TopOnly

    from chutecli.model.free_surface import FREE_SURFACES, register

    cond = register(_TopOnly())
    try:
        with DaskExecutor(cluster.scheduler_address) as ex:
            seen = dict(ex.map_unordered(_registered_names, [()] * 3))
    finally:
        del FREE_SURFACES[cond.name]
    assert len(seen) == 3 and all(cond.name in names for names in seen.values())
