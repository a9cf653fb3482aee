"""Section 2: the paper's procedure along the smooth 16° curve against Newton with continuation."""

from __future__ import annotations

import math
import time

import chutecli
import numpy as np
from chutecli.analysis.branches import stability_from_slopes
from chutecli.numerics import discretisation as disc
from chutecli.numerics import picard as pc
from chutecli.numerics.continuation import Continuation
from chutecli.numerics.family import ChuteFamily
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, interpolate_state
from chutecli.tracing import TRACE_DEFAULTS, trace_inclination

from .common import CASES, N_PAPER, StallStop, fmt, lnT_top_state, log, loose_guess, mdot_picard, mdot_state, table

# ---------------------------------------------------------------------------
# 2. Picard stepping along the smooth 16° curve vs Newton continuation
# ---------------------------------------------------------------------------

def _sheets(curve):
    """Arclength intervals of one traced curve between turning points in H/d: [(s_lo, s_hi), …]."""
    cuts = sorted(e.point.s for e in curve.events if e.name == "parameter")
    s = [pt.s for pt in curve.points]
    edges = [min(s)] + cuts + [max(s)]
    return list(zip(edges[:-1], edges[1:]))


def traced_solutions_at(trace, cont, p):
    """Every traced solution at p = ln(H/d): dicts with ṁ*, ln T*(1), sheet, stability."""
    found = []
    for ci, curve in enumerate(trace.curves):
        pts = sorted(curve.points, key=lambda q: q.s)
        sheets = _sheets(curve)
        for a, b in zip(pts[:-1], pts[1:]):
            fa, fb = a.p - p, b.p - p
            if fa == 0.0:
                pt = a
            elif fa * fb < 0.0:
                pt = cont.locate_level(a, b, "parameter", p, tol=1e-11)
            else:
                continue
            if any(abs(pt.values["ln_T_top"] - f["ln_T_top"]) < 1e-7 for f in found):
                continue
            sheet = next(k for k, (lo, hi) in enumerate(sheets) if lo - 1e-12 <= pt.s <= hi + 1e-12)
            found.append({"curve": ci, "sheet": f"{ci}.{sheet}", "mdot_star": pt.values["flow_rate"],
                          "ln_T_top": pt.values["ln_T_top"], "s": pt.s, "x": pt.x,
                          "stable": stability_from_slopes(pt.slopes["flow_rate"], pt.slopes["holdup"])})
    return found


def section2(opts):
    log("\n## 2. The paper's procedure along the smooth 16° curve vs Newton with continuation (N = 81)")
    case = chutecli.load_case(CASES / "jnj1990-smooth.toml").with_flow(theta_deg=16.0, H_over_d=1.0)
    grid = disc.Grid.uniform(N_PAPER)
    # Newton with continuation: the whole curve, through its folds
    t = time.perf_counter()
    trace = trace_inclination(case, 16.0, (1.0, 60.0), N_PAPER)
    t_trace = time.perf_counter() - t
    fam = ChuteFamily(trace.prm, trace.grid, case.numerics.lock_smoothing)
    cont = Continuation(fam, **{**TRACE_DEFAULTS, "tol": case.numerics.tolerance})
    folds = [{"H_over_d": float(np.exp(e.point.p)), "mdot_star": e.point.values["flow_rate"], "kind": e.kind}
             for c in trace.curves for e in c.events if e.name == "parameter"]
    sheets = []
    for ci, c in enumerate(trace.curves):
        for k, (lo, hi) in enumerate(_sheets(c)):
            inside = [pt for pt in c.points if lo - 1e-12 <= pt.s <= hi + 1e-12]
            A = np.exp([pt.p for pt in inside])
            q = [pt.values["flow_rate"] for pt in inside]
            sheets.append({"sheet": f"{ci}.{k}", "H_over_d": (float(A.min()), float(A.max())),
                           "mdot_star": (float(min(q)), float(max(q)))})
    newton = {"wall_time_s": t_trace, "curves": len(trace.curves), "points": sum(len(c.points) for c in trace.curves),
              "folds_in_H_over_d": folds, "sheets": sheets,
              "end_reasons": [list(c.end_reasons) for c in trace.curves], "gaps": trace.gaps,
              "note": "trace_inclination: scan at 8 seed depths + pseudo-arclength continuation, N = 81"}
    log(f"  Newton continuation: {newton['points']} points on {newton['curves']} curve(s) in {t_trace:.2f} s; "
        f"turning points in H/d at " + ", ".join(f"{f['H_over_d']:.4g} ({f['kind']}, ṁ* = {f['mdot_star']:.4g})"
                                                for f in folds))

    depths = np.exp(np.linspace(0.0, math.log(60.0), opts.picard_depths))
    directions = [("up", depths)] + ([("down", depths[::-1])] if opts.picard_down else [])
    runs = {}
    for name, seq in directions:
        rows, u, T = [], None, None
        prev_sheet = None
        t_total = 0.0
        for hd in seq:
            prm = case.with_flow(H_over_d=float(hd)).flow_parameters()
            p = math.log(float(hd))
            start = "previous converged state"
            if u is None:
                if name == "up":
                    uu, lnT, _, _, _ = loose_guess(prm, grid)
                    u, T = uu, np.exp(lnT)
                    start = "loose scan guess"
                else:
                    # start the downward pass on the state the upward pass reached at H/d = 60
                    last = runs["up"]["_last_state"]
                    u, T = last
                    start = "upward pass's state at H/d = 60"
            t = time.perf_counter()
            res = pc.picard_solve(prm, grid, u, T, maxiter=opts.picard_maxiter)
            dt = time.perf_counter() - t
            t_total += dt
            row = {"H_over_d": float(hd), "start": start, "converged": res.converged, "iterations": res.iterations,
                   "seconds": dt, "message": res.message}
            if not res.converged:
                row["status"] = "failed"
                rows.append(row)
                continue
            q_stop = mdot_picard(prm, grid, res)
            row["mdot_star"] = q_stop
            row["ln_T_top"] = float(np.log(res.T[-1]))
            # Picard's own fixed point: the same iteration continued from the stopped state
            stall = StallStop(window=opts.stall_window)
            tight = pc.picard_solve(prm, grid, res.u, res.T, tol=1e-10, maxiter=opts.picard_tight_maxiter,
                                    callback=stall)
            q_fp = mdot_picard(prm, grid, tight) if np.all(np.isfinite(tight.T)) else float("nan")
            row["fixed_point"] = {"converged_to_1e-10": tight.converged, "extra_iterations": tight.iterations,
                                  "mdot_star": q_fp, "message": tight.message}
            row["stopping_error"] = abs(q_stop - q_fp) / abs(q_fp) if np.isfinite(q_fp) else float("nan")
            # The Newton solution (box scheme) this Picard state corresponds to, on the traced curve:
            # Newton started from the Picard fixed point (or else the stopped state) and matched by
            # ln T*(1); when Newton converges from neither, the nearest traced solution in ṁ*.
            traced = traced_solutions_at(trace, cont, p)
            row["traced_solutions"] = len(traced)
            match, how = None, None
            tries = ([("fixed point", tight)] if np.all(np.isfinite(tight.T)) else []) + [("stopped state", res)]
            for label, pr_ in tries:
                with np.errstate(all="ignore"):
                    nr = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance)).solve(
                        pc.picard_state(pr_, prm))
                if nr.converged and traced:
                    q_n, l_n = mdot_state(nr.x, grid, prm), lnT_top_state(nr.x)
                    cand = min(traced, key=lambda f: abs(f["ln_T_top"] - l_n))
                    if abs(cand["mdot_star"] - q_n) <= 1e-6 * abs(q_n):
                        match, how = cand, f"Newton from the Picard {label}"
                        break
                    row["newton_off_curve"] = {"mdot_star": q_n, "ln_T_top": l_n, "from": label}
            if match is None and traced and np.isfinite(q_fp):
                cand = min(traced, key=lambda f: abs(f["mdot_star"] - q_fp))
                if abs(cand["mdot_star"] - q_fp) <= 0.1 * abs(cand["mdot_star"]):
                    match, how = cand, "nearest traced ṁ* (Newton did not converge from the Picard states)"
            if match is not None:
                q_n = match["mdot_star"]
                row["newton"] = {"mdot_star": q_n, "ln_T_top": match["ln_T_top"], "matched_by": how}
                row["sheet"], row["stable"] = match["sheet"], match["stable"]
                row["sheets_here"] = sorted({f["sheet"] for f in traced})
                row["gap_fixed_point_vs_newton"] = abs(q_fp - q_n) / abs(q_n) if np.isfinite(q_fp) else None
                # Newton's own discretisation error at N = 81 (Richardson with N = 161)
                g161 = disc.Grid.uniform(2 * N_PAPER - 1)
                n161 = DiscreteProblem(prm, g161, NewtonOptions(tol=case.numerics.tolerance)).solve(
                    interpolate_state(match["x"], grid, g161, prm))
                if n161.converged:
                    q161 = mdot_state(n161.x, g161, prm)
                    row["newton"]["disc_error_N81"] = abs(q_n - q161) * 4.0 / 3.0 / abs(q161)
            # classification
            not_solution = (not tight.converged and not (tight.max_change < 1e-6)) or \
                (np.isfinite(row["stopping_error"]) and row["stopping_error"] > 1e-2) or not np.isfinite(q_fp)
            if not_solution:
                row["status"] = "stopped, not a solution"
            elif match is None:
                row["status"] = "converged off the traced curve"
            elif prev_sheet is not None and match["sheet"] != prev_sheet:
                forced = prev_sheet not in row.get("sheets_here", [])
                row["status"] = "jump (" + ("forced: its sheet ended at a fold" if forced else
                                            "its sheet continues here") + f"), {prev_sheet} → {match['sheet']}"
            else:
                row["status"] = "ok"
            if how and how.startswith("nearest"):
                row["status"] += " [matched by ṁ*]"
            if match is not None:
                prev_sheet = match["sheet"]
            rows.append(row)
            u, T = res.u, res.T
        runs[name] = {"points": rows, "picard_wall_time_s": t_total, "_last_state": (u, T)}
    for name in runs:
        runs[name].pop("_last_state", None)

    # print
    for name, run in runs.items():
        table_rows = []
        for r in run["points"]:
            fp = r.get("fixed_point", {})
            nf = r.get("newton", {})
            table_rows.append([f"{r['H_over_d']:.3g}", r["iterations"], fmt(r["seconds"], ".2f"),
                               fmt(r.get("mdot_star"), ".5g"), fmt(fp.get("mdot_star"), ".5g"),
                               fmt(r.get("stopping_error"), ".1e"), fmt(nf.get("mdot_star"), ".5g"),
                               fmt(r.get("gap_fixed_point_vs_newton"), ".1e"), fmt(nf.get("disc_error_N81"), ".1e"),
                               r.get("sheet", "—"), {True: "yes", False: "no", None: "—"}[r.get("stable")],
                               r["status"]])
        log(table(["H/d", "its", "s", "ṁ* stop", "ṁ* fixpt", "stop err", "ṁ* Newton", "P−N gap", "N disc",
                   "sheet", "stable", "status"], table_rows,
                  f"\n2{'a' if name == 'up' else 'b'}. Picard stepping H/d {'1 → 60' if name == 'up' else '60 → 1'}"
                  f" ({len(run['points'])} depths, each from the previous converged state, maxiter "
                  f"{opts.picard_maxiter}); Picard total {run['picard_wall_time_s']:.1f} s"))
    summary = {}
    for name, run in runs.items():
        pts = run["points"]
        visited = {r.get("sheet") for r in pts if r.get("sheet")}
        summary[name] = {
            "depths": len(pts),
            "failed": sum(r["status"] == "failed" for r in pts),
            "jumps": [f"H/d {pts[i - 1]['H_over_d']:.3g} → {r['H_over_d']:.3g}: {r['status']}"
                      for i, r in enumerate(pts) if r["status"].startswith("jump")],
            "not_a_solution": [r["H_over_d"] for r in pts if r["status"] == "stopped, not a solution"],
            "stopping_error_max": max((r.get("stopping_error") for r in pts
                                       if r.get("stopping_error") is not None and np.isfinite(r["stopping_error"])),
                                      default=None),
            "stopping_error_over_1e-3": [r["H_over_d"] for r in pts if (r.get("stopping_error") or 0) > 1e-3],
            "sheets_never_visited": [s["sheet"] for s in sheets if s["sheet"] not in visited],
            "picard_wall_time_s": run["picard_wall_time_s"],
        }
    log("\n  Newton continuation sheets (pieces between turning points in H/d): " +
        "; ".join(f"{s['sheet']}: H/d {s['H_over_d'][0]:.4g}–{s['H_over_d'][1]:.4g}, "
                  f"ṁ* {s['mdot_star'][0]:.4g}–{s['mdot_star'][1]:.4g}" for s in sheets))
    for name, s in summary.items():
        log(f"  Picard {name}: {s['failed']} failed; jumps: {s['jumps'] or 'none'}; stopped-not-a-solution at "
            f"H/d {s['not_a_solution'] or 'none'}; max stopping error in ṁ* {fmt(s['stopping_error_max'], '.1e')} "
            f"(> 1e-3 at {len(s['stopping_error_over_1e-3'])} depths); sheets never reached: "
            f"{s['sheets_never_visited'] or 'none'}; Picard time {s['picard_wall_time_s']:.1f} s vs Newton "
            f"continuation {t_trace:.1f} s for the whole curve")
    return {"newton_continuation": newton, "picard": runs, "summary": summary,
            "classification": {
                "failed": "the stopping rule was not met within maxiter, or the iterate became non-finite",
                "stopped, not a solution": "the stopping rule was met but continuing the same iteration (tol 1e-10) "
                                           "moves ṁ* by more than 1 % (100× the 0.01 % rule), or does not settle",
                "jump": "the nearest Newton solution lies on another sheet of the traced curve than the previous "
                        "depth's (forced: the previous sheet has no solution at this depth, it ended at a fold)",
                "converged off the traced curve": "no traced Newton solution at this depth matches the Picard "
                                                  "state (Newton from it converged elsewhere, or no traced ṁ* "
                                                  "within 10 %)",
                "ok": "same sheet as before, and a solution",
                "columns": "ṁ* stop = at the paper's stopping rule; ṁ* fixpt = Picard continued to tol 1e-10 (its "
                           "own fixed point); stop err = |stop − fixpt|/fixpt; ṁ* Newton = the traced Newton (box scheme) "
                           "solution it corresponds to: Newton started from the Picard fixed point (else the stopped "
                           "state) and matched by ln T*(1), else the nearest traced ṁ* within 10 %; P−N gap = |fixpt − Newton|/Newton (the two "
                           "discretisations); N disc = Newton's own error at N = 81, |q81 − q161|·4/3/q161",
            }}
