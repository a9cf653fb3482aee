"""The ``chute sweep`` command and ``chute solve --all`` / ``--mdot``.

Every test goes through :data:`chutecli.cli.app` with ``typer.testing.CliRunner``
(stdout and stderr are captured separately).  Sweeps are kept small
(``-n 41``, narrow H/d ranges around the folds, ``--no-plot`` except for the
one run whose curves.png is checked); the files are parsed and cross-checked
against each other (jumps against the recorded extrema, jump targets against
the traced stable branches, the terminal table against jumps.csv).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import chutecli.analysis.inclination
from chutecli.output.files import MANIFEST
from cli_support import PNG_MAGIC, REPO, ROUGH, SMOOTH, assert_nothing_written, edited_case, err_lines, invoke, listing, plain  # noqa: F401


N41 = ["-n", "41"]
FAST = [*N41, "--no-plot"]

CURVE_REQUIRED = ["theta_deg", "branch", "s", "H_over_d", "m_T_star", "mdot_star", "nu_mean", "u_slip_star",
                  "locked_fraction", "regime", "stable"]
JUMP_REQUIRED = ["theta_deg", "kind", "mdot_star", "m_T_star_from", "m_T_star_to", "H_over_d_from",
                 "H_over_d_to", "front_speed"]
SOLUTION_REQUIRED = ["branch", "m_T_star", "mdot_star", "u_slip_star", "nu_mean", "locked_fraction", "regime",
                     "stable"]
INCLINATION_FILES = ["curves.csv", "jumps.csv", "result.json"]
EVENT_OF = {"extremum of mdot*": "event:flow_rate", "extremum of m_T*": "event:holdup"}
REGIMES = {"loose, collisional", "dense, sheared", "block on shear layer", "sliding block"}

# The basic sweep: smooth base, two inclinations, H/d around the fold of 16°.
BASIC = ["sweep", SMOOTH, "--theta", "15,16", "--hd", "5:15", *N41]
# A cheaper two-inclination sweep for the interruption test.
SMALL = ["sweep", SMOOTH, "--theta", "15.5,16", "--hd", "8:12", *FAST]


















def table_rows(stdout: str) -> list[list[str]]:
    """Logical rows of a rich box table whose first column is never empty.

    A cell that wraps continues on the next line with an empty first column;
    the continuation is joined to the row above with a space.
    """
    rows: list[list[str]] = []
    for line in plain(stdout).splitlines():
        if not line.startswith("│"):
            continue
        cells = [c.strip() for c in line.strip().strip("│").split("│")]
        if cells[0] or not rows:
            rows.append(cells)
        else:
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells)]
    return rows


def mtimes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


def hidden_files(folder: Path) -> list[Path]:
    """Staging leftovers: anything whose name starts with a dot, but the manifest of a finished run."""
    return [p for p in folder.rglob(".*") if p.name != MANIFEST]


def counting(monkeypatch, fail_for=()):
    """Replace chutecli.analysis.inclination.sweep_inclination (imported by the CLI at call time) with a recorder.

    Calls the real function, except for an inclination in ``fail_for``, for
    which it raises KeyboardInterrupt (as a Ctrl-C in the middle of it would).
    """
    real = chutecli.analysis.inclination.sweep_inclination
    calls: list[float] = []

    def wrapper(case, theta_deg, *args, **kwargs):
        calls.append(float(theta_deg))
        if float(theta_deg) in fail_for:
            raise KeyboardInterrupt
        return real(case, theta_deg, *args, **kwargs)

    monkeypatch.setattr(chutecli.analysis.inclination, "sweep_inclination", wrapper)
    return calls


def forbid_recomputation(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("sweep_inclination was called on a resumed sweep")

    monkeypatch.setattr(chutecli.analysis.inclination, "sweep_inclination", boom)


def interpolate_on_branch(rows: pd.DataFrame, mdot: float):
    """(m_T*, H/d) where ṁ* = mdot on one branch (rows of curves.csv), linear in s, or None."""
    rows = rows.sort_values("s")
    q, m, A = (rows[c].to_numpy() for c in ("mdot_star", "m_T_star", "H_over_d"))
    for i in range(len(q) - 1):
        if (q[i] - mdot) * (q[i + 1] - mdot) <= 0.0 and q[i] != q[i + 1]:
            w = (mdot - q[i]) / (q[i + 1] - q[i])
            return m[i] + w * (m[i + 1] - m[i]), A[i] + w * (A[i + 1] - A[i])
    return None


# ---------------------------------------------------------------------------
# The basic sweep (smooth, 15° and 16°, H/d 5–15, with curves.png), once.
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def basic(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("basic")
    out = tmp / "out"
    result = invoke([*BASIC, "--out", out])
    return result, tmp, out


@pytest.fixture(scope="module")
def basic_curves(basic):
    return pd.read_csv(basic[2] / "curves.csv")


@pytest.fixture(scope="module")
def basic_jumps(basic):
    return pd.read_csv(basic[2] / "jumps.csv")


@pytest.fixture(scope="module")
def basic_summary(basic):
    return json.loads((basic[2] / "sweep.json").read_text(encoding="utf-8"))


def test_basic_sweep_writes_every_file(basic):
    result, tmp, out = basic
    assert result.exit_code == 0, result.stderr
    assert listing(out) == ["curves.csv", "curves.png", "inclinations", "jumps.csv", "sweep.json"]
    assert sorted(p.name for p in (out / "inclinations").iterdir()) == ["theta-15", "theta-16"]
    for th in ("15", "16"):
        folder = out / "inclinations" / f"theta-{th}"
        assert sorted(p.name for p in folder.iterdir()) == INCLINATION_FILES
        data = json.loads((folder / "result.json").read_text(encoding="utf-8"))
        assert data["theta_deg"] == float(th) and data["grid_points"] == 41
        assert isinstance(data["fingerprint"], str) and data["fingerprint"]
        per = pd.read_csv(folder / "curves.csv")
        assert (per["theta_deg"] == float(th)).all() and len(per) > 10
    assert hidden_files(tmp) == []  # no staging folders or temporary files left behind
    assert [p.name for p in tmp.iterdir()] == ["out"]


def test_basic_curves_csv(basic_curves):
    df = basic_curves
    missing = [c for c in CURVE_REQUIRED if c not in df.columns]
    assert not missing, f"curves.csv lacks {missing}"
    assert sorted(df["theta_deg"].unique()) == [15.0, 16.0]
    assert set(df["stable"].map(str).str.lower().unique()) <= {"true", "false"}
    assert set(df["stable"].map(str).str.lower().unique()) == {"true", "false"}  # the fold makes unstable states
    assert df["H_over_d"].min() >= 5.0 * (1 - 1e-9) and df["H_over_d"].max() <= 15.0 * (1 + 1e-9)
    assert df["H_over_d"].min() == pytest.approx(5.0, rel=1e-6)  # the curves reach the ends of the range
    assert df["H_over_d"].max() == pytest.approx(15.0, rel=1e-6)
    numeric = ["s", "H_over_d", "m_T_star", "mdot_star", "nu_mean", "u_slip_star", "locked_fraction"]
    assert not df[numeric].isna().any().any()
    assert ((df["m_T_star"] > 0) & (df["mdot_star"] > 0)).all()
    assert ((df["nu_mean"] > 0) & (df["nu_mean"] < 0.65)).all()
    assert ((df["locked_fraction"] >= 0) & (df["locked_fraction"] <= 1)).all()
    assert set(df["regime"].unique()) <= REGIMES
    # m_T* = H/d · mean ν for every traced point
    np.testing.assert_allclose(df["m_T_star"], df["H_over_d"] * df["nu_mean"], rtol=1e-8)
    # one stability flag per branch
    assert (df.groupby(["theta_deg", "branch"])["stable"].nunique() == 1).all()


def test_basic_per_inclination_files_add_up_to_the_combined_ones(basic, basic_curves, basic_jumps):
    out = basic[2]
    parts = [pd.read_csv(out / "inclinations" / f"theta-{th}" / "curves.csv") for th in ("15", "16")]
    pd.testing.assert_frame_equal(pd.concat(parts, ignore_index=True), basic_curves)
    parts = [pd.read_csv(out / "inclinations" / f"theta-{th}" / "jumps.csv") for th in ("15", "16")]
    pd.testing.assert_frame_equal(pd.concat(parts, ignore_index=True), basic_jumps)


def test_basic_jumps_sit_at_recorded_extrema(basic_jumps, basic_summary):
    """Each jump starts where its stable branch ends: at a located extremum.

    A stable branch ends at an extremum of ṁ* along the curve or, when the
    curve turns back in hold-up first, at an extremum of m_T* (where
    dṁ*/dm_T* changes sign through infinity); either way the jump's feed is
    the largest (feed increase) or smallest (feed decrease) feed the branch
    carries, and it is one of the recorded folds_and_extrema.
    """
    jumps = basic_jumps
    missing = [c for c in JUMP_REQUIRED if c not in jumps.columns]
    assert not missing, f"jumps.csv lacks {missing}"
    assert set(jumps["kind"]) <= {"feed increase", "feed decrease"}
    assert sorted(jumps["theta_deg"].unique()) == [15.0, 16.0]
    assert "feed increase" in set(jumps[jumps["theta_deg"] == 16.0]["kind"])
    assert "feed decrease" in set(jumps[jumps["theta_deg"] == 16.0]["kind"])
    by_theta = {inc["theta_deg"]: inc for inc in basic_summary["inclinations"]}
    assert sorted(by_theta) == [15.0, 16.0]
    at_mdot_extremum = 0
    for j in jumps.itertuples():
        inc = by_theta[j.theta_deg]
        branch = next(b for b in inc["branches"] if b["branch"] == j.branch_from)
        assert branch["stable"] is True
        if j.kind == "feed increase":
            assert j.mdot_star == pytest.approx(branch["mdot_star_max"], rel=1e-6)
        else:
            assert j.mdot_star == pytest.approx(branch["mdot_star_min"], rel=1e-6)
        hits = [e for e in inc["folds_and_extrema"] if e["what"] in EVENT_OF
                and math.isclose(e["mdot_star"], j.mdot_star, rel_tol=1e-6)
                and math.isclose(e["m_T_star"], j.m_T_star_from, rel_tol=1e-6)
                and math.isclose(e["H_over_d"], j.H_over_d_from, rel_tol=1e-6)]
        assert len(hits) == 1, (j, inc["folds_and_extrema"])
        what = hits[0]["what"]
        assert EVENT_OF[what] in (branch["starts_at"], branch["ends_at"]), (j, branch)
        if what == "extremum of mdot*":
            at_mdot_extremum += 1
            assert hits[0]["kind"] == ("max" if j.kind == "feed increase" else "min")
    # 16°: the curve's maximum and minimum of ṁ* (the fold) both end a stable branch
    extrema16 = [e for e in by_theta[16.0]["folds_and_extrema"] if e["what"] == "extremum of mdot*"]
    assert {e["kind"] for e in extrema16} == {"max", "min"}
    for e in extrema16:
        kind = "feed increase" if e["kind"] == "max" else "feed decrease"
        rows = jumps[(jumps["theta_deg"] == 16.0) & (jumps["kind"] == kind)]
        assert np.isclose(rows["mdot_star"], e["mdot_star"], rtol=1e-6).sum() == 1, (e, rows)
    assert at_mdot_extremum >= 3


def test_basic_jump_targets_lie_on_stable_branches(basic_jumps, basic_curves):
    curves = basic_curves
    for j in basic_jumps.itertuples():
        assert j.branch_to >= 0, f"no landing state found for {j}"
        rows = curves[(curves["theta_deg"] == j.theta_deg) & (curves["branch"] == j.branch_to)]
        assert len(rows) >= 2
        assert rows["stable"].all(), f"jump lands on an unstable branch: {j}"
        hit = interpolate_on_branch(rows, j.mdot_star)
        assert hit is not None, f"branch {j.branch_to} does not carry ṁ* = {j.mdot_star}"
        m_to, A_to = hit
        assert j.m_T_star_to == pytest.approx(m_to, rel=0.02), j
        assert j.H_over_d_to == pytest.approx(A_to, rel=0.02), j
        # a feed increase lands at larger hold-up, a decrease at smaller
        if j.kind == "feed increase":
            assert j.m_T_star_to > j.m_T_star_from
        else:
            assert j.m_T_star_to < j.m_T_star_from
        assert j.depth_ratio == pytest.approx(j.H_over_d_to / j.H_over_d_from, rel=1e-6)
        assert np.isfinite(j.front_speed)


def test_basic_terminal_table_matches_jumps_csv(basic, basic_jumps):
    result = basic[0]
    stdout = plain(result.stdout)
    assert "jnj1990-smooth: jumps between branches" in stdout
    rows = [r for r in table_rows(stdout) if r[0].endswith("°")]
    assert len(rows) == len(basic_jumps)
    kinds = [r[1] for r in rows]
    assert "feed increase" in kinds and "feed decrease" in kinds
    for row, j in zip(rows, basic_jumps.itertuples()):
        assert row[0] == f"{j.theta_deg:g}°"
        assert row[1] == j.kind
        assert float(row[2]) == float(f"{j.mdot_star:.5g}")
        assert row[3] == f"{j.m_T_star_from:.4g} → {j.m_T_star_to:.4g}"
        assert row[4] == f"{j.H_over_d_from:.4g} → {j.H_over_d_to:.4g}"
    assert "θ = 15°:" in stdout and "θ = 16°:" in stdout
    assert "curves.png" in stdout


def test_basic_sweep_json(basic_summary, basic_curves):
    s = basic_summary
    assert s["case"] == "jnj1990-smooth"
    assert s["H_over_d_range"] == [5.0, 15.0]
    assert s["grid_points"] == 41
    assert [inc["theta_deg"] for inc in s["inclinations"]] == [15.0, 16.0]
    for inc in s["inclinations"]:
        assert inc["folds_and_extrema"], inc["theta_deg"]
        assert inc["gaps_without_solution"] == []
        branches = basic_curves[basic_curves["theta_deg"] == inc["theta_deg"]]["branch"].unique()
        assert sorted(b["branch"] for b in inc["branches"]) == sorted(branches)
        assert inc["seconds"] > 0


def test_basic_curves_png(basic):
    data = (basic[2] / "curves.png").read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_MAGIC)


# ---------------------------------------------------------------------------
# Where the inclinations come from, and where the output goes.
# ---------------------------------------------------------------------------


def test_sweep_section_of_the_case_alone(tmp_path, monkeypatch):
    case = edited_case(tmp_path, {
        'name = "jnj1990-smooth"': 'name = "one-angle"',
        'theta_deg = "15:18:0.5"': "theta_deg = [16.0]",
        "H_over_d_min = ": "H_over_d_min = 5.0",
        "H_over_d_max = ": "H_over_d_max = 15.0",
    })
    monkeypatch.chdir(tmp_path)
    result = invoke(["sweep", case.name, *FAST])
    assert result.exit_code == 0, result.stderr
    out = tmp_path / "chute-out" / "one-angle-sweep"  # the default output folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml", "chute-out"]
    assert [p.name for p in (tmp_path / "chute-out").iterdir()] == ["one-angle-sweep"]
    assert listing(out) == ["curves.csv", "inclinations", "jumps.csv", "sweep.json"]
    df = pd.read_csv(out / "curves.csv")
    assert list(df["theta_deg"].unique()) == [16.0]
    assert df["H_over_d"].min() == pytest.approx(5.0, rel=1e-6)
    assert df["H_over_d"].max() == pytest.approx(15.0, rel=1e-6)
    assert [p.name for p in (out / "inclinations").iterdir()] == ["theta-16"]
    summary = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    assert summary["case"] == "one-angle" and summary["H_over_d_range"] == [5.0, 15.0]
    assert "curves.png" not in plain(result.stdout)


def test_command_line_overrides_the_sweep_section(tmp_path):
    case = edited_case(tmp_path, {
        'theta_deg = "15:18:0.5"': "theta_deg = [15.0]",
        "H_over_d_min = ": "H_over_d_min = 5.0",
        "H_over_d_max = ": "H_over_d_max = 15.0",
    })
    out = tmp_path / "out"
    result = invoke(["sweep", case, "--theta", "16", "--hd", "9:11", "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    df = pd.read_csv(out / "curves.csv")
    assert list(df["theta_deg"].unique()) == [16.0]
    assert df["H_over_d"].min() == pytest.approx(9.0, rel=1e-6)
    assert df["H_over_d"].max() == pytest.approx(11.0, rel=1e-6)


def test_theta_range_includes_stop(tmp_path):
    out = tmp_path / "out"
    result = invoke(["sweep", SMOOTH, "--theta", "15:16:0.5", "--hd", "8:12", "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    df = pd.read_csv(out / "curves.csv")
    assert sorted(df["theta_deg"].unique()) == [15.0, 15.5, 16.0]
    assert sorted(p.name for p in (out / "inclinations").iterdir()) == ["theta-15", "theta-15.5", "theta-16"]
    summary = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    assert [inc["theta_deg"] for inc in summary["inclinations"]] == [15.0, 15.5, 16.0]


# ---------------------------------------------------------------------------
# Bad input: exit 2, the option named, nothing written.
# ---------------------------------------------------------------------------

# (id, options, option named, text expected)
USAGE_ERRORS = [
    ("theta-not-a-number", ["--theta", "15:abc"], "--theta", "start:stop:step"),
    ("theta-start-above-stop", ["--theta", "16:15:0.5"], "--theta", "greater than"),
    ("theta-zero-step", ["--theta", "15:16:0"], "--theta", "step"),
    ("theta-two-parts", ["--theta", "15:16"], "--theta", "start:stop:step"),
    ("theta-empty", ["--theta", ""], "--theta", "empty"),
    ("theta-95", ["--theta", "95"], "--theta", "(0, 90)"),
    ("theta-0-in-list", ["--theta", "16,0"], "--theta", "(0, 90)"),
    ("theta-range-past-90", ["--theta", "85:95:5"], "--theta", "(0, 90)"),
    ("hd-reversed", ["--theta", "16", "--hd", "10:5"], "--hd", "MIN < MAX"),
    ("hd-equal", ["--theta", "16", "--hd", "10:10"], "--hd", "MIN < MAX"),
    ("hd-not-a-range", ["--theta", "16", "--hd", "x"], "--hd", "MIN:MAX"),
    ("hd-one-value", ["--theta", "16", "--hd", "10"], "--hd", "MIN:MAX"),
    ("hd-zero", ["--theta", "16", "--hd", "0:10"], "--hd", "MIN < MAX"),
]


@pytest.mark.parametrize("options, name, text", [e[1:] for e in USAGE_ERRORS], ids=[e[0] for e in USAGE_ERRORS])
def test_bad_theta_or_depth_is_a_usage_error(tmp_path, monkeypatch, options, name, text):
    monkeypatch.chdir(tmp_path)  # the default output folder would be created here
    out = tmp_path / "out"
    result = invoke(["sweep", SMOOTH, *options, "--out", out, *FAST])
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    err = plain(result.stderr)
    assert name in err, err
    words = " ".join(err.replace("│", " ").split())  # the boxed message wraps
    assert text in words, words
    assert "Traceback" not in err
    assert plain(result.stdout).strip() == ""
    assert_nothing_written(tmp_path, out)


# (id, extra arguments, case-file line replacements, text expected on the one line)
CASE_ERRORS = [
    ("set-restitution", ["--theta", "16", "--set", "material.restitution=1.5"], {},
     ["--set material.restitution:", "(0, 1]"]),
    ("set-unknown-key", ["--theta", "16", "--set", "model.kinetc_pressure=false"], {},
     ["--set model.kinetc_pressure", "model.kinetic_pressure"]),
    ("file-sweep-theta-95", [], {'theta_deg = "15:18:0.5"': "theta_deg = [16.0, 95.0]"},
     ["sweep.theta_deg:", "(0, 90)"]),
    ("file-sweep-range-reversed", [], {"H_over_d_min = ": "H_over_d_min = 70.0"},
     ["sweep.H_over_d_max:", "greater than"]),
]


@pytest.mark.parametrize("args, replacements, texts", [e[1:] for e in CASE_ERRORS], ids=[e[0] for e in CASE_ERRORS])
def test_bad_case_input_is_one_line(tmp_path, monkeypatch, args, replacements, texts):
    monkeypatch.chdir(tmp_path)
    case = edited_case(tmp_path, replacements, name="bad.toml")
    out = tmp_path / "out"
    result = invoke(["sweep", case, *args, "--out", out, *FAST])
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = err_lines(result)
    assert len(lines) == 1, f"expected one line on stderr, got:\n{result.stderr}"
    for text in texts:
        assert text in lines[0], f"{text!r} not in {lines[0]!r}"
    if replacements:
        assert f"{case}:" in lines[0]
    assert "Traceback" not in result.stderr
    assert plain(result.stdout).strip() == ""
    assert_nothing_written(tmp_path, out, {"bad.toml"})


# ---------------------------------------------------------------------------
# --resume, interruption, --jobs.
# ---------------------------------------------------------------------------


def test_resume_reuses_finished_inclinations(basic, basic_curves, basic_jumps, tmp_path, monkeypatch):
    assert basic[0].exit_code == 0
    out = tmp_path / "out"
    shutil.copytree(basic[2], out)
    (out / "curves.csv").unlink()
    (out / "jumps.csv").unlink()
    before = mtimes(out / "inclinations")
    forbid_recomputation(monkeypatch)
    result = invoke([*BASIC, "--no-plot", "--resume", "--out", out])
    assert result.exit_code == 0, result.stderr
    assert "resuming" in plain(result.stderr)
    assert "2 of 2" in plain(result.stderr)
    assert mtimes(out / "inclinations") == before
    # the combined files are rebuilt from the stored results, unchanged
    pd.testing.assert_frame_equal(pd.read_csv(out / "curves.csv"), basic_curves)
    pd.testing.assert_frame_equal(pd.read_csv(out / "jumps.csv"), basic_jumps)
    assert "feed increase" in [r[1] for r in table_rows(result.stdout)]


def test_resume_recomputes_when_the_inputs_differ(tmp_path, monkeypatch):
    out = tmp_path / "out"
    base = ["sweep", SMOOTH, "--theta", "16", "--hd", "9:11", "--out", out, *FAST]
    result = invoke(base)
    assert result.exit_code == 0, result.stderr
    result_json = out / "inclinations" / "theta-16" / "result.json"
    fp = json.loads(result_json.read_text())["fingerprint"]
    reference = pd.read_csv(out / "curves.csv")

    calls = counting(monkeypatch)
    result = invoke([*base, "--resume", "--set", "model.f4=true"])
    assert result.exit_code == 0, result.stderr
    assert calls == [16.0]  # a different model: the stored result does not count
    assert "resuming" not in plain(result.stderr)
    fp_f4 = json.loads(result_json.read_text())["fingerprint"]
    assert fp_f4 != fp
    changed = pd.read_csv(out / "curves.csv")
    assert not np.allclose(changed["mdot_star"].iloc[-1], reference["mdot_star"].iloc[-1], rtol=1e-6)

    # the same options again: now reused
    result = invoke([*base, "--resume", "--set", "model.f4=true"])
    assert result.exit_code == 0, result.stderr
    assert calls == [16.0]
    assert "resuming" in plain(result.stderr)

    # another --hd range is another computation too
    result = invoke([*base, "--resume", "--set", "model.f4=true", "--hd", "9:10.5"])
    assert result.exit_code == 0, result.stderr
    assert calls == [16.0, 16.0]


def test_interrupted_sweep_keeps_finished_inclinations_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "out"
    calls = counting(monkeypatch, fail_for=(16.0,))
    result = invoke([*SMALL, "--out", out])
    assert result.exit_code == 130, (result.exit_code, result.stdout, result.stderr)
    assert calls == [15.5, 16.0]
    assert "interrupted" in plain(result.stderr) and "--resume" in plain(result.stderr)
    # the finished inclination is complete (and in the manifest), the other one absent, nothing half-written
    assert listing(out) == ["inclinations"]
    assert sorted(p.name for p in (out / "inclinations").iterdir()) == ["theta-15.5"]
    first = out / "inclinations" / "theta-15.5"
    assert sorted(p.name for p in first.iterdir()) == INCLINATION_FILES
    assert json.loads((first / "result.json").read_text())["theta_deg"] == 15.5
    assert len(pd.read_csv(first / "curves.csv")) > 10
    pd.read_csv(first / "jumps.csv")
    assert hidden_files(tmp_path) == []
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    before = mtimes(first)

    monkeypatch.undo()
    calls = counting(monkeypatch)
    result = invoke([*SMALL, "--out", out, "--resume"])
    assert result.exit_code == 0, result.stderr
    assert calls == [16.0]  # only the unfinished inclination
    assert "resuming: 1 of 2" in plain(result.stderr)
    assert mtimes(first) == before
    df = pd.read_csv(out / "curves.csv")
    assert sorted(df["theta_deg"].unique()) == [15.5, 16.0]
    assert sorted(p.name for p in (out / "inclinations").iterdir()) == ["theta-15.5", "theta-16"]
    assert hidden_files(tmp_path) == []


def test_parallel_jobs_give_the_same_curves(basic, basic_curves, basic_jumps, tmp_path):
    assert basic[0].exit_code == 0
    out = tmp_path / "out"
    result = invoke([*BASIC, "--no-plot", "--jobs", "2", "--out", out])
    assert result.exit_code == 0, result.stderr
    df = pd.read_csv(out / "curves.csv")
    ref = basic_curves
    assert list(df.columns) == list(ref.columns) and len(df) == len(ref)
    numeric = [c for c in ref.columns if pd.api.types.is_numeric_dtype(ref[c]) and ref[c].dtype != bool]
    np.testing.assert_allclose(df[numeric].to_numpy(float), ref[numeric].to_numpy(float), rtol=1e-9, atol=1e-12)
    for c in set(ref.columns) - set(numeric):
        assert (df[c] == ref[c]).all(), c
    jumps = pd.read_csv(out / "jumps.csv")
    assert list(jumps["kind"]) == list(basic_jumps["kind"])
    np.testing.assert_allclose(jumps["mdot_star"], basic_jumps["mdot_star"], rtol=1e-9)
    assert sorted(p.name for p in (out / "inclinations").iterdir()) == ["theta-15", "theta-16"]


# ---------------------------------------------------------------------------
# chute solve --all / --mdot
# ---------------------------------------------------------------------------


def test_solve_all_rough_19(tmp_path):
    out = tmp_path / "all"
    result = invoke(["solve", ROUGH, "--theta", "19", "--hd", "10", "--all", "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    df = pd.read_csv(out / "solutions.csv")
    missing = [c for c in SOLUTION_REQUIRED if c not in df.columns]
    assert not missing, f"solutions.csv lacks {missing}"
    assert len(df) == 3
    assert df["nu_mean"].round(6).nunique() == 3
    assert (df["regime"] == "block on shear layer").sum() == 1
    assert set(df["regime"]) <= REGIMES
    np.testing.assert_allclose(df["H_over_d"], 10.0, rtol=1e-9)
    np.testing.assert_allclose(df["m_T_star"], 10.0 * df["nu_mean"], rtol=1e-8)
    assert set(df["stable"].map(str).str.lower()) <= {"true", "false"}
    assert listing(out) == [
        "profile-1.csv", "profile-2.csv", "profile-3.csv", "solutions.csv", "summary.json"]  # --no-plot
    for k, row in enumerate(df.itertuples(), start=1):
        prof = pd.read_csv(out / f"profile-{k}.csv")
        assert len(prof) == 41
        assert prof["y_over_d"].max() == pytest.approx(10.0, rel=1e-9)
        assert np.trapezoid(prof["nu"], prof["Y"]) == pytest.approx(row.nu_mean, rel=1e-6)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["case"] == "jnj1990-rough" and summary["theta_deg"] == 19.0
    assert summary["selected_by"] == {"H_over_d": 10.0}
    assert len(summary["solutions"]) == 3
    for s, row in zip(summary["solutions"], df.itertuples()):
        assert s["m_T_star"] == pytest.approx(row.m_T_star, rel=1e-8)
        assert s["branch"] == row.branch and s["stable"] == bool(row.stable)
        assert s["converged"] is True
        # each state's grid error, on the trace's grid family (tested against n = 1281 in test_accuracy.py)
        est = s["discretisation_error_estimate"]
        assert (est["grid_points"], est["coarse_grid_points"]) == (41, 21) and "reason" not in est
        assert all(math.isfinite(est[q]) for q in ("m_T_star", "mdot_star", "u_slip_star", "T_star_top"))
    stdout = plain(result.stdout)
    line = " ".join(stdout.split())
    assert "grid error (est., the largest of m_T*, ṁ*, u*_slip and T*(1); Richardson against 21 points)" in line
    assert all(f"#{k}: " in line for k in (1, 2, 3))
    assert "every state with H/d = 10 at θ = 19°" in stdout
    rows = [r for r in table_rows(stdout) if r[0].isdigit()]
    assert [int(r[0]) for r in rows] == [1, 2, 3]
    assert "…" not in stdout  # nothing cut at CliRunner's 80 columns
    # H/d is in the title, not a column: # br. m_T* ṁ* …
    assert [float(r[2]) for r in rows] == [float(f"{v:.5g}") for v in df["m_T_star"]]
    assert [r[-1] for r in rows] == ["yes" if v else "no" for v in df["stable"]]


def test_solve_all_estimates_on_the_trace_family(tmp_path, monkeypatch):
    """Wiring: each state of --all is estimated with traced=True, also under --method picard (the
    trace is Newton's either way); test_accuracy.py checks what traced=True computes."""
    import chutecli.workflows  # the command calls chutecli.states, which estimates each state

    seen, real = [], chutecli.workflows._steady.discretisation_error

    def spy(*args, **kw):
        seen.append(kw.get("traced", False))
        return real(*args, **kw)

    monkeypatch.setattr(chutecli.workflows._steady, "discretisation_error", spy)
    result = invoke(["solve", SMOOTH, "--hd", "10.3", "--all", "--method", "picard", "--out", tmp_path / "o", *FAST])
    assert result.exit_code == 0, result.stderr
    assert seen == [True, True, True]
    sols = json.loads((tmp_path / "o" / "summary.json").read_text(encoding="utf-8"))["solutions"]
    assert all("reason" not in s["discretisation_error_estimate"] for s in sols)
    assert "Richardson against 21 points" in " ".join(plain(result.stdout).split())


def test_solve_mdot_smooth_16(tmp_path):
    out = tmp_path / "mdot"
    result = invoke(["solve", SMOOTH, "--theta", "16", "--mdot", "17", "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    df = pd.read_csv(out / "solutions.csv")
    missing = [c for c in SOLUTION_REQUIRED if c not in df.columns]
    assert not missing, f"solutions.csv lacks {missing}"
    assert len(df) >= 2
    np.testing.assert_allclose(df["mdot_star"], 17.0, rtol=1e-6)
    assert df["H_over_d"].round(6).nunique() == len(df)
    for k, row in enumerate(df.itertuples(), start=1):
        prof = pd.read_csv(out / f"profile-{k}.csv")
        assert prof["y_over_d"].max() == pytest.approx(row.H_over_d, rel=1e-9)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["selected_by"] == {"mdot_star": 17.0}
    assert len(summary["solutions"]) == len(df)
    for s in summary["solutions"]:
        assert s["mdot_star"] == pytest.approx(17.0, rel=1e-6)
    assert "every state with ṁ* = 17 at θ = 16°" in plain(result.stdout)
    rows = [r for r in table_rows(plain(result.stdout)) if r[0].isdigit()]
    # ṁ* is in the title, not a column: # br. H/d m_T* …
    assert [float(r[2]) for r in rows] == [float(f"{v:.5g}") for v in df["H_over_d"]]
    assert [float(r[3]) for r in rows] == [float(f"{v:.5g}") for v in df["m_T_star"]]


@pytest.mark.parametrize("value", ["-3", "0", "nan"])
def test_solve_mdot_must_be_positive(tmp_path, monkeypatch, value):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "mdot"
    result = invoke(["solve", SMOOTH, "--theta", "16", f"--mdot={value}", "--out", out, *FAST])
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    assert "--mdot" in plain(result.stderr)
    assert "Traceback" not in result.stderr
    assert_nothing_written(tmp_path, out)


def test_compare_free_surface_sweeps_the_other_condition_with_the_options_it_needs(tmp_path):
    """--compare-free-surface from a force-balance case with f4 on: the second sweep is asymptotic, and
    with f4 off (case.with_free_surface applies what the asymptote needs), written to compare-asymptotic/."""
    out = tmp_path / "o"
    result = invoke(["sweep", SMOOTH, "--theta", "16", "--hd", "9:11", "--set", "model.f4=true",
                     "--compare-free-surface", "--out", out, *FAST])
    assert result.exit_code == 0, result.output
    first, second = (json.loads((d / "sweep.json").read_text()) for d in (out, out / "compare-asymptotic"))
    assert first["model"]["free_surface"] == "force-balance" and first["model"]["f4"] is True
    assert second["model"] == {**first["model"], "free_surface": "asymptotic", "f4": False}
    assert (out / "compare-asymptotic" / "inclinations" / "theta-16" / "result.json").exists()
    assert not (out / "curves-compare.png").exists()  # --no-plot
