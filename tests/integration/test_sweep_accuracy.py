"""Accuracy of a sweep: curve points, folds and jumps within 1e-4 of the truth (issue 15).

The default sweep (numerics.richardson = true, N = 161) reports every curve
point, event (fold in H/d, extremum of ṁ* or m_T*) and jump Richardson-
extrapolated from the trace grid and the grid with every cell halved
(chutecli/analysis/sweep_accuracy.py).  The truth is computed here for the
same rows on grids with every cell halved, quartered and eighthed (321, 641,
1281 points), each solved to numerics.tolerance with events and landing
states located exactly on each grid, Richardson-extrapolated from the two
finest after checking that the three show order 2 (± 0.1).  The truth's own
error is then ~(1281/161)⁻³ ≈ 1/500 of the 161/321 extrapolation's, far below
the 1e-4 asserted.

In the session that made this the default (smooth 16°, H/d 5–15): the
N = 161 values were up to 2.9e-3 off (front speed; 5e-4 for ṁ* at the folds),
the extrapolated ones ≤ 8e-6 (points), ≤ 3e-7 (events), ≤ 7e-6 (jumps).

Rows whose order check against 81 points fails, or whose extrapolation's
estimated error is above 2e-5, are solved on 641 points too and Romberg-
extrapolated (``grids`` "161/321/641").  Rough 19°, H/d 1–60, before that:
2 of 119 sampled points up to 2.0e-4 off, extrapolated jumps up to 4.6e-4
(front speed, and a landing state moved linearly near a fold), 102 points,
1 event, 2 jumps flagged (up to 1.9e-3 off); after: ≤ 3.8e-5 / 1.3e-5 / 5.6e-5,
none flagged.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from conftest import CASES

from chutecli.analysis import sweep_accuracy as sa
from chutecli.analysis.inclination import analyse, sweep_inclination
from chutecli.case import apply_overrides, load_case
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.tracing import TRACE_DEFAULTS, trace_inclination

TARGET = 1e-4
ORDER_BAND = (1.9, 2.1)
#: The truth is trusted without order 2 (± 0.1) where its two extrapolations agree to this: 10× below the
#: target, and the truth's own error is a fraction of it. Rough 19°, H/d 58: order 2.21, spread 3.6e-6.
TRUTH_SPREAD = 1e-5
JUMP_VALUES = ("mdot_star", "m_T_star_from", "m_T_star_to", "H_over_d_from", "H_over_d_to", "depth_ratio",
               "front_speed")


@lru_cache(maxsize=None)
def traced(base, theta, hd, overrides=()):
    case = load_case(CASES / f"jnj1990-{base}.toml")
    if overrides:
        case = apply_overrides(case, list(overrides))
    trace = trace_inclination(case, theta, hd, case.numerics.grid_points)
    cont = Continuation(ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing),
                        **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    plain = analyse(trace, cont, 0.01, case.name)
    return case, trace, plain, sa.extrapolated_result(case, trace, plain, 0.01)


def rel(a, b):
    return abs(a / b - 1.0)


def check_orders(checks, where):
    """The truth is trusted where 321/641/1281 show order 2 (± 0.1), or where its two
    extrapolations R(321, 641) and R(641, 1281) agree to TRUTH_SPREAD anyway (the differences are
    then so small that their ratio is round-off and higher-order noise: orders 1.7–2.7 were seen
    there, smooth 16.5–17° and rough 19°)."""
    for k, (o, spread) in checks.items():
        # NaN: the quantity is the same on every grid (H/d at fixed depth) or round-off-level
        assert np.isnan(o) or ORDER_BAND[0] <= o <= ORDER_BAND[1] or spread <= TRUTH_SPREAD, \
            f"{where}: truth's order of {k} is {o:.3f}, spread {spread:.1e}"


def errors(base, theta, hd, overrides=(), point_indices=None):
    """(largest relative error of the N-point values, of the extrapolated ones) for points, events, jumps."""
    case, trace, plain, result = traced(base, theta, hd, overrides)
    truth = sa.fine_grid_truth(case, trace, plain, point_indices=point_indices)
    out = {}
    worst_plain = worst = 0.0
    assert truth["points"]
    for rx in result.points + result.events + result.jumps:
        # the grids a row's values come from: two or three for an extrapolated row, one otherwise
        counts = [int(g) for g in rx["grids"].split("/")]
        assert len(counts) in ((2, 3) if rx["extrapolated"] else (1,)), rx
        assert counts == [(case.numerics.grid_points - 1) * 2**j + 1 for j in range(len(counts))] or len(counts) == 1
    for rp, rx in zip(plain.points, result.points):
        key = sa.row_key(rp["curve"], rp["s"])
        if key not in truth["points"] or rp["point"].startswith("event:"):
            continue  # an event's row holds the event located on each grid: checked with the events
        values, orders = truth["points"][key]
        check_orders(orders, f"point at H/d {values['H_over_d']:.4g}")
        if not rx["extrapolated"]:
            continue  # counted from result.accuracy by the caller
        worst_plain = max(worst_plain, *(rel(rp[k], values[k]) for k in ("m_T_star", "mdot_star")))
        worst = max(worst, *(rel(rx[k], values[k]) for k in sa.POINT_QUANTITIES))
    out["points"] = (worst_plain, worst)
    worst_plain = worst = 0.0
    for rp, rx, t in zip(plain.events, result.events, truth["events"], strict=True):
        assert t is not None, rp
        values, orders = t
        check_orders(orders, f"{rp['what']} {rp['kind']}")
        if not rx["extrapolated"]:
            continue
        worst_plain = max(worst_plain, *(rel(rp[k], values[k]) for k in ("H_over_d", "m_T_star", "mdot_star")))
        worst = max(worst, *(rel(rx[k], values[k]) for k in ("H_over_d", "m_T_star", "mdot_star")))
    out["events"] = (worst_plain, worst)
    worst_plain = worst = 0.0
    for rp, rx, t in zip(plain.jumps, result.jumps, truth["jumps"], strict=True):
        if t is None:
            assert rp["branch_to"] < 0  # nowhere to land: only its fold, checked as an event
            continue
        values, orders = t
        check_orders(orders, f"jump at mdot* {rp['mdot_star']:.5g}")
        if not rx["extrapolated"]:
            continue
        names = [k for k in JUMP_VALUES if k in values]
        worst_plain = max(worst_plain, *(rel(rp[k], values[k]) for k in names))
        worst = max(worst, *(rel(rx[k], values[k]) for k in names))
    out["jumps"] = (worst_plain, worst)
    return out, result


def test_default_sweep_points_folds_and_jumps_within_1e4_of_the_truth():
    """Smooth 16°, H/d 5–15 at the default N = 161: two folds in H/d, four extrema, four jumps."""
    out, result = errors("smooth", 16.0, (5.0, 15.0))
    assert len(result.events) >= 4 and len(result.jumps) >= 2
    assert result.accuracy["grid_points"] == [81, 161, 321]
    assert result.accuracy["points_extrapolated"] == result.accuracy["points"]
    for what, (plain, extrapolated) in out.items():
        assert extrapolated <= TARGET, (what, plain, extrapolated)
    # the test has teeth: the trace grid's own values are off by more than the target
    assert max(plain for plain, _ in out.values()) > 10 * TARGET


def test_one_newton_step_on_the_finer_grid_is_enough_for_a_curve_point():
    """POINT_TOL: the finer grid's curve point after one Newton step from the shifted state agrees
    with the fully converged one to ≤ 1e-6 relative (the extrapolation needs ~1e-5 of the h² term)."""
    case, trace, _, _ = traced("smooth", 16.0, (5.0, 15.0))
    ex = sa._Extrapolator(case, trace)
    shift, worst = None, 0.0
    for pt in trace.curves[0].points:
        loose = ex.fine_points.carried(pt, trace.grid, shift=shift)
        shift = (loose[0] - sa.carry(pt.x, trace.grid, ex.fine.grid), loose[1] - pt.p)
        tight = ex.fine.carried(pt, trace.grid)
        a, b = ex.fine.quantities(*loose[:2]), ex.fine.quantities(*tight[:2])
        worst = max(worst, *(rel(a[k], b[k]) for k in sa.POINT_QUANTITIES))
    assert worst <= 1e-6


def test_richardson_false_keeps_the_trace_grids_values():
    case = apply_overrides(load_case(CASES / "jnj1990-smooth.toml"), ["numerics.richardson=false"])
    import chutecli

    res = chutecli.workflows.sweep(case, 16.0, (5.0, 15.0), 41).inclinations[0]
    assert res.accuracy is None and "extrapolated" not in res.points[0]
    on = chutecli.workflows.sweep(load_case(CASES / "jnj1990-smooth.toml"), 16.0, (5.0, 15.0), 41).inclinations[0]
    assert on.accuracy is not None and all("extrapolated" in r for r in on.points + on.jumps + on.events)
    # the other users of traced curves (compare, fit) keep the trace grid's values
    assert sweep_inclination(load_case(CASES / "jnj1990-smooth.toml"), 16.0, (5.0, 15.0), 41).accuracy is None


def test_order_check_rejects_a_wrong_order_and_passes_round_off():
    mid = {"q": 1.0}
    assert sa.order_ok({"q": 1.0 + 4e-3}, mid, {"q": 1.0 - 1e-3}, ["q"])[0]  # order 2
    assert not sa.order_ok({"q": 1.0 + 1e-3}, mid, {"q": 1.0 - 1e-3}, ["q"])[0]  # order 0
    assert not sa.order_ok({"q": 1.0 - 4e-3}, mid, {"q": 1.0 - 1e-3}, ["q"])[0]  # differences change sign
    assert sa.order_ok({"q": 1.0 + 1e-13}, mid, {"q": 1.0 - 1e-13}, ["q"])[0]  # round-off
    assert sa.order_ok({"q": 1.0 + 1e-5}, mid, {"q": 1.0 - 1e-4}, ["q"])[0]  # correction 3e-5: exempt
    assert sa.extrapolate({"q": 1.0}, {"q": 0.75}, ["q"])["q"] == pytest.approx(2.0 / 3.0)


def _expansion(a, b, h=(2.0, 1.0, 0.5), exact=1.0):
    """q(h) = q∞ + a h² + b h⁴ on three grids whose cells halve (coarse, mid, fine)."""
    return [{"q": exact + a * x**2 + b * x**4} for x in h]


def test_romberg_removes_the_h2_and_h4_terms():
    # the second step's weight 1/15: exact for q∞ + a h² + b h⁴ (evaluated by hand: h = 1, ½, ¼)
    mid, fine, finest = _expansion(0.3, -0.2, h=(1.0, 0.5, 0.25))
    assert sa.romberg(mid, fine, finest, ["q"])["q"] == pytest.approx(1.0, abs=1e-14)
    # one step leaves −b h⁴/4 (h of the mid grid): R = q_f + (q_f − q_n)/3
    assert sa.extrapolate(mid, fine, ["q"])["q"] - 1.0 == pytest.approx(0.2 / 4, rel=1e-12)
    # nu_mean follows m_T*/(H/d), as extrapolate does
    lv = [{"H_over_d": 10.0 + e, "m_T_star": 5.0 + 2 * e, "nu_mean": 0.5 + 0.1 * e} for e in (4e-3, 1e-3, 2.5e-4)]
    out = sa.romberg(*lv, ["H_over_d", "m_T_star", "nu_mean"])
    assert out["nu_mean"] == pytest.approx(lv[2]["nu_mean"] + out["m_T_star"] / out["H_over_d"]
                                           - lv[2]["m_T_star"] / lv[2]["H_over_d"], rel=1e-14)


def test_error_estimate_is_the_h4_error_of_one_richardson_step():
    # q∞ + a h² + b h⁴: R(mid, fine) − q∞ = −b h⁴/4 and R(coarse, mid) − q∞ = −4 b h⁴ (h the mid grid's),
    # so |R(mid, fine) − R(coarse, mid)|/15 is exactly the error of R(mid, fine)
    coarse, mid, fine = _expansion(0.3, 0.02)
    r = sa.extrapolate(mid, fine, ["q"])["q"]
    assert sa.error_estimate(coarse, mid, fine, ["q"]) == pytest.approx(abs(r - 1.0) / abs(r), rel=1e-10)
    assert sa.error_estimate(*_expansion(0.3, 0.0), ["q"]) <= 1e-15  # pure h²: nothing left


#: Rows the sweep does not extrapolate, known and not fixed, as (points, events, jumps), by (base, θ, overrides):
#: none.  Smooth 16° under the asymptotic surface (clustered grids), H/d 5–30, had 5 points flagged (at H/d 27.4
#: and 28.9 no state on 321 points, at H/d 29.1, 29.2 and 29.8 none on 641: the undamped normal-plane corrector
#: cycles from every start tried); they are now solved at their depth by damped Newton on every grid of the row
#: (Extrapolator._carried_or_at_depth).  Every row that failed the order check against 81 points before (rough
#: 19°: 102 points, 1 event, 2 jumps; smooth 17°: the jump at mdot* 707.7 near a cusp; the asymptotic surface:
#: 37 points) is Romberg-extrapolated from 161/321/641.
NOT_EXTRAPOLATED = {}

BENCHMARK_SWEEP = [("smooth", th, (1.0, 60.0), ()) for th in (15.0, 15.5, 16.0, 16.5, 17.0, 17.5, 18.0)]
OTHERS = [
    # on the separate loose curve at H/d 44–60 the 161-point values are ~8e-3 off and R(161, 321) up to
    # 2.0e-4 (its h⁴ term is large there): those rows are Romberg-extrapolated from 161/321/641 (≤ 7e-6)
    ("rough", 19.0, (1.0, 60.0), ()),
    ("smooth", 16.0, (5.0, 30.0), ("model.free_surface=asymptotic",)),
]


@pytest.mark.slow
@pytest.mark.parametrize("base,theta,hd,overrides", BENCHMARK_SWEEP + OTHERS)
def test_benchmark_sweep_folds_and_jumps_within_1e4(base, theta, hd, overrides):
    """The benchmark sweep (smooth 15–18°, H/d 1–60, thick blocks included), rough 19° and the
    asymptotic surface (clustered grids): every event and jump, and every 10th curve point."""
    out, result = errors(base, theta, hd, overrides)
    a = result.accuracy
    missed = tuple(a[k] - a[f"{k}_extrapolated"] for k in ("points", "events", "jumps"))
    known = NOT_EXTRAPOLATED.get((base, theta, tuple(overrides)), (0, 0, 0))
    assert all(m <= k for m, k in zip(missed, known)), (missed, a["not_extrapolated"])
    for what, (plain, extrapolated) in out.items():
        assert extrapolated <= TARGET, (what, plain, extrapolated)
