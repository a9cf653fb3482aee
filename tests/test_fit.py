"""``chute fit``: recovering known parameters from SYNTHETIC data.

The data are generated from the model itself at known parameter values
(:mod:`chutecli.analysis.synthetic`) with seeded 5 % Gaussian noise; they are
labelled synthetic in the files and outputs.  ``tests/data/synthetic_smooth.csv``
is such a file (see ``tests/data/README.md``): smooth base, φ′ = 0.35,
e_w = 0.85 (table 2 has 0.25 and 0.91), θ = 16° and 17°.

Default run: parameter handling, the identifiability of (φ′, e_w) from the
Jacobian, a one-parameter fit through the command line, the search, flags,
Jacobian and profile intervals on misfits known in closed form (no tracing),
warm-started residuals and seeded traces against a full trace.
Slow: the two-parameter fit from the table-2 values, the warm fit and the seeded
fit against the full-trace fit, the four data sets on which the old search failed silently,
and the reproducibility of the bundled synthetic file; the coverage test is
tests/test_fit_coverage.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from chutecli.analysis.fit import PARAMETERS, Fitter, _covariance, parse_vary
from chutecli.analysis.synthetic import make_synthetic, write_synthetic
from chutecli.case import apply_overrides, load_case
from chutecli.data import read_curve_data
from cli_support import PNG_MAGIC, REPO, SMOOTH, assert_nothing_written, err_lines, invoke, plain

N = 41
HD = (1.0, 30.0)
SYNTHETIC_FILE = REPO / "tests" / "data" / "synthetic_smooth.csv"
TRUE = {"specularity": 0.35, "e_w": 0.85}


# ---------------------------------------------------------------------------
# Parameters and bounds
# ---------------------------------------------------------------------------

def test_parse_vary_and_bounds():
    ps = parse_vary("specularity, e_w")
    assert [p.name for p in ps] == ["specularity", "e_w"]
    assert ps[0].lo > 0  # φ′ = 0 has no steady flow: bounded away from it
    narrow = parse_vary("e_w", ["e_w=0.5:0.95"])
    assert (narrow[0].lo, narrow[0].hi) == (0.5, 0.95)
    for bad, bounds in (("spec", ()), ("e_w,e_w", ()), ("", ()), ("e_w", ["e_w=0:2"]), ("e_w", ["Fr=1:2"]),
                        ("e_w", ["e_w=0.9"]), ("e_w", ["e_w=0.9:0.5"])):
        with pytest.raises(ValueError):
            parse_vary(bad, bounds)


def test_unknown_residual_is_rejected(smooth_case):
    frame = pd.DataFrame({"theta_deg": [16.0], "m_T_star": [1.0], "mdot_star": [1.0]})
    with pytest.raises(ValueError, match="residual"):
        Fitter(smooth_case, frame, parse_vary("e_w"), HD, N, residual="chi")


@pytest.mark.parametrize("name", list(PARAMETERS))
def test_unit_box_round_trip(name):
    p = PARAMETERS[name]
    for u in (0.0, 0.3, 1.0):
        assert p.to_unit(p.from_unit(u)) == pytest.approx(u, abs=1e-12)
    assert p.from_unit(-1.0) == p.lo and p.from_unit(2.0) == p.hi


def test_cli_rejects_unknown_parameters_and_bad_data(tmp_path):
    data = tmp_path / "d.csv"
    data.write_text("theta_deg,m_T_star,mdot_star\n16,2,3\n16,3,5\n16,4,8\n")
    out = tmp_path / "fit"
    res = invoke(["fit", SMOOTH, "--data", data, "--vary", "roughness", "--out", out])
    assert res.exit_code == 2 and "roughness" in plain(res.stderr)
    data.write_text("theta_deg,m_T_star,mdot_star\n16,2,3\n16,x,5\n")
    res = invoke(["fit", SMOOTH, "--data", data, "--vary", "e_w", "--out", out])
    assert res.exit_code == 2
    lines = err_lines(res)
    assert len(lines) == 1 and f"{data}: line 3: column m_T_star" in lines[0]
    assert_nothing_written(tmp_path, out, {"d.csv"})


# ---------------------------------------------------------------------------
# Identifiability
# ---------------------------------------------------------------------------

def test_specularity_and_wall_restitution_are_identifiable_at_one_inclination(smooth_case):
    """The Jacobian of the residuals at the true values, from the 16° rows of the synthetic file.

    Both parameters move the curve (φ′ the slip, e_w the wall dissipation) and their effects
    are correlated but not collinear: condition number of J with unit columns about 5.5,
    correlation about 0.94, standard errors about 0.01 each (9 points at 5 %).  Found here;
    with 17° alone it is similar (about 4.8 and 0.92).
    """
    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    frame = ds.frame[ds.frame["theta_deg"] == 16.0]
    with Fitter(smooth_case, frame, parse_vary("specularity,e_w"), HD, N, jobs=2) as f:
        J = f.jacobian(f.unit_of([TRUE["specularity"], TRUE["e_w"]]), central=True)
    cov, _, cond = _covariance(J)
    sd = np.sqrt(np.diag(cov)) * np.array([p.hi - p.lo for p in parse_vary("specularity,e_w")])
    corr = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
    print(f"16°: cond {cond:.3g}, correlation {corr:.3f}, standard errors {sd}")
    assert cond < 30 and abs(corr) < 0.99
    assert np.all(sd < 0.05)


# ---------------------------------------------------------------------------
# A one-parameter fit through the command line
# ---------------------------------------------------------------------------

def test_cli_fit_recovers_the_specularity(tmp_path, smooth_case):
    """φ′ = 0.35 (e_w at its table-2 value 0.91), 16°, 12 synthetic points with 5 % noise;
    the fit starts from table 2 (φ′ = 0.25).  Found: φ′ = 0.343, 95 % interval [0.335, 0.352]."""
    truth = apply_overrides(smooth_case, ["base.specularity=0.35"])
    frame = make_synthetic(truth, [16.0], noise=0.05, seed=11, grid_points=N, H_over_d_range=HD,
                           targets={16.0: list(np.geomspace(0.5, 12.0, 10))})
    data = tmp_path / "synthetic.csv"
    write_synthetic(frame, data, "test data: specularity 0.35")
    out = tmp_path / "fit"
    res = invoke(["fit", SMOOTH, "--data", data, "--vary", "specularity", "--grid", "2", "--design", "0", "--starts", "1",
                  "-n", N, "--hd", "1:30", "--jobs", "2", "--out", out])
    assert res.exit_code == 0, res.stderr
    text = plain(res.stdout)
    assert "SYNTHETIC" in text and "misfit" in text
    summary = json.loads((out / "fit.json").read_text())
    (p,) = summary["parameters"]
    print(f"specularity: true 0.35, start {p['start']}, fitted {p['best']:.4f}, 95 % {p['ci95']}, "
          f"chi2 {summary['misfit']['chi2_start']:.4g} -> {summary['misfit']['chi2_best']:.4g}")
    assert p["name"] == "specularity" and p["start"] == 0.25
    assert p["ci95"][0] <= 0.35 <= p["ci95"][1]
    assert p["ci95"][1] - p["ci95"][0] < 0.1
    assert summary["misfit"]["chi2_best"] < summary["misfit"]["chi2_start"]
    assert summary["data"]["source"] == "synthetic"
    fitted = load_case(out / "fitted-case.toml")
    assert fitted.base.specularity == pytest.approx(p["best"])
    points = pd.read_csv(out / "fit-points.csv")
    assert len(points) == len(frame) and {"residual", "residual_start", "mdot_pred_start"} <= set(points.columns)
    assert (points["residual"] ** 2).sum() == pytest.approx(summary["misfit"]["chi2_best"], rel=1e-6)
    assert (out / "fit.png").read_bytes()[:8] == PNG_MAGIC


# ---------------------------------------------------------------------------
# Slow: both parameters from the table-2 values, and the bundled file
# ---------------------------------------------------------------------------

@pytest.mark.slow
def test_fit_recovers_specularity_and_wall_restitution(smooth_case):
    """From φ′ = 0.25, e_w = 0.91 (table 2) to the true 0.35, 0.85 with 21 points at 16° and 17°.

    The data are one noise realization, so the truth is asserted within 3σ of
    the fit (σ from its 95 % interval): a 95 % interval misses the truth in one
    realization out of twenty by construction, 3σ in one out of 370.
    """
    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    with Fitter(smooth_case, ds.frame, parse_vary("specularity,e_w"), (1.0, 60.0), N, jobs=2) as f:
        fit = f.run(grid=3, starts=2, max_nfev=30)
    for p in fit.parameters:
        print(f"{p['name']}: true {TRUE[p['name']]}, fitted {p['best']:.4f}, 95 % {p['ci95']}")
        sigma = (p["ci95"][1] - p["ci95"][0]) / (2 * 1.96)
        assert abs(p["best"] - TRUE[p["name"]]) <= 3 * sigma
        assert not p["at_bound"]
    print(f"chi2 {fit.chi2_start:.4g} -> {fit.chi2_best:.4g}, reduced {fit.reduced_chi2:.3g}, "
          f"cond {fit.condition_number:.3g}, evaluations {fit.evaluations}, {fit.seconds:.0f} s")
    assert fit.chi2_best < fit.chi2_start
    assert fit.reduced_chi2 < 3


@pytest.mark.slow
def test_bundled_synthetic_file_is_what_its_command_makes(tmp_path, smooth_case):
    from chutecli.analysis.synthetic import main

    out = tmp_path / "again.csv"
    main([str(SMOOTH), "--set", "base.specularity=0.35", "--set", "base.wall_restitution=0.85", "--theta", "16,17",
          "--points", "8", "--noise", "0.05", "--seed", "3", "-n", "41", "--hd", "1:30", "--out", str(out)])
    a = pd.read_csv(SYNTHETIC_FILE, comment="#")
    b = pd.read_csv(out, comment="#")
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    num = a.select_dtypes("number").columns
    assert np.allclose(a[num], b[num], rtol=1e-6, atol=0, equal_nan=True)
    assert (a["source"] == "synthetic").all()
    assert SYNTHETIC_FILE.read_text().startswith("# SYNTHETIC DATA")


# ---------------------------------------------------------------------------
# The search, the flags and the intervals on misfits known in closed form
# ---------------------------------------------------------------------------

class _Analytic(Fitter):
    """A Fitter whose residuals are a given function of the parameter values (no tracing).

    ``fn(values) -> (residuals, identities)``; everything else (design, starts, Jacobian,
    tests, profile) is the real code.
    """

    def __init__(self, fn, params, n):
        frame = pd.DataFrame({"theta_deg": [16.0] * n, "m_T_star": [1.0] * n, "mdot_star": [1.0] * n,
                              "m_T_star_err": [0.1] * n, "mdot_star_err": [0.1] * n})
        super().__init__(_CaseStub(), frame, params, HD, N, warm=False)
        self.fn = fn

    def evaluate(self, value_sets, full=False):
        out = []
        for v in value_sets:
            k = self._key(v)
            if k not in self.rcache:
                self.evaluations += 1
                r, ids = self.fn(np.array(k))
                self.rcache[k] = (np.asarray(r, float), list(ids), "analytic")
            out.append(self.rcache[k][:2])
        return out

    def point_metrics(self, values):
        return {}


class _CaseStub:
    class base:
        wall_friction_angle_deg = 10.0
        specularity = 0.5
        wall_restitution = 0.5


def _linear_model(truth, sigma, n=12, seed=0):
    """Residuals of a straight line y = a + b x with known noise: r = (a + b x − y)/σ."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n)
    y = truth[0] + truth[1] * x + sigma * rng.standard_normal(n)

    def fn(v):
        return (v[0] + v[1] * x - y) / sigma, [0] * n
    return fn, x, y


def test_profile_interval_of_a_linear_model_is_the_exact_one():
    """For residuals linear in the parameters, χ² is quadratic: the profile interval (Δχ² = 3.84 after
    re-minimising the other parameter) equals best ± 1.96 σ from (JᵀJ)⁻¹, and the p-value is
    P(χ²_{n−2} ≥ χ²).  Both computed independently here with numpy/scipy."""
    from scipy.stats import chi2 as chi2_dist

    params = parse_vary("specularity,e_w")
    fn, x, y = _linear_model((0.4, 0.3), 0.02)
    f = _Analytic(fn, params, len(x))
    est = f.run(grid=2, starts=1, design=4, max_nfev=30)
    A = np.vstack([np.ones_like(x), x]).T / 0.02
    coef, *_ = np.linalg.lstsq(A, y / 0.02, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    chi2_best = float(np.sum((A @ coef - y / 0.02) ** 2))
    assert est.chi2_best == pytest.approx(chi2_best, rel=1e-6, abs=1e-6)
    assert est.p_value == pytest.approx(chi2_dist.sf(chi2_best, len(x) - 2), rel=1e-6)
    scale = max(1.0, chi2_best / (len(x) - 2))
    for k, p in enumerate(est.parameters):
        assert p["best"] == pytest.approx(coef[k], abs=1e-4)
        half = 1.959964 * math.sqrt(cov[k, k] * scale)
        lo, hi = p["ci95_profile"]
        assert lo == pytest.approx(coef[k] - half, abs=0.02 * half)
        assert hi == pytest.approx(coef[k] + half, abs=0.02 * half)
        assert p["ci95_jacobian"][0] == pytest.approx(coef[k] - half, abs=0.02 * half)
    assert est.warnings == []


def test_search_finds_the_deeper_of_two_basins_and_flags_a_poor_fit():
    """χ² with a shallow basin at the case's values' side and a deeper one far away: the space-filling
    design and the distinct-basin starts reach the deeper one.  With residuals 10× the noise
    the fit is flagged (p < 1e-3)."""
    params = parse_vary("specularity,e_w")
    n = 10

    def fn(v):
        a = np.hypot(v[0] - 0.2, v[1] - 0.2) / 0.05  # shallow: floor 3 per point
        b = np.hypot(v[0] - 0.8, v[1] - 0.75) / 0.05
        if a < b:
            return np.full(n, math.sqrt(a * a + 3.0)), [1] * n
        return np.full(n, math.sqrt(b * b + 0.5)), [2] * n

    f = _Analytic(fn, params, n)
    est = f.run(grid=0, starts=2, design=8, max_nfev=40, profile=False)
    best = [p["best"] for p in est.parameters]
    assert best == pytest.approx([0.8, 0.75], abs=2e-3)
    assert est.chi2_best == pytest.approx(5.0, rel=1e-3)
    assert est.p_value > 1e-3 and not any("poor" in w for w in est.warnings)

    def bad(v):
        r, ids = fn(v)
        return r * 10.0, ids

    est = _Analytic(bad, params, n).run(grid=0, starts=2, design=8, max_nfev=40, profile=False)
    assert est.p_value < 1e-3 and any(w.startswith("poor fit") for w in est.warnings)


def test_jacobian_does_not_straddle_a_branch_switch():
    """A residual that jumps where its nearest branch changes (identity 1 → 2 at u₀ = 0.5 + 0.5 h):
    the forward difference straddles the jump; the Jacobian takes the other side, which is exact."""
    params = parse_vary("e_w")
    p = params[0]
    f = _Analytic(lambda v: (np.array([3.0 * p.to_unit(v[0]) + (5.0 if p.to_unit(v[0]) > 0.5 + 5e-4 else 0.0)]),
                             [1 if p.to_unit(v[0]) <= 0.5 + 5e-4 else 2]), params, 1)
    info = {}
    J = f.jacobian(np.array([0.5]), central=False, info=info)
    assert J[0, 0] == pytest.approx(3.0, rel=1e-6)
    assert info["straddled"] == [0]
    J = f.jacobian(np.array([0.5]), central=True, info=info)
    assert J[0, 0] == pytest.approx(3.0, rel=1e-6) and info["straddled"] == [0]
    J = f.jacobian(np.array([0.2]), central=True, info=info)
    assert J[0, 0] == pytest.approx(3.0, rel=1e-6) and info["straddled"] == []


def test_minimum_test_sees_a_run_that_stopped_early():
    params = parse_vary("specularity,e_w")
    fn, x, y = _linear_model((0.4, 0.3), 0.02)
    f = _Analytic(fn, params, len(x))
    A = np.vstack([np.ones_like(x), x]).T / 0.02
    coef, *_ = np.linalg.lstsq(A, y / 0.02, rcond=None)
    for u_vals, expect_zero in ((coef, True), (coef + [0.02, -0.03], False)):
        u = f.unit_of(u_vals)
        r = f.residuals(f.values_of(u))
        J = f.jacobian(u, central=True)
        gain = f.minimum_test(u, J, r)
        chi_now = float(r @ r)
        chi_min = float(np.sum((A @ coef - y / 0.02) ** 2))
        # for a linear model the Gauss-Newton gain is exactly the distance to the minimum in χ²
        assert gain == pytest.approx(chi_now - chi_min, rel=1e-5, abs=1e-6)
        assert (gain < 1e-6) == expect_zero


# ---------------------------------------------------------------------------
# Warm starts: the same residuals as a full trace
# ---------------------------------------------------------------------------

def test_local_residuals_equal_the_full_trace(smooth_case):
    """Residuals continued from the full trace at the truth equal a full trace's (bundled data, 16° and 17°).

    At the reference itself the same nodes are corrected at the same parameters: equal to the
    corrector tolerance (found 1.5e-10 with the old fixed pieces; 1.9e-7 at one 17° point with the
    growing windows, not traced to its cause (probably a fold re-located next to its own node, as
    windows are cut wherever a slope changes sign): bound 1e-6, 5e-5 % of a 95 % half-width).  At φ′ + 0.001 (a finite-difference step of the fit)
    the full trace has other nodes than the continued pieces, so the two differ by the
    interpolation error of a traced curve: found 1.3e-3 of an error bar; the bound 5e-3 is
    0.25 % of a 95 % interval's half-width.
    """
    from chutecli.analysis import local_curves as lc
    from chutecli.analysis.compare import compare_points

    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    frame = ds.frame.reset_index(drop=True)

    def ov(phi, ew):
        return [f"base.specularity={phi!r}", f"base.wall_restitution={ew!r}"]

    def full(phi, ew):
        got = {th: lc.trace_for_fit(smooth_case, th, (1.0, 60.0), N, ov(phi, ew)) for th in (16.0, 17.0)}
        return got, compare_points(frame, {th: v[0] for th, v in got.items()})["residual"].to_numpy(float)

    traced, r_ref = full(0.35, 0.85)
    ref = lc.build_reference((0.35, 0.85), [0.0, 0.0], frame, traced)
    r_same, _ = lc.local_residuals(smooth_case, frame, ref, ov(0.35, 0.85), N)
    assert np.max(np.abs(r_same - r_ref)) < 1e-6
    r_local, ids = lc.local_residuals(smooth_case, frame, ref, ov(0.351, 0.85), N)
    _, r_full = full(0.351, 0.85)
    print(f"local vs full at φ′ = 0.351: max |Δr| {np.max(np.abs(r_local - r_full)):.2g}")
    assert np.max(np.abs(r_local - r_full)) < 5e-3
    assert abs(r_local @ r_local - r_full @ r_full) < 0.05


def test_seeded_trace_equals_the_trace_with_the_scan(smooth_case):
    """A trace seeded from a nearby set's curves (no scan) against one with the scan at the same set,
    bundled data, 16° and 17°, two sets 0.01 of the bounds apart (the fit's Jacobians and profiles):
    the same seeds at the same depths followed by the same continuation, so the same nodes: the
    residuals (in error bars) agree to round-off (found 1e-13; bound 1e-9 error bars, room for round-off
    and far below the 1e-2 error bars a fit resolves) and
    the branch structure is the same.  From the case's own values (φ′ 0.25, e_w 0.91: 17° has 15
    branches there, 5 at the other set) the structure differs, and the seeded trace says so (found:
    a seed that no longer converges at its depth)."""
    from chutecli.analysis import local_curves as lc
    from chutecli.analysis.compare import compare_points

    frame = read_curve_data(SYNTHETIC_FILE, smooth_case).frame.reset_index(drop=True)
    ov0 = ["base.specularity=0.36", "base.wall_restitution=0.86"]
    ov1 = ["base.specularity=0.3699", "base.wall_restitution=0.8695"]
    for th in (16.0, 17.0):
        rows = frame[frame["theta_deg"] == th].reset_index(drop=True)
        _, b0 = lc.trace_for_fit(smooth_case, th, (1.0, 60.0), N, ov0)
        sk = lc.skeleton_of(b0)
        assert sk is not None and len(sk.seeds) == len({b.curve for b in b0})
        r_scan, b_scan = lc.trace_for_fit(smooth_case, th, (1.0, 60.0), N, ov1)
        r_seed, b_seed = lc.trace_seeded(smooth_case, th, (1.0, 60.0), N, ov1, sk)
        assert lc.branch_signature(b_seed) == lc.branch_signature(b_scan)
        a, b = (compare_points(rows, {th: r}) for r in (r_scan, r_seed))
        assert np.max(np.abs(a["residual"].to_numpy() - b["residual"].to_numpy())) < 1e-9
        assert a["branch_nearest"].tolist() == b["branch_nearest"].tolist()
    _, b_case = lc.trace_for_fit(smooth_case, 17.0, (1.0, 60.0), N)
    with pytest.raises(lc.LocalFailure, match="branch structure changed|seed did not converge|two curves"):
        lc.trace_seeded(smooth_case, 17.0, (1.0, 60.0), N, ov1, lc.skeleton_of(b_case))


@pytest.mark.slow
def test_warm_fit_equals_the_full_trace_fit(smooth_case):
    """The whole two-parameter fit with and without warm starts: the same answer within a tenth of
    its standard error (the local runs stop at xtol = 1e-3 of the box, ~0.1 standard error here)."""
    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    out = {}
    for warm in (True, False):
        with Fitter(smooth_case, ds.frame, parse_vary("specularity,e_w"), (1.0, 60.0), N, jobs=2, warm=warm) as f:
            out[warm] = f.run(grid=3, starts=2, design=8, max_nfev=30, profile=False)
            print(f"warm={warm}: {[p['best'] for p in out[warm].parameters]}, chi2 {out[warm].chi2_best:.5g}, "
                  f"{out[warm].seconds:.0f} s, {f.counts}")
    for a, b in zip(out[True].parameters, out[False].parameters):
        assert abs(a["best"] - b["best"]) <= 0.1 * b["stderr_scaled"]
    assert out[True].chi2_best == pytest.approx(out[False].chi2_best, abs=0.05)


@pytest.mark.slow
def test_seeded_fit_equals_the_fit_with_the_scan_everywhere(smooth_case):
    """The bundled fit with seeded traces (the default) and with every set traced with the scan: seeded
    traces follow the same seeds by the same continuation (the same nodes, residuals equal to 1e-13 in
    test_seeded_trace_equals_the_trace_with_the_scan), so the same answer; bound a hundredth of a
    standard error and χ² to 1e-6 (benchmarks/fit_cpu.py found every digit equal but the last 2-3)."""
    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    out = {}
    for seeded in (True, False):
        with Fitter(smooth_case, ds.frame, parse_vary("specularity,e_w"), (1.0, 60.0), N, jobs=2,
                    seeded=seeded) as f:
            out[seeded] = f.run(grid=3, starts=2, design=8, max_nfev=25)
    assert out[True].evaluation_counts["seeded"] > 0 and out[False].evaluation_counts["seeded"] == 0
    for a, b in zip(out[True].parameters, out[False].parameters):
        assert abs(a["best"] - b["best"]) <= 0.01 * b["stderr_scaled"]
        assert a["ci95"] == pytest.approx(b["ci95"], abs=0.01 * b["stderr_scaled"])
    assert out[True].chi2_best == pytest.approx(out[False].chi2_best, abs=1e-6)


# ---------------------------------------------------------------------------
# The four data sets on which the old search failed silently (issue 20)
# ---------------------------------------------------------------------------

def synthetic_like_bundled(case, seed):
    """A data set made exactly like tests/data/synthetic_smooth.csv (tests/data/README.md), another seed."""
    truth = apply_overrides(case, [f"base.specularity={TRUE['specularity']}",
                                   f"base.wall_restitution={TRUE['e_w']}"])
    return make_synthetic(truth, [16.0, 17.0], 8, 0.05, seed, grid_points=N, H_over_d_range=HD)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [106, 114, 117, 119])
def test_search_reaches_the_global_minimum_on_the_old_failures(tmp_path, smooth_case, seed):
    """χ² at the answer is never above χ² at the true parameters (the old search reported
    753 vs 28.9, 877 vs 18.4, 79.5 vs 35.1 and 31.3 vs 26.0 for these seeds, and the search of
    issue 20's first round still 35.97 vs 35.12 for 119).  Found with the branch derivatives:
    106: 22.77 vs 28.82 (φ′ 0.365, e_w 0.859), 114: 23.28 vs 26.00 (0.353, 0.856), 117: 14.90 vs
    18.37 (0.360, 0.857), 119: 34.08 vs 35.12 (0.344, 0.845); 106 and 119 flagged for an
    inconsistent Jacobian at the answer (a branch switch next to it)."""
    from chutecli.data import read_curve_data as read

    frame = synthetic_like_bundled(smooth_case, seed)
    path = tmp_path / f"seed{seed}.csv"
    write_synthetic(frame, path, f"seed {seed}")
    ds = read(path, smooth_case)
    from chutecli.analysis.curves import hd_range_for

    hd = hd_range_for(ds.frame["m_T_star"], smooth_case)
    with Fitter(smooth_case, ds.frame, parse_vary("specularity,e_w"), hd, N, jobs=2) as f:  # chute fit's defaults
        est = f.run(grid=3, starts=2, design=8, max_nfev=25)
        chi2_truth = f.chi2([TRUE["specularity"], TRUE["e_w"]], full=True)
    print(f"seed {seed}: best {[p['best'] for p in est.parameters]}, chi2 {est.chi2_best:.4g} (truth "
          f"{chi2_truth:.4g}), p {est.p_value:.3g}, warnings {est.warnings}, {est.seconds:.0f} s")
    assert est.chi2_best <= chi2_truth + 1e-6


# ---------------------------------------------------------------------------
# Derivatives along the nearest branch (the local runs' Jacobian)
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("at", [(0.3655, 0.8631), (0.3664, 0.8575)])
def test_branch_derivatives_equal_central_differences_of_full_traces(smooth_case, at):
    """∂r/∂u from :func:`local_curves.branch_sensitivities` (envelope theorem on the nearest branch,
    nodes corrected at u + h e_k) against central differences of full traces (step 2e-3 of the box,
    an independent evaluation: other nodes, other seeds, the whole tracer), bundled data at 16°,
    near the answer.  Found 0.7 % (φ′) and 3.5 % (e_w) at 16° (0.7 %, 2.5 % over both inclinations);
    the differences carry the traced curves' interpolation noise (~1e-3 of an error bar per point,
    ÷ 4e-3 ≈ 0.3 per entry of ~50) and the branch derivative interpolates the nodes' shifts linearly
    where compare's interpolant is PCHIP (one point next to the lower fold at 16° differs by 5 %).
    The local runs need a direction, not the covariance (that is the central difference at the
    answer): the bound is 5 % per column.  At (0.3664, 0.8575) the nearest point of the 4th point is the
    fold that ends its branch (the fold moves past its traced neighbour: located again between the
    next ones): found 0.5 % and 2.2 % per column, that row -452 against -450 and 694 against 680."""
    from chutecli.analysis import local_curves as lc
    from chutecli.analysis.compare import compare_points
    from chutecli.analysis.fit import overrides_for

    ds = read_curve_data(SYNTHETIC_FILE, smooth_case)
    frame = ds.frame[ds.frame["theta_deg"] == 16.0].reset_index(drop=True)
    params = parse_vary("specularity,e_w")
    u0 = np.array([p.to_unit(v) for p, v in zip(params, at)])

    def ov(u):
        return overrides_for(params, [p.from_unit(x) for p, x in zip(params, u)])

    h = 1e-3
    pert = [ov(u0 + h * np.eye(2)[k]) for k in range(2)]
    res, _, J = lc.trace_with_sensitivities(smooth_case, 16.0, (1.0, 60.0), N, ov(u0), pert, [h, h],
                                            frame.to_dict("records"))

    def full(u):
        got = lc.trace_for_fit(smooth_case, 16.0, (1.0, 60.0), N, ov(u))
        rows = compare_points(frame, {16.0: got[0]})
        return rows["residual"].to_numpy(float), rows["branch_nearest"].to_numpy(int)

    r0, b0 = full(u0)
    assert np.all(np.isfinite(J))
    for k in range(2):
        e = 2e-3 * np.eye(2)[k]
        (rp, bp), (rm, bm) = full(u0 + e), full(u0 - e)
        assert np.all(bp == b0) and np.all(bm == b0)  # no switch of the nearest branch: differences are valid
        Jc = (rp - rm) / 4e-3
        rel = np.linalg.norm(J[:, k] - Jc) / np.linalg.norm(Jc)
        print(f"column {params[k].name}: |J_branch - J_central| / |J_central| = {rel:.3g}")
        assert rel < 0.05


def test_a_second_run_in_the_first_runs_basin_stops_there():
    """One quadratic basin, two starts from distinct design points: the second run stops when it comes
    within JOIN of the first's end (no lower χ²), and the answer is the exact least-squares one."""
    from chutecli.analysis.fit import JOIN

    params = parse_vary("specularity,e_w")
    fn, x, y = _linear_model((0.4, 0.3), 0.02)
    est = _Analytic(fn, params, len(x)).run(grid=0, starts=2, design=8, max_nfev=30, profile=False)
    A = np.vstack([np.ones_like(x), x]).T / 0.02
    coef, *_ = np.linalg.lstsq(A, y / 0.02, rcond=None)
    assert [p["best"] for p in est.parameters] == pytest.approx(coef, abs=1e-4)
    first, second = est.starts[:2]
    assert second["status"] == -10 and "joined" in second["message"]
    u1, u2 = (np.array([p.to_unit(v) for p, v in zip(params, r["end"])]) for r in (first, second))
    assert np.max(np.abs(u1 - u2)) <= JOIN and second["chi2"] >= first["chi2"]


def test_profiles_find_their_first_points_prefetched():
    """The profiles' first points (and their first Gauss-Newton steps) are evaluated in one batch
    beforehand, so that the workers trace them together; the profiles then find them cached."""
    params = parse_vary("specularity,e_w")
    fn, x, y = _linear_model((0.4, 0.3), 0.02)
    f = _Analytic(fn, params, len(x))
    calls = []
    orig = f.evaluate

    def spy(value_sets, full=False):
        calls.append([f._key(v) for v in value_sets])
        return orig(value_sets, full)

    f.evaluate = spy
    est = f.run(grid=2, starts=1, design=4, max_nfev=30)
    # the first point of both profiles (on a quadratic misfit the linear prediction itself: no
    # Gauss-Newton step promises anything) were evaluated in one call, before the profiles ran
    firsts = {tuple(float(v) for v in prof["points"][0]["values"]) for prof in est.profiles}
    assert len(firsts) == 2 and any(firsts <= set(c) for c in calls)
