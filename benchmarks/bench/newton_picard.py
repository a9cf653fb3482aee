"""Section 1: cost per converged point, Newton against Picard, same grid, same guess, same process."""

from __future__ import annotations

import gc
import time

import chutecli
import numpy as np
from chutecli.numerics import discretisation as disc
from chutecli.numerics import picard as pc
from chutecli.numerics.steady import DiscreteProblem, NewtonOptions, state_from_profiles

from .common import (
    ACCURACY,
    CASES,
    N_PAPER,
    SECTION1_CASES,
    StallStop,
    fmt,
    log,
    loose_guess,
    mdot_picard,
    mdot_state,
    ms,
    picard_iterate_mdots,
    stats,
    table,
)

# ---------------------------------------------------------------------------
# 1. cost per converged point: Newton vs Picard
# ---------------------------------------------------------------------------

def section1(opts):
    log(f"\n## 1. Cost per converged point, Newton vs Picard (N = {N_PAPER}, same guess, same process)")
    out = []
    for base, fname, theta, hd in SECTION1_CASES:
        case = chutecli.load_case(CASES / fname).with_flow(theta_deg=theta, H_over_d=hd)
        prm = case.flow_parameters()
        grid = disc.Grid.uniform(N_PAPER)
        u0, lnT0, G0, z0, info = loose_guess(prm, grid, case.numerics.tolerance)
        T0 = np.exp(lnT0)
        x0 = state_from_profiles(prm, u0, lnT0, G0, z0)
        row = {"base": base, "theta_deg": theta, "H_over_d": hd, "grid_points": N_PAPER, **info}

        # --- references, each solver's own fixed point on this grid -----------------
        nref = DiscreteProblem(prm, grid, NewtonOptions(tol=1e-12, maxiter=60)).solve(x0)
        q_nref = mdot_state(nref.x, grid, prm)
        rec = StallStop(record=True, window=opts.stall_window)
        pref = pc.picard_solve(prm, grid, u0, T0, tol=1e-12, maxiter=opts.picard_ref_maxiter, callback=rec)
        q_pref = mdot_picard(prm, grid, pref)
        q_it = picard_iterate_mdots(prm, grid, rec.iterates)
        err_it = np.abs(q_it - q_pref) / abs(q_pref)
        row["reference"] = {
            "newton": {"mdot_star": q_nref, "converged_to_1e-12": nref.converged, "residual": nref.residual_norm,
                       "iterations": nref.iterations},
            "picard": {"mdot_star": q_pref, "converged_to_1e-12": pref.converged, "stalled": rec.stalled,
                       "iterations": pref.iterations, "last_change": pref.max_change, "message": pref.message},
            "gap_between_fixed_points": abs(q_pref - q_nref) / abs(q_nref),
        }
        same_branch = abs(q_pref - q_nref) / abs(q_nref) < 0.05

        # --- iteration counts at equal accuracy ------------------------------------
        below = err_it <= ACCURACY
        k_first = int(np.argmax(below)) + 1 if below.any() else None
        above = np.nonzero(~below)[0]
        k_stay = (int(above[-1]) + 2 if above.size else 1) if below.any() and below[-1] else None
        if k_stay is not None and k_stay > len(err_it):
            k_stay = None
        nk, nerr = None, None
        for k in range(1, 61):
            rk = DiscreteProblem(prm, grid, NewtonOptions(tol=0.0, maxiter=k)).solve(x0)
            e = abs(mdot_state(rk.x, grid, prm) - q_nref) / abs(q_nref)
            if e <= ACCURACY:
                nk, nerr = k, e
                break
        # --- timed runs, interleaved -------------------------------------------------
        newton_rule = DiscreteProblem(prm, grid, NewtonOptions(tol=case.numerics.tolerance,
                                                               maxiter=case.numerics.max_iterations))
        newton_acc = DiscreteProblem(prm, grid, NewtonOptions(tol=0.0, maxiter=nk or 60))

        def run_newton_rule():
            return newton_rule.solve(x0)

        def run_newton_acc():
            return newton_acc.solve(x0)

        def run_picard_rule():
            return pc.picard_solve(prm, grid, u0, T0)

        def run_picard_first():
            return pc.picard_solve(prm, grid, u0, T0, tol=0.0, maxiter=k_first)

        def run_picard_stay():
            return pc.picard_solve(prm, grid, u0, T0, tol=0.0, maxiter=k_stay)

        timings = {k: [] for k in ("newton_rule", "newton_acc", "picard_rule", "picard_first", "picard_stay")}
        last = {}
        # warm-up (imports, caches)
        run_newton_rule(); run_newton_acc()
        n_rounds = max(opts.newton_repeats, opts.picard_repeats)
        for r in range(n_rounds):
            jobs = []
            if r < opts.newton_repeats:
                jobs += [("newton_rule", run_newton_rule), ("newton_acc", run_newton_acc)]
            if r < opts.picard_repeats:
                jobs.append(("picard_rule", run_picard_rule))
                if k_first is not None:
                    jobs.append(("picard_first", run_picard_first))
                if k_stay is not None and k_stay != k_first:
                    jobs.append(("picard_stay", run_picard_stay))
            for name, fn in jobs:
                gc.collect()
                t = time.perf_counter()
                last[name] = fn()
                timings[name].append(time.perf_counter() - t)
        nr, pr = last["newton_rule"], last["picard_rule"]
        q_nr = mdot_state(nr.x, grid, prm)
        q_pr = mdot_picard(prm, grid, pr)
        row["own_stopping_rule"] = {
            "newton": {**stats(timings["newton_rule"]), "iterations": nr.iterations, "converged": nr.converged,
                       "rule": f"max scaled residual ≤ {case.numerics.tolerance:g}",
                       "mdot_error": abs(q_nr - q_nref) / abs(q_nref)},
            "picard": {**stats(timings["picard_rule"]), "iterations": pr.iterations, "converged": pr.converged,
                       "rule": "every relative change < 1e-4 (0.01 %), relaxation 0.2 (the paper's)",
                       "mdot_error": abs(q_pr - q_pref) / abs(q_pref), "message": pr.message},
        }
        row["own_stopping_rule"]["ratio_picard_over_newton"] = (
            row["own_stopping_rule"]["picard"]["median"] / row["own_stopping_rule"]["newton"]["median"])
        acc = {"criterion": f"|ṁ* − ṁ*_ref|/ṁ*_ref ≤ {ACCURACY:g}, each against its own fixed point",
               "newton": {**stats(timings["newton_acc"]), "iterations": nk, "mdot_error": nerr}}
        if k_first is not None:
            acc["picard_first"] = {**stats(timings["picard_first"]), "iterations": k_first,
                                   "mdot_error": float(err_it[k_first - 1])}
            acc["ratio_picard_over_newton"] = acc["picard_first"]["median"] / acc["newton"]["median"]
        else:
            acc["picard_first"] = {"iterations": None, "note": "Picard never reached the accuracy"}
            acc["ratio_picard_over_newton"] = None
        if k_stay is not None:
            t_stay = (np.median(timings["picard_stay"]) if timings["picard_stay"] else acc["picard_first"]["median"])
            acc["picard_stays_below"] = {"iterations": k_stay, "median": float(t_stay)}
            acc["ratio_stays_below"] = float(t_stay) / acc["newton"]["median"]
        row["equal_accuracy"] = acc
        row["picard_time_per_iteration"] = (row["own_stopping_rule"]["picard"]["median"] / max(pr.iterations, 1))
        row["newton_time_per_iteration"] = (row["own_stopping_rule"]["newton"]["median"] / max(nr.iterations, 1))
        row["same_branch"] = bool(same_branch)
        out.append(row)
        log(f"  {base} {theta:g}° H/d = {hd:g}: Newton {ms(row['own_stopping_rule']['newton']['median'])}, "
            f"Picard {ms(row['own_stopping_rule']['picard']['median'])} (rule); at 1e-6: "
            f"Newton {ms(acc['newton']['median'])}, Picard "
            f"{ms(acc['picard_first'].get('median', float('nan')))}")

    rows = []
    for r in out:
        o, a = r["own_stopping_rule"], r["equal_accuracy"]
        rows.append([f"{r['base']} {r['theta_deg']:g}°" + (" †" if r["guess"].startswith("refined") else ""),
                     f"{r['H_over_d']:g}",
                     ms(o["newton"]["median"]), o["newton"]["iterations"], fmt(o["newton"]["mdot_error"], ".1e"),
                     ms(o["picard"]["median"]), o["picard"]["iterations"], fmt(o["picard"]["mdot_error"], ".1e"),
                     fmt(o["ratio_picard_over_newton"], ".0f") + "×"])
    log(table(["case", "H/d", "Newton", "its", "ṁ* err", "Picard", "its", "ṁ* err", "Picard/Newton"], rows,
              "\n1a. Each solver with its own stopping rule (Newton: residual ≤ 1e-10; Picard: the paper's "
              "'every change < 0.01 %')\n    ṁ* err = |ṁ* − ṁ*_ref|/ṁ*_ref against the solver's own converged "
              "fixed point on the same grid; † = guess is the refined adaptive shot (Newton fails from the "
              "bracket profile there)"))
    rows = []
    for r in out:
        a = r["equal_accuracy"]
        pf = a["picard_first"]
        st = a.get("picard_stays_below", {})
        rows.append([f"{r['base']} {r['theta_deg']:g}°" + (" †" if r["guess"].startswith("refined") else ""),
                     f"{r['H_over_d']:g}",
                     ms(a["newton"]["median"]), a["newton"]["iterations"],
                     ms(pf.get("median")), pf.get("iterations") or "never",
                     fmt(a["ratio_picard_over_newton"], ".0f") + "×",
                     st.get("iterations", "—"), fmt(a.get("ratio_stays_below"), ".0f") + "×",
                     fmt(r["reference"]["gap_between_fixed_points"], ".1e")])
    log(table(["case", "H/d", "Newton", "its", "Picard", "its", "ratio", "its(stay)", "ratio(stay)",
               "|ṁ*P−ṁ*N|/ṁ*"], rows,
              f"\n1b. Equal accuracy: time until |ṁ* − ṁ*_ref|/ṁ*_ref ≤ {ACCURACY:g} (the ratio the target is about)\n"
              "    its(stay) = first Picard iteration after which the error stays below; last column: gap between "
              "the two fixed points (the two discretisations, O(h²))"))
    ratios = [r["equal_accuracy"]["ratio_picard_over_newton"] for r in out]
    rule_ratios = [r["own_stopping_rule"]["ratio_picard_over_newton"] for r in out]
    summary = {
        "equal_accuracy_ratio_min": min((x for x in ratios if x is not None), default=None),
        "equal_accuracy_ratio_median": float(np.median([x for x in ratios if x is not None])) if any(
            x is not None for x in ratios) else None,
        "own_rule_ratio_min": min(rule_ratios), "own_rule_ratio_median": float(np.median(rule_ratios)),
        "picard_never_reached": sum(x is None for x in ratios),
    }
    return {"cases": out, "summary": summary}
