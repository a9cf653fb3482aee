"""``chute compare``: reading measurement files, comparing points with computed curves.

All "measurements" here are SYNTHETIC: generated from the model itself
(:func:`chutecli.analysis.synthetic.make_synthetic`, exact states located on
the stable branches to solver tolerance) with or without seeded noise.  No
measured data are used or claimed.

Everything is traced at N = 41 over H/d 1–30 on the smooth base at 16°
(table 2 values), where the curve folds: ṁ* in about [15.3, 18.7] is carried
by two or three stable states (checked from the traced intervals below).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from chutecli.analysis.compare import branch_curves, compare_points, metrics
from chutecli.analysis.curves import curves_for, hd_range_for, states_at_levels
from chutecli.analysis.synthetic import add_noise, make_synthetic, write_synthetic
from chutecli.data import DataError, read_curve_data, read_profile_data, scales
from cli_support import PNG_MAGIC, SMOOTH, assert_nothing_written, err_lines, invoke, plain

N = 41
HD = (1.0, 30.0)
THETA = 16.0
HOLDUPS = [0.4, 0.8, 1.5, 3.0, 5.0, 8.0, 12.0, 16.0]
IN_HYSTERESIS = [16.5, 17.5]  # ṁ* between the fold's minimum and maximum at 16° (three stable states)
OUTSIDE = [3.0, 30.0]


def _with_lines(frame):
    return frame.assign(line=np.arange(2, 2 + len(frame)))


@pytest.fixture(scope="module")
def curves16(smooth_case):
    return curves_for(smooth_case, [THETA], HD, N)


@pytest.fixture(scope="module")
def exact16(smooth_case):
    """Noise-free synthetic points at 16°: at fixed hold-ups, and at fixed feeds in and out of the hysteresis."""
    hold = make_synthetic(smooth_case, [THETA], noise=0.0, grid_points=N, H_over_d_range=HD, targets={THETA: HOLDUPS})
    feed = make_synthetic(smooth_case, [THETA], noise=0.0, grid_points=N, H_over_d_range=HD, by="flow_rate",
                          targets={THETA: IN_HYSTERESIS + OUTSIDE})
    return _with_lines(hold), _with_lines(feed)


# ---------------------------------------------------------------------------
# Reading data files
# ---------------------------------------------------------------------------

GOOD = "theta_deg,m_T_star,mdot_star,entry\n16,2.0,3.0,dense\n16,4.0,8.0,loose\n"


def _write(tmp_path, text, name="data.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_reads_a_good_file_with_default_uncertainties(tmp_path, smooth_case):
    path = _write(tmp_path, "# a comment line\n\n" + GOOD)
    ds = read_curve_data(path, smooth_case)
    f = ds.frame
    assert list(f["line"]) == [4, 5]  # the file's own line numbers (comment and blank line counted)
    assert list(f["entry"]) == ["dense", "loose"]
    assert np.allclose(f["m_T_star_err"], 0.05 * f["m_T_star"])
    assert np.allclose(f["mdot_star_err"], 0.05 * f["mdot_star"])
    assert "default" in ds.used["σ(m_T*)"] and ds.used["m_T*"] == "m_T_star"


@pytest.mark.parametrize("text, line, column, why", [
    ("theta_deg,m_T_star\n16,2\n", 1, "mdot_star", "missing"),
    ("m_T_star,mdot_star\n2,3\n", 1, "theta_deg", "missing"),
    ("theta_deg,m_T_star,mdot_star\n16,2,3\n16,abc,3\n", 3, "m_T_star", "not a number"),
    ("theta_deg,m_T_star,mdot_star\n16,2,3\n16,-1.5,3\n", 3, "m_T_star", "must be > 0"),
    ("theta_deg,m_T_star,mdot_star\n16,2,nan\n", 2, "mdot_star", "not a finite number"),
    ("theta_deg,m_T_star,mdot_star\n95,2,3\n", 2, "theta_deg", "(0, 90)"),
    ("theta_deg,m_T_star,mdot_star\n0,2,3\n", 2, "theta_deg", "(0, 90)"),
    ("theta_deg,m_T_star,mdot_star\n16,,3\n", 2, "m_T_star", "empty"),
    ("theta_deg,m_T_star,mdot_star,entry\n16,2,3,gate\n", 2, "entry", "dense"),
    ("theta_deg,m_T_star,mdot_star,mdot_star_err\n16,2,3,-0.1\n", 2, "mdot_star_err", "must be > 0"),
    ("theta_deg,m_T_star,mdot_star\n16,2,3\n16,2\n", 3, None, "expected 3 fields"),
    ("theta_deg,m_T_star,m_T_star\n16,2,3\n", 1, "m_T_star", "twice"),
    ("# only a comment\n", 1, None, "empty file"),
])
def test_each_kind_of_bad_data_names_file_line_and_column(tmp_path, smooth_case, text, line, column, why):
    path = _write(tmp_path, text)
    with pytest.raises(DataError) as info:
        read_curve_data(path, smooth_case)
    exc = info.value
    msg = str(exc)
    assert "\n" not in msg
    assert exc.line == line and exc.column == column
    prefix = f"{path}: line {line}" + (f": column {column}" if column else "")
    assert msg.startswith(prefix + ": "), msg
    assert why in msg


def test_dimensional_columns_are_converted_with_the_case_material(tmp_path, smooth_case):
    """By hand: d = 0.001 m, ρp = 2900 kg/m³, g = 9.81 m/s².  ρp d = 2.9 kg/m²;
    ρp d √(g d) = 2.9 × √(0.00981) = 2.9 × 0.0990454 = 0.2872317 kg/(m s)."""
    path = _write(tmp_path, "theta_deg,holdup_kg_m2,flow_rate_kg_m_s,holdup_kg_m2_err\n"
                            "16,2.9,0.2872317,0.29\n16,14.5,2.872317,\n")
    ds = read_curve_data(path, smooth_case)
    f = ds.frame
    assert f["m_T_star"].tolist() == pytest.approx([1.0, 5.0], rel=1e-12)
    assert f["mdot_star"].tolist() == pytest.approx([1.0, 10.0], rel=1e-6)
    assert f["m_T_star_err"].tolist() == pytest.approx([0.1, 0.25], rel=1e-12)  # given, then 5 % default
    assert f["mdot_star_err"].tolist() == pytest.approx([0.05, 0.5], rel=1e-6)
    assert scales(smooth_case) == pytest.approx((2.9, 0.2872317), rel=1e-6)
    assert "holdup_kg_m2" in ds.used["m_T*"] and "ρp = 2900 kg/m³" in ds.used["m_T*"]
    assert "flow_rate_kg_m_s" in ds.used["ṁ*"]


def test_dimensionless_columns_win_and_the_others_are_reported_ignored(tmp_path, smooth_case):
    path = _write(tmp_path, "theta_deg,m_T_star,mdot_star,holdup_kg_m2,note\n16,2,3,99,x\n")
    ds = read_curve_data(path, smooth_case)
    assert ds.frame["m_T_star"].iloc[0] == 2.0
    assert set(ds.ignored) == {"holdup_kg_m2", "note"}
    assert "ignored columns" in ds.describe()


def test_profile_file_reading(tmp_path):
    path = _write(tmp_path, "theta_deg,m_T_star,y_over_d,u_over_sqrt_gd\n16,8,0,1.0\n16,8,5,2.0\n")
    ds = read_profile_data(path)
    assert ds.frame["u_err"].tolist() == pytest.approx([0.1, 0.2])
    bad = _write(tmp_path, "theta_deg,m_T_star,y_over_d,u_over_sqrt_gd\n16,8,-1,1.0\n", "bad.csv")
    with pytest.raises(DataError, match=r"line 2: column y_over_d: must be >= 0"):
        read_profile_data(bad)
    none = _write(tmp_path, "theta_deg,y_over_d,u_over_sqrt_gd\n16,1,1.0\n", "none.csv")
    with pytest.raises(DataError, match=r"line 1: column m_T_star: missing"):
        read_profile_data(none)


# ---------------------------------------------------------------------------
# Comparison on synthetic data
# ---------------------------------------------------------------------------

def test_branches_rebuilt_from_rows_share_their_end_points(curves16):
    res = curves16[THETA]
    bcs = branch_curves(res)
    assert len(bcs) == len(res.branches)
    for a, b in zip(bcs[:-1], bcs[1:]):
        if a.curve == b.curve:
            assert a.m[-1] == b.m[0] and a.q[-1] == b.q[0]


def test_noise_free_synthetic_data_give_near_zero_error(curves16, exact16, smooth_case):
    """The synthetic points are exact states of the same discretisation (N = 41); the comparison
    interpolates between traced points (PCHIP in arclength, steps Δs ≤ 0.15), which is all the
    error left: about 1e-4 relative here (max 2.4e-4), so 1e-3 is a safe bound."""
    hold, _ = exact16
    rows = compare_points(hold, curves16, smooth_case.base.wall_friction_angle_deg)
    m = metrics(rows)["overall"]
    print(f"noise-free: rms {m['rms_rel_error_mdot']:.2e}, max {m['max_rel_error_mdot']:.2e}, "
          f"median distance {m['median_scaled_distance']:.2e}")
    assert m["n_points"] == len(hold) >= len(HOLDUPS)
    assert m["n_predicted"] == m["n_points"]
    assert m["rms_rel_error_mdot"] < 1e-3 and m["max_rel_error_mdot"] < 1e-3
    assert abs(m["bias_rel_mdot"]) < 1e-3
    assert m["fraction_within_error"] == 1.0
    assert rows["scaled_distance"].max() < 0.02
    # each point is predicted on the branch it was generated on
    assert (rows["branch_pred"].to_numpy() == hold["branch_true"].to_numpy()).all()


def test_hysteresis_flags(curves16, exact16, smooth_case):
    res = curves16[THETA]
    three = [(lo, hi) for lo, hi, n in res.intervals if n == 3]
    for q in IN_HYSTERESIS:
        assert any(lo < q < hi for lo, hi in three), (q, res.intervals)
    for q in OUTSIDE:
        assert not any(lo <= q <= hi for lo, hi, _ in res.intervals)
    _, feed = exact16
    rows = compare_points(feed, curves16, smooth_case.base.wall_friction_angle_deg)
    inside = rows[feed["mdot_star"].round(6).isin(IN_HYSTERESIS).to_numpy()]
    outside = rows[feed["mdot_star"].round(6).isin(OUTSIDE).to_numpy()]
    assert len(inside) == 3 * len(IN_HYSTERESIS)  # three stable states carry each of these feeds
    assert inside["in_multiplicity"].all() and (inside["n_stable_at_mdot"] == 3).all()
    assert (inside["multiplicity_mdot_min"] < inside["mdot_star"]).all()
    assert (inside["multiplicity_mdot_max"] > inside["mdot_star"]).all()
    assert inside["flag"].str.contains("hysteresis").all()
    assert len(outside) == len(OUTSIDE)
    assert not outside["in_multiplicity"].any() and (outside["n_stable_at_mdot"] == 1).all()
    assert outside["multiplicity_mdot_min"].isna().all()
    assert rows["within_error"].all() and rows["rel_error_mdot"].abs().max() < 1e-3
    # at the hold-up of a point on the middle stable branch, other branches (stable and not) have states too
    middle = inside[inside["branch_pred"] == inside["branch_pred"].median()]
    items = middle["mdot_all_branches"].iloc[0].split(";")
    assert len(items) >= 2 and any(i.endswith(":U") for i in items)


def test_noisy_synthetic_data_give_plausible_metrics(smooth_case, curves16):
    """5 % Gaussian noise on both m_T* and ṁ*, error bars ±5 %.  For a point scattered about a
    straight branch, the scaled distance to it is |N(0, 1)| (the component of a 2-D standard normal
    across the branch), so 68 % should be within error; curvature and nearby branches can only
    raise that.  ṁ* at the *measured* hold-up is off by the ṁ* noise plus the slope times the
    hold-up noise: a relative rms of about 0.05·√(1 + k²) ≈ 0.07–0.09 for d ln ṁ/d ln m = k ≈ 1–1.5."""
    targets = list(np.geomspace(0.35, 15.0, 40))
    exact = make_synthetic(smooth_case, [THETA], noise=0.0, grid_points=N, H_over_d_range=HD, targets={THETA: targets})
    noisy = _with_lines(add_noise(exact, 0.05, 7, smooth_case.base.name))
    assert (noisy["source"] == "synthetic").all()
    rows = compare_points(noisy, curves16, smooth_case.base.wall_friction_angle_deg)
    m = metrics(rows)["overall"]
    print(f"5 % noise, {m['n_points']} points: within error {m['fraction_within_error']:.2f}, "
          f"rms {m['rms_rel_error_mdot']:.3f}, bias {m['bias_rel_mdot']:+.3f}")
    assert m["n_points"] >= 40
    assert 0.5 <= m["fraction_within_error"] <= 0.95
    assert 0.03 <= m["rms_rel_error_mdot"] <= 0.2
    assert abs(m["bias_rel_mdot"]) < 0.05
    assert 0.5 < np.sqrt(np.mean(rows["residual"] ** 2)) < 1.5  # the distance is in units of the error bars
    # the effective-variance ṁ* residual agrees with the signed distance to first order
    both = rows[rows["branch_pred"] == rows["branch_nearest"]]
    assert np.corrcoef(both["residual"], both["residual_mdot"])[0, 1] > 0.9


def test_metrics_per_entry_and_base_and_points_at_or_below_the_wall_friction_angle(smooth_case, curves16, exact16):
    hold, _ = exact16
    frame = hold.copy()
    frame["entry"] = ["dense", "loose"] * (len(frame) // 2) + ["dense"] * (len(frame) % 2)
    frame["base"] = "smooth"
    low = frame.iloc[[0]].assign(theta_deg=12.0, line=99)  # δ = 12.3° on smooth aluminium
    frame = pd.concat([frame, low], ignore_index=True)
    results = {**curves16, **curves_for(smooth_case, [12.0], HD, N)}
    assert results[12.0] is None  # no steady flow traced below the wall friction angle
    rows = compare_points(frame, results, smooth_case.base.wall_friction_angle_deg)
    m = metrics(rows)
    assert set(m["by_theta"]) == {"12", "16"}
    assert set(m["by_entry"]) == {"dense", "loose"} and set(m["by_base"]) == {"smooth"}
    assert m["by_entry"]["dense"]["n_points"] + m["by_entry"]["loose"]["n_points"] == len(frame)
    last = rows.iloc[-1]
    assert "theta<=delta" in last["flag"] and "no curve" in last["flag"]
    assert not last["within_error"] and math.isnan(last["mdot_pred"])
    assert m["overall"]["n_no_curve"] == 1 and m["overall"]["n_predicted"] == len(frame) - 1
    assert m["overall"]["fraction_within_error"] == pytest.approx((len(frame) - 1) / len(frame))
    assert m["by_theta"]["16"]["fraction_within_error"] == 1.0


def test_hd_range_from_the_data(smooth_case):
    assert hd_range_for([4.0, 6.0], smooth_case) == pytest.approx((2.0, 50.0))
    assert hd_range_for([0.5, 30.0], smooth_case) == pytest.approx((1.0, 60.0))  # clipped to the case's range


# ---------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------

def test_cli_compare_writes_tables_and_figures(tmp_path, exact16, smooth_case, curves16):
    hold, _ = exact16
    data = tmp_path / "synthetic.csv"
    write_synthetic(hold.drop(columns="line"), data, "noise-free test data")
    out = tmp_path / "cmp"
    res = invoke(["compare", SMOOTH, "--data", data, "-n", N, "--hd", "1:30", "--out", out])
    assert res.exit_code == 0, res.stderr
    text = plain(res.stdout)
    assert "SYNTHETIC" in text and "wrote" in text
    rows = pd.read_csv(out / "comparison.csv")
    assert len(rows) == len(hold) and (rows["source"] == "synthetic").all()
    assert rows["within_error"].all()
    m = json.loads((out / "metrics.json").read_text())
    for key in ("n_points", "rms_rel_error_mdot", "max_rel_error_mdot", "bias_rel_mdot", "fraction_within_error"):
        assert key in m["overall"] and key in m["by_theta"]["16"]
    assert m["overall"]["rms_rel_error_mdot"] < 1e-3
    assert m["data"]["source"] == "synthetic" and m["H_over_d_range"] == [1.0, 30.0]
    assert (out / "compare.png").read_bytes()[:8] == PNG_MAGIC


def test_cli_compare_velocity_profiles(tmp_path, exact16, smooth_case):
    """A synthetic profile: the model's own velocity at m_T* = 8 (16°), sampled at every 4th node."""
    hold, _ = exact16
    state = states_at_levels(smooth_case, THETA, "holdup", [8.0], HD, N)[8.0]
    assert len(state) == 1
    sol = state[0]["solution"]
    prof = pd.DataFrame({"theta_deg": THETA, "m_T_star": 8.0, "y_over_d": sol.y_over_d[::4],
                         "u_over_sqrt_gd": sol.u_over_sqrt_gd[::4], "source": "synthetic"})
    ppath = tmp_path / "profiles.csv"
    prof.to_csv(ppath, index=False)
    data = tmp_path / "synthetic.csv"
    hold.drop(columns="line").to_csv(data, index=False)
    out = tmp_path / "cmp"
    res = invoke(["compare", SMOOTH, "--data", data, "--profiles", ppath, "-n", N, "--hd", "1:30", "--out", out])
    assert res.exit_code == 0, res.stderr
    table = pd.read_csv(out / "profiles.csv")
    best = table[table["best"]]
    assert len(best) == 1 and best["rms_rel_error_u"].iloc[0] < 1e-6
    assert best["fraction_within_error_u"].iloc[0] == 1.0
    assert (out / "profiles.png").read_bytes()[:8] == PNG_MAGIC
    assert "profile θ = 16°" in plain(res.stdout)


@pytest.mark.parametrize("text, column", [
    ("theta_deg,m_T_star\n16,2\n", "mdot_star"),
    ("theta_deg,m_T_star,mdot_star\n16,2,3\n16,two,3\n", "m_T_star"),
    ("theta_deg,m_T_star,mdot_star\n16,-2,3\n", "m_T_star"),
    ("theta_deg,m_T_star,mdot_star\n120,2,3\n", "theta_deg"),
])
def test_cli_bad_data_exits_2_with_one_line_and_writes_nothing(tmp_path, text, column):
    data = tmp_path / "bad.csv"
    data.write_text(text)
    out = tmp_path / "cmp"
    res = invoke(["compare", SMOOTH, "--data", data, "-n", N, "--out", out])
    assert res.exit_code == 2
    lines = err_lines(res)
    assert len(lines) == 1 and str(data) in lines[0] and f"column {column}" in lines[0] and "line " in lines[0]
    assert_nothing_written(tmp_path, out, {"bad.csv"})


def test_cli_exits_1_when_no_curve_can_be_traced(tmp_path):
    data = tmp_path / "low.csv"
    data.write_text("theta_deg,m_T_star,mdot_star\n12,2,3\n")  # below δ = 12.3°: no steady flow
    out = tmp_path / "cmp"
    res = invoke(["compare", SMOOTH, "--data", data, "-n", N, "--hd", "1:30", "--out", out])
    assert res.exit_code == 1
    assert "no computed curve" in plain(res.stderr)
    assert_nothing_written(tmp_path, out, {"low.csv"})
