"""``chute profiles``: the steady state's profiles at several depths (:func:`profiles`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..analysis.accuracy import discretisation_error
from ..api import checked_arguments, solve
from ..case import Case
from ..errors import ArgumentError, ArgumentTypeError
from ._common import _frame, _reporter


# ---------------------------------------------------------------------------
# chute profiles
# ---------------------------------------------------------------------------

#: `chute profiles` draws every depth on one figure: more than this many curves cannot be told apart.
MAX_PROFILE_DEPTHS = 20

@dataclass(frozen=True)
class ProfilesResult:
    """Solutions at several depths of one inclination (``chute profiles``, like the paper's figure 19).

    Attributes
    ----------
    case : Case
    solutions : tuple of Solution
    accuracy : tuple of chutecli.analysis.accuracy.GridErrorEstimate
        The estimated grid error of each solution (Richardson, as ``chute solve``).
    """

    case: Case
    solutions: tuple
    accuracy: tuple

    @property
    def table(self):
        """One row per depth: H/d, m_T*, ṁ*, the densest ν, the dense part and the fall of ν at the surface [d]."""
        return _frame([{"H_over_d": s.H_over_d, "m_T_star": s.holdup, "mdot_star": s.flow_rate,
                        "nu_max": float(np.max(s.nu)), "dense_thickness_d": s.dense_thickness_d,
                        "surface_sharpness_d": s.surface_sharpness_d, "regime": s.regime} for s in self.solutions])

    @property
    def profiles(self):
        """profiles.csv: every depth's profile, with a column ``H_over_d``."""
        import pandas as pd

        from ..output.tables import profile_frame

        frames = []
        for s in self.solutions:
            f = profile_frame(s)
            f.insert(0, "H_over_d", s.H_over_d)
            frames.append(f)
        return pd.concat(frames, ignore_index=True)

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute profiles`` into ``folder``."""
        from ..output.solve_files import write_profiles

        write_profiles(Path(folder), self.case, list(self.solutions), list(self.accuracy), plot=plot)
        return Path(folder)

    def plot(self):
        """Velocity, volume fraction and temperature of every depth on one figure."""
        from ..output.figures import profiles_figure

        return profiles_figure(list(self.solutions), title=f"{self.case.name}: θ = {self.case.flow.theta_deg:g}°")


def profiles(case: Case, theta_deg=None, H_over_d: Sequence[float] = (5.0, 12.0, 30.0), start=None,
             grid_points=None, progress=False, *, hd=None) -> ProfilesResult:
    """Solve at several depths of one inclination (``chute profiles``).

    Parameters
    ----------
    case : Case
    theta_deg : float, optional
        Inclination [degrees]. Default: ``flow.theta_deg``.
    H_over_d : sequence of float
        Depths A = H/d [particle diameters], at most 20.
    start : {"loose", "dense"}, optional
        Which solution at each depth. Default: ``numerics.start``.
    grid_points : int, optional
    hd : sequence of float, optional
        The former name of ``H_over_d`` (deprecated; still accepted).

    Raises
    ------
    SolverError
        At the first depth with no converged solution.
    """
    case = checked_arguments("profiles", case, theta_deg=theta_deg, grid_points=grid_points, start=start)
    name = "H_over_d"
    if hd is not None:
        import warnings

        warnings.warn("profiles: hd= is now H_over_d=", DeprecationWarning, stacklevel=2)
        H_over_d, name = hd, "hd"
    if isinstance(H_over_d, (str, bytes)) or not isinstance(H_over_d, Sequence) and not isinstance(H_over_d, np.ndarray):
        raise ArgumentTypeError(f"profiles: {name}: expected a sequence of depths, got {type(H_over_d).__name__}")
    depths = [float(a) for a in H_over_d]
    if not depths or len(depths) > MAX_PROFILE_DEPTHS:
        raise ArgumentError(f"profiles: {name}: expected 1 to {MAX_PROFILE_DEPTHS} depths, got {len(depths)}")
    for a in depths:
        checked_arguments("profiles", case, H_over_d=a)
    note = _reporter(progress)
    sols = []
    for a in depths:
        note(f"profiles {case.name}: solving at H/d = {a:g}")
        sols.append(solve(case, H_over_d=a, start=start, grid_points=grid_points))
    accuracy = tuple(discretisation_error(case, s, grid_points) for s in sols)
    return ProfilesResult(case=case, solutions=tuple(sols), accuracy=accuracy)
