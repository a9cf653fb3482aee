"""Files of a transient run: xt.csv, outflow.csv, fronts.csv, transient.json, xt.png, outflow.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._version import __version__
from .files import staged_directory, to_json, write_atomic

XT_COLUMNS = ["t", "x", "m_T_star", "mdot_star", "branch", "regime"]
OUTFLOW_COLUMNS = ["t", "mdot_in", "mdot_out", "holdup_total"]
FRONT_COLUMNS = ["t", "front", "x", "speed", "speed_rh", "m_T_star_left", "mdot_star_left", "branch_left",
                 "m_T_star_right", "mdot_star_right", "branch_right"]

COLUMN_NOTES = {
    "xt.csv": {
        "t": "time [(d/g)^0.5]", "x": "distance down the chute of the cell centre [d]",
        "m_T_star": "hold-up m_T/(rho_p d)", "mdot_star": "flow rate mdot/(rho_p d (g d)^0.5) of the cell's state",
        "branch": "branch of the steady curve the cell's state lies on (numbering of jumps.csv / curves.csv)",
        "regime": "flow regime of that state; 'extrapolated' below the traced H/d range, 'empty' at m_T* = 0",
    },
    "outflow.csv": {
        "t": "time [(d/g)^0.5]",
        "mdot_in": "flow rate entering at x = 0, averaged over the interval ending at t (the first row: at t = 0); "
                   "the feed, or less when waves from the chute reach the entry",
        "mdot_out": "flow rate leaving at x = length, averaged the same way",
        "holdup_total": "integral of m_T* over the chute at t [d]; its change between rows is the interval "
                        "times (mdot_in - mdot_out)",
    },
    "fronts.csv": {
        "t": "time of the snapshot [(d/g)^0.5]", "front": "id, the same for one front followed in time",
        "x": "where the hold-up crosses the mean of the states either side [d]",
        "speed": "dx/dt since the previous snapshot [(g d)^0.5], positive down the chute (nan when first seen)",
        "speed_rh": "Rankine-Hugoniot speed (mdot_right - mdot_left)/(m_T_right - m_T_left) of the states either "
                    "side [(g d)^0.5]",
        "m_T_star_left": "hold-up upstream of the front, four cells beyond its transition", "mdot_star_left": "its flow rate",
        "branch_left": "its branch", "m_T_star_right": "hold-up downstream", "mdot_star_right": "its flow rate",
        "branch_right": "its branch",
    },
}


def xt_frame(result):
    import pandas as pd

    n, k = len(result.x), len(result.t)
    seg, m = result.seg.ravel(), result.m.ravel()
    return pd.DataFrame({"t": np.repeat(result.t, n), "x": np.tile(result.x, k), "m_T_star": m,
                         "mdot_star": result.law.flux(seg, m), "branch": result.law.seg_branch[seg],
                         "regime": result.regime().ravel()})[XT_COLUMNS]


def outflow_frame(result):
    import pandas as pd

    return pd.DataFrame({c: result.outflow[c] for c in OUTFLOW_COLUMNS})


def fronts_frame(result):
    import pandas as pd

    return pd.DataFrame(result.fronts, columns=FRONT_COLUMNS)


def summary(result, case, trace_info):
    from ..analysis.transient import front_summary

    s = result.settings
    final = result.final_state()
    return {
        "case": case.name, "theta_deg": result.law.theta_deg,
        "settings": {"length_d": s.length, "duration": s.duration, "feed": [list(f) for f in s.feed],
                     "entry": s.entry, "initial": s.initial, "cells": s.cells, "output_interval": s.output_interval,
                     "units": "length in d, time in (d/g)^0.5, mdot* and m_T* as in docs/model.md section 6",
                     "d_cm": case.material.diameter_cm, "g_cm_s2": case.material.gravity_cm_s2},
        "entry_states": [{"time": e.time, "feed": e.feed, "m_T_star": e.m_T_star, "mdot_star": e.mdot_star,
                          "branch": e.branch, "note": e.note} for e in result.entries],
        "final_state": final, "steady_at_end": result.steady_at_end(),
        "final_outflow": float(result.outflow["mdot_out"][-1]),
        "fronts": front_summary(result.fronts),
        "mass_balance_relative_error": result.mass_error, "time_steps": result.steps,
        "seconds": result.seconds, "traced_curves": trace_info,
        "pieces": [{"piece": k, "m_T_star_min": result.law.piece_range(k)[0],
                    "m_T_star_max": result.law.piece_range(k)[1],
                    "branches": sorted({int(b) for b in result.law.seg_branch[result.law.first[k]:result.law.last[k]]})}
                   for k in range(result.law.n_pieces)],
        "m_T_star_extrapolated_below": result.law.m_traced_min,
        "notes": result.notes, "columns": COLUMN_NOTES,
        "case_parameters": case.to_dict(), "chutecli_version": __version__,
    }


def write_transient(target: Path, case, result, trace_info, plot=True):
    """Write every file of a run into ``target`` at once (temporary folder, then renames)."""
    written = ["xt.csv", "outflow.csv", "fronts.csv", "transient.json"]
    with staged_directory(target) as stage:
        xt_frame(result).to_csv(stage / "xt.csv", index=False, float_format="%.10g")
        outflow_frame(result).to_csv(stage / "outflow.csv", index=False, float_format="%.12g")
        fronts_frame(result).to_csv(stage / "fronts.csv", index=False, float_format="%.10g")
        write_atomic(stage / "transient.json", to_json(summary(result, case, trace_info)))
        if plot:
            from .figures import save_figure

            save_figure(xt_figure(result, case.name), stage / "xt.png")
            save_figure(outflow_figure(result, case.name), stage / "outflow.png")
            written += ["xt.png", "outflow.png"]
    return written


def xt_figure(result, title=""):
    """Space–time picture: hold-up (colour) and branch (right panel), fronts as dots."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap

    fig, axes = plt.subplots(1, 2, figsize=(11, 5), sharey=True, constrained_layout=True)
    x, t = result.x, result.t
    # imshow, not pcolormesh: cells and snapshots are (nearly) uniform, and it draws 10^5–10^6 cells at once
    dxh = 0.5 * (x[1] - x[0]) if len(x) > 1 else 0.5
    dth = 0.5 * (t[-1] - t[0]) / max(len(t) - 1, 1)
    extent = (x[0] - dxh, x[-1] + dxh, t[0] - dth, t[-1] + dth)
    pc = axes[0].imshow(result.m, origin="lower", aspect="auto", extent=extent, cmap="viridis",
                        interpolation="nearest")
    fig.colorbar(pc, ax=axes[0], label=r"hold-up $m_T^*$")
    branches = np.array([result.branch(k) for k in range(len(t))])
    labels = sorted(set(branches.ravel().tolist()))
    index = np.searchsorted(labels, branches)
    cmap = ListedColormap([plt.get_cmap("tab10")(i % 10) for i in range(len(labels))])
    bn = axes[1].imshow(index, origin="lower", aspect="auto", extent=extent, cmap=cmap, interpolation="nearest",
                        norm=BoundaryNorm(np.arange(len(labels) + 1) - 0.5, len(labels)))
    cb = fig.colorbar(bn, ax=axes[1], ticks=range(len(labels)), label="branch")
    cb.ax.set_yticklabels([str(b) for b in labels])
    if result.fronts:
        fx = [f["x"] for f in result.fronts]
        ft = [f["t"] for f in result.fronts]
        for ax in axes:
            ax.plot(fx, ft, "w.", ms=3, label="fronts")
        axes[0].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.set_xlabel(r"distance down the chute $x/d$")
    axes[0].set_ylabel(r"time $t/\sqrt{d/g}$")
    s = result.settings
    fig.suptitle(f"{title}: θ = {result.law.theta_deg:g}°, {s.entry} entry, initially {s.initial}, "
                 f"feed {', '.join(f'{q:g} from t = {tk:g}' for tk, q in s.feed)}", fontsize=10)
    return fig


def outflow_figure(result, title=""):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    o = result.outflow
    ax.step(o["t"], o["mdot_in"], where="pre", label=r"$\dot m^*_{in}$ (entering)", color="C0")
    ax.step(o["t"], o["mdot_out"], where="pre", label=r"$\dot m^*_{out}$ (leaving)", color="C1")
    ax.set_xlabel(r"time $t/\sqrt{d/g}$")
    ax.set_ylabel(r"flow rate $\dot m^*$")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(o["t"], o["holdup_total"], color="0.4", ls="--", label=r"$\int m_T^*\,dx$")
    ax2.set_ylabel(r"total hold-up $\int m_T^* dx$ [d]")
    lines = ax.get_legend_handles_labels()
    more = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="best", fontsize=8)
    ax.set_title(f"{title}: θ = {result.law.theta_deg:g}°, {result.settings.entry} entry", fontsize=10)
    return fig
