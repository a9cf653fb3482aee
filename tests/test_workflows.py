"""The Python API of every command (chutecli/workflows/): same files as the CLI, arguments checked first."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

import chutecli
from chutecli.errors import ArgumentError, ArgumentTypeError, CaseError, ChuteError
from cli_support import REPO, SMOOTH, invoke

matplotlib.use("Agg")

DATA = REPO / "tests" / "data" / "synthetic_smooth.csv"
SWEEP_ARGS = dict(theta_deg=[15.5, 16.0], H_over_d_range=(8.0, 12.0), grid_points=41)


@pytest.fixture(scope="module")
def swept():
    return chutecli.sweep(chutecli.load_case(SMOOTH), **SWEEP_ARGS)


def _without_timing(data):
    """sweep.json and result.json carry the wall-clock seconds of each inclination: not comparable across runs."""
    if isinstance(data, dict):
        return {k: _without_timing(v) for k, v in data.items() if k != "seconds"}
    if isinstance(data, list):
        return [_without_timing(v) for v in data]
    return data


def _same_files(a: Path, b: Path):
    files_a = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file() and not p.name.startswith("."))
    files_b = sorted(p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file() and not p.name.startswith("."))
    assert files_a == files_b
    for rel in files_a:
        if rel.endswith(".json"):
            assert _without_timing(json.loads((a / rel).read_text())) == \
                _without_timing(json.loads((b / rel).read_text())), rel
        elif rel.endswith(".csv"):
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_sweep_result_writes_the_files_of_chute_sweep(swept, tmp_path):
    result = invoke(["sweep", SMOOTH, "--theta", "15.5,16", "--hd", "8:12", "-n", "41", "--no-plot",
                     "--out", tmp_path / "cli"])
    assert result.exit_code == 0, result.stderr
    swept.to_files(tmp_path / "api", plot=False)
    _same_files(tmp_path / "cli", tmp_path / "api")


def test_sweep_result_tables_are_the_csv_files(swept, tmp_path):
    swept.to_files(tmp_path / "o", plot=False)
    on_disk = pd.read_csv(tmp_path / "o" / "curves.csv")
    assert list(swept.curves.columns) == list(on_disk.columns)
    np.testing.assert_allclose(swept.curves["mdot_star"].to_numpy(float), on_disk["mdot_star"].to_numpy(float),
                               rtol=1e-9)
    assert list(swept.jumps.columns) == list(pd.read_csv(tmp_path / "o" / "jumps.csv").columns)
    assert set(swept.branches["theta_deg"]) == {15.5, 16.0}
    assert {"theta_deg", "mdot_star_min", "mdot_star_max", "stable_states"} <= set(swept.hysteresis.columns)
    assert swept.theta_deg == [15.5, 16.0]


def test_sweep_result_plots(swept):
    import matplotlib.pyplot as plt

    fig = swept.plot()
    assert len(fig.axes) == 2
    fig2, ax = plt.subplots()
    assert swept.plot(ax=ax) is ax and ax.lines
    plt.close("all")


def test_solution_as_a_dataframe_and_a_figure():
    sol = chutecli.solve(chutecli.default_case(), grid_points=41)
    frame = sol.to_dataframe()
    assert len(frame) == 161 and frame["y_over_d"].iloc[-1] == pytest.approx(20.0)
    assert len(sol.plot().axes) == 3


def test_steady_result_is_the_solve_and_writes_the_files_of_chute_solve(tmp_path):
    """workflows.steady = chutecli.solve + the grid-error estimate; to_files writes what chute solve writes."""
    from chutecli.workflows import steady

    case = chutecli.default_case().replace(**{"output.plot": False})
    res = steady(case, theta_deg=16.5, H_over_d=12.0, grid_points=41)
    sol = chutecli.solve(case, theta_deg=16.5, H_over_d=12.0, grid_points=41)
    assert (res.case.flow.theta_deg, res.case.flow.H_over_d) == (16.5, 12.0)
    assert res.solution.flow_rate == sol.flow_rate and res.solution.holdup == sol.holdup
    assert res.accuracy.available and set(res.accuracy.errors) >= {"m_T_star", "mdot_star", "u_slip_star"}
    result = invoke(["solve", "--theta", "16.5", "--hd", "12", "-n", "41", "--out", tmp_path / "cli",
                     "--set", "output.plot=false"])
    assert result.exit_code == 0, result.stderr
    res.to_files(tmp_path / "api", plot=False)
    _same_files(tmp_path / "cli", tmp_path / "api")
    with pytest.raises(ArgumentError, match="steady: grid_points"):
        steady(case, grid_points=2)


def test_profiles_result_writes_the_files_of_chute_profiles(tmp_path):
    res = chutecli.profiles(chutecli.default_case().replace(**{"output.plot": False}), H_over_d=(5.0, 12.0),
                            grid_points=41)
    assert [s.H_over_d for s in res.solutions] == [5.0, 12.0]
    assert list(res.table["H_over_d"]) == [5.0, 12.0]
    result = invoke(["profiles", "--hd", "5,12", "-n", "41", "--out", tmp_path / "cli", "--set", "output.plot=false"])
    assert result.exit_code == 0, result.stderr
    res.to_files(tmp_path / "api", plot=False)
    _same_files(tmp_path / "cli", tmp_path / "api")


def test_states_at_a_depth_and_at_a_feed():
    case = chutecli.default_case()
    at_depth = chutecli.states(case, H_over_d=10.3, grid_points=41)
    assert len(at_depth.states) >= 1
    np.testing.assert_allclose(at_depth.table["H_over_d"], 10.3, rtol=1e-9)
    feed = float(at_depth.table["mdot_star"].iloc[0])
    at_feed = chutecli.states(case, flow_rate=feed, grid_points=41)
    assert np.min(np.abs(at_feed.table["H_over_d"].to_numpy(float) - 10.3)) < 1e-6


def test_compare_and_its_files(tmp_path):
    case = chutecli.load_case(SMOOTH)
    res = chutecli.compare(case, DATA, grid_points=21, H_over_d_range=(1.0, 30.0))
    assert len(res.points) == 21 and "overall" in res.metrics
    result = invoke(["compare", SMOOTH, "--data", DATA, "-n", "21", "--hd", "1:30", "--no-plot",
                     "--out", tmp_path / "cli"])
    assert result.exit_code == 0, result.stderr
    res.to_files(tmp_path / "api", plot=False)
    _same_files(tmp_path / "cli", tmp_path / "api")


@pytest.mark.parametrize("function, kwargs, error, text", [
    ("sweep", {"theta_deg": 95}, CaseError, "sweep: theta_deg"),
    ("sweep", {"theta_deg": "15:18:0"}, ArgumentError, "sweep: theta_deg"),
    ("sweep", {"theta_deg": 16, "H_over_d_range": (10, 5)}, ArgumentError, "sweep: H_over_d_range"),
    ("sweep", {"theta_deg": 16, "grid_points": 41.5}, ArgumentTypeError, "sweep: grid_points"),
    ("sweep", {"theta_deg": 16, "jobs": 0}, ArgumentError, "sweep: jobs"),
    ("sweep", {"theta_deg": 16, "overshoot": 2}, ArgumentError, "sweep: overshoot"),
    ("sweep", {"theta_deg": 16, "resume": True}, ArgumentError, "sweep: resume"),
    ("sweep", {"theta_deg": 16, "progress": 3}, ArgumentTypeError, "progress"),
    ("profiles", {"H_over_d": "5,12"}, ArgumentTypeError, "profiles: H_over_d"),
    ("profiles", {"H_over_d": [5, 1e6]}, CaseError, "profiles: H_over_d"),
    ("profiles", {"start": "middle"}, ArgumentError, "profiles: start"),
    ("states", {"flow_rate": -1}, ArgumentError, "states: flow_rate"),
    ("states", {"flow_rate": "x"}, ArgumentTypeError, "states: flow_rate"),
    ("sweep", {"theta_deg": 16, "overshoot": "x"}, ArgumentTypeError, "sweep: overshoot"),
    ("compare", {"data": 3}, ArgumentTypeError, "compare: data"),
    ("compare", {"data": "no-such.csv"}, chutecli.DataError, "no-such.csv: no such file"),
    ("fit", {"data": DATA, "vary": "bogus"}, ArgumentError, "fit: vary"),
    ("fit", {"data": DATA, "residual": "x"}, ArgumentError, "fit: residual"),
    ("fit", {"data": DATA, "derivatives": "x"}, ArgumentError, "fit: derivatives"),
    ("fit", {"data": DATA, "grid": 99}, ArgumentError, "fit: grid"),
])
def test_every_function_rejects_a_bad_argument_before_any_work(monkeypatch, function, kwargs, error, text):
    def no_work(*a, **k):
        pytest.fail("work started")
    for name in ("chutecli.analysis.inclination.sweep_inclination", "chutecli.api._converge_seeds",
                 "chutecli.analysis.curves.curves_for", "chutecli.tracing.trace_inclination"):
        monkeypatch.setattr(name, no_work)
    with pytest.raises(error) as info:
        getattr(chutecli, function)(chutecli.default_case(), **kwargs)
    assert isinstance(info.value, ChuteError) and text in str(info.value) and "\n" not in str(info.value)


def test_a_path_is_not_a_case():
    with pytest.raises(ArgumentTypeError, match="load_case"):
        chutecli.sweep("cases/jnj1990-smooth.toml", theta_deg=16)


def test_case_replace_validates_like_set():
    case = chutecli.default_case()
    changed = case.replace(**{"base.specularity": 0.3, "model.f4": True})
    assert changed.base.specularity == 0.3 and changed.model.f4 is True
    with pytest.raises(CaseError, match=r"^replace base.specularity: must be in \[0, 1\], got 2$"):
        case.replace(**{"base.specularity": 2})
    with pytest.raises(CaseError, match="unknown key"):
        case.replace(**{"base.specularty": 0.3})


def test_presets_list_their_source():
    p = chutecli.presets()
    assert set(p) == {"material", "base"}
    assert p["base"]["smooth-aluminium"]["specularity"] == 0.25 and "table 2" in p["base"]["160-grit"]["source"]
    assert p["material"]["jnj1990-glass-beads"]["diameter_cm"] == 0.10


def test_transient_result_writes_the_files_of_chute_transient(tmp_path):
    args = ["--theta", "16", "-n", "41", "--hd", "1:20", "--feed", "0:17, 10:19.5", "--entry", "loose",
            "--initial", "steady", "--length", "100", "--cells", "50", "--duration", "600"]
    result = invoke(["transient", SMOOTH, *args, "--no-plot", "--out", tmp_path / "cli"])
    assert result.exit_code == 0, result.stderr
    res = chutecli.transient(chutecli.load_case(SMOOTH), theta_deg=16.0, feed="0:17, 10:19.5", entry="loose",
                             initial="steady", length=100.0, cells=50, duration=600.0, H_over_d_range=(1.0, 20.0),
                             grid_points=41)
    res.to_files(tmp_path / "api", plot=False)
    cli_files = {p.name: p for p in (tmp_path / "cli").glob("*.csv")}
    assert sorted(cli_files) == ["fronts.csv", "outflow.csv", "xt.csv"]
    for name, path in cli_files.items():
        assert path.read_bytes() == (tmp_path / "api" / name).read_bytes(), name
    assert list(res.outflow.columns) == ["t", "mdot_in", "mdot_out", "holdup_total"]
    with pytest.raises(ArgumentError, match="transient"):
        chutecli.transient(chutecli.default_case(), feed="5:17")


def test_profiles_still_accepts_its_former_argument_name_with_a_deprecation_warning():
    case = chutecli.default_case()
    with pytest.warns(DeprecationWarning, match="H_over_d"):
        res = chutecli.profiles(case, hd=(6.0,), grid_points=41)
    assert [s.H_over_d for s in res.solutions] == [6.0]
    with pytest.raises(ArgumentTypeError, match="profiles: hd"), pytest.warns(DeprecationWarning):
        chutecli.profiles(case, hd="6")


def test_the_former_name_hd_range_still_works_with_a_deprecation_warning(swept):
    case = chutecli.default_case()
    with pytest.warns(DeprecationWarning, match="H_over_d_range"):
        res = chutecli.sweep(case, theta_deg=16.0, hd_range=(9.0, 11.0), grid_points=21)
    assert res.H_over_d_range == (9.0, 11.0)
    with pytest.warns(DeprecationWarning, match="H_over_d_range"):
        assert res.hd_range == (9.0, 11.0)
    with pytest.raises(ArgumentError, match="not both"), pytest.warns(DeprecationWarning):
        chutecli.sweep(case, theta_deg=16.0, hd_range=(9.0, 11.0), H_over_d_range=(9.0, 11.0))
