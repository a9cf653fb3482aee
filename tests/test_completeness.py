"""Every branch, really (issue 14): the traced curves against an independent fine scan.

At several depths — seed depths, depths between them, the range end H/d = 60
— the states found by a cold start of its own (a uniform scan ten times finer
than the solver's, its own search for the edges of the regions with no
trajectory and twice the solver's density of points towards them, Newton on
the trace grid from every bracket) must be exactly the crossings of the curves
the sweep traced at that depth: the same number, and each state of one set
matched by one of the other in m_T*, ṁ* and the whole state vector.
No count is written down: both sets are computed.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from chutecli.case import load_case
from chutecli.numerics import shooting
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles
from chutecli.tracing import SAME_STATE, TRACE_DEFAULTS, _Crossings, curve_crossings, state_distance, trace_inclination
from conftest import CASES

N = 81
HD = (1.0, 60.0)


@lru_cache(maxsize=None)
def traced(base, theta):
    case = load_case(CASES / f"jnj1990-{base}.toml")
    trace = trace_inclination(case, theta, HD, N)
    family = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    return case, trace, family, Continuation(family, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})


def crossings(base, theta, A):
    _, trace, _, cont = traced(base, theta)
    return [pt.x for c in trace.curves for pt in curve_crossings(cont, c, np.log(A))]


def _edges(prm, grid, m):
    """Finite/NaN edges by plain bisection (64 halvings), one shot at a time."""
    fin = np.isfinite(m)
    out = []
    for i in np.nonzero(fin[:-1] != fin[1:])[0]:
        a, b, finite_a = grid[i], grid[i + 1], fin[i]
        for _ in range(64):
            c = 0.5 * (a + b)
            if not a < c < b:
                break
            if np.isfinite(shooting.scan(prm, np.array([c]))[0]) == finite_a:
                a = c
            else:
                b = c
        out.append((a, -1.0) if finite_a else (b, 1.0))
    return out


@lru_cache(maxsize=None)
def fine_scan_states(base, theta, A):
    """Every state a fine cold start finds at depth A, on the trace grid (independent of the sweep)."""
    case, trace, family, _ = traced(base, theta)
    prm = trace.prm.with_depth(A)
    grid = np.linspace(*shooting.LN_T_TOP_RANGE, 1441)
    m = shooting.scan(prm, grid)
    extra = [e + side * 0.05 * 10.0 ** -np.arange(0.0, 11.5, 1.0 / 16) for e, side in _edges(prm, grid, m)]
    if extra:
        more = np.concatenate(extra)
        grid = np.concatenate([grid, more])
        m = np.concatenate([m, shooting.scan(prm, more)])
        order = np.argsort(grid)
        grid, m = grid[order], m[order]
    pairs = shooting.bracket_roots(grid, m)
    cols = sorted({k for p in pairs for k in p})
    _, paths = shooting.scan(prm, grid[cols], return_paths=True)
    paths = {k: paths[:, :, j] for j, k in enumerate(cols)}
    problem = DiscreteProblem(prm, trace.grid, NewtonOptions(case.numerics.tolerance, 60, case.numerics.lock_smoothing))
    states = []
    for _, profile in shooting.bracket_paths(prm, grid, m, paths):
        z, lnT, G, u = profile(trace.grid.Y)
        res = problem.solve(state_from_profiles(prm, u, lnT, G, z))
        if res.converged and family.max_volume_fraction(res.x) < prm.nu0 - 1e-3 and \
                not any(state_distance(res.x, s) < SAME_STATE for s in states):
            states.append(res.x)
    return states


def _summary(family, A, xs):
    return sorted((round(family.functionals(x, np.log(A))["flow_rate"], 4),
                   round(family.functionals(x, np.log(A))["holdup"], 4)) for x in xs)


DEPTHS = {
    # seed depths, depths between them (4.5, 13, 23, 45, 50), and the range end
    ("smooth", 16.0): (4.5, 13.0, 23.0, 45.0, 60.0),
    ("rough", 19.0): (10.0, 24.0, 45.0, 50.0, 60.0),
}


#: Where a cold start in ln T*(1) cannot see every state: rough 19°, H/d = 60.
#: There the surface temperatures of the states of one family approach the
#: edge of the region with no trajectory geometrically (2.8e-3, 2.8e-5,
#: 2.1e-8, 6.7e-11 from it, roughly ×1/300 each) and the next one would be
#: ~1e-13 from it, where the RK4 mismatch is round-off noise (sign flips at
#: 4e-15–1.6e-14 from the edge).  That state (ṁ* ≈ 29, the end of the loose
#: curve) is traced from a seed at a smaller depth; here it must at least be
#: on a curve that the fine scan sees at a smaller depth of the list.
BEYOND_RESOLUTION = {("rough", 19.0, 60.0)}


def _matched(xs, ys):
    return [x for x in xs if any(state_distance(x, y) < 1e-6 for y in ys)]


@pytest.mark.parametrize("base, theta, A", [(b, t, A) for (b, t), ds in DEPTHS.items() for A in ds])
def test_fine_scan_states_are_the_traced_crossings(base, theta, A):
    _, trace, family, cont = traced(base, theta)
    scan = fine_scan_states(base, theta, A)
    cross = crossings(base, theta, A)
    assert len(scan) > 0
    msg = f"fine scan {_summary(family, A, scan)}\ncrossings {_summary(family, A, cross)}"
    # every state of the fine scan is a traced crossing (the same discrete solution up to the solver's
    # tolerances), and no two are one
    assert len(_matched(scan, cross)) == len(scan), msg
    missed = [x for x in cross if not _matched([x], scan)]
    if (base, theta, A) not in BEYOND_RESOLUTION:
        assert not missed, msg
        return
    assert len(missed) < len(cross), msg
    smaller = [a for a in DEPTHS[base, theta] if a < A]
    for x in missed:
        curve = next(c for c in trace.curves if _matched([x], [pt.x for pt in curve_crossings(cont, c, np.log(A))]))
        assert any(_matched([pt.x for pt in curve_crossings(cont, curve, np.log(a))], fine_scan_states(base, theta, a))
                   for a in smaller), msg


def test_two_states_with_one_surface_temperature_are_both_traced():
    """Rough 19°, H/d = 60: traced states whose T*(1) agree to 1e-4 but whose flow rates differ
    (the old identity by depth and ln T*(1) within 0.05 took such a state as traced already).
    Each is confirmed as a solution by Newton from itself on the trace grid, and the seed test
    tells them apart."""
    case, trace, family, cont = traced("rough", 19.0)
    A = 60.0
    xs = crossings("rough", 19.0, A)
    f = [family.functionals(x, np.log(A)) for x in xs]
    pairs = [(i, j) for i in range(len(xs)) for j in range(i) if abs(f[i]["ln_T_top"] - f[j]["ln_T_top"]) < 1e-4
             and abs(f[i]["flow_rate"] - f[j]["flow_rate"]) > 0.05 * f[j]["flow_rate"]]
    assert pairs, [(round(v["ln_T_top"], 6), round(v["flow_rate"], 1)) for v in f]
    problem = DiscreteProblem(trace.prm.with_depth(A), trace.grid, NewtonOptions(case.numerics.tolerance))
    for i, j in pairs:
        for k in (i, j):
            res = problem.solve(xs[k])
            assert res.converged and state_distance(res.x, xs[k]) < 1e-8
        # the seed identity: a curve list holding only the curve through state i does not claim j
        curves_i = [c for c in trace.curves if any(state_distance(pt.x, xs[i]) < SAME_STATE
                                                   for pt in curve_crossings(cont, c, np.log(A)))]
        seen = _Crossings(cont, family)
        assert seen.traced(curves_i, A, xs[i])
        if not any(state_distance(pt.x, xs[j]) < SAME_STATE for c in curves_i
                   for pt in curve_crossings(cont, c, np.log(A))):
            assert not seen.traced(curves_i, A, xs[j])


@pytest.mark.parametrize("A", [60.0, 50.0])
def test_states_listed_at_a_depth_are_every_crossing(A):
    """chute solve --all lists the states of the traced curves at its depth
    (analysis.inclination.states_on_trace): every crossing of every curve, each once, those
    exactly at the end of the range (H/d = 60, where every curve of rough 19°
    but the first ends) included."""
    from chutecli.analysis.inclination import states_on_trace

    case, trace, family, cont = traced("rough", 19.0)
    listed = [s.solution for s in states_on_trace(case, trace, "parameter", float(np.log(A)))]
    cross = crossings("rough", 19.0, A)
    assert len(listed) == len(cross)
    for x in cross:
        matches = [s for s in listed if state_distance(s.state, x) < SAME_STATE]
        assert len(matches) == 1
        f = family.functionals(x, np.log(A))
        # both located with the corrector, to different tolerances (1e-11 and 1e-9 in arclength)
        assert matches[0].flow_rate == pytest.approx(f["flow_rate"], rel=1e-8)
        assert matches[0].H_over_d == pytest.approx(A, rel=1e-9)
