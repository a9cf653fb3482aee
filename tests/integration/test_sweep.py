"""The sweep engine against the paper's findings (docs/model.md §9) and itself.

Each claim of the paper is tested as the tool finds it.  Where the tool finds
something else, the test asserts what it finds and says so (the issue note
reports the difference); the code is never bent to reproduce a claim.
Curves are traced on N = 81 (plenty for the shape of a curve; the grid
convergence of single points is in test_convergence.py).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pandas as pd
import pytest

from chutecli.case import apply_overrides, load_case
from chutecli.numerics import discretisation as disc
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.numerics.steady import interpolate_state
from chutecli.analysis.inclination import analyse, sweep_inclination
from chutecli.tracing import trace_inclination
from conftest import CASES

N = 81


@lru_cache(maxsize=None)
def inclination(base, theta, overrides=(), hd=(1.0, 30.0), n=N, fixed_step=None):
    case = load_case(CASES / f"jnj1990-{base}.toml")
    if overrides:
        case = apply_overrides(case, list(overrides))
    options = {}
    if fixed_step:
        # no step adaptation: point positions s = k·Δs do not depend on Newton
        # iteration counts, which could differ in the last bit between machines
        options = dict(ds=fixed_step, ds_max=fixed_step, target_iterations=100)
    # as `chute sweep` does it (numerics.richardson = true)
    return sweep_inclination(case, theta, hd, n, richardson=case.numerics.richardson, **options)


def mdot_extrema(res, curve=0):
    ev = [e for e in res.events if e["curve"] == curve and e["what"] == "extremum of mdot*"]
    return [e for e in ev if e["kind"] == "max"], [e for e in ev if e["kind"] == "min"]


P_K = {"full theory": (), "p_k = 0": ("model.kinetic_pressure=false",)}


@pytest.mark.parametrize("variant", list(P_K))
def test_smooth_15_and_16_fold_with_a_block_above_and_a_shrinking_drop(variant):
    """Smooth base, 15° and 16°, both pressure variants (paper §7): ṁ* is
    non-monotonic along the curve, a local maximum followed along the curve
    by a local minimum, and the upper part is block-like; the relative drop
    of ṁ* shrinks from 15° to 16°.

    Found here, and different from the paper's wording: at 15° (both
    variants) the minimum lies at *smaller* m_T* than the maximum — the curve
    bends back in hold-up across the gap — while at 16° it lies at larger m_T*.
    """
    drops = {}
    for theta in (15.0, 16.0):
        res = inclination("smooth", theta, P_K[variant])
        maxima, minima = mdot_extrema(res)
        assert len(maxima) == 1 and len(minima) == 1, (maxima, minima)
        mx, mn = maxima[0], minima[0]
        pts = pd.DataFrame(res.points)
        s_max = pts.loc[(pts.mdot_star - mx["mdot_star"]).abs().idxmin(), "s"]
        s_min = pts.loc[(pts.mdot_star - mn["mdot_star"]).abs().idxmin(), "s"]
        assert s_min > s_max, "the maximum must come first along the curve from thin layers"
        drops[theta] = (mx["mdot_star"] - mn["mdot_star"]) / mx["mdot_star"]
        if theta == 16.0:
            assert mn["m_T_star"] > mx["m_T_star"]
        else:
            assert mn["m_T_star"] < mx["m_T_star"]
        beyond = pts[(pts.s > s_min) & (pts.stable)]
        assert beyond.locked_fraction.max() > 0.3, "the upper branch becomes a block on a shear layer"
        before = pts[pts.s < s_max]
        assert before.locked_fraction.max() < beyond.locked_fraction.max()
        print(f"{variant} {theta}°: max {mx['mdot_star']:.4f} at m_T* {mx['m_T_star']:.4f}, "
              f"min {mn['mdot_star']:.4f} at m_T* {mn['m_T_star']:.4f}, drop {100 * drops[theta]:.1f} %")
    assert drops[16.0] < drops[15.0]


def test_smooth_17_with_p_k_zero_keeps_a_small_fold():
    """The paper saw no discontinuity at 17° with p_k = 0.  Traced carefully, a
    small fold remains: ṁ* falls by 7.0 % at almost constant hold-up
    (m_T* ≈ 6.65, H/d ≈ 12.9), the same on N = 81 and 161 with small steps
    (and on 321, 641: 6.98 %, see the issue note)."""
    case = apply_overrides(load_case(CASES / "jnj1990-smooth.toml"), ["model.kinetic_pressure=false"])
    drops = []
    for n in (81, 161):
        res = analyse(trace_inclination(case, 17.0, (5.0, 25.0), n, seed_depths=(5.0,), ds_max=0.05))
        maxima, minima = mdot_extrema(res)
        assert len(maxima) == 1 and len(minima) == 1
        drops.append((maxima[0]["mdot_star"] - minima[0]["mdot_star"]) / maxima[0]["mdot_star"])
        assert abs(maxima[0]["m_T_star"] - minima[0]["m_T_star"]) < 0.01 * maxima[0]["m_T_star"]
    print("relative drop of mdot* at 17°, p_k = 0:", drops)
    assert 0.06 < drops[1] < 0.08
    assert abs(drops[0] - drops[1]) < 1e-3


def test_rough_18_dense_block_curve_is_monotonic_and_a_separate_loose_curve_exists():
    """Rough 18° (table 2): a monotonic curve of nearly close-packed,
    block-like flow, as the paper says.  Found in addition: a separate curve
    of loose, collisional flow at larger H/d (it begins at a fold near
    H/d ≈ 16), which the paper's stepping from the block curve could not reach."""
    res = inclination("rough", 18.0, (), (1.0, 60.0))
    pts = pd.DataFrame(res.points)
    block = pts[pts.curve == 0].sort_values("s")
    assert block.H_over_d.min() == pytest.approx(1.0) and block.H_over_d.max() == pytest.approx(60.0)
    # monotonic up to round-off: the seed at H/d = 1 and the curve's end located on the boundary
    # (~1e-12 below it) are one state, whose values, each Richardson-extrapolated, differ by ~3e-12
    for q in (block.mdot_star, block.m_T_star):
        assert np.all(np.diff(q) > -1e-10 * q.to_numpy()[1:])
    assert block.stable.all()
    thick = block[block.H_over_d > 5]  # a layer one or two grains deep is only partly locked
    assert (thick.locked_fraction > 0.85).all()
    assert (thick.nu_mean > 0.56).all()  # nearly close-packed (ν0 = 0.65)
    others = pts[pts.curve != 0]
    assert len(others) > 0, "the separate curve"
    assert others.H_over_d.min() > 10.0
    assert (others.regime == "loose, collisional").any()


def test_traced_points_satisfy_the_equations_and_survive_refinement():
    """Continuation does not drift off the solution set: traced points
    (including located folds) satisfy the discrete equations to solver
    tolerance, and each re-converges on a grid twice as fine in a few Newton
    steps to a state within discretisation error."""
    case = load_case(CASES / "jnj1990-smooth.toml")
    trace = trace_inclination(case, 16.0, (5.0, 15.0), N, seed_depths=(5.0,))
    curve = trace.curves[0]
    fam = ChuteFamily(trace.prm, trace.grid)
    fine_grid = disc.Grid.uniform(2 * N - 1)
    fine = ChuteFamily(trace.prm, fine_grid)
    sample = [pt for pt in curve.points if pt.kind.startswith("event")] + curve.points[:: max(len(curve.points) // 6, 1)]
    for pt in sample:
        assert np.max(np.abs(fam.residual(pt.x, pt.p))) <= case.numerics.tolerance
        # refine: Newton on the fine grid at the same arclength constraint (bordered, so folds are fine too)
        cont = Continuation(fine, tol=1e-10)
        prm = trace.prm.with_depth(float(np.exp(pt.p)))
        x0 = interpolate_state(pt.x, trace.grid, fine_grid, prm)
        tx, tp = cont.tangent(x0, pt.p)
        res = cont.correct(x0, pt.p, tx, tp, 0.0, cont._w(x0, pt.p))
        assert res is not None, f"no convergence on the fine grid at H/d = {np.exp(pt.p):.4f}"
        x1, p1, its, _ = res
        assert its <= 5
        q0 = fam.functionals(pt.x, pt.p)["flow_rate"]
        q1 = fine.functionals(x1, p1)["flow_rate"]
        assert abs(q1 - q0) < 0.02 * abs(q0)  # the N = 81 → 161 discretisation error is ~0.5 %


def test_a_seed_moved_to_the_trace_grid_solves_the_traced_equations():
    """Seeds from the asymptotic-surface solver live on their own clustered grid and are
    re-converged on the trace's grid before tracing.  With lock smoothing that must be the
    smoothed system the trace follows (it was the exact kink: residual 0.4 in the family)."""
    import chutecli
    from chutecli.case import default_case
    from chutecli.tracing import _on_trace_grid, trace_grid

    case = apply_overrides(default_case(), ["model.free_surface=asymptotic", "numerics.lock_smoothing=1e-2"])
    seed = chutecli.solve(case, grid_points=41)
    assert seed.locked_fraction > 0.5  # so smoothing changes the equations
    family = ChuteFamily(case.flow_parameters(), trace_grid(case, 41), case.numerics.lock_smoothing)
    assert disc.Grid(seed.Y) != family.grid
    x = _on_trace_grid(seed, family, case)
    assert x is not None
    p = np.log(seed.H_over_d)
    assert np.max(np.abs(family.residual(x, p))) <= case.numerics.tolerance
    exact = ChuteFamily(family.prm, family.grid, 0.0)
    assert np.max(np.abs(exact.residual(x, p))) > 1e3 * case.numerics.tolerance


# ---------------------------------------------------------------------------
# Golden files: a small, fast sweep of each bundled case.  Regenerate only on
# purpose: pytest tests/integration/test_sweep.py -k golden --force-regen
# ---------------------------------------------------------------------------

GOLDEN = {
    "smooth": dict(theta=16.0, hd=(5.0, 15.0), n=41),
    "rough": dict(theta=19.0, hd=(1.5, 6.0), n=41),
}
GOLDEN_STEP = 0.05


@pytest.fixture
def original_datadir():
    """Golden files live in tests/golden/ (pytest-regressions reads and, on --force-regen, writes here)."""
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "golden"

CURVE_TOLERANCES = dict(
    # traced points fall where the adaptive step puts them; compare the
    # located features (jumps) tightly and the point values moderately
    s=dict(rtol=1e-6, atol=1e-8), H_over_d=dict(rtol=1e-6), m_T_star=dict(rtol=1e-6), mdot_star=dict(rtol=1e-6),
    nu_mean=dict(rtol=1e-6), u_slip_star=dict(rtol=1e-6), locked_fraction=dict(atol=1e-6),
)


@pytest.mark.parametrize("base", list(GOLDEN))
def test_golden_sweep(base, dataframe_regression):
    g = GOLDEN[base]
    res = inclination(base, g["theta"], (), g["hd"], g["n"], GOLDEN_STEP)
    curves = pd.DataFrame(res.points).drop(columns=["point"])
    curves["stable"] = curves["stable"].astype(int)
    curves["extrapolated"] = curves["extrapolated"].astype(int)
    dataframe_regression.check(curves, basename=f"{base}_curves", default_tolerance=dict(rtol=1e-6),
                               tolerances=CURVE_TOLERANCES)


@pytest.mark.parametrize("base", list(GOLDEN))
def test_golden_jumps(base, dataframe_regression):
    g = GOLDEN[base]
    res = inclination(base, g["theta"], (), g["hd"], g["n"], GOLDEN_STEP)
    jumps = pd.DataFrame(res.jumps)
    jumps["extrapolated"] = jumps["extrapolated"].astype(int)
    assert len(jumps) > 0
    dataframe_regression.check(jumps, basename=f"{base}_jumps", default_tolerance=dict(rtol=1e-7, atol=1e-10))
