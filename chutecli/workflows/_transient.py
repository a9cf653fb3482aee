"""``chute transient``: the chute along its length when the feed changes (:func:`transient`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..api import checked_arguments
from ..case import Case
from ..errors import ArgumentError, ArgumentTypeError, SolverError
from ._common import Step, _grid, _hd_range, _positive_int, _renamed, _reporter


# ---------------------------------------------------------------------------
# chute transient
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class TransientResult:
    """A chute of finite length in time: hold-up and flow rate along it, the outflow, the fronts.

    Attributes
    ----------
    case : Case
    run : chutecli.analysis.transient.Result
        Snapshots, outflow, fronts, the mass balance (see that module).
    trace : dict
        The steady curves the flux law came from: H/d range, grid points, branches, jumps.
    """

    case: Case
    run: Any
    trace: dict

    @property
    def xt(self):
        """xt.csv: ``t, x, m_T_star, mdot_star, branch, regime`` per cell and snapshot."""
        from ..output.transient_files import xt_frame

        return xt_frame(self.run)

    @property
    def outflow(self):
        """outflow.csv: ``t, mdot_in, mdot_out, holdup_total``."""
        from ..output.transient_files import outflow_frame

        return outflow_frame(self.run)

    @property
    def fronts(self):
        """fronts.csv: each discontinuity in each snapshot, with its speed and the states either side."""
        from ..output.transient_files import fronts_frame

        return fronts_frame(self.run)

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute transient``; returns their names."""
        from ..output.transient_files import write_transient

        return write_transient(Path(folder), self.case, self.run, self.trace, plot=plot)

    def plot(self):
        """The space–time picture of the hold-up (branches marked) and the outflow: two figures."""
        from ..output.transient_files import outflow_figure, xt_figure

        return xt_figure(self.run, self.case.name), outflow_figure(self.run, self.case.name)


#: Ranges of a transient run: a chute of 1 d to 1e7 d, up to 1e7 (d/g)^½ (a day for 1 mm beads), 3–1e5 cells.
TRANSIENT_LIMITS = {"length": (1.0, 1e7), "duration": (1e-6, 1e7), "cells": (3, 100_000)}


def transient(case: Case, theta_deg=None, length=None, feed=None, entry=None, initial=None, duration=None,
              cells=None, every=None, H_over_d_range=None, grid_points=None, progress=False, *, hd_range=None) -> TransientResult:
    """Simulate a chute of finite length in time (``chute transient``): feed steps, entry, moving fronts.

    Mass balance ∂m_T*/∂t* + ∂ṁ*/∂x* = 0 with the flux ṁ*(m_T*) of the steady curves traced at θ
    (a kinematic wave; :mod:`chutecli.analysis.transient` states the assumptions and the scheme).

    Parameters
    ----------
    case : Case
    theta_deg : float, optional
        Inclination [degrees]. Default: ``flow.theta_deg``.
    length : float, optional
        Chute length [particle diameters]. Default: ``[transient]`` of the case, else 2000.
    feed : str, optional
        Feed steps ``"TIME:FEED, ..."``: ṁ* from each time [(d/g)^½] on.
    entry : {"dense", "loose"}, optional
    initial : {"empty", "steady"}, optional
    duration : float, optional
        Simulated time [(d/g)^½].
    cells : int, optional
    every : float, optional
        Time between snapshots [(d/g)^½].
    H_over_d_range : (float, float), optional
        H/d range of the traced curves. Default: the case's ``[sweep]`` range.
    grid_points : int, optional

    Raises
    ------
    SolverError
        No curve could be traced, or the run left the traced range.
    """
    H_over_d_range = _renamed("transient", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from ..analysis.curves import curves_for
    from ..analysis.transient import TransientError, law_from_curves, settings_from_case, simulate

    from ..analysis.transient import ENTRY_CONDITIONS, INITIAL_CONDITIONS

    case = checked_arguments("transient", case, theta_deg=theta_deg, grid_points=grid_points)
    hd = _hd_range("transient", H_over_d_range, case)
    n = _grid("transient", case, grid_points)
    for name, value, (lo, hi) in (("length", length, TRANSIENT_LIMITS["length"]),
                                  ("duration", duration, TRANSIENT_LIMITS["duration"]),
                                  ("every", every, TRANSIENT_LIMITS["duration"])):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ArgumentTypeError(f"transient: {name}: expected a number, got {type(value).__name__} {value!r}")
        if not lo <= value <= hi:
            raise ArgumentError(f"transient: {name}: must be in [{lo:g}, {hi:g}], got {value!r}")
    if cells is not None:
        _positive_int("transient", "cells", cells, *TRANSIENT_LIMITS["cells"])
    for name, value, allowed in (("entry", entry, ENTRY_CONDITIONS), ("initial", initial, INITIAL_CONDITIONS)):
        if value is not None and value not in allowed:
            raise ArgumentError(f"transient: {name}: must be one of {', '.join(repr(a) for a in allowed)}, got {value!r}")
    if feed is not None and not isinstance(feed, str):
        raise ArgumentTypeError(f"transient: feed: expected a string 'TIME:FEED, ...', got {type(feed).__name__}")
    try:
        settings = settings_from_case(case, length, duration, feed, entry, initial, cells, every)
    except ValueError as exc:
        raise ArgumentError(f"transient: feed: {exc}") from None
    for name, (lo, hi) in TRANSIENT_LIMITS.items():  # the case's [transient] values too
        value = getattr(settings, name, None)
        if value is not None and not lo <= value <= hi:
            raise ArgumentError(f"transient: {name} (from the case's [transient]): must be in [{lo:g}, {hi:g}], "
                                f"got {value!r}")
    note = _reporter(progress)
    th = case.flow.theta_deg
    note(f"transient {case.name}: tracing the steady curves at θ = {th:g}°")
    traced = curves_for(case, [th], hd, n)[float(th)]
    if traced is None:
        raise SolverError(f"no steady curve could be traced at θ = {th:g}° (H/d {hd[0]:g}–{hd[1]:g}, N = {n}); "
                          f"nothing written")
    try:
        law = law_from_curves(traced.points, th)
        run = simulate(law, settings, progress=(lambda t: note(Step(f"transient: t = {t:.0f}", t,
                                                                    settings.duration))) if progress else None)
    except TransientError as exc:
        raise SolverError(f"{exc}; nothing written") from None
    info = {"H_over_d_range": list(hd), "grid_points": n, "branches": traced.branches, "jumps": traced.jumps}
    return TransientResult(case=case, run=run, trace=info)
