"""Files of a regime map (``chute map``): map.csv, cusps.csv, regions.csv, map.json, map.png."""

from __future__ import annotations

from pathlib import Path

from .._version import __version__
from .files import staged_directory, to_json, write_atomic
from .sweep_files import write_rows_csv

MAP_COLUMNS = ["locus", "kind", "theta_deg", "parameter", "parameter_value", "H_over_d", "m_T_star", "mdot_star",
               "stable_states", "s", "point"]
CUSP_COLUMNS = ["locus", "kind_before", "kind_after", "extremum", "theta_deg", "parameter", "parameter_value",
                "H_over_d", "m_T_star", "mdot_star", "meaning"]
REGION_COLUMNS = ["theta_deg", "parameter", "parameter_value", "mdot_star_min", "mdot_star_max", "stable_states",
                  "regimes"]
CHECK_COLUMNS = ["locus", "kind", "theta_deg", "parameter", "parameter_value", "quantity", "map_value",
                 "sweep_value", "relative_difference"]

COLUMN_NOTES = {
    "map.csv": {
        "locus": "index of the fold locus (a connected curve of folds continued in the second parameter)",
        "kind": "mdot_max | mdot_min (extremum of mdot* along the mdot*-m_T* curve: a feed past it must jump), "
                "H_over_d_turn (turning point of H/d along the curve), m_T_turn (extremum of m_T*)",
        "theta_deg": "inclination [degrees]",
        "parameter": "the second parameter when it is not the inclination (specularity, e_w, Fr [dyn/cm2], "
                     "alpha); empty when it is theta",
        "parameter_value": "its value (empty when the second parameter is theta)",
        "H_over_d": "depth of the fold state [particle diameters]",
        "m_T_star": "hold-up m_T/(rho_p d)", "mdot_star": "flow rate mdot/(rho_p d (g d)^0.5)",
        "stable_states": "stable states carrying this fold's mdot* at its theta (or parameter value), the fold "
                         "state included when it ends a stable branch (a branch whose end is within 1e-5 "
                         "relative counts), from the stable branches of the nearest swept value with no event "
                         "(cusp, singular point, a locus leaving the H/d range or ending) between, their ends "
                         "carried along the loci (cubic splines in arclength between locus points; Newton on the "
                         "fold system at a swept or region value) and the H/d range ends along fixed-depth "
                         "tracks in the parameter; empty at a cusp and where an event lies between the point and "
                         "every swept value",
        "s": "arclength along the locus from its starting fold (weighted norm)",
        "point": "start (a fold of a sweep) | sweep (the locus's crossing of a swept value, not a start: one "
                 "Newton solve of the fold system there) | region (its crossing of a region value that was "
                 "carried, not swept) | regular | cusp (an extremum of the second parameter along the locus) | "
                 "boundary (the locus leaves the parameter or H/d range)",
    },
    "cusps.csv": {
        "kind_before": "kind of the locus on one side", "kind_after": "on the other",
        "extremum": "max: the fold pair exists below this value of the parameter, min: above it",
        "meaning": "what ends there",
    },
    "regions.csv": {
        "theta_deg": "one row per feed interval at each value of the --regions grid across the range (ends "
                     "included) and at each swept value (starts, checks); at a swept value from the sweep's "
                     "branches, at a region value carried along the loci from the nearest sweep with no event "
                     "between (map.json regions_carried; fold ends by Newton on the fold system, H/d range "
                     "ends by a fixed-depth track), swept where it cannot be carried; at theta <= delta (no "
                     "steady flow) one row and no sweep",
        "mdot_star_min": "feed interval, from", "mdot_star_max": "to (inf: beyond every state of the H/d range)",
        "stable_states": "number of kinematically stable states carrying a feed in the interval",
        "regimes": "regimes of those states: loose, collisional | dense, sheared | block on shear layer | "
                   "sliding block; none",
    },
    "check.csv": {
        "quantity": "the fold's defining value compared: H_over_d for a turning point, else the functional",
        "relative_difference": "|map - sweep| / |sweep| at the same grid",
    },
}


def map_summary(result) -> dict:
    from dataclasses import asdict

    case = result.case
    return {
        "case": case.name,
        "second_parameter": result.parameter,
        "parameter_range": list(result.q_range),
        "theta_deg_fixed": result.theta_deg_fixed,
        "H_over_d_range": list(result.H_over_d_range),
        "grid_points": result.grid_points,
        "starting_sweeps": [float(q) for q in result.start_values],
        "regions_at": sorted({float(q) for q in result.regions["parameter_value" if result.parameter != "theta"
                                                               else "theta_deg"]}),
        "regions_carried": [float(q) for q in getattr(result, "regions_derived", ())],
        "loci": result.loci_summary,
        "folds_on_traced_loci": result.skipped,
        "cusps": result.cusps.to_dict(orient="records"),
        "check": result.check.to_dict(orient="records"),
        "check_max_relative_difference": (float(result.check["relative_difference"].max())
                                          if len(result.check) else None),
        "seconds": result.seconds,
        "columns": COLUMN_NOTES,
        "model": asdict(case.model),
        "case_parameters": case.to_dict(),
        "chutecli_version": __version__,
    }


def write_map(result, out: Path, plot: bool = True):
    """All the files of a map, all or nothing."""
    with staged_directory(Path(out)) as stage:
        write_rows_csv(stage / "map.csv", result.map.to_dict(orient="records"), MAP_COLUMNS)
        write_rows_csv(stage / "cusps.csv", result.cusps.to_dict(orient="records"), CUSP_COLUMNS)
        write_rows_csv(stage / "regions.csv", result.regions.to_dict(orient="records"), REGION_COLUMNS)
        if len(result.check):
            write_rows_csv(stage / "check.csv", result.check.to_dict(orient="records"), CHECK_COLUMNS)
        write_atomic(stage / "map.json", to_json(map_summary(result)))
        if plot:
            from .figures import map_figure, save_figure

            save_figure(map_figure(result), stage / "map.png")
