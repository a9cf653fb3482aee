"""The regime map (chutecli.workflows.map, analysis.regime_map, numerics.chute_folds) on the chute.

The map's folds are zeros of the discrete equations plus the fold condition;
the sweep's are located by its event search along each traced curve.  Both
on the same grid must agree to far better than 1e-6 wherever a locus passes
(the sweeps the map runs with ``check`` are ordinary sweeps, independent of
the loci).
"""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.case import load_case
from chutecli.numerics.chute_folds import case_key, parameters_at
from chutecli.workflows import map as regime_map
from tests.cli_support import ROUGH, SMOOTH, invoke, plain


@pytest.mark.parametrize("name, value", [("theta", 15.7), ("specularity", 0.31), ("e_w", 0.83), ("Fr", 0.7),
                                         ("alpha", 2.4)])
def test_second_parameter_changes_the_groups_as_the_case_file_would(name, value):
    case = load_case(SMOOTH)
    other = case.with_flow(theta_deg=value) if name == "theta" else case.replace(**{case_key(name): value})
    assert parameters_at(case.flow_parameters(), name, value, case.material.friction_coefficient_dyn_cm2) == \
        other.flow_parameters()


@pytest.fixture(scope="module")
def smooth_map():
    # One start at 15.55°, six ordinary sweeps at 15.16 … 15.94° (none at the start)
    return regime_map(load_case(SMOOTH), theta_deg=(15.0, 16.1), H_over_d_range=(2.5, 20.0), starts=1, check=6,
                      grid_points=41)


def test_map_folds_equal_the_sweeps_folds_at_six_inclinations_along_each_locus(smooth_map):
    chk = smooth_map.check
    # every fold a check sweep located lies on a locus, and every locus point there has a sweep fold
    assert (chk["locus"] >= 0).all() and chk["sweep_value"].notna().all()
    assert len(smooth_map.loci_summary) == 6  # mdot* max/min, H/d turns, m_T* extrema: one fold pair each
    for locus, rows in chk.groupby("locus"):
        assert len(set(rows["theta_deg"])) == 6, locus
        assert rows["relative_difference"].max() < 1e-6, rows
    assert chk["relative_difference"].max() < 1e-9  # as measured: ≤ 2e-11 (both are converged to 1e-10)


def test_map_loci_are_continuous_over_the_range_and_end_at_its_edges(smooth_map):
    m = smooth_map.map
    assert set(m["kind"]) == {"mdot_max", "mdot_min", "H_over_d_turn", "m_T_turn"}
    for row in smooth_map.loci_summary:
        assert (row["end_low"], row["end_high"]) == ("left the range of q", "left the range of q"), row
        th = m[m["locus"] == row["locus"]]["theta_deg"]
        assert th.min() == pytest.approx(15.0, abs=1e-8) and th.max() == pytest.approx(16.1, abs=1e-8)
    assert smooth_map.cusps.empty  # the pairs persist over 15–16.1° (the first cusp is at 16.46°)
    # the hysteresis interval at the start: between the mdot* minimum and maximum, 2-3 stable states
    start = m[m["point"] == "start"].set_index("kind")
    lo, hi = start.loc["mdot_min", "mdot_star"], start.loc["mdot_max", "mdot_star"]
    reg = smooth_map.regions
    reg = reg[np.isclose(reg["theta_deg"], 15.55)]
    multi = reg[reg["stable_states"] >= 2]
    # the regions come from the sweep's own extrema (located to 1e-9 in arclength), the map's from
    # Newton on the fold system: they agree to ~1e-11 (7e-12 measured)
    assert multi["mdot_star_min"].min() == pytest.approx(lo, rel=1e-9)
    assert multi["mdot_star_max"].max() == pytest.approx(hi, rel=1e-9)
    assert start.loc["mdot_max", "stable_states"] == 2 and start.loc["mdot_min", "stable_states"] == 2


def test_map_files(smooth_map, tmp_path):
    import json

    import pandas as pd

    smooth_map.to_files(tmp_path)
    m = pd.read_csv(tmp_path / "map.csv")
    assert list(m.columns[:9]) == ["locus", "kind", "theta_deg", "parameter", "parameter_value", "H_over_d",
                                   "m_T_star", "mdot_star", "stable_states"]
    assert m["parameter"].isna().all() and m["parameter_value"].isna().all()  # θ is the second parameter
    meta = json.loads((tmp_path / "map.json").read_text())
    assert meta["second_parameter"] == "theta" and len(meta["loci"]) == 6
    assert len(meta["regions_at"]) == 15 and meta["regions_at"][0] == 15.0
    assert meta["check_max_relative_difference"] < 1e-6
    for name in ("cusps.csv", "regions.csv", "check.csv", "map.png"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("args, needle", [
    (["--theta", "14:18", "--range", "0.2:0.3"], "--range"),
    (["--vary", "gravity", "--range", "0:1"], "--vary"),
    (["--vary", "e_w"], "--range"),
    ([], "--theta"),
    (["--theta", "18:14"], "--theta"),
])
def test_map_bad_options_are_one_line_exit_2(args, needle, tmp_path):
    res = invoke(["map", SMOOTH, *args, "--out", tmp_path / "m"])
    assert res.exit_code == 2
    text = plain(res.output)
    assert needle in text and "Traceback" not in text
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_map_command_writes_the_map(tmp_path):
    res = invoke(["map", SMOOTH, "--theta", "15:15.6", "--hd", "2:30", "-n", "41", "--starts", "1", "--regions", "3",
                  "--out", tmp_path / "m", "--jobs", "2"])
    assert res.exit_code == 0, res.output
    for name in ("map.csv", "cusps.csv", "regions.csv", "map.json", "map.png"):
        assert (tmp_path / "m" / name).exists()
    import pandas as pd

    assert sorted(set(pd.read_csv(tmp_path / "m" / "regions.csv")["theta_deg"])) == pytest.approx([15.0, 15.3, 15.6])


@pytest.mark.slow
def test_h_over_d_turning_cusp_is_where_the_fold_pair_is_born():
    """The cusp of the H/d-turn locus near 16.46° (smooth, N = 41): the pair of turning points exists just
    above θ_c and not just below, and the cusp is the same located from either side."""
    from chutecli.analysis import regime_map as rm

    case = load_case(SMOOTH)
    res = regime_map(case, theta_deg=(16.3, 16.6), H_over_d_range=(2.0, 30.0), starts=2, grid_points=41)
    cusps = res.cusps[res.cusps["kind_before"] == "H_over_d_turn"]
    assert len(cusps) >= 1
    c = cusps.iloc[0]
    th, A = c["theta_deg"], c["H_over_d"]
    setup = rm.MapSetup(case, "theta", (16.3, 16.6), (2.0, 30.0), 41)
    assert c["extremum"] == "min"  # the pair exists above θ_c
    near = []
    # 0.02° either side: closer above, the S of the curve is too small for the sweep's steps to see
    # (its two turning points lie within one step), which is what the continued locus does not need
    for q in (th - 0.02, th + 0.02):
        _, starts = rm.initial_sweep(setup, q)
        near.append([np.exp(s.p) for s in starts if s.kind == "H_over_d_turn" and abs(np.exp(s.p) / A - 1) < 0.05])
    # (the main pair's turning points lie 8 % and more away from A there)
    assert near[0] == [] and len(near[1]) == 2


@pytest.mark.slow
def test_map_in_the_wall_restitution_at_fixed_inclination():
    res = regime_map(load_case(ROUGH), theta_deg=18.0, vary="e_w", vary_range=(0.7, 0.8), starts=1, check=2,
                     grid_points=41)
    assert res.parameter == "e_w" and (res.map["parameter"] == "e_w").all()
    assert (res.map["theta_deg"] == 18.0).all()
    matched = res.check["relative_difference"].dropna()
    assert len(matched) >= 4 and matched.max() < 1e-6


@pytest.mark.parametrize("surface, name", [("force-balance", "flow_rate"), ("force-balance", "holdup"),
                                           ("asymptotic", "flow_rate"), ("asymptotic", "holdup")])
def test_functional_gradient_equals_the_row_by_row_complex_step(surface, name):
    """The O(N) ∂m/∂x of the map's ṁ*/m_T* extrema against the complex step of the whole functional in every
    unknown separately (an independent evaluation through ChuteFamily.functionals), at a solved state; the
    asymptotic surface has a tail that depends on the top node's ν, T and u."""
    from chutecli.analysis import regime_map as rm
    from chutecli.numerics import discretisation as disc

    case = load_case(SMOOTH).replace(**{"model.free_surface": surface})
    setup = rm.MapSetup(case, "theta", (15.0, 16.0), (2.0, 30.0), 41)
    grid = setup.grid()
    chute = setup.chute(grid)
    Y = grid.Y  # a smooth layer, dense at the base, loose and hot at the top (any state tests a gradient)
    x, p = disc.join(3.0 * Y**0.7 + 0.5, -2.0 + 1.5 * Y, 1.0 - Y, 0.3 * (1.0 - Y), 2.0 - 3.0 * Y**2), np.log(12.0)
    m, m_x, _, _ = chute.functional_gradient(name, x, p, 15.5)
    fam = chute.family(15.5)
    n, h = x.size, 1e-30
    X = np.tile(x.astype(complex), (n, 1))
    X[np.arange(n), np.arange(n)] += 1j * h
    ref = np.imag(fam.functionals(X, p)[name]) / h
    assert m == pytest.approx(float(np.real(fam.functionals(x, p)[name])), rel=1e-15)
    assert np.max(np.abs(m_x - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert np.count_nonzero(ref) >= x.size // 5  # z of every node enters (and u for ṁ*)
    if surface == "asymptotic":
        assert ref[-4] != 0.0  # ln T at the top (the tail's thickness)


def test_a_step_collapse_next_to_a_singular_point_of_its_locus_says_so():
    """The e_w map's ṁ* maximum that collapses at e_w = 0.91676 (rough 18°, N = 41) does so just past the
    singular point its locus found at 0.916763 (as measured); a collapse elsewhere keeps its reason."""
    from types import SimpleNamespace

    from chutecli.analysis.regime_map import near_singular_point

    why = "step collapse (…) at e_w = 0.91676 (the lock point is not at a grid node: 1.9e-02; cause not identified)"
    rows = [{"locus": 2, "meaning": "singular point of the curves (…)", "parameter_value": 0.916763,
             "theta_deg": 18.0, "H_over_d": 26.8154}]
    end = SimpleNamespace(q=0.91676, values={"H_over_d": 26.6952})
    said = near_singular_point(SimpleNamespace(index=2), why, end, rows, "e_w")
    assert "just past the singular point" in said and "0.916763" in said and "not identified" not in said
    assert near_singular_point(SimpleNamespace(index=3), why, end, rows, "e_w") == why  # another locus's
    far = SimpleNamespace(q=0.90, values={"H_over_d": 26.6952})
    assert near_singular_point(SimpleNamespace(index=2), why, far, rows, "e_w") == why


def _stable_count(branches, f, rel=1e-5):
    """Stable states of an ordinary sweep carrying feed f, a branch's end within ``rel`` of f included (the
    sweep locates the ṁ* of an m_T* extremum to ~1e-6): straight from its branches, not from regions.csv."""
    b = branches[branches["stable"] & ~branches["negligible"]]
    return int(((b["mdot_star_min"] * (1 - rel) <= f) & (f <= b["mdot_star_max"] * (1 + rel))).sum())


def _one_grid(case):
    """The map (loci and regions) is on the trace grid's own terms; chute sweep extrapolates by default."""
    return case.replace(**{"numerics.richardson": False})


#: The sweep locates an m_T* extremum to ~1e-9 in arclength, where ṁ* is linear in arclength: its ṁ* is ~1e-6
#: off (measured 1.03e-6 at 15.275°); the map's is the fold system's, to solver tolerance.  ṁ* extrema (quadratic
#: there) and the H/d range ends agree to far better.
MT_FOLD_MDOT = 3e-6


def _edge_tolerance(at, f):
    """rel tolerance of a regions.csv edge f against a sweep's: MT_FOLD_MDOT at an m_T* fold of the map there."""
    mt = at[at["kind"] == "m_T_turn"]["mdot_star"].to_numpy()
    return MT_FOLD_MDOT if np.any(np.abs(mt / f - 1.0) < 1e-5) else 1e-9


# 15.275°, 15.6875°, 15.9625° are values of the default region grid (9 over 15–16.1°) that are neither the start
# (15.55°) nor a check sweep (15.157 … 15.943°): the map carries the nearest sweep's stable branches there along
# the loci (and the H/d range ends along fixed-depth tracks), no sweep is run there
@pytest.mark.parametrize("theta", [15.275, 15.6875])
def test_regions_between_the_starting_sweeps_equal_an_ordinary_sweep_there(smooth_map, theta):
    from chutecli.analysis.regime_map import region_rows
    from chutecli.workflows import sweep

    assert any(abs(q - theta) < 1e-12 for q in smooth_map.regions_derived)  # carried, not swept
    case = _one_grid(load_case(SMOOTH))
    sw = sweep(case, theta_deg=theta, H_over_d_range=(2.5, 20.0), grid_points=41)
    mine = smooth_map.regions[np.isclose(smooth_map.regions["theta_deg"], theta, rtol=0, atol=1e-12)]
    theirs = region_rows(sw.inclinations[0], theta, delta_deg=case.base.wall_friction_angle_deg)
    at = smooth_map.map[np.isclose(smooth_map.map["theta_deg"], theta, rtol=0, atol=1e-12)]
    assert len(mine) == len(theirs) >= 5
    for (_, a), b in zip(mine.iterrows(), theirs):
        assert (a["stable_states"], a["regimes"]) == (b["stable_states"], b["regimes"])
        for key in ("mdot_star_min", "mdot_star_max"):
            if b[key] > 0 and np.isfinite(b[key]):
                assert a[key] == pytest.approx(b[key], rel=_edge_tolerance(at, b[key])), (key, b)
    # and the hysteresis interval there is bounded by the loci's ṁ* minimum and maximum at that θ (located by
    # Newton on the fold system, independently of the sweep): to the sweeps' accuracy of ṁ* extrema
    m = smooth_map.map
    at = m[np.isclose(m["theta_deg"], theta, rtol=0, atol=1e-12)].set_index("kind")
    multi = mine[mine["stable_states"] >= 2]
    assert multi["mdot_star_min"].min() == pytest.approx(at.loc["mdot_min", "mdot_star"], rel=1e-9)
    assert multi["mdot_star_max"].max() == pytest.approx(at.loc["mdot_max", "mdot_star"], rel=1e-9)


@pytest.mark.parametrize("theta", [15.1375, 15.6875, 15.9625])
def test_stable_states_along_the_loci_equal_an_ordinary_sweeps_count(smooth_map, theta):
    from chutecli.workflows import sweep

    m = smooth_map.map
    at = m[np.isclose(m["theta_deg"], theta, rtol=0, atol=1e-12)]
    assert len(at) == 6 and set(at["point"]) == {"region"}  # one crossing of each locus at a region value
    branches = sweep(_one_grid(load_case(SMOOTH)), theta_deg=theta, H_over_d_range=(2.5, 20.0), grid_points=41).branches
    for _, r in at.iterrows():
        assert r["stable_states"] == _stable_count(branches, r["mdot_star"]), r
    # the feeds at the ṁ* fold pair's ends are carried by 2 states (the fold state and one on another branch)
    assert set(at[at["kind"].str.startswith("mdot")]["stable_states"]) == {2}


def test_stable_states_are_filled_at_every_point(smooth_map):
    m = smooth_map.map
    assert smooth_map.cusps.empty and m["stable_states"].notna().all()  # no event in 15–16.1°: all carried
    assert len(set(np.round(smooth_map.regions["theta_deg"], 9))) == 15  # 9 region values (one the start) + 6 checks
    assert len(smooth_map.sweeps) == 7  # the start and the check sweeps: no region value needed one


def _regular_points(m, k=3):
    """k regular locus points, of different loci, at values that are no swept or region value."""
    pts = m[m["point"] == "regular"]
    picks = []
    for locus in (0, 2, 5):
        rows = pts[pts["locus"] == locus]
        picks.append(rows.iloc[len(rows) // 3 + len(picks)])
    return picks[:k]


def test_stable_states_at_points_between_swept_values_equal_an_ordinary_sweeps_count(smooth_map):
    """Issue 17: stable_states at locus points whose θ is neither a start, a check nor a region value (carried
    along the loci from the nearest sweep) equal the count of an ordinary one-grid sweep at that θ."""
    from chutecli.workflows import sweep

    swept = set(np.round(smooth_map.regions["theta_deg"], 9))
    for r in _regular_points(smooth_map.map):
        assert round(r["theta_deg"], 9) not in swept
        branches = sweep(_one_grid(load_case(SMOOTH)), theta_deg=float(r["theta_deg"]), H_over_d_range=(2.5, 20.0),
                         grid_points=41).branches
        assert r["stable_states"] == _stable_count(branches, r["mdot_star"]), r


def test_shaded_intervals_between_swept_values_equal_an_ordinary_sweeps(smooth_map):
    """map.png's carried hysteresis intervals at two values of its fine grid that are no swept or region
    value: the number of stable states at every feed between their ends equals an ordinary sweep's, and the
    ends agree to 1e-4 (they are cubic splines of the loci in arclength between points up to 0.3 apart, for
    a figure: 1.5e-5 measured at N = 41)."""
    from chutecli.analysis.regime_map import region_rows
    from chutecli.workflows import sweep

    sh = smooth_map.shading
    swept = set(np.round(smooth_map.regions["theta_deg"], 9))
    grid = sorted(q for q in set(sh["theta_deg"]) if round(q, 9) not in swept)
    for theta in (grid[len(grid) // 4], grid[(3 * len(grid)) // 4]):
        mine = sh[sh["theta_deg"] == theta]
        sw = sweep(_one_grid(load_case(SMOOTH)), theta_deg=float(theta), H_over_d_range=(2.5, 20.0), grid_points=41)
        theirs = [r for r in region_rows(sw.inclinations[0], theta) if r["stable_states"] >= 2]
        edges = sorted({e for r in theirs for e in (r["mdot_star_min"], r["mdot_star_max"])})
        for a, b in zip(edges[:-1], edges[1:]):
            f = np.sqrt(a * b)
            n_sweep = sum(r["stable_states"] for r in theirs if r["mdot_star_min"] <= f <= r["mdot_star_max"])
            n_map = mine[(mine["mdot_star_min"] <= f) & (f <= mine["mdot_star_max"])]["stable_states"]
            assert n_map.tolist() == [n_sweep], (theta, f)
        assert mine["mdot_star_min"].min() == pytest.approx(edges[0], rel=1e-4)
        assert mine["mdot_star_max"].max() == pytest.approx(edges[-1], rel=1e-4)


@pytest.mark.slow
def test_map_on_two_workers_equals_the_map_in_one_process(smooth_map):
    """With --jobs 2 the fixed-depth tracks of the swept branches' boundary ends are computed on the workers,
    all at once (workflows._map), instead of one by one in the process as the Carrier asks: the same
    function of the same arguments, so the same regions, shading and stable_states, and the same loci (to 1e-12
    relative: identical is expected, and only that bound is asserted)."""
    import pandas as pd

    two = regime_map(load_case(SMOOTH), theta_deg=(15.0, 16.1), H_over_d_range=(2.5, 20.0), starts=1, check=6,
                     grid_points=41, jobs=2)
    for name in ("map", "regions", "shading", "cusps"):
        a, b = getattr(smooth_map, name), getattr(two, name)
        sort = [c for c in ("locus", "theta_deg", "s", "mdot_star_min") if c in a.columns]
        pd.testing.assert_frame_equal(a.sort_values(sort).reset_index(drop=True),
                                      b.sort_values(sort).reset_index(drop=True), check_exact=False, rtol=1e-12)
