"""Files of a sweep: per-inclination results (for --resume), curves.csv, jumps.csv, curves.png."""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .._version import __version__
from .files import staged_directory, to_json, write_atomic

CURVE_COLUMNS = ["theta_deg", "branch", "s", "H_over_d", "m_T_star", "mdot_star", "nu_mean", "u_slip_star",
                 "locked_fraction", "regime", "stable", "curve", "point", "extrapolated", "grids"]
JUMP_COLUMNS = ["theta_deg", "kind", "mdot_star", "m_T_star_from", "m_T_star_to", "H_over_d_from", "H_over_d_to",
                "front_speed", "depth_ratio", "overshoot", "branch_from", "branch_to", "extrapolated", "grids"]

COLUMN_NOTES = {
    "curves.csv": {
        "theta_deg": "inclination [degrees]",
        "branch": "branch index at this inclination: a maximal piece of a curve with one sign of dmdot*/dm_T*",
        "s": "arclength along the traced curve (weighted norm, p = ln H/d) [dimensionless]",
        "H_over_d": "depth H/d [particle diameters]",
        "m_T_star": "hold-up m_T/(rho_p d)",
        "mdot_star": "flow rate mdot/(rho_p d (g d)^0.5)",
        "nu_mean": "depth-averaged volume fraction",
        "u_slip_star": "slip velocity u(0)/(g H sin(theta))^0.5",
        "locked_fraction": "share of the depth moving as a rigid block",
        "regime": "loose, collisional | dense, sheared | block on shear layer | sliding block",
        "stable": "kinematic-wave stability under feed control: dmdot*/dm_T* > 0",
        "curve": "index of the connected traced curve the point lies on",
        "point": "regular | start (a seed) | event:<name> (located extremum) | boundary (H/d range end)",
        "extrapolated": "True: H_over_d, m_T_star, mdot_star, nu_mean, u_slip_star are Richardson-extrapolated "
                        "from the trace grid and the grid with every cell halved, or (grids with three counts) "
                        "Romberg-extrapolated from those and the grid with every cell quartered "
                        "(numerics.richardson; an event point is the event located on each grid); False: one "
                        "finer grid's values, named in grids (observed order out of range, see sweep.json "
                        "accuracy); empty: the trace grid's own values (numerics.richardson = false). "
                        "locked_fraction and regime are the trace grid's",
        "grids": "the point counts of the grids the values come from: 161/321 (Richardson), 161/321/641 "
                 "(Romberg, where the order check against 81 points or the error estimate failed), one count "
                 "(that grid's own values, extrapolated False); empty: the trace grid's (numerics.richardson = false)",
    },
    "jumps.csv": {
        "kind": "feed increase (past the largest feed a stable branch carries, at its high-m_T* end) or feed "
                "decrease (past the smallest, at its low end); a branch ends where mdot* or m_T* has an "
                "extremum along the curve",
        "mdot_star": "the feed at the threshold",
        "m_T_star_from": "hold-up of the state that ends", "m_T_star_to": "hold-up of the stable state it jumps to",
        "H_over_d_from": "depth before [particle diameters]", "H_over_d_to": "depth after",
        "front_speed": "c = (change of mdot*)/(change of m_T*) between the old state and the new state at a feed "
                       "beyond the threshold by `overshoot`, in units of (g d)^0.5; positive = down the chute; "
                       "c -> 0 as the overshoot -> 0",
        "depth_ratio": "H_to / H_from", "overshoot": "relative feed overshoot used for front_speed",
        "branch_from": "branch that ends", "branch_to": "branch jumped to (-1: no stable state at this feed found)",
        "extrapolated": "True: every number Richardson- (or, grids with three counts, Romberg-) extrapolated (the "
                        "fold, the landing state and the overshoot state recomputed on each grid); False: the one "
                        "grid's named in grids (see sweep.json accuracy); empty: the trace grid's own "
                        "(numerics.richardson = false)",
        "grids": "as in curves.csv: the point counts of the grids the numbers come from",
    },
}


def fingerprint(case, theta_deg, H_over_d_range, grid_points, overshoot) -> str:
    """What an inclination's result depends on: a rerun with --resume reuses it only if equal."""
    d = case.to_dict()
    for section in ("output", "sweep", "flow", "transient", "name", "description", "parallel"):
        d.pop(section, None)
    key = json.dumps({"case": d, "theta": float(theta_deg), "hd": [float(v) for v in H_over_d_range],
                      "n": int(grid_points), "overshoot": float(overshoot), "version": __version__,
                      # 2: rows Richardson-extrapolated under numerics.richardson (issue 15); older checkpoints
                      # of the same version hold the trace grid's own values; 3: rows failing the order check
                      # Romberg-extrapolated on a third grid, and the grids column
                      "rows": 3},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def inclination_folder(out: Path, theta_deg: float) -> Path:
    """inclinations/theta-<θ>/, with θ written exactly (repr), so close angles never share a folder."""
    return Path(out) / "inclinations" / f"theta-{repr(float(theta_deg)).removesuffix('.0')}"


def write_rows_csv(path: Path, rows, columns):
    """Rows (dicts) as CSV, formatted as ``DataFrame.to_csv(index=False, float_format="%.10g")``
    formats them when each column holds one type, as the sweep's rows do (NaN and missing keys
    as an empty field, ±inf, integral floats without ".0", numpy scalars, csv quoting); the
    tests check the bytes against pandas.  Always UTF-8 with "\\n" line ends (pandas would
    use os.linesep).  A column mixing floats with strings or bools would differ: pandas then
    writes str(float), not "%.10g".

    The standard library's writer, not pandas: a sweep writes nothing else
    that needs pandas, and importing it costs ~38 MB in the coordinating
    process of a parallel sweep, on top of its workers.
    """
    def cell(v):
        if isinstance(v, (bool, np.bool_)):
            return "True" if v else "False"
        if isinstance(v, (float, np.floating)):
            return "" if np.isnan(v) else "%.10g" % v
        return v

    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        w.writerows([cell(row.get(c, np.nan)) for c in columns] for row in rows)


def write_inclination(result, out: Path, fp: str):
    """One inclination's files, all or nothing (written as soon as it finishes)."""
    folder = inclination_folder(out, result.theta_deg)
    with staged_directory(folder) as stage:
        write_rows_csv(stage / "curves.csv", result.points, CURVE_COLUMNS)
        write_rows_csv(stage / "jumps.csv", result.jumps, JUMP_COLUMNS)
        write_atomic(stage / "result.json", to_json({"fingerprint": fp, **asdict(result)}))


def load_inclination(out: Path, theta_deg: float, fp: str):
    """A finished inclination from a previous run, or None if absent or computed differently."""
    from ..analysis.inclination import InclinationResult

    path = inclination_folder(out, theta_deg) / "result.json"
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if data.pop("fingerprint", None) != fp:
        return None
    data["intervals"] = [tuple(v) for v in data["intervals"]]
    data["gaps"] = [tuple(v) for v in data["gaps"]]
    for table in ("points", "jumps", "events", "branches"):
        # JSON has no NaN: to_json wrote missing numbers as null
        data[table] = [{k: (np.nan if v is None else v) for k, v in row.items()} for row in data[table]]
    return InclinationResult(**data)


def curves_rows(results) -> list[dict]:
    """The rows of curves.csv: every traced point of every inclination."""
    return [r for res in results for r in res.points]


def jumps_rows(results) -> list[dict]:
    """The rows of jumps.csv."""
    return [r for res in results for r in res.jumps]


def sweep_summary(case, results, H_over_d_range, grid_points) -> dict:
    return {
        "case": case.name,
        "H_over_d_range": list(H_over_d_range),
        "grid_points": grid_points,
        "inclinations": [
            {
                "theta_deg": r.theta_deg,
                "curves": r.curves,
                "branches": r.branches,
                "folds_and_extrema": r.events,
                "multiplicity_intervals": [{"mdot_star_min": a, "mdot_star_max": b, "stable_states": n}
                                           for a, b, n in r.intervals],
                "gaps_without_solution": [{"H_over_d_from": a, "H_over_d_to": b} for a, b in r.gaps],
                "seconds": r.seconds,
                "accuracy": r.accuracy,
            }
            for r in results
        ],
        "columns": COLUMN_NOTES,
        "model": asdict(case.model),
        "case_parameters": case.to_dict(),
        "chutecli_version": __version__,
    }


def write_combined(case, results, out: Path, H_over_d_range, grid_points, plot=True):
    """curves.csv, jumps.csv, sweep.json and curves.png for all finished inclinations."""
    results = sorted(results, key=lambda r: r.theta_deg)
    with staged_directory(Path(out)) as stage:
        write_rows_csv(stage / "curves.csv", curves_rows(results), CURVE_COLUMNS)
        write_rows_csv(stage / "jumps.csv", jumps_rows(results), JUMP_COLUMNS)
        write_atomic(stage / "sweep.json", to_json(sweep_summary(case, results, H_over_d_range, grid_points)))
        if plot:
            from .figures import plot_curves

            plot_curves(results, stage / "curves.png", title=case.name)

