"""Transient chute (issue 18): the finite-volume kinematic-wave scheme and its runs on a traced curve.

The scheme is checked against exact Riemann solutions of Burgers' equation
(whose flux the cubic Hermite interpolant with exact slopes reproduces
exactly), for mass conservation to round-off, and on the traced smooth 16°
curve against Rankine–Hugoniot speeds and steady states computed directly
from the traced points (linear interpolation, not the PCHIP law the scheme
uses).
"""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.analysis import transient as tr
from chutecli.analysis.curves import curves_for

from cli_support import SMOOTH, assert_nothing_written, err_lines, invoke, plain

#: The traced curve the tests use: coarse (N = 41) and limited in depth, ~2 s.
TRACE = {"theta": 16.0, "hd": (1.0, 20.0), "n": 41}


@pytest.fixture(scope="module")
def traced16(smooth_case):
    return curves_for(smooth_case, [TRACE["theta"]], TRACE["hd"], TRACE["n"])[TRACE["theta"]]


@pytest.fixture(scope="module")
def law16(traced16):
    return tr.law_from_curves(traced16.points, TRACE["theta"])


def _branch_rows(traced, branch):
    rows = sorted((r for r in traced.points if r["branch"] == branch), key=lambda r: r["s"])
    return np.array([r["m_T_star"] for r in rows]), np.array([r["mdot_star"] for r in rows])


def _holdup_on_branch(traced, branch, feed):
    """m_T* with ṁ* = feed on a stable branch, linearly between traced points (independent of PCHIP)."""
    m, q = _branch_rows(traced, branch)
    order = np.argsort(q)
    assert q[order][0] <= feed <= q[order][-1]
    return float(np.interp(feed, q[order], m[order]))


def _piece_of_branch(law, m, branch):
    for k in law.pieces_at(m):
        if branch in set(law.seg_branch[law.first[k]:law.last[k]].tolist()):
            return k
    raise AssertionError(f"no piece of branch {branch} holds m_T* = {m}")


def _stable_branches(traced):
    """(loose, dense): the stable branch with the largest ṁ* below the fold, and the one beyond it."""
    jump = next(j for j in traced.jumps if j["kind"] == "feed increase" and j["branch_from"] == 0)
    return jump["branch_from"], jump["branch_to"], jump


# ---------------------------------------------------------------------------
# The scheme on Burgers' equation, f = u²/2 (exact Riemann solutions)
# ---------------------------------------------------------------------------

def _burgers_law():
    u = np.linspace(-2.0, 2.0, 41)  # a node at u = 0, the minimum: every segment is monotone
    return tr.assemble([tr.PieceData(u, 0.5 * u**2, slopes=u)])


def _riemann_error(ul, ur, x0, duration, cells, exact):
    law = _burgers_law()
    settings = tr.Settings(length=1.0, duration=duration, feed=((0.0, 0.5 * ul**2),), entry="loose",
                           cells=cells, output_interval=duration)
    x = (np.arange(cells) + 0.5) / cells
    res = tr.simulate(law, settings, initial=(np.where(x < x0, ul, ur), np.zeros(cells, int)))
    return float(np.sum(np.abs(res.m[-1] - exact(res.x))) / cells), res


@pytest.mark.parametrize("case", ["shock", "rarefaction"])
def test_burgers_riemann_problems_converge_at_first_order(case):
    if case == "shock":
        # u_l = 1 > u_r = 0: one shock at the Rankine–Hugoniot speed (f(1) - f(0))/(1 - 0) = 1/2
        ul, ur, x0, T = 1.0, 0.0, 0.25, 1.0
        exact = lambda x: np.where(x < x0 + 0.5 * T, ul, ur)  # noqa: E731
    else:
        # u_l = 0.5 < u_r = 1.5: the centred fan u = (x - x0)/t between the characteristic speeds 0.5 and 1.5
        ul, ur, x0, T = 0.5, 1.5, 0.2, 0.4
        exact = lambda x: np.clip((x - x0) / T, ul, ur)  # noqa: E731
    cells = np.array([100, 200, 400])
    errors = np.array([_riemann_error(ul, ur, x0, T, n, exact)[0] for n in cells])
    orders = np.log2(errors[:-1] / errors[1:])
    if case == "rarefaction":
        # A monotone first-order scheme's L1 error on a centred rarefaction from a jump is
        # O(Δx |log Δx|) (Tang & Teng, Math. Comp. 64, 1995): first order up to the logarithm,
        # measured here as 0.75, 0.78 (0.84 at 3200 cells).  Compare the order with the log taken out.
        orders += np.log2(np.log(cells[1:]) / np.log(cells[:-1]))
    assert errors[-1] < 0.01, errors
    assert np.all(orders > 0.9), (errors, orders)


def test_burgers_shock_conserves_mass_and_feeds_the_entry():
    _, res = _riemann_error(1.0, 0.0, 0.25, 1.0, 200, lambda x: x)
    assert res.mass_error < 1e-12
    # ∫ u dx grows at f(u_l) − f(u_r) = 1/2 while the shock is inside: 0.25 + 0.5 × 1
    assert res.outflow["holdup_total"][-1] == pytest.approx(0.75, rel=1e-12)
    assert np.allclose(res.outflow["mdot_in"], 0.5, rtol=1e-13)


# ---------------------------------------------------------------------------
# The flux law of a traced curve
# ---------------------------------------------------------------------------

def test_law_reproduces_traced_points_and_adds_no_extrema(traced16, law16):
    for r in traced16.points:
        k = _piece_of_branch(law16, r["m_T_star"], r["branch"])
        g = law16.locate(k, r["m_T_star"])
        assert float(law16.flux(g, r["m_T_star"])) == pytest.approx(r["mdot_star"], rel=1e-9)
    for g in np.nonzero(law16.seg_piece >= 0)[0]:
        m = np.linspace(law16.M[g], law16.M[g + 1], 33)
        q = law16.flux(np.full(33, g), m)
        lo, hi = sorted((law16.Q[g], law16.Q[g + 1]))
        assert lo - 1e-12 * (1 + hi) <= q.min() and q.max() <= hi + 1e-12 * (1 + hi), g
    # the smooth 16° curve turns back in m_T* twice: three pieces overlap near the fold
    assert law16.n_pieces == 3
    assert law16.pieces_at(0.0) and float(law16.flux(law16.locate(law16.pieces_at(0.0)[0], 0.0), 0.0)) == 0.0


def test_entry_states(traced16, law16):
    loose, dense, jump = _stable_branches(traced16)
    feed = 17.0  # inside the hysteresis interval of smooth 16°
    d, lo = tr.entry_state(law16, feed, "dense"), tr.entry_state(law16, feed, "loose")
    assert (d.branch, lo.branch) == (dense, loose)
    assert d.m_T_star == pytest.approx(_holdup_on_branch(traced16, dense, feed), rel=2e-3)
    assert lo.m_T_star == pytest.approx(_holdup_on_branch(traced16, loose, feed), rel=2e-3)
    beyond = tr.entry_state(law16, 1.01 * jump["mdot_star"], "loose")  # only the dense state carries it
    assert beyond.branch == dense and not beyond.note
    top = tr.entry_state(law16, 1e3, "dense")
    assert "no stable state carries" in top.note and top.mdot_star == pytest.approx(law16.Q.max())


# ---------------------------------------------------------------------------
# Runs on the traced curve
# ---------------------------------------------------------------------------

def test_mass_is_conserved_to_round_off(law16):
    settings = tr.Settings(length=300.0, duration=400.0, feed=((0.0, 10.0), (50.0, 19.0), (150.0, 12.0)),
                           entry="loose", cells=150, output_interval=20.0)
    res = tr.simulate(law16, settings)
    assert res.mass_error < 1e-12
    o = res.outflow
    change = np.diff(o["holdup_total"])
    flow = np.diff(o["t"]) * (o["mdot_in"][1:] - o["mdot_out"][1:])
    assert np.max(np.abs(change - flow)) < 1e-12 * o["holdup_total"].max()
    assert o["holdup_total"][-1] > 0


def _front_speed(res):
    """Slope of the tracked front's position over the second half of its life [(g d)^½]."""
    ids = {f["front"] for f in res.fronts}
    fid = max(ids, key=lambda i: sum(f["front"] == i for f in res.fronts))
    seen = [f for f in res.fronts if f["front"] == fid]
    half = seen[len(seen) // 2:]
    return np.polyfit([f["t"] for f in half], [f["x"] for f in half], 1)[0], seen


@pytest.mark.parametrize("kind", ["on the dense branch", "dense into loose at its maximum"])
def test_a_front_between_two_stable_states_moves_at_the_rankine_hugoniot_speed(traced16, law16, kind):
    loose, dense, jump = _stable_branches(traced16)
    m_d, q_d = _branch_rows(traced16, dense)
    up = int(np.argmin(np.abs(q_d - (22.0 if kind == "on the dense branch" else 19.0))))
    if kind == "on the dense branch":
        k = int(np.argmin(np.abs(q_d - 17.0)))
        down_m, down_q, down_branch = m_d[k], q_d[k], dense
    else:  # the loose branch's last state, its maximum (the fold of jumps.csv)
        down_m, down_q, down_branch = jump["m_T_star_from"], jump["mdot_star"], loose
    # traced states either side: the speed is computed from the curve's own values
    speed = (q_d[up] - down_q) / (m_d[up] - down_m)
    cells, length = 400, 400.0
    x = (np.arange(cells) + 0.5) * length / cells
    m0 = np.where(x < 50.0, m_d[up], down_m)
    pieces = np.where(x < 50.0, _piece_of_branch(law16, m_d[up], dense), _piece_of_branch(law16, down_m, down_branch))
    duration = 250.0 / speed
    settings = tr.Settings(length=length, duration=duration, feed=((0.0, float(q_d[up])),), entry="dense",
                           cells=cells, output_interval=duration / 40)
    res = tr.simulate(law16, settings, initial=(m0, pieces))
    measured, seen = _front_speed(res)
    assert measured == pytest.approx(speed, rel=0.01), (measured, speed)
    assert seen[-1]["branch_left"] == dense
    # the state ahead is the one the front started against (at the fold the node is shared by the
    # loose branch and the unstable piece after it, so its branch label is not the test)
    assert seen[-1]["m_T_star_right"] == pytest.approx(down_m, rel=1e-3)
    assert seen[-1]["mdot_star_right"] == pytest.approx(down_q, rel=1e-3)


def test_feed_beyond_the_loose_maximum_ends_on_the_dense_state_jumps_names(traced16, law16):
    loose, dense, jump = _stable_branches(traced16)
    feed = 19.5
    assert feed > jump["mdot_star"]
    settings = tr.Settings(length=200.0, duration=900.0, feed=((0.0, 17.0), (10.0, feed)), entry="loose",
                           initial="steady", cells=100, output_interval=50.0)
    res = tr.simulate(law16, settings)
    assert res.branch(0)[0] == loose  # starts loose
    final = res.final_state()
    assert final is not None and res.steady_at_end()
    assert final["branch"] == jump["branch_to"] == dense
    assert final["mdot_star"] == pytest.approx(feed, rel=1e-6)
    assert final["m_T_star"] == pytest.approx(_holdup_on_branch(traced16, dense, feed), rel=2e-3)
    # the front starts at the entry and runs down the chute
    fronts = tr.front_summary(res.fronts)
    main = max(fronts, key=lambda f: f["snapshots"])
    assert main["x_first"] < 20.0 and main["mean_speed"] > 0


def test_dense_and_loose_entry_end_on_different_steady_states(traced16, law16):
    loose, dense, _ = _stable_branches(traced16)
    finals = {}
    for entry in ("dense", "loose"):
        settings = tr.Settings(length=200.0, duration=400.0, feed=((0.0, 17.0), (20.0, 16.0)), entry=entry,
                               initial="steady", cells=100, output_interval=50.0)
        res = tr.simulate(law16, settings)
        assert res.steady_at_end()
        finals[entry] = res.final_state()
    assert finals["dense"]["branch"] == dense and finals["loose"]["branch"] == loose
    for entry, branch in (("dense", dense), ("loose", loose)):
        assert finals[entry]["m_T_star"] == pytest.approx(_holdup_on_branch(traced16, branch, 16.0), rel=2e-3)
    assert finals["dense"]["m_T_star"] > 1.2 * finals["loose"]["m_T_star"]


def test_dense_entry_into_an_empty_chute_fills_it_loose(traced16, law16):
    # The piece-keeping rule: a filling cell passes through hold-ups where only the loose
    # piece exists, and nothing later forces it off (the feed is below the loose maximum).
    loose, _, _ = _stable_branches(traced16)
    settings = tr.Settings(length=200.0, duration=600.0, feed=((0.0, 17.0),), entry="dense", cells=100,
                           output_interval=50.0)
    res = tr.simulate(law16, settings)
    assert res.final_state()["branch"] == loose and res.steady_at_end()


def test_hold_up_beyond_the_traced_range_stops_the_run(law16):
    settings = tr.Settings(length=10.0, duration=5.0, feed=((0.0, 17.0),), entry="dense", cells=10,
                           output_interval=5.0)
    top = law16.M.max()
    with pytest.raises(tr.TransientError, match="lies on no traced piece"):
        tr.simulate(law16, settings, initial=(np.full(10, 2.0 * top), np.full(10, law16.n_pieces - 1)))


# ---------------------------------------------------------------------------
# chute transient
# ---------------------------------------------------------------------------

FAST = ["--theta", "16", "-n", "41", "--hd", "1:20"]


def test_cli_transient_writes_its_files(tmp_path, traced16):
    out = tmp_path / "run"
    result = invoke(["transient", SMOOTH, *FAST, "--feed", "0:17, 10:19.5", "--entry", "loose", "--initial",
                     "steady", "--length", "100", "--cells", "50", "--duration", "600", "--out", out])
    assert result.exit_code == 0, result.stderr
    import pandas as pd

    xt, flow, fronts = (pd.read_csv(out / f) for f in ("xt.csv", "outflow.csv", "fronts.csv"))
    assert list(xt.columns) == ["t", "x", "m_T_star", "mdot_star", "branch", "regime"]
    assert list(flow.columns) == ["t", "mdot_in", "mdot_out", "holdup_total"]
    assert {"t", "x", "speed", "m_T_star_left", "m_T_star_right"} <= set(fronts.columns) and len(fronts) > 0
    assert (out / "xt.png").read_bytes()[:4] == b"\x89PNG" and (out / "outflow.png").exists()
    assert "the whole chute on branch" in plain(result.stdout)


@pytest.mark.parametrize("options, name", [
    (["--feed", "5:17"], "--feed"),
    (["--feed", "0:17, 0:3"], "--feed"),
    (["--feed", "0:abc"], "--feed"),
    (["--feed", "0:17", "--entry", "gate"], "--entry"),
    (["--feed", "0:17", "--initial", "full"], "--initial"),
    (["--feed", "0:17", "--length", "-3"], "--length"),
    (["--feed", "0:17", "--every", "1e-4"], "--every"),
    ([], "--feed"),
])
def test_cli_transient_bad_options_are_one_line(tmp_path, monkeypatch, options, name):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    result = invoke(["transient", SMOOTH, *FAST, *options, "--out", out])
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    lines = err_lines(result)
    assert len(lines) == 1 and name in lines[0], lines
    assert_nothing_written(tmp_path, out)


def test_cli_transient_bad_case_section_names_the_key(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case = tmp_path / "bad.toml"
    case.write_text(SMOOTH.read_text(encoding="utf-8") + '\n[transient]\nfeed = "0:5, 3"\n', encoding="utf-8")
    out = tmp_path / "run"
    result = invoke(["transient", case, *FAST, "--out", out])
    assert result.exit_code == 2
    lines = err_lines(result)
    assert len(lines) == 1 and f"{case}: transient.feed" in lines[0], lines
    assert_nothing_written(tmp_path, out, {"bad.toml"})


def test_case_section_si_spellings_convert_with_d_and_g(smooth_case):
    from chutecli.case import apply_overrides

    case = apply_overrides(smooth_case, ["transient.length_m=1.4", "transient.duration_s=2", "transient.feed=0:5",
                                         "transient.entry=loose"])
    s = tr.settings_from_case(case)
    # d = 0.1 cm: 1.4 m = 1400 d; g = 981 cm/s²: (d/g)^½ = (0.1/981)^½ s, so 2 s = 2 (981/0.1)^½
    assert s.length == pytest.approx(1400.0, rel=1e-12)
    assert s.duration == pytest.approx(2.0 * (981.0 / 0.1) ** 0.5, rel=1e-12)
    assert (s.feed, s.entry, s.initial, s.cells) == (((0.0, 5.0),), "loose", "empty", 1000)
    assert tr.settings_from_case(case, length=10.0, entry="dense").length == 10.0


def test_compiled_step_loop_equals_its_python_source(traced16, law16):
    # the numba kernel and the Python it is compiled from, step for step (the fallback without numba)
    if not hasattr(tr._advance, "py_func"):
        pytest.skip("kernels are off: only the Python loop exists")
    n = 40
    x = np.arange(n)
    m0 = np.where(x < 10, 7.5, 4.9)
    loose, dense, _ = _stable_branches(traced16)
    seg0 = np.array([law16.locate(_piece_of_branch(law16, v, dense if v > 6 else loose), v) for v in m0])
    e = tr.entry_state(law16, 19.0, "dense")
    runs = []
    for fn in (tr._advance, tr._advance.py_func):
        m, seg = m0.copy(), seg0.copy()
        out = fn(m, seg, 0.0, 40.0, 2.0, e.mdot_star, e.seg, e.m_T_star, law16.M, law16.Q, law16.D, law16.seg_piece,
                 law16.seg_stable, law16.seg_speed, law16.first, law16.last, tr.CFL, 10**6, np.empty(n + 1))
        runs.append((m, seg, out))
    (m1, s1, o1), (m2, s2, o2) = runs
    assert o1[0] == o2[0] == 0 and o1[4] == o2[4] > 10
    assert np.array_equal(s1, s2)
    assert np.allclose(m1, m2, rtol=1e-13, atol=0)


def test_feed_dropped_while_a_dense_front_is_in_the_chute(traced16, law16):
    # The draining dense layer reaches the loose hold-up ahead of it from the other piece: a jump
    # at nearly one hold-up, whose Rankine–Hugoniot speed is unbounded.  That once stalled the time
    # step (2e6 steps in 100 √(d/g)); the run must finish, conserve mass, and end on one state.
    loose, _, _ = _stable_branches(traced16)
    settings = tr.Settings(length=200.0, duration=800.0, feed=((0.0, 17.0), (10.0, 19.5), (150.0, 17.0)),
                           entry="loose", initial="steady", cells=100, output_interval=50.0)
    res = tr.simulate(law16, settings, max_steps=200_000)
    assert res.mass_error < 1e-12
    # the dense layer behind the front drains onto the loose piece: the chute ends loose again
    assert res.final_state()["branch"] == loose and res.steady_at_end()
    assert res.final_state()["m_T_star"] == pytest.approx(_holdup_on_branch(traced16, loose, 17.0), rel=2e-3)


def test_a_run_in_short_compiled_calls_is_the_same_run(law16, monkeypatch):
    """Between calls of at most CHUNK_STEPS steps Python sees Ctrl-C; the steps themselves are unchanged."""
    settings = tr.Settings(length=300.0, duration=400.0, feed=((0.0, 10.0), (50.0, 19.0), (150.0, 12.0)),
                           entry="loose", cells=150, output_interval=20.0)
    whole = tr.simulate(law16, settings)
    calls = []
    advance = tr._advance

    def counted(*a):
        out = advance(*a)
        calls.append((a[-2], out[4]))  # (cap, steps taken)
        return out

    monkeypatch.setattr(tr, "_advance", counted)
    monkeypatch.setattr(tr, "CHUNK_STEPS", 10**9)
    tr.simulate(law16, settings)
    one_call_per_stop = len(calls)
    calls.clear()
    monkeypatch.setattr(tr, "CHUNK_STEPS", 3)
    chunked = tr.simulate(law16, settings)
    assert max(k for _, k in calls) == 3 and {c for c, _ in calls} == {3}
    assert len(calls) > 2 * one_call_per_stop  # it did run in short calls
    assert np.array_equal(whole.m, chunked.m) and np.array_equal(whole.seg, chunked.seg)
    # the flux integrals are summed per call, so their sums group differently: equal to round-off
    for k in whole.outflow:
        np.testing.assert_allclose(chunked.outflow[k], whole.outflow[k], rtol=1e-13, atol=1e-13)
