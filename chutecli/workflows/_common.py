"""Argument checks, progress reporting and small helpers shared by the workflow functions."""

from __future__ import annotations

import numbers
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from .. import solution as _solution
from ..api import checked_arguments
from ..case import H_OVER_D_RANGE, Case, parse_theta_values
from ..errors import ArgumentError, ArgumentTypeError


# ---------------------------------------------------------------------------
# Argument checks shared by the functions below
# ---------------------------------------------------------------------------

class Step(str):
    """A progress message; ``done`` of ``total`` units finished (None where not counted)."""

    done: int | None
    total: int | None

    def __new__(cls, text, done=None, total=None):
        self = super().__new__(cls, text)
        self.done, self.total = done, total
        return self


def _reporter(progress) -> Callable[[str], None]:
    if progress is None or progress is False:
        return lambda msg: None
    if progress is True:
        return lambda msg: print(msg, file=sys.stderr, flush=True)
    if callable(progress):
        return progress
    raise ArgumentTypeError(f"progress: expected True, False, None or a callable, got {type(progress).__name__}")


def _thetas(function: str, theta_deg, case: Case) -> list[float]:
    if theta_deg is None:
        if not case.sweep.theta_deg:
            raise ArgumentError(f"{function}: theta_deg: no inclinations: give theta_deg or [sweep] theta_deg "
                                f"in the case")
        values = list(case.sweep.theta_deg)
    elif isinstance(theta_deg, str):
        try:
            values = list(parse_theta_values(theta_deg))
        except ValueError as exc:
            raise ArgumentError(f"{function}: theta_deg: {exc}") from None
    elif isinstance(theta_deg, numbers.Real) and not isinstance(theta_deg, bool):
        values = [theta_deg]
    else:
        try:
            values = list(theta_deg)
        except TypeError:
            raise ArgumentTypeError(f"{function}: theta_deg: expected a number, a list of numbers or a range "
                                    f"string '15:18:0.5', got {type(theta_deg).__name__}") from None
    out = []
    for v in values:
        checked_arguments(function, case, theta_deg=v)  # the case file's bounds, naming theta_deg
        out.append(float(v))
    if not out:
        raise ArgumentError(f"{function}: theta_deg: no inclinations given")
    return list(dict.fromkeys(out))




class _FormerNames:
    """Result attributes under their former names (deprecated; still readable)."""

    @property
    def hd_range(self):
        """Former name of ``H_over_d_range``."""
        import warnings

        warnings.warn("hd_range is now H_over_d_range", DeprecationWarning, stacklevel=2)
        return self.H_over_d_range

def _renamed(function: str, name: str, value, old: str, old_value):
    """The value of an argument that was renamed: the old keyword still works, with a DeprecationWarning."""
    if old_value is None:
        return value
    import warnings

    warnings.warn(f"{function}: {old}= is now {name}=", DeprecationWarning, stacklevel=3)
    if value is not None:
        raise ArgumentError(f"{function}: give {name} (or its former name {old}), not both")
    return old_value

def _hd_range(function: str, H_over_d_range, case: Case) -> tuple[float, float]:
    if H_over_d_range is None:
        return case.sweep.H_over_d_min, case.sweep.H_over_d_max
    try:
        lo, hi = (float(v) for v in H_over_d_range)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{function}: H_over_d_range: expected (min, max) in particle diameters, "
                                f"got {H_over_d_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi <= H_OVER_D_RANGE[1]):
        raise ArgumentError(f"{function}: H_over_d_range: need 0 < min < max <= {H_OVER_D_RANGE[1]:g}; got {H_over_d_range!r}")
    return lo, hi


def _positive_int(function: str, name: str, value, lo=1, hi=None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArgumentTypeError(f"{function}: {name}: expected an integer, got {type(value).__name__} {value!r}")
    if value < lo or (hi is not None and value > hi):
        raise ArgumentError(f"{function}: {name}: must be in [{lo}, {hi if hi is not None else '∞'}], got {value}")
    return int(value)


def _scheduler(function: str, scheduler, case: Case):
    from ..parallel import scheduler_address

    if scheduler is not None and not isinstance(scheduler, str):
        raise ArgumentTypeError(f"{function}: scheduler: expected an address string such as 'tcp://host:8786', "
                                f"got {type(scheduler).__name__}")
    return scheduler_address(scheduler, case)


def _grid(function: str, case: Case, grid_points) -> int:
    checked_arguments(function, case, grid_points=grid_points)
    return int(grid_points or case.numerics.grid_points)


def _data(function: str, data, case: Case, profiles=False):
    from ..data import DataSet, read_curve_data, read_profile_data

    if isinstance(data, DataSet):
        return data
    if not isinstance(data, (str, Path)):
        raise ArgumentTypeError(f"{function}: {'profiles' if profiles else 'data'}: expected a CSV path or a "
                                f"chutecli.data.DataSet, got {type(data).__name__}")
    return read_profile_data(data) if profiles else read_curve_data(data, case)


def _frame(rows, columns=None):
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    if columns is not None:
        frame = frame.reindex(columns=list(columns))
    return frame


def _data_hd_range(function, H_over_d_range, case, holdups):
    from ..analysis.curves import hd_range_for

    return _hd_range(function, H_over_d_range, case) if H_over_d_range is not None else hd_range_for(holdups, case)


# Solution.to_dataframe() / plot() are output/'s table and figure; solution.py sits below output/
# and cannot import it, so the layer above both hands them down (solution.PRESENTERS).
def _solution_frame(sol):
    from ..output.tables import profile_frame

    return profile_frame(sol)


def _solution_figure(sol, title):
    from ..output.figures import profile_figure

    return profile_figure(sol, title)


_solution.PRESENTERS.update(frame=_solution_frame, figure=_solution_figure)
