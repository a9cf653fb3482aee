"""chute study: one Parquet row per (parameter set, inclination), the same curves as a sweep, resumable."""

from __future__ import annotations

import pandas as pd
import pytest

import chutecli
from chutecli.studies import load_study, run_study
from cli_support import SMOOTH, err_lines, invoke

STUDY = f'''case = "{SMOOTH.as_posix()}"
theta_deg = [16]
hd_range = [9, 11]
grid_points = 21
[vary]
"base.specularity" = [0.25, 0.3]
'''


@pytest.fixture
def study_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(STUDY, encoding="utf-8")
    return path


def test_each_row_holds_the_curves_a_sweep_traces(study_file, tmp_path):
    counts = run_study(load_study(study_file), tmp_path / "o")
    assert counts == {"computed": 2, "kept": 0, "total": 2}
    rows = pd.read_parquet(tmp_path / "o" / "rows").sort_values("set")
    assert list(rows["base.specularity"]) == [0.25, 0.3]
    for _, row in rows.iterrows():
        case = chutecli.load_case(SMOOTH).replace(**{"base.specularity": row["base.specularity"]})
        sweep = chutecli.sweep(case, theta_deg=16.0, H_over_d_range=(9.0, 11.0), grid_points=21)
        assert list(row["mdot_star"]) == list(sweep.curves["mdot_star"])
        assert row["n_branches"] == len(sweep.branches)


def test_the_command_writes_and_resumes(study_file, tmp_path):
    out = tmp_path / "o"
    result = invoke(["study", study_file, "--out", out])
    assert result.exit_code == 0, result.stderr
    parts = sorted((out / "rows").rglob("*.parquet"))
    assert len(parts) == 2
    stamps = [p.stat().st_mtime_ns for p in parts]
    result = invoke(["study", study_file, "--out", out, "--resume"])
    assert result.exit_code == 0 and "0 rows computed, 2 kept" in result.stdout
    assert [p.stat().st_mtime_ns for p in parts] == stamps


@pytest.mark.parametrize("text, key", [
    ("theta_deg = [16]\n[vary]\n'base.specularity' = [0.3]\n", "case"),
    (STUDY.replace("[9, 11]", "[11, 9]"), "hd_range"),
    (STUDY.replace('"base.specularity" = [0.25, 0.3]', '"base.specularity" = [0.25, 7]'), "set 1"),
    (STUDY.replace("theta_deg = [16]", "theta_deg = [95]"), "theta_deg"),
    ("bogus = 1\n" + STUDY, "bogus"),
    (STUDY.replace("grid_points = 21", "grid_points = 2"), "grid_points"),
])
def test_a_bad_study_file_is_one_line(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    result = invoke(["study", path, "--out", tmp_path / "o"])
    lines = err_lines(result)
    assert result.exit_code == 2 and len(lines) == 1 and key in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_the_api_function_returns_the_rows(study_file, tmp_path):
    res = chutecli.study(study_file, tmp_path / "o")
    assert (res.computed, res.kept, res.total) == (2, 0, 2)
    assert sorted(res.rows["base.specularity"]) == [0.25, 0.3]
    again = chutecli.study(study_file, tmp_path / "o", resume=True)
    assert (again.computed, again.kept) == (0, 2)
