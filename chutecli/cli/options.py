"""The options that several commands share, each declared once.

A command takes them as parameter annotations (``grid_points: GridPoints = None``).
Where commands word an option's help for what it does there (``--jobs``
runs inclinations in ``sweep``, tasks in ``study``), the option is a
function of that help text: its flags, type and bounds still live here only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

CaseArg = Annotated[
    Optional[Path],
    typer.Argument(
        help="Case file (TOML). Default: the bundled case jnj1990-smooth "
             "(glass beads on smooth aluminium, 16°, H/d = 20).",
        show_default=False,
    ),
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set", metavar="SECTION.KEY=VALUE",
        help="Override any case key, validated like the file, e.g. --set model.kinetic_pressure=false. "
             "Repeatable.",
        show_default=False,
    ),
]
ThetaOpt = Annotated[Optional[float], typer.Option("--theta", help="Inclination θ in degrees; overrides flow.theta_deg.",
                                                   show_default=False)]
DepthOpt = Annotated[Optional[float], typer.Option("--hd", help="Depth H/d in particle diameters; overrides flow.H_over_d.",
                                                   show_default=False)]
SchedulerOpt = Annotated[Optional[str], typer.Option(
    "--scheduler", metavar="ADDRESS",
    help="Run the work on a dask.distributed cluster (e.g. tcp://127.0.0.1:8786; start one with `dask scheduler` "
         "and `dask worker ADDRESS`). Default: [parallel] scheduler of the case, then $CHUTECLI_SCHEDULER, else "
         "local processes (--jobs).", show_default=False)]
DataOpt = Annotated[Path, typer.Option(
    "--data", help="Measurements, CSV with a header: theta_deg, m_T_star (or holdup_kg_m2), mdot_star (or "
                   "flow_rate_kg_m_s); optional m_T_star_err, mdot_star_err (default ±5 %), entry (dense/loose), "
                   "base, depth_over_d, source.", show_default=False)]
#: --hd of the commands that trace curves for data (compare, fit).
HdRangeOpt = Annotated[Optional[str], typer.Option(
    "--hd", help="H/d range MIN:MAX to trace. Default: from the data, [0.5 min m_T*, 2.5 max m_T*/0.3] clipped "
                 "to the case's sweep H/d range.", show_default=False)]

GRID_POINTS_HELP = "Grid points across the layer; overrides numerics.grid_points."


def grid_points_opt(help: str = GRID_POINTS_HELP, optional: bool = True):
    """``--grid-points/-n`` (at least 3; the upper bound is checked by ``_common._grid_points`` with the
    case's range).  ``optional``: no default, the case's numerics.grid_points is used."""
    return Annotated[Optional[int] if optional else int,
                     typer.Option("--grid-points", "-n", min=3, help=help,
                                  **({"show_default": False} if optional else {}))]


GridPointsOpt = grid_points_opt()


def jobs_opt(help: str):
    """``--jobs/-j``: parallel processes, at least 1 (default 1)."""
    return Annotated[int, typer.Option("--jobs", "-j", min=1, help=help)]


def out_opt(default_folder: str):
    """``--out``: the output folder, by default ./chute-out/<default_folder>/."""
    return Annotated[Optional[Path], typer.Option(
        "--out", help=f"Output folder. Default: ./chute-out/{default_folder}/.", show_default=False)]


def plot_opt(help: str):
    """``--plot/--no-plot`` (default: plot)."""
    return Annotated[bool, typer.Option("--plot/--no-plot", help=help)]


def resume_opt(help: str):
    """``--resume``: continue an interrupted run from what its output folder holds."""
    return Annotated[bool, typer.Option("--resume", help=help)]
