"""Files and figures of ``chute compare`` and ``chute fit``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .._version import __version__
from ..analysis.compare import METRIC_NOTES, POINT_COLUMNS, POINT_NOTES, branch_curves
from .files import staged_directory, to_json, write_atomic

SYNTHETIC_LABEL = "SYNTHETIC data (generated from the model, not measured)"


def data_label(frame) -> str:
    """'synthetic' when every point says so, 'partly synthetic' when some do, else ''."""
    src = frame["source"].fillna("").astype(str).str.lower() if "source" in frame else pd.Series([], dtype=str)
    n = int((src == "synthetic").sum())
    if n == 0:
        return ""
    return "synthetic" if n == len(frame) else "partly synthetic"


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------

def _panel_grid(n):
    import matplotlib.pyplot as plt

    ncols = min(3, max(n, 1))
    nrows = int(math.ceil(max(n, 1) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(4.6 * ncols, 6.4), 4.1 * nrows + 0.4), squeeze=False,
                             constrained_layout=True)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:max(n, 1)]


def _draw_branches(ax, result, colour, lw=1.6, alpha=1.0, label=None, limits=None):
    done = False
    for c in branch_curves(result):
        if c.negligible or not c.usable:
            continue
        m, q = c.dense(4)
        ax.plot(m, q, color=colour, lw=lw if c.stable else lw * 0.75, ls="-" if c.stable else "--", alpha=alpha,
                label=None if done else label)
        done = True
    if result is not None:
        for lo, hi, _ in result.intervals:
            if limits is None or (hi >= limits[0] and lo <= limits[1]):
                ax.axhspan(lo, hi, color=colour, alpha=0.07 * alpha, lw=0)


def _draw_points(ax, rows):
    styles = {"dense": dict(marker="o", mfc="C3", mec="C3", label="dense entry"),
              "loose": dict(marker="o", mfc="white", mec="C3", label="loose entry"),
              "": dict(marker="D", mfc="C0", mec="C0", ms=4.5, label="entry not given")}
    for entry, st in styles.items():
        g = rows[rows["entry"].fillna("").astype(str) == entry]
        if g.empty:
            continue
        ax.errorbar(g["m_T_star"], g["mdot_star"], xerr=g["m_T_star_err"], yerr=g["mdot_star_err"], ls="none",
                    ecolor=st["mec"], elinewidth=0.8, capsize=2, marker=st["marker"], mfc=st["mfc"], mec=st["mec"],
                    ms=st.get("ms", 5), label=st["label"], zorder=5)


def _limits(rows, pad=0.25):
    m = np.concatenate([(rows["m_T_star"] - rows["m_T_star_err"]).to_numpy(float),
                        (rows["m_T_star"] + rows["m_T_star_err"]).to_numpy(float)])
    q = np.concatenate([(rows["mdot_star"] - rows["mdot_star_err"]).to_numpy(float),
                        (rows["mdot_star"] + rows["mdot_star_err"]).to_numpy(float)])
    return (max(0.0, m.min() - pad * np.ptp(m) - 0.05 * m.max()), m.max() * (1 + pad)), \
           (max(0.0, q.min() - pad * np.ptp(q) - 0.05 * q.max()), q.max() * (1 + pad))


def curves_with_data_figure(rows: pd.DataFrame, result_sets, labels, title=""):
    """One panel per θ: computed curves (stable solid, unstable dashed) and data with error bars.

    ``result_sets`` is a list of {θ: InclinationResult} (e.g. [after] or
    [before, after]); the first is drawn thin and grey when there are two.
    Hysteresis intervals (ṁ* carried by ≥ 2 stable states) are shaded.
    Filled circles: dense entry; open: loose entry; diamonds: entry not given.
    """
    from matplotlib.lines import Line2D

    thetas = sorted(set(float(t) for t in rows["theta_deg"]))
    fig, axes = _panel_grid(len(thetas))
    styles = [("0.55", 1.1, 0.9), ("k", 1.6, 1.0)] if len(result_sets) == 2 else [("k", 1.6, 1.0)]
    for ax, th in zip(axes, thetas):
        g = rows[rows["theta_deg"] == th]
        (x0, x1), (y0, y1) = _limits(g)
        for (colour, lw, alpha), results, label in zip(styles, result_sets, labels):
            _draw_branches(ax, results.get(th), colour, lw, alpha, label, (y0, y1))
            if results.get(th) is None:
                ax.text(0.5, 0.5, f"no computed curve\n({label})", transform=ax.transAxes, ha="center",
                        va="center", fontsize=8, color=colour)
        _draw_points(ax, g)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_title(f"θ = {th:g}°", fontsize=10)
        ax.set_xlabel(r"hold-up $m_T^* = m_T/(\rho_p d)$")
        ax.set_ylabel(r"flow rate $\dot m^* = \dot m/(\rho_p d\sqrt{g d})$")
        ax.grid(True, alpha=0.3)
    handles, names = [], []
    for (colour, lw, _), label in zip(styles, labels):
        handles += [Line2D([], [], color=colour, lw=lw), Line2D([], [], color=colour, lw=lw * 0.75, ls="--")]
        names += [f"{label}: stable", f"{label}: unstable"]
    h, n = axes[0].get_legend_handles_labels()
    for hh, nn in zip(h, n):
        if "entry" in nn and nn not in names:
            handles.append(hh)
            names.append(nn)
    axes[0].legend(handles, names, fontsize=7, loc="upper left", framealpha=0.9)
    fig.suptitle(title, fontsize=10)
    return fig


def profiles_figure(profile_results, title=""):
    """One panel per measured profile: measured u(y) with error bars, computed stable states."""
    fig, axes = _panel_grid(len(profile_results))
    for ax, pr in zip(axes, profile_results):
        meas = pr["measured"]
        ax.errorbar(meas["u_over_sqrt_gd"], meas["y_over_d"], xerr=meas["u_err"], ls="none", marker="o", ms=4,
                    color="C3", capsize=2, label="data", zorder=5)
        for st, summary in zip(pr["states"], pr["summary"]):
            sol = st["solution"]
            ax.plot(sol.u_over_sqrt_gd, sol.y_over_d, lw=1.7 if summary["best"] else 1.0,
                    ls="-" if summary["best"] else ":",
                    label=f"branch {st['branch']}: m_T* {st['m_T_star']:.3g}, ṁ* {st['mdot_star']:.3g}"
                          + (" (best)" if summary["best"] else ""))
        if not pr["states"]:
            ax.text(0.5, 0.5, "no stable computed state here", transform=ax.transAxes, ha="center", fontsize=8)
        ax.set_title(f"θ = {pr['theta_deg']:g}°, {pr['key']} = {pr['key_value']:.4g}", fontsize=9)
        ax.set_xlabel(r"velocity $u/\sqrt{g d}$")
        ax.set_ylabel(r"height $y/d$")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    return fig


def _title(kind, case, label):
    head = f"{case.name}: {kind}"
    return f"{head}\n{SYNTHETIC_LABEL}" if label == "synthetic" else (
        f"{head}\ndata partly SYNTHETIC (rows with source = synthetic)" if label else head)


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------

def _curves_summary(results):
    out = []
    for th in sorted(results):
        res = results[th]
        if res is None:
            out.append({"theta_deg": th, "traced": False})
            continue
        out.append({"theta_deg": th, "traced": True, "branches": len(res.branches),
                    "stable_branches": sum(bool(b["stable"]) and not b.get("negligible", False) for b in res.branches),
                    "multiplicity_intervals": [{"mdot_star_min": a, "mdot_star_max": b, "stable_states": n}
                                               for a, b, n in res.intervals],
                    "gaps_without_solution": [{"H_over_d_from": a, "H_over_d_to": b} for a, b in res.gaps],
                    "seconds": res.seconds})
    return out


def _profile_rows(profile_results):
    rows = []
    for pr in profile_results:
        src = data_label(pr["measured"]) or "as given"
        for s in pr["summary"]:
            rows.append({"theta_deg": pr["theta_deg"], "profile_key": pr["key"], "profile_value": pr["key_value"],
                         "data_source": src, "n_measured": len(pr["measured"]), **s})
        if not pr["summary"]:
            rows.append({"theta_deg": pr["theta_deg"], "profile_key": pr["key"], "profile_value": pr["key_value"],
                         "data_source": src, "n_measured": len(pr["measured"]), "branch": -1})
    return rows


def write_compare(target: Path, case, data, rows, metric, results, H_over_d_range, grid_points, plot=True,
                  profile_results=None, profile_data=None):
    """comparison.csv, metrics.json, compare.png (and profiles.csv, profiles.png) — all or nothing."""
    label = data_label(data.frame)
    written = ["comparison.csv", "metrics.json"]
    with staged_directory(target) as stage:
        rows.to_csv(stage / "comparison.csv", index=False, float_format="%.10g", columns=POINT_COLUMNS)
        summary = {
            "case": case.name,
            "data": {"file": data.path, "columns_used": data.used, "columns_ignored": data.ignored,
                     "n_points": len(data.frame), "source": label or "as given in the file (not labelled synthetic)"},
            "H_over_d_range": list(H_over_d_range), "grid_points": grid_points,
            **metric,
            "definitions": METRIC_NOTES,
            "comparison_columns": POINT_NOTES,
            "curves": _curves_summary(results),
            "case_parameters": case.to_dict(),
            "chutecli_version": __version__,
        }
        if profile_results is not None:
            summary["profiles"] = {"file": profile_data.path, "columns_used": profile_data.used,
                                   "comparisons": _profile_rows(profile_results)}
            pd.DataFrame(_profile_rows(profile_results)).to_csv(stage / "profiles.csv", index=False,
                                                                float_format="%.10g")
            written.append("profiles.csv")
        write_atomic(stage / "metrics.json", to_json(summary))
        if plot:
            from .figures import save_figure

            save_figure(curves_with_data_figure(rows, [results], ["computed"], _title("compare", case, label)),
                        stage / "compare.png")
            written.append("compare.png")
            if profile_results:
                plab = data_label(profile_data.frame)
                save_figure(profiles_figure(profile_results, _title("velocity profiles", case, plab)),
                            stage / "profiles.png")
                written.append("profiles.png")
    return written


def fit_summary(case, data, fit, H_over_d_range, grid_points, settings):
    return {
        "case": case.name,
        "data": {"file": data.path, "columns_used": data.used, "n_points": len(data.frame),
                 "source": data_label(data.frame) or "as given in the file (not labelled synthetic)"},
        "H_over_d_range": list(H_over_d_range), "grid_points": grid_points, "settings": settings,
        "parameters": fit.parameters,
        "misfit": {"chi2_start": fit.chi2_start, "chi2_best": fit.chi2_best, "n_points": fit.n_points,
                   "dof": fit.dof, "reduced_chi2": fit.reduced_chi2,
                   "p_value": getattr(fit, "p_value", None),
                   "p_value_definition": "P(chi2 with dof degrees of freedom >= chi2_best): below 1e-3 the fit is "
                                         "flagged as poor",
                   "residual": settings.get("residual", "distance"),
                   "definition": "chi2 = sum of squared fit residuals, each in units of its uncertainty: 'distance' = "
                                 "signed scaled distance to the nearest stable branch, 'mdot' = effective-variance "
                                 "mdot* residual at the measured hold-up (see chutecli.analysis.compare)"},
        "confidence_intervals": fit.ci_scaling,
        "covariance": fit.covariance, "correlation": fit.correlation,
        "condition_number": fit.condition_number,
        "condition_number_definition": "cond(J) with unit-norm columns: how collinear the parameters' effects on "
                                       "the residuals are (for two parameters sqrt((1+|rho|)/(1-|rho|)); 10 means "
                                       "|rho| ~ 0.98); compare the intervals with the bounds to judge identifiability",
        "singular_values_unit_box": fit.singular_values,
        "warnings": list(getattr(fit, "warnings", [])),
        "gauss_newton_gain": getattr(fit, "gauss_newton_gain", None),
        "straddled_points": list(getattr(fit, "straddled_points", [])),
        "profiles": list(getattr(fit, "profiles", [])),
        "evaluation_counts": dict(getattr(fit, "evaluation_counts", {})),
        "jacobian_branch_vs_differences": dict(getattr(fit, "jacobian_branch_vs_differences", {})),
        "coarse_grid": fit.grid, "local_runs": fit.starts, "evaluations": fit.evaluations, "seconds": fit.seconds,
        "metrics_start": fit.metrics_start, "metrics_best": fit.metrics_best,
        "chutecli_version": __version__,
    }


def write_fit(target: Path, case, fitted_case, data, fit, rows_start, rows_best, before, after, H_over_d_range,
              grid_points, settings, plot=True):
    """fit.json, fit-points.csv, fitted-case.toml, fit.png — all or nothing."""
    from ..case import dump_case_toml

    label = data_label(data.frame)
    written = ["fit.json", "fit-points.csv", "fitted-case.toml"]
    with staged_directory(target) as stage:
        write_atomic(stage / "fit.json", to_json(fit_summary(case, data, fit, H_over_d_range, grid_points, settings)))
        both = rows_best.copy()
        both.insert(list(both.columns).index("mdot_pred"), "mdot_pred_start", rows_start["mdot_pred"].to_numpy())
        both.insert(list(both.columns).index("residual"), "residual_start", rows_start["residual"].to_numpy())
        both.to_csv(stage / "fit-points.csv", index=False, float_format="%.10g")
        dump_case_toml(fitted_case, stage / "fitted-case.toml")
        if plot:
            from .figures import save_figure

            text = ", ".join(f"{p['name']} {p['start']:.4g} → {p['best']:.4g} [{p['ci95'][0]:.3g}, {p['ci95'][1]:.3g}]"
                             for p in fit.parameters)
            save_figure(curves_with_data_figure(rows_best, [before, after], ["start", "fitted"],
                                                _title(f"fit ({text})", case, label)), stage / "fit.png")
            written.append("fit.png")
    return written
