"""Matplotlib figures.  Uses the non-interactive Agg backend (no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from ..solution import Solution  # noqa: E402


def _locked_spans(sol: Solution):
    """(y0, y1) in particle diameters of each locked stretch of the layer.

    The ends are where the piecewise-linear lock margin Σ − N_f* sinφ/B
    crosses zero, as in :func:`chutecli.solution.locked_length`.
    """
    m = sol.lock_margin
    y = sol.y_over_d
    edges = [y[0]] if m[0] <= 0 else []
    for i in np.nonzero((m[:-1] <= 0) != (m[1:] <= 0))[0]:
        edges.append(y[i] + (y[i + 1] - y[i]) * m[i] / (m[i] - m[i + 1]))
    if m[-1] <= 0:
        edges.append(y[-1])
    return list(zip(edges[0::2], edges[1::2]))


def profile_figure(sol: Solution, title: str | None = None):
    """Velocity, volume fraction and grain temperature against y/d, side by side."""
    fig, axes = plt.subplots(1, 3, figsize=(11, 4.6), sharey=True, constrained_layout=True)
    y = sol.y_over_d
    panels = [
        (sol.u_over_sqrt_gd, r"velocity $u/\sqrt{g d}$", "linear"),
        (sol.nu, r"volume fraction $\nu$", "linear"),
        (sol.T_over_gd, r"grain temperature $T/(g d)$", "log"),
    ]
    spans = _locked_spans(sol)
    tail = sol.tail()
    tail_panels = [tail["u_star"] * np.sqrt(sol.H_over_d * sol.parameters.sin_theta), tail["nu"],
                   tail["T_star"] * sol.parameters.cos_theta] if tail is not None else [None] * 3
    for ax, (values, label, scale), tv in zip(axes, panels, tail_panels):
        ax.plot(values, y, color="C0", lw=1.8)
        if tv is not None:
            ax.plot(tv, tail["y_over_d"], color="C0", lw=1.4, ls=":", label="asymptote (5.4)–(5.6)")
            ax.axhline(sol.H_over_d, color="C3", lw=0.9, ls="--", label="matching height")
        ax.set_xscale(scale)
        ax.set_xlabel(label)
        ax.grid(True, alpha=0.3)
        for k, (a, b) in enumerate(spans):
            ax.axhspan(a, b, color="0.85", zorder=0, label="locked (rigid block)" if k == 0 else None)
    axes[1].axvline(sol.parameters.nu_min, color="0.5", ls=":", lw=1, label=r"$\nu_{min}$ (friction onset)")
    axes[1].axvline(sol.parameters.nu0, color="0.5", ls="--", lw=1, label=r"$\nu_0$ (close packing)")
    axes[1].set_xlim(0, sol.parameters.nu0 * 1.02)
    axes[0].set_xlim(left=0)
    axes[0].set_ylabel(r"height above the base $y/d$")
    axes[0].set_ylim(0, sol.H_over_d if tail is None else float(tail["y_over_d"][-1]))
    axes[1].legend(loc="upper left", fontsize=8, framealpha=0.9)
    if spans or tail is not None:
        axes[0].legend(loc="lower right", fontsize=8, framealpha=0.9)
    head = title or sol.case_name
    fig.suptitle(
        f"{head}: θ = {sol.theta_deg:g}°, H/d = {sol.H_over_d:g}  —  "
        f"$m_T^*$ = {sol.holdup:.4g}, $\\dot m^*$ = {sol.flow_rate:.4g}, "
        f"$u^*_{{slip}}$ = {sol.slip_velocity:.4g}, {sol.regime}",
        fontsize=10,
    )
    return fig


def save_figure(fig, path: Path, dpi=120):
    fig.savefig(Path(path), dpi=dpi)
    plt.close(fig)


def plot_profile(sol: Solution, path: Path, title: str | None = None):
    save_figure(profile_figure(sol, title), path)
    return Path(path)



def _draw_curves(ax, results, colours, label=True):
    for colour, res in zip(colours, sorted(results, key=lambda r: r.theta_deg)):
        label_done = not label
        for b in res.branches:
            pts = sorted((r for r in res.points if r["branch"] == b["branch"]), key=lambda r: r["s"])
            if len(pts) < 2:
                continue
            ax.plot([r["m_T_star"] for r in pts], [r["mdot_star"] for r in pts], color=colour,
                    lw=1.6 if b["stable"] else 1.1, ls="-" if b["stable"] else "--",
                    label=None if label_done else f"θ = {res.theta_deg:g}°")
            label_done = True
        ext = [e for e in res.events if e["what"] == "extremum of mdot*"]
        if ext:
            ax.plot([e["m_T_star"] for e in ext], [e["mdot_star"] for e in ext], "o", color=colour, ms=3.5)
        for j in res.jumps:
            if np.isfinite(j["m_T_star_to"]):
                ax.annotate("", xy=(j["m_T_star_to"], j["mdot_star"]), xytext=(j["m_T_star_from"], j["mdot_star"]),
                            arrowprops=dict(arrowstyle="->", color=colour, lw=1.0, alpha=0.8))


def curves_figure(results, title: str | None = None, window=(25.0, 60.0)):
    """ṁ* against m_T* for every inclination, like the paper's figures 5, 7, 8, 12–14.

    Left: the paper's axes (m_T* up to 25, ṁ* up to 60).  Right: every traced
    curve on log–log axes.  Stable branches solid, unstable (dṁ*/dm_T* < 0)
    dashed; extrema of ṁ* as dots; forced jumps as arrows at constant feed.
    """
    fig, (ax, ax_all) = plt.subplots(1, 2, figsize=(13, 5.6), constrained_layout=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(results), 1)))
    _draw_curves(ax, results, colours)
    _draw_curves(ax_all, results, colours, label=False)
    for a in (ax, ax_all):
        a.set_xlabel(r"hold-up $m_T^* = m_T/(\rho_p d)$")
        a.grid(True, alpha=0.3, which="both")
    ax.set_ylabel(r"flow rate $\dot m^* = \dot m/(\rho_p d \sqrt{g d})$")
    ax.set_xlim(0, window[0])
    ax.set_ylim(0, window[1])
    ax.set_title("the paper's axes", fontsize=9)
    ax_all.set_xscale("log")
    ax_all.set_yscale("log")
    ax_all.set_title("every traced curve", fontsize=9)
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], color="k", lw=1.6), Line2D([], [], color="k", lw=1.1, ls="--"),
                Line2D([], [], color="k", marker="o", ls="none", ms=4),
                Line2D([], [], color="k", marker=r"$\rightarrow$", ls="none", ms=10)]
    labels += ["stable", "unstable (dṁ*/dm_T* < 0)", "extremum of ṁ*", "jump at constant feed"]
    ax.legend(handles, labels, fontsize=8, loc="upper left", framealpha=0.9)
    fig.suptitle(title or "", fontsize=10)
    return fig


def plot_curves(results, path: Path, title: str | None = None):
    save_figure(curves_figure(results, title), path)
    return Path(path)


def profiles_figure(solutions, title: str | None = None):
    """Several solutions' profiles on one set of axes (like the paper's figure 19)."""
    fig, axes = plt.subplots(1, 3, figsize=(11, 4.8), sharey=True, constrained_layout=True)
    colours = plt.cm.plasma(np.linspace(0.0, 0.8, max(len(solutions), 1)))
    top = 0.0
    for colour, sol in zip(colours, solutions):
        label = f"H/d = {sol.H_over_d:.4g}, $\\dot m^*$ = {sol.flow_rate:.4g}"
        series = [sol.u_over_sqrt_gd, sol.nu, sol.T_over_gd]
        tail = sol.tail()
        for k, (ax, values) in enumerate(zip(axes, series)):
            ax.plot(values, sol.y_over_d, color=colour, lw=1.7, label=label if k == 1 else None)
            if tail is not None:
                tv = [tail["u_star"] * np.sqrt(sol.H_over_d * sol.parameters.sin_theta), tail["nu"],
                      tail["T_star"] * sol.parameters.cos_theta][k]
                ax.plot(tv, tail["y_over_d"], color=colour, lw=1.2, ls=":")
                ax.axhline(sol.H_over_d, color=colour, lw=0.6, ls="--", alpha=0.6)
        top = max(top, float(tail["y_over_d"][-1]) if tail is not None else sol.H_over_d)
    labels = [r"velocity $u/\sqrt{g d}$", r"volume fraction $\nu$", r"grain temperature $T/(g d)$"]
    for ax, lab in zip(axes, labels):
        ax.set_xlabel(lab)
        ax.grid(True, alpha=0.3)
    axes[2].set_xscale("log")
    axes[0].set_ylabel(r"height above the base $y/d$")
    axes[0].set_ylim(0, top)
    axes[1].legend(fontsize=8, loc="upper right")
    if solutions and solutions[0].has_tail:
        axes[0].text(0.02, 0.98, "dotted: asymptote above the matching height (dashed)", transform=axes[0].transAxes,
                     va="top", fontsize=7)
    fig.suptitle(title or "", fontsize=10)
    return fig


def plot_profiles(solutions, path: Path, title: str | None = None):
    save_figure(profiles_figure(solutions, title), path)
    return Path(path)


def compare_curves_figure(results, other, labels, title: str | None = None, window=(25.0, 60.0)):
    """The ṁ*–m_T* curves of two model variants (e.g. free-surface conditions) on one axes."""
    fig, (ax, ax_all) = plt.subplots(1, 2, figsize=(13, 5.6), constrained_layout=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(results), 1)))
    for a in (ax, ax_all):
        for colour, res in zip(colours, sorted(results, key=lambda r: r.theta_deg)):
            for b in res.branches:
                pts = sorted((r for r in res.points if r["branch"] == b["branch"]), key=lambda r: r["s"])
                a.plot([r["m_T_star"] for r in pts], [r["mdot_star"] for r in pts], color=colour, lw=1.6,
                       ls="-" if b["stable"] else "--")
        for colour, res in zip(colours, sorted(other, key=lambda r: r.theta_deg)):
            for b in res.branches:
                pts = sorted((r for r in res.points if r["branch"] == b["branch"]), key=lambda r: r["s"])
                a.plot([r["m_T_star"] for r in pts], [r["mdot_star"] for r in pts], color=colour, lw=1.0,
                       ls=":", alpha=0.9)
        a.set_xlabel(r"hold-up $m_T^*$")
        a.grid(True, alpha=0.3, which="both")
    ax.set_ylabel(r"flow rate $\dot m^*$")
    ax.set_xlim(0, window[0])
    ax.set_ylim(0, window[1])
    ax_all.set_xscale("log")
    ax_all.set_yscale("log")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=1.6) for c in colours[: len(results)]]
    names = [f"θ = {r.theta_deg:g}°" for r in sorted(results, key=lambda r: r.theta_deg)]
    handles += [Line2D([], [], color="k", lw=1.6), Line2D([], [], color="k", lw=1.0, ls=":")]
    names += list(labels)
    ax.legend(handles, names, fontsize=8, loc="upper left")
    fig.suptitle(title or "", fontsize=10)
    return fig


# ---------------------------------------------------------------------------
# chute map: the fold loci in the (θ, ṁ*) and (θ, H/d) planes
# ---------------------------------------------------------------------------

MAP_KIND_STYLE = {
    "mdot_max": ("C3", "-", r"$\dot m^*$ maximum"),
    "mdot_min": ("C0", "-", r"$\dot m^*$ minimum"),
    "H_over_d_turn": ("C2", "--", "turning point of H/d"),
    "m_T_turn": ("C4", ":", r"extremum of $m_T^*$"),
}


def _runs(frame):
    """Consecutive rows of one locus with one kind (a line each)."""
    for _, locus in frame.sort_values(["locus", "s"]).groupby("locus", sort=True):
        start = 0
        kinds = list(locus["kind"])
        for i in range(1, len(kinds) + 1):
            if i == len(kinds) or kinds[i] != kinds[start]:
                yield kinds[start], locus.iloc[max(start - 1, 0):i]
                start = i


def _plain_number(v, _=None):
    return f"{v:g}"


def _shade_carried(ax, shading, xname, shades):
    """Fill the carried hysteresis intervals: one polygon per band, its lower and upper edges joined from one
    value to the next where the same branch ends, carried from the same swept value, bound the interval
    (where the value carried from changes, both are carried to the value of the change and the bands meet
    there)."""
    groups = []  # (q, reference, rows) in the order of the rows: at a change the old reference first
    for (q, ref), g in shading.groupby([xname, "reference"], sort=False):
        groups.append((q, ref, g.sort_values("mdot_star_min")))
    groups.sort(key=lambda t: t[0])  # stable: keeps the old reference first at a value
    runs, prev, prev_runs, prev_ref = [], [], [], None
    for q, ref, g in groups:
        cur = list(zip(g["mdot_star_min"], g["mdot_star_max"], g["stable_states"],
                       zip(g["edge_low"], g["edge_high"])))
        keys = {iv[3]: k for k, iv in enumerate(prev)} if ref == prev_ref else {}
        here = []
        for lo, hi, n, key in cur:
            j = keys.get(key)
            if j is not None and prev[j][2] == n:
                run = prev_runs[j]
            else:
                run = {"n": int(n), "q": [], "lo": [], "hi": []}
                runs.append(run)
            run["q"].append(q)
            run["lo"].append(lo)
            run["hi"].append(hi)
            here.append(run)
        prev, prev_runs, prev_ref = cur, here, ref
    placed = []  # (q, log ṁ*, count) of the numbers written: one per band where runs of it abut
    qspan = max(shading[xname]) - min(shading[xname]) or 1.0
    for run in sorted(runs, key=lambda r: -len(r["q"])):
        if len(run["q"]) < 2:
            continue
        q = np.array(run["q"])
        ax.fill(np.concatenate([q, q[::-1]]), np.concatenate([run["lo"], run["hi"][::-1]]),
                color=shades.get(run["n"], "0.4"), lw=0, zorder=0)
        width = np.log(np.array(run["hi"]) / np.array(run["lo"]))
        inner = slice(len(q) // 10, len(q) - len(q) // 10)  # the number inside the band, not on an edge
        k = inner.start + int(np.argmax(width[inner]))
        y = np.sqrt(run["lo"][k] * run["hi"][k])
        if any(n == run["n"] and abs(q[k] - a) < 0.1 * qspan and abs(np.log(y) - b) < 1.0 for a, b, n in placed):
            continue
        placed.append((q[k], np.log(y), run["n"]))
        ax.text(q[k], y, f"{run['n']}", fontsize=7, va="center", ha="center", color="0.2", zorder=1)


def map_figure(result):
    """(parameter, ṁ*) with the hysteresis regions shaded and labelled and the cusps marked, beside
    (parameter, H/d) with the fold loci.  The regions are the feed intervals with 2 or more stable states
    carried along the loci on a fine grid (MapResult.shading): between two neighbouring values an interval
    is filled as the quadrilateral joining its ends where the same branch ends bound it at both, so the
    shading follows the loci; where no value is carried (an event with no sweep beside it) it is left
    blank.  Without shading (older results) each swept value's intervals are shaded over its span."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    xname = "theta_deg" if result.parameter == "theta" else "parameter_value"
    xlabel = r"inclination $\theta$ [deg]" if result.parameter == "theta" else result.parameter
    shades = {2: "0.85", 3: "0.7", 4: "0.55"}
    regions = result.regions
    shading = getattr(result, "shading", None)
    if shading is not None and len(shading):
        _shade_carried(ax1, shading, xname, shades)
    elif len(regions):
        qs = np.array(sorted(set(regions[xname])))
        mids = 0.5 * (qs[1:] + qs[:-1])
        lo_edge = np.concatenate([[max(result.q_range[0], qs[0] - (mids[0] - qs[0] if len(mids) else 0.1))], mids])
        hi_edge = np.concatenate([mids, [min(result.q_range[1], qs[-1] + (qs[-1] - mids[-1] if len(mids) else 0.1))]])
        for _, r in regions.iterrows():
            n = int(r["stable_states"])
            if n < 2 or not np.isfinite(r["mdot_star_max"]):
                continue
            k = int(np.argmin(np.abs(qs - r[xname])))
            ax1.fill_between([lo_edge[k], hi_edge[k]], r["mdot_star_min"], r["mdot_star_max"],
                             color=shades.get(n, "0.4"), zorder=0, lw=0)
            ax1.text(qs[k], np.sqrt(r["mdot_star_min"] * r["mdot_star_max"]), f"{n}", fontsize=6,
                     va="center", ha="center", color="0.25", zorder=1)
    seen = set()
    for kind, run in _runs(result.map):
        colour, ls, label = MAP_KIND_STYLE[kind]
        lab = label if kind not in seen else None
        seen.add(kind)
        ax1.plot(run[xname], run["mdot_star"], color=colour, ls=ls, lw=1.4, label=lab)
        ax2.plot(run[xname], run["H_over_d"], color=colour, ls=ls, lw=1.4, label=lab)
    cusps = result.cusps
    if len(cusps):
        single = cusps["meaning"].str.startswith("singular")
        for sel, mark, lab in ((~single, "k*", "cusp (a fold pair meets and vanishes)"),
                               (single, "kX", "singular point (curves split or rejoin)")):
            if sel.any():
                ax1.plot(cusps[sel][xname], cusps[sel]["mdot_star"], mark, ms=8, label=lab)
                ax2.plot(cusps[sel][xname], cusps[sel]["H_over_d"], mark, ms=8)
        # one label per distinct point (a singular point is on several loci), none closer than 1 % of the
        # range to the last one labelled (the points of a cluster are in cusps.csv)
        span = result.q_range[1] - result.q_range[0]
        last = -np.inf
        for (q, m, A) in sorted({(round(r[xname], 5), r["mdot_star"], r["H_over_d"]) for _, r in cusps.iterrows()},
                                key=lambda t: t[0]):
            if q - last < 0.01 * span:
                continue
            last = q
            text = f"{q:.4g}" + ("°" if result.parameter == "theta" else "")
            for ax, y in ((ax1, m), (ax2, A)):
                ax.annotate(text, (q, y), xytext=(4, -10), textcoords="offset points", fontsize=7)
    starts = result.map[result.map["point"] == "start"]
    ax1.plot(starts[xname], starts["mdot_star"], "o", mfc="none", mec="k", ms=4, label="fold of a sweep")
    for ax, name in ((ax1, r"flow rate $\dot m^*$"), (ax2, "depth H/d")):
        ax.set_yscale("log")
        # plain tick labels: the default's mathtext (10^k) cost a second of the map's plot on first use
        ax.yaxis.set_major_formatter(FuncFormatter(_plain_number))
        ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(name)
        ax.set_xlim(*result.q_range)
        ax.grid(True, alpha=0.3, which="both")
    ax1.legend(fontsize=8, loc="upper left", framealpha=0.9)
    if shading is not None and len(shading):
        ax1.set_title("fold loci; shaded: feeds with ≥ 2 stable states (number), carried along the loci\n"
                      "(blank between two events with no sweep between them)", fontsize=9)
    else:
        swept = len(set(regions[xname])) if len(regions) else 0
        ax1.set_title(f"fold loci; shaded: feeds with ≥ 2 stable states (number), by sweeps at {swept} values",
                      fontsize=9)
    ax2.set_title("fold loci in depth", fontsize=9)
    fixed = "" if result.parameter == "theta" else f" at θ = {result.theta_deg_fixed:g}°"
    fig.suptitle(f"{result.case.name}: regime map{fixed}, N = {result.grid_points}", fontsize=10)
    return fig
