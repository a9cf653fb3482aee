"""The ``chute solve`` command: outputs, terminal table, bad input, non-convergence.

Every test goes through :data:`chutecli.cli.app` with ``typer.testing.CliRunner``
(stdout and stderr are captured separately).  Solves are kept small
(``--grid-points 41 --no-plot``) except the one full default run, whose files
are parsed and cross-checked against independent recomputations from the CSV.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import chutecli
from chutecli.case import apply_overrides
from cli_support import PNG_MAGIC, REPO, ROUGH, SMOOTH, assert_nothing_written, edited_case, err_lines, invoke, listing, plain  # noqa: F401


FAST = ["--grid-points", "41", "--no-plot"]

PROFILE_REQUIRED = [
    "Y", "y_over_d", "nu", "u_star", "u_over_sqrt_gd", "T_star", "T_over_gd", "Sigma_star", "locked",
    "collisional_normal_stress_star", "frictional_normal_stress_star",
    "collisional_shear_stress_star", "frictional_shear_stress_star",
]
SUMMARY_REQUIRED = [
    "case", "theta_deg", "H_over_d", "m_T_star", "mdot_star", "u_slip_star", "nu_mean", "nu_top",
    "locked_fraction", "converged", "residual_norm", "iterations", "grid_points", "model", "start",
    "chutecli_version",
]












def modified_case(tmp_path: Path, prefix: str, new_line: str, name: str = "bad.toml") -> Path:
    """cases/jnj1990-smooth.toml with the one line starting with ``prefix`` replaced."""
    return edited_case(tmp_path, {prefix: new_line}, name)


def summary_of(directory: Path) -> dict:
    return json.loads((directory / "summary.json").read_text(encoding="utf-8"))


def table_value(stdout: str, label: str) -> str:
    """The value cell of one row of the rich headline table."""
    m = re.search(rf"^\W*{re.escape(label)}\s*\W\s*([-+0-9.eE]+)\s", plain(stdout), re.MULTILINE)
    assert m, f"no row {label!r} in:\n{stdout}"
    return m.group(1)


# ---------------------------------------------------------------------------
# The full default run (bundled case, default grid, with plot), once.
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("default")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp)
        result = invoke(["solve"])
    return result, tmp, tmp / "chute-out" / "jnj1990-smooth"


@pytest.fixture(scope="module")
def default_profile(default_run):
    return pd.read_csv(default_run[2] / "profile.csv")


@pytest.fixture(scope="module")
def default_summary(default_run):
    return summary_of(default_run[2])


def test_default_run_writes_the_three_files_into_chute_out(default_run):
    result, cwd, target = default_run
    assert result.exit_code == 0, result.stderr
    assert plain(result.stderr).strip() == ""
    assert target.is_dir()
    assert listing(target) == ["profile.csv", "profile.png", "summary.json"]
    # No staging folders left behind next to the target or in the working directory.
    assert [p.name for p in (cwd / "chute-out").iterdir()] == ["jnj1990-smooth"]
    assert [p.name for p in cwd.iterdir()] == ["chute-out"]


def test_default_run_reports_its_grid_error(default_run, default_summary):
    """summary.json and the table carry the error estimate of the extrapolated m_T*, ṁ*, u*_slip
    (numerics.richardson, the default: from 321 and 641 points; tested against the truth in
    test_accuracy.py); ṁ* is ~1e-8 off (0.2 % on 161 points alone), no warning."""
    est = default_summary["discretisation_error_estimate"]
    assert est["grid_points"] == 641 and est["coarse_grid_points"] == 321
    assert abs(est["mdot_star"]) < 1e-6
    assert default_summary["richardson"]["grid_points"] == [161, 321, 641]
    assert set(est) >= {"m_T_star", "mdot_star", "u_slip_star", "T_star_top", "meaning"} and "reason" not in est
    assert "grid error (est.)" in plain(default_run[0].stdout)
    assert "warning" not in plain(default_run[0].stderr)


def test_a_large_grid_error_is_a_warning(tmp_path):
    """Thick block on a thin shear layer: ṁ* ~2 % off at n = 161 alone (README; numerics.richardson
    = false); the run says to refine.  (The worst quantity here is T*(1), 2.9 %.)"""
    result = invoke(["solve", SMOOTH, "--hd", "60", "--no-plot", "--out", tmp_path / "o",
                     "--set", "numerics.richardson=false"])
    assert result.exit_code == 0, result.stderr
    lines = " ".join(err_lines(result))
    assert "estimated discretisation error of T*(1) is +2.9 % with -n 161" in lines
    assert "-n 321" in lines
    est = summary_of(tmp_path / "o")["discretisation_error_estimate"]
    assert est["mdot_star"] == pytest.approx(0.019, abs=2e-3)


def test_an_unavailable_grid_error_says_why(tmp_path):
    """Near a fold (dense start just below H/d ≈ 10 at n = 41) the coarse grid has no solution:
    a warning with the reason, "not available" in the table, the reason in summary.json."""
    result = invoke(["solve", SMOOTH, "--hd", "9.98", "--start", "dense", "-n", "41", "--no-plot",
                     "--out", tmp_path / "o", "--set", "numerics.richardson=false"])
    assert result.exit_code == 0, result.stderr
    assert "could not estimate the discretisation error" in " ".join(err_lines(result))
    assert "not available" in plain(result.stdout)
    est = summary_of(tmp_path / "o")["discretisation_error_estimate"]
    assert est["mdot_star"] is None and "did not converge" in est["reason"]


def test_profiles_report_each_grid_error(tmp_path):
    """chute profiles: one estimate per depth, the same as chute solve's at that depth; the
    thick block (H/d = 60, T*(1) 2.9 % off, see above) gets its warning."""
    from chutecli.analysis.accuracy import discretisation_error
    from chutecli.cli import GRID_ERROR_WARN

    result = invoke(["profiles", SMOOTH, "--hd", "5,60", "--out", tmp_path / "o",
                     "--set", "numerics.richardson=false"])  # the 161-point answers, whose error is large
    assert result.exit_code == 0, result.stderr
    sols = summary_of(tmp_path / "o")["solutions"]
    assert [s["H_over_d"] for s in sols] == [5.0, 60.0]
    case = apply_overrides(chutecli.load_case(SMOOTH).with_flow(H_over_d=60.0), ["numerics.richardson=false"])
    expected = discretisation_error(case, chutecli.solve(case)).errors
    est = sols[1]["discretisation_error_estimate"]
    assert (est["grid_points"], est["coarse_grid_points"]) == (161, 81)
    assert {q: est[q] for q in expected} == pytest.approx(expected, rel=1e-9)
    assert abs(sols[0]["discretisation_error_estimate"]["mdot_star"]) < GRID_ERROR_WARN
    stdout, stderr = " ".join(plain(result.stdout).split()), " ".join(plain(result.stderr).split())
    assert "H/d 5: " in stdout and "H/d 60: T*(1) +2.9 %" in stdout
    assert "warning (H/d = 60): the estimated discretisation error of T*(1) is +2.9 % with -n 161" in stderr
    assert "H/d = 5)" not in stderr


def test_picard_solutions_have_no_grid_error_and_no_warning(tmp_path):
    result = invoke(["solve", "--method", "picard", "-n", "41", "--no-plot", "--out", tmp_path / "o"])
    assert result.exit_code == 0, result.stderr
    assert "warning" not in plain(result.stderr)
    assert "picard" in summary_of(tmp_path / "o")["discretisation_error_estimate"]["reason"]


def test_default_profile_csv(default_profile, default_summary):
    df = default_profile
    missing = [c for c in PROFILE_REQUIRED if c not in df.columns]
    assert not missing, f"profile.csv lacks {missing}"
    # the profile grid: the finest of the case's numerics.grid_points = 161 refined twice (numerics.richardson)
    assert len(df) == default_summary["grid_points"] == 641
    assert default_summary["richardson"]["grid_points"] == [161, 321, 641]
    assert not df[PROFILE_REQUIRED].isna().any().any()
    assert ((df["nu"] > 0) & (df["nu"] < 0.65)).all()
    assert set(df["locked"].unique()) <= {0, 1}
    assert df["Y"].iloc[0] == pytest.approx(0.0) and df["Y"].iloc[-1] == pytest.approx(1.0)
    assert (np.diff(df["Y"]) > 0).all()
    np.testing.assert_allclose(df["y_over_d"], 20.0 * df["Y"], rtol=1e-9, atol=1e-12)


def test_default_summary_json(default_summary, default_profile):
    s, df = default_summary, default_profile
    missing = [k for k in SUMMARY_REQUIRED if k not in s]
    assert not missing, f"summary.json lacks {missing}"
    assert s["case"] == "jnj1990-smooth"
    assert s["theta_deg"] == 16.0 and s["H_over_d"] == 20.0
    assert s["converged"] is True
    assert 0 <= s["residual_norm"] < 1e-8
    assert isinstance(s["iterations"], int) and s["iterations"] >= 1
    assert s["start"] in ("loose", "dense")
    assert s["chutecli_version"] == chutecli.__version__
    assert s["model"]["kinetic_pressure"] is True and s["model"]["f4"] is False

    # Independent recomputation of the headline numbers from the CSV profile.
    Y, nu, u = df["Y"].to_numpy(), df["nu"].to_numpy(), df["u_star"].to_numpy()
    A, theta = s["H_over_d"], math.radians(s["theta_deg"])
    m_T = A * np.trapezoid(nu, Y)
    mdot = A**1.5 * math.sqrt(math.sin(theta)) * np.trapezoid(nu * u, Y)
    # the headline m_T*, ṁ*, u*_slip are extrapolated; the profile grid's own are recorded next to them
    own = s["richardson"]["on_profile_grid"]
    assert own["holdup"] == pytest.approx(m_T, rel=1e-9)
    assert own["flow_rate"] == pytest.approx(mdot, rel=1e-9)
    assert own["slip_velocity"] == pytest.approx(u[0], rel=1e-9)
    for key, name in (("m_T_star", "holdup"), ("mdot_star", "flow_rate"), ("u_slip_star", "slip_velocity")):
        assert s[key] == s["richardson"][name]
        assert s[key] == pytest.approx(own[name], rel=2e-4) and s[key] != own[name]  # 641 points: ~1e-4 off
    assert s["nu_mean"] == pytest.approx(np.trapezoid(nu, Y), rel=1e-9)
    assert s["nu_top"] == pytest.approx(nu[-1], rel=1e-9)
    assert 0.0 <= s["locked_fraction"] <= 1.0
    if s["locked_fraction"] > 0:
        assert df["locked"].sum() > 0


def test_default_profile_png(default_run):
    png = default_run[2] / "profile.png"
    data = png.read_bytes()
    assert len(data) > 0
    assert data.startswith(PNG_MAGIC)


def test_default_terminal_table_matches_summary(default_run, default_summary):
    stdout = plain(default_run[0].stdout)
    assert "m_T*" in stdout and "ṁ*" in stdout
    printed = table_value(stdout, "ṁ*")
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    assert float(printed) == pytest.approx(default_summary["mdot_star"], abs=0.51 * 10.0**-decimals)
    assert float(printed) == float(f"{default_summary['mdot_star']:.6g}")
    assert float(table_value(stdout, "m_T*")) == float(f"{default_summary['m_T_star']:.6g}")
    assert "jnj1990-smooth" in stdout


# ---------------------------------------------------------------------------
# Other successful runs.
# ---------------------------------------------------------------------------


def test_rough_case_with_theta_and_depth_options(tmp_path):
    out = tmp_path / "rough"
    result = invoke(["solve", ROUGH, "--theta", "19", "--hd", "10", "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    assert listing(out) == ["profile.csv", "summary.json"]  # --no-plot
    s = summary_of(out)
    assert s["case"] == "jnj1990-rough"
    assert s["theta_deg"] == 19.0 and s["H_over_d"] == 10.0
    assert s["grid_points"] == 161 and s["converged"] is True  # -n 41, refined to 81 and 161
    df = pd.read_csv(out / "profile.csv")
    assert len(df) == 161
    assert s["richardson"]["on_profile_grid"]["holdup"] == pytest.approx(10.0 * np.trapezoid(df["nu"], df["Y"]),
                                                                        rel=1e-9)
    assert [p.name for p in tmp_path.iterdir()] == ["rough"]


@pytest.fixture(scope="module")
def full_theory_41(tmp_path_factory):
    out = tmp_path_factory.mktemp("full41") / "out"
    result = invoke(["solve", SMOOTH, "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    return summary_of(out)


def test_reduced_model_via_set(tmp_path, full_theory_41):
    out = tmp_path / "reduced"
    result = invoke(["solve", SMOOTH, "--set", "model.kinetic_pressure=false", "--set", "model.f4=true",
                     "--out", out, *FAST])
    assert result.exit_code == 0, result.stderr
    s = summary_of(out)
    assert s["converged"] is True
    assert s["model"]["kinetic_pressure"] is False
    assert s["model"]["f4"] is True
    assert full_theory_41["model"]["kinetic_pressure"] is True and full_theory_41["model"]["f4"] is False
    assert (s["theta_deg"], s["H_over_d"], s["grid_points"]) == (
        full_theory_41["theta_deg"], full_theory_41["H_over_d"], full_theory_41["grid_points"])
    assert not math.isclose(s["m_T_star"], full_theory_41["m_T_star"], rel_tol=1e-6)
    assert not math.isclose(s["mdot_star"], full_theory_41["mdot_star"], rel_tol=1e-6)


def test_help_explains_every_option():
    result = invoke(["solve", "--help"])
    assert result.exit_code == 0
    text = plain(result.stdout)
    for name in ["--theta", "--hd", "--set", "--start", "--grid-points", "--out", "--plot", "--no-plot",
                 "CASE_PATH"]:
        assert name.lower() in text.lower(), name
    for phrase in ["Inclination", "Depth H/d", "Override any case key", "loose", "dense",
                   "Grid points", "Output folder", "profile.png"]:
        assert phrase in text, phrase


def test_help_shows_units_of_theta_and_depth():
    text = plain(invoke(["solve", "--help"]).stdout)
    words = " ".join(text.replace("│", " ").split())  # help wraps across box lines
    assert "θ in degrees" in words and "particle diameters" in words


def test_no_plot_does_not_claim_a_png(tmp_path):
    out = tmp_path / "out"
    result = invoke(["solve", "--out", out, *FAST])
    assert result.exit_code == 0
    assert not (out / "profile.png").exists()
    assert "profile.png" not in plain(result.stdout)


# ---------------------------------------------------------------------------
# Bad input: exit 2, one line on stderr naming the source and key, nothing written.
# ---------------------------------------------------------------------------

# (id, line prefix in the smooth case file, replacement line, key named, extra text expected)
FILE_ERRORS = [
    ("unknown-key", "kinetic_pressure = ", "kinetc_pressure = true",
     "model.kinetc_pressure", "model.kinetic_pressure"),
    ("wrong-type", "grid_points = ", 'grid_points = "many"', "numerics.grid_points", "integer"),
    ("wrong-type-bool", "f4 = ", 'f4 = "yes"', "model.f4", "true or false"),
    ("e_p-high", "restitution = ", "restitution = 1.2", "material.restitution", "(0, 1]"),
    ("e_p-zero", "restitution = ", "restitution = 0.0", "material.restitution", "(0, 1]"),
    ("e_w-zero", "wall_restitution = ", "wall_restitution = 0", "base.wall_restitution", "(0, 1]"),
    ("e_w-high", "wall_restitution = ", "wall_restitution = 1.01", "base.wall_restitution", "(0, 1]"),
    ("specularity-high", "specularity = ", "specularity = 1.5", "base.specularity", "[0, 1]"),
    ("specularity-negative", "specularity = ", "specularity = -0.1", "base.specularity", "[0, 1]"),
    ("nu_min-equal-nu0", "friction_onset = ", "friction_onset = 0.65", "material.friction_onset",
     "close_packing"),
    ("nu_min-above-nu0", "friction_onset = ", "friction_onset = 0.7", "material.friction_onset",
     "close_packing"),
    ("theta-90", "theta_deg = 16", "theta_deg = 90.0", "flow.theta_deg", "(0, 90)"),
    ("theta-0", "theta_deg = 16", "theta_deg = 0", "flow.theta_deg", "(0, 90)"),
    ("depth-zero", "H_over_d = 20", "H_over_d = 0", "flow.H_over_d", "in (0, 10000]"),
    ("depth-negative", "H_over_d = 20", "H_over_d = -5.0", "flow.H_over_d", "in (0, 10000]"),
    ("unknown-base-preset", 'preset = "smooth-aluminium"', 'preset = "polished-steel"', "base.preset",
     "'160-grit', 'smooth-aluminium'"),
    ("unknown-material-preset", 'preset = "jnj1990-glass-beads"', 'preset = "sand"', "material.preset",
     "'jnj1990-glass-beads'"),
]

# (id, --set assignment, key named, extra text expected)
SET_ERRORS = [
    ("unknown-key", "model.kinetc_pressure=false", "model.kinetc_pressure", "model.kinetic_pressure"),
    ("unknown-section", "modle.f4=true", "modle", "model"),
    ("wrong-type", "flow.theta_deg=abc", "flow.theta_deg", "number"),
    ("wrong-type-bool", "model.f4=maybe", "model.f4", "true or false"),
    ("wrong-type-int", "numerics.grid_points=41.5", "numerics.grid_points", "integer"),
    ("e_p-zero", "material.restitution=0", "material.restitution", "(0, 1]"),
    ("e_p-high", "material.restitution=1.5", "material.restitution", "(0, 1]"),
    ("e_w-high", "base.wall_restitution=1.5", "base.wall_restitution", "(0, 1]"),
    ("e_w-zero", "base.wall_restitution=0", "base.wall_restitution", "(0, 1]"),
    ("specularity-high", "base.specularity=1.1", "base.specularity", "[0, 1]"),
    ("specularity-negative", "base.specularity=-0.5", "base.specularity", "[0, 1]"),
    ("nu_min-above-nu0", "material.friction_onset=0.7", "material.friction_onset", "close_packing"),
    ("nu0-below-nu_min", "material.close_packing=0.45", "material.close_packing", "friction_onset"),
    ("theta-90", "flow.theta_deg=90", "flow.theta_deg", "(0, 90)"),
    ("theta-negative", "flow.theta_deg=-3", "flow.theta_deg", "(0, 90)"),
    ("depth-zero", "flow.H_over_d=0", "flow.H_over_d", "in (0, 10000]"),
    ("unknown-base-preset", "base.preset=rough", "base.preset", "'160-grit', 'smooth-aluminium'"),
    ("unknown-material-preset", "material.preset=sand", "material.preset", "'jnj1990-glass-beads'"),
    ("unknown-start", "numerics.start=sideways", "numerics.start", "'loose', 'dense'"),
    ("malformed", "foo", "--set", "foo"),
    ("malformed-empty-key", "model.=1", "--set", "model.=1"),
]

# (id, options, text naming the option, extra text expected)
OPTION_ERRORS = [
    ("theta-95", ["--theta", "95"], "--theta", "(0, 90)"),
    ("theta-0", ["--theta", "0"], "--theta", "(0, 90)"),
    ("theta-nan", ["--theta", "nan"], "--theta", "finite"),
    ("hd-negative", ["--hd", "-1"], "--hd", "in (0, 10000]"),
    ("hd-zero", ["--hd", "0"], "--hd", "in (0, 10000]"),
    ("hd-inf", ["--hd", "inf"], "--hd", "finite"),
]


def assert_clean_case_error(result, *expected: str):
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = err_lines(result)
    assert len(lines) == 1, f"expected one line on stderr, got:\n{result.stderr}"
    for text in expected:
        assert text in lines[0], f"{text!r} not in {lines[0]!r}"
    assert "Traceback" not in result.stderr
    assert plain(result.stdout).strip() == ""





@pytest.mark.parametrize("prefix, new_line, key, extra", [e[1:] for e in FILE_ERRORS],
                         ids=[e[0] for e in FILE_ERRORS])
def test_bad_case_file(tmp_path, prefix, new_line, key, extra):
    bad = modified_case(tmp_path, prefix, new_line)
    out = tmp_path / "out"
    result = invoke(["solve", bad, "--out", out, *FAST])
    assert_clean_case_error(result, f"{bad}: {key}:", extra)
    assert_nothing_written(tmp_path, out, {bad.name})


@pytest.mark.parametrize("assignment, key, extra", [e[1:] for e in SET_ERRORS],
                         ids=[e[0] for e in SET_ERRORS])
def test_bad_set_override(tmp_path, assignment, key, extra):
    out = tmp_path / "out"
    result = invoke(["solve", "--set", assignment, "--out", out, *FAST])
    expected = ["--set", key, extra] if key == "--set" else [f"--set {key}", extra]
    assert_clean_case_error(result, *expected)
    assert_nothing_written(tmp_path, out)


def test_bad_set_override_on_a_case_file(tmp_path):
    # The override, not the file, is named when the override is what is wrong.
    out = tmp_path / "out"
    result = invoke(["solve", SMOOTH, "--set", "model.kinetic_pressure=false",
                     "--set", "base.specularity=2", "--out", out, *FAST])
    assert_clean_case_error(result, "--set base.specularity:", "[0, 1]")
    assert_nothing_written(tmp_path, out)


@pytest.mark.parametrize("options, name, extra", [e[1:] for e in OPTION_ERRORS],
                         ids=[e[0] for e in OPTION_ERRORS])
def test_bad_flow_option(tmp_path, options, name, extra):
    out = tmp_path / "out"
    result = invoke(["solve", SMOOTH, *options, "--out", out, *FAST])
    assert_clean_case_error(result, f"{name}:", extra)
    assert_nothing_written(tmp_path, out)


def test_bad_input_does_not_create_the_default_output_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in (["--theta", "95"], ["--set", "base.specularity=2"], ["--hd", "0"]):
        result = invoke(["solve", *args, *FAST])
        assert result.exit_code == 2
        assert list(tmp_path.iterdir()) == []


def test_missing_section_in_file(tmp_path):
    lines = [line for line in SMOOTH.read_text(encoding="utf-8").splitlines()
             if not line.startswith(("[flow]", "theta_deg = 16", "H_over_d = 20"))]
    bad = tmp_path / "noflow.toml"
    bad.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "out"
    result = invoke(["solve", bad, "--out", out, *FAST])
    assert_clean_case_error(result, f"{bad}: flow:", "missing required section")
    assert_nothing_written(tmp_path, out, {bad.name})


def test_error_text_is_printed_verbatim(tmp_path):
    bad = modified_case(tmp_path, "restitution = ", "restitution = 1.2", name="case[bold].toml")
    result = invoke(["solve", bad, "--out", tmp_path / "out", *FAST])
    assert result.exit_code == 2
    assert f"{bad}: material.restitution:" in plain(result.stderr)


# Typer/Click usage errors: a boxed message; check the exit code and the option name.
USAGE_ERRORS = [
    ("start-sideways", ["--start", "sideways"], ["--start", "sideways"]),
    ("grid-points-2", ["--grid-points", "2"], ["--grid-points"]),
    ("theta-not-a-number", ["--theta", "abc"], ["--theta"]),
]


def test_missing_case_file_is_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    result = invoke(["solve", "missing.toml", "--out", out, "--no-plot"])
    assert_clean_case_error(result, "missing.toml:", "no such file")
    assert_nothing_written(tmp_path, out)


@pytest.mark.parametrize("options, names", [e[1:] for e in USAGE_ERRORS], ids=[e[0] for e in USAGE_ERRORS])
def test_usage_errors(tmp_path, monkeypatch, options, names):
    monkeypatch.chdir(tmp_path)  # "missing.toml" is relative to here, and short enough not to wrap
    out = tmp_path / "out"
    result = invoke(["solve", *options, "--out", out, "--no-plot"])
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    text = plain(result.stderr)
    for name in names:
        assert name in text, f"{name!r} not in:\n{text}"
    assert "Traceback" not in text
    assert_nothing_written(tmp_path, out)


# ---------------------------------------------------------------------------
# Non-convergence: exit 1, a message with what was tried, no result files.
# ---------------------------------------------------------------------------


def test_no_steady_solution_below_wall_friction_angle(tmp_path):
    out = tmp_path / "out"
    result = invoke(["solve", SMOOTH, "--theta", "12", "--out", out, *FAST])
    assert result.exit_code == 1, (result.stdout, result.stderr)
    lines = err_lines(result)
    assert len(lines) == 1, result.stderr
    msg = lines[0]
    for text in ["scan", "δ", "12.3", "θ = 12", "H/d = 20", "kinetic_pressure"]:
        assert text in msg, f"{text!r} not in {msg!r}"
    assert plain(result.stdout).strip() == ""
    assert_nothing_written(tmp_path, out)


def test_newton_iteration_limit(tmp_path):
    out = tmp_path / "out"
    result = invoke(["solve", "--set", "numerics.max_iterations=1", "--out", out, *FAST])
    assert result.exit_code == 1, (result.stdout, result.stderr)
    lines = err_lines(result)
    assert len(lines) == 1, result.stderr
    msg = lines[0]
    for text in ["residual", "iterations", "θ = 16", "H/d = 20", "kinetic_pressure"]:
        assert text in msg, f"{text!r} not in {msg!r}"
    m = re.search(r"residual ([0-9.eE+-]+) after (\d+) iterations", msg)
    assert m, msg
    assert float(m.group(1)) > 0 and int(m.group(2)) == 1
    assert plain(result.stdout).strip() == ""
    assert_nothing_written(tmp_path, out)
