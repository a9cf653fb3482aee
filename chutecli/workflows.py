"""The Python API of every ``chute`` command: one function each, with the command's names and defaults.

>>> import chutecli
>>> case = chutecli.load_case("cases/jnj1990-smooth.toml")
>>> sw = chutecli.sweep(case, theta_deg=[15, 16], H_over_d_range=(1, 30), grid_points=41)
>>> sw.curves.head()                      # curves.csv as a DataFrame
>>> sw.jumps, sw.folds, sw.branches, sw.hysteresis
>>> fig = sw.plot()
>>> sw.to_files("runs/sweep")             # exactly the files `chute sweep` writes

Each function checks its arguments before any work (errors name the Python
argument) and returns a frozen result object holding what the command
writes: tables as pandas DataFrames with the CSV column names, ``to_files``
(the command's files, through the same writers) and ``plot`` (a matplotlib
figure).  ``to_files`` writes the files alone: the command also keeps a
manifest and a lock in its folder (:mod:`chutecli.output.files`).  The command line (:mod:`chutecli.cli`) calls these functions and
only parses, prints and exits.

Progress: ``progress=True`` prints one line per stage to stderr; a callable
is called with each message, a :class:`Step` (a string that may also carry
``done`` and ``total`` counts of the stage's units, e.g. inclinations).
"""

from __future__ import annotations

import math
import numbers
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import solution as _solution
from .analysis.accuracy import discretisation_error
from .api import checked_arguments, solve
from .case import H_OVER_D_RANGE, Case, parse_theta_values
from .errors import ArgumentError, ArgumentTypeError, SolverError

__all__ = ["steady", "SteadyResult", "sweep", "profiles", "states", "compare", "fit", "transient", "SweepResult", "ProfilesResult",
           "StatesResult", "CompareResult", "FitResult", "TransientResult", "study", "StudyResult", "Step", "map",
           "MapResult"]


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
    from .parallel import scheduler_address

    if scheduler is not None and not isinstance(scheduler, str):
        raise ArgumentTypeError(f"{function}: scheduler: expected an address string such as 'tcp://host:8786', "
                                f"got {type(scheduler).__name__}")
    return scheduler_address(scheduler, case)


def _grid(function: str, case: Case, grid_points) -> int:
    checked_arguments(function, case, grid_points=grid_points)
    return int(grid_points or case.numerics.grid_points)


def _data(function: str, data, case: Case, profiles=False):
    from .data import DataSet, read_curve_data, read_profile_data

    if isinstance(data, DataSet):
        return data
    if not isinstance(data, (str, Path)):
        raise ArgumentTypeError(f"{function}: {'profiles' if profiles else 'data'}: expected a CSV path or a "
                                f"chutecli.data.DataSet, got {type(data).__name__}")
    return read_profile_data(data) if profiles else read_curve_data(data, case)


# ---------------------------------------------------------------------------
# chute sweep
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepResult(_FormerNames):
    """Every traced curve of each inclination, and its branches, folds and jumps (``chute sweep``).

    Attributes
    ----------
    case : Case
    inclinations : tuple of chutecli.analysis.inclination.InclinationResult
        One per inclination, in increasing θ.
    H_over_d_range : (float, float)
        H/d range traced [particle diameters].
    grid_points : int
    overshoot : float
        Relative feed overshoot used for the jump front speeds.
    """

    case: Case
    inclinations: tuple
    H_over_d_range: tuple
    grid_points: int
    overshoot: float = 0.01

    @property
    def theta_deg(self) -> list[float]:
        """The inclinations [degrees]."""
        return [r.theta_deg for r in self.inclinations]

    @property
    def curves(self):
        """curves.csv: one row per traced point (columns of :data:`chutecli.output.sweep_files.CURVE_COLUMNS`)."""
        from .output.sweep_files import CURVE_COLUMNS, curves_rows

        return _frame(curves_rows(self.inclinations), CURVE_COLUMNS)

    @property
    def jumps(self):
        """jumps.csv: one row per forced jump between branches."""
        from .output.sweep_files import JUMP_COLUMNS, jumps_rows

        return _frame(jumps_rows(self.inclinations), JUMP_COLUMNS)

    @property
    def folds(self):
        """Located folds and extrema (of H/d, ṁ*, m_T*) along every curve, with ``theta_deg``."""
        return _frame([{"theta_deg": r.theta_deg, **e} for r in self.inclinations for e in r.events])

    @property
    def branches(self):
        """One row per branch (a piece of a curve with one sign of dṁ*/dm_T*), with ``theta_deg``."""
        return _frame([{"theta_deg": r.theta_deg, **b} for r in self.inclinations for b in r.branches])

    @property
    def hysteresis(self):
        """Feed intervals with several stable states: ``theta_deg, mdot_star_min, mdot_star_max, stable_states``."""
        return _frame([{"theta_deg": r.theta_deg, "mdot_star_min": a, "mdot_star_max": b, "stable_states": n}
                       for r in self.inclinations for a, b, n in r.intervals],
                      ["theta_deg", "mdot_star_min", "mdot_star_max", "stable_states"])

    def to_files(self, folder, plot: bool = True, inclinations: bool = True) -> Path:
        """Write exactly the files of ``chute sweep`` (curves.csv, jumps.csv, sweep.json, curves.png,
        inclinations/theta-<θ>/) into ``folder``, through the same writers.  ``inclinations=False``
        leaves out inclinations/, for a sweep that wrote them there as they finished (``checkpoint``)."""
        from .output.sweep_files import fingerprint, write_combined, write_inclination

        folder = Path(folder)
        for r in self.inclinations if inclinations else ():
            write_inclination(r, folder, fingerprint(self.case, r.theta_deg, self.H_over_d_range, self.grid_points,
                                                     self.overshoot))
        write_combined(self.case, list(self.inclinations), folder, self.H_over_d_range, self.grid_points, plot=plot)
        return folder

    def plot(self, ax=None):
        """ṁ* against m_T* for every inclination: a new figure (the paper's axes beside a log–log view),
        or, given ``ax``, the curves drawn on it.  Returns the figure or the axes."""
        from .output.figures import _draw_curves, curves_figure

        if ax is None:
            return curves_figure(list(self.inclinations), title=self.case.name)
        import matplotlib.pyplot as plt

        _draw_curves(ax, list(self.inclinations), plt.cm.viridis(np.linspace(0.0, 0.9, max(len(self.inclinations),
                                                                                           1))))
        return ax


def free_surface_comparison_folder(folder, other_case) -> Path:
    """Where ``chute sweep --compare-free-surface`` keeps the sweep with ``other_case``'s free-surface
    condition: ``folder/compare-<condition>/``."""
    return Path(folder) / f"compare-{other_case.model.free_surface}"


def write_free_surface_comparison(first: SweepResult, second: SweepResult, folder, plot: bool = True) -> Path:
    """The files of ``chute sweep --compare-free-surface``: the combined files of ``second`` (the sweep
    with the other free-surface condition) in :func:`free_surface_comparison_folder`, its inclinations
    having been written there as they finished, and with ``plot`` both sets of curves in
    ``folder/curves-compare.png``.  Returns the subfolder."""
    from .output.figures import compare_curves_figure, save_figure
    from .output.files import staged_directory

    folder = Path(folder)
    sub = free_surface_comparison_folder(folder, second.case)
    second.to_files(sub, plot=False, inclinations=False)
    if plot:
        fig = compare_curves_figure(list(first.inclinations), list(second.inclinations),
                                    (f"free surface: {first.case.model.free_surface}",
                                     f"free surface: {second.case.model.free_surface}"),
                                    title=f"{first.case.name}: free-surface conditions compared")
        with staged_directory(folder) as stage:
            save_figure(fig, stage / "curves-compare.png")
    return sub


def _frame(rows, columns=None):
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    if columns is not None:
        frame = frame.reindex(columns=list(columns))
    return frame


def sweep(case: Case, theta_deg=None, H_over_d_range=None, grid_points=None, jobs: int = 1, overshoot: float = 0.01,
          progress=False, checkpoint=None, resume: bool = False, scheduler=None, *, hd_range=None) -> SweepResult:
    """Trace the ṁ*–m_T* curves of each inclination through their folds (``chute sweep``).

    Parameters
    ----------
    case : Case
    theta_deg : float, sequence of float or str, optional
        Inclinations [degrees]: one, a list, or a range ``"15:18:0.5"``.
        Default: ``[sweep] theta_deg`` of the case.
    H_over_d_range : (float, float), optional
        H/d range to trace [particle diameters]. Default: the case's ``[sweep]`` range.
    grid_points : int, optional
        Grid points across the layer. Default: ``numerics.grid_points``.
    jobs : int
        Inclinations traced in parallel processes.
    overshoot : float
        Relative feed overshoot past a threshold used for the jump front speed, in [1e-6, 0.5].
    progress : bool or callable
        True: one line per stage on stderr; a callable receives each message.
    checkpoint : path, optional
        Folder into which each inclination is written as soon as it finishes
        (``inclinations/theta-<θ>/``, as the command does), so that an
        interrupted sweep can be continued.
    resume : bool
        With ``checkpoint``: reuse inclinations already finished there with
        the same case and options.
    scheduler : str, optional
        Address of a dask.distributed scheduler (``tcp://host:8786``) to run
        the inclinations on; default: the case's ``[parallel] scheduler``,
        then ``$CHUTECLI_SCHEDULER``, else local processes (``jobs``).

    Returns
    -------
    SweepResult

    Raises
    ------
    SolverError
        When no curve is found at any inclination (the message says why, e.g.
        θ at or below the wall friction angle).
    """
    H_over_d_range = _renamed("sweep", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from .output.sweep_files import fingerprint, load_inclination, write_inclination

    case = checked_arguments("sweep", case)
    thetas = _thetas("sweep", theta_deg, case)
    hd = _hd_range("sweep", H_over_d_range, case)
    n = _grid("sweep", case, grid_points)
    jobs = _positive_int("sweep", "jobs", jobs)
    if isinstance(overshoot, bool) or not isinstance(overshoot, numbers.Real):
        raise ArgumentTypeError(f"sweep: overshoot: expected a number, got {type(overshoot).__name__} {overshoot!r}")
    if not 1e-6 <= overshoot <= 0.5:
        raise ArgumentError(f"sweep: overshoot: must be in [1e-06, 0.5], got {overshoot!r}")
    if resume and checkpoint is None:
        raise ArgumentError("sweep: resume: needs a checkpoint folder to resume from")
    if checkpoint is not None and not isinstance(checkpoint, (str, Path)):
        raise ArgumentTypeError(f"sweep: checkpoint: expected a folder path, got {type(checkpoint).__name__}")
    note = _reporter(progress)
    done, todo = {}, []
    for th in thetas:
        fp = fingerprint(case, th, hd, n, overshoot)
        prev = load_inclination(Path(checkpoint), th, fp) if (resume and checkpoint is not None) else None
        if prev is not None:
            done[th] = prev
        else:
            todo.append((th, fp))
    if resume and done:
        note(f"resuming: {len(done)} of {len(thetas)} inclinations already finished in {checkpoint}")

    def finished(res, fp):
        if checkpoint is not None:
            write_inclination(res, Path(checkpoint), fp)
        done[res.theta_deg] = res

    _trace_inclinations(case, todo, hd, n, overshoot, jobs, note, finished, _scheduler("sweep", scheduler, case))
    if not any(r.curves for r in done.values()):
        raise SolverError(_no_curve_message(case, [done[th] for th in sorted(done)], hd, n))
    return SweepResult(case=case, inclinations=tuple(done[th] for th in sorted(done)), H_over_d_range=hd,
                       grid_points=n, overshoot=float(overshoot))


def _no_curve_message(case, results, H_over_d_range, n) -> str:
    """Why a sweep found nothing at any inclination, in one line."""
    from .api import no_steady_state_hint

    thetas = sorted(r.theta_deg for r in results)
    text = (f"no steady solution found at θ = {', '.join(f'{t:g}' for t in thetas)}° for H/d "
            f"{H_over_d_range[0]:g}–{H_over_d_range[1]:g} (N = {n}): the surface-temperature scan bracketed no root at any "
            f"seed depth")
    hints = {no_steady_state_hint(case.flow_parameters(theta_deg=t, H_over_d=H_over_d_range[0])) for t in thetas} - {""}
    if hints:
        text += "; " + "; ".join(sorted(hints))
    if case.numerics.max_iterations < 20:
        text += f"; numerics.max_iterations = {case.numerics.max_iterations} may be too few for Newton"
    return text + "; nothing written"


def _trace_inclinations(case, todo, H_over_d_range, n, overshoot, jobs, note, finished, scheduler=None):
    """Trace each (θ, fingerprint) of ``todo``, calling ``finished(result, fingerprint)`` as each ends."""
    from functools import partial

    from .analysis.inclination import sweep_inclination

    if not todo:
        return
    if scheduler is None and (jobs == 1 or len(todo) == 1):
        for k, (th, fp) in enumerate(todo, start=1):
            note(Step(f"sweep {case.name}: tracing θ = {th:g}° ({k} of {len(todo)})", k - 1, len(todo)))
            finished(sweep_inclination(case, th, H_over_d_range, n, overshoot, progress=note,
                                       richardson=case.numerics.richardson), fp)
            note(Step(f"sweep {case.name}: θ = {th:g}° done ({k} of {len(todo)})", k, len(todo)))
        return
    from .parallel import executor

    k = min(jobs, len(todo))
    where = f"on the cluster at {scheduler}" if scheduler else f"in {k} processes"
    with executor(k, scheduler) as ex:
        note(Step(f"sweep {case.name}: tracing {len(todo)} inclinations {where}", 0, len(todo)))
        args = [(case, th, H_over_d_range, n, overshoot) for th, _ in todo]
        task = partial(sweep_inclination, richardson=case.numerics.richardson)
        for count, (i, res) in enumerate(ex.map_unordered(task, args), start=1):
            th, fp = todo[i]
            finished(res, fp)
            note(Step(f"sweep {case.name}: θ = {th:g}° done ({count} of {len(todo)})", count, len(todo)))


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

        from .output.tables import profile_frame

        frames = []
        for s in self.solutions:
            f = profile_frame(s)
            f.insert(0, "H_over_d", s.H_over_d)
            frames.append(f)
        return pd.concat(frames, ignore_index=True)

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute profiles`` into ``folder``."""
        from .output.solve_files import write_profiles

        write_profiles(Path(folder), self.case, list(self.solutions), list(self.accuracy), plot=plot)
        return Path(folder)

    def plot(self):
        """Velocity, volume fraction and temperature of every depth on one figure."""
        from .output.figures import profiles_figure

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


# ---------------------------------------------------------------------------
# chute solve
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SteadyResult:
    """One steady flow with its estimated grid error (``chute solve``).

    Attributes
    ----------
    case : Case
        The case solved (with the θ and H/d asked for).
    solution : chutecli.solution.Solution
    accuracy : chutecli.analysis.accuracy.GridError
        The estimated discretisation error of m_T*, ṁ*, u*_slip and T*(1).
    """

    case: Case
    solution: Any
    accuracy: Any

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute solve``: profile.csv, summary.json, profile.png (``plot``)."""
        from .output.solve_files import write_solution

        write_solution(Path(folder), self.solution, self.case, self.accuracy, plot=plot)
        return Path(folder)

    def plot(self):
        """The profile figure (matplotlib Figure)."""
        return self.solution.plot()


def steady(case: Case, *, theta_deg=None, H_over_d=None, start=None, grid_points=None) -> SteadyResult:
    """:func:`chutecli.solve` plus the grid-error estimate ``chute solve`` reports with it.

    Raises
    ------
    SolverError
        When no steady state converges (the message says why).
    """
    case = checked_arguments("steady", case, theta_deg=theta_deg, H_over_d=H_over_d, grid_points=grid_points,
                             start=start)
    sol = solve(case, start=start, grid_points=grid_points)
    return SteadyResult(case=case, solution=sol, accuracy=discretisation_error(case, sol, grid_points))


# ---------------------------------------------------------------------------
# chute solve --all / --mdot
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StatesResult:
    """Every state on the traced curves at one depth, or with one feed (``chute solve --all`` / ``--mdot``).

    Attributes
    ----------
    case : Case
        With ``flow.theta_deg`` (and ``flow.H_over_d`` for a depth) set.
    states : tuple of chutecli.analysis.inclination.State
        Each with its ``solution``, ``branch``, ``curve`` and ``stable``.
    accuracy : tuple
        The estimated grid error of each state.
    selected_by : dict
        ``{"H_over_d": …}`` or ``{"mdot_star": …}``.
    """

    case: Case
    states: tuple
    accuracy: tuple
    selected_by: dict = field(default_factory=dict)

    @property
    def table(self):
        """solutions.csv: one row per state."""
        from .output.tables import states_frame

        return states_frame(list(self.states))

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute solve --all`` (or ``--mdot``) into ``folder``."""
        from .output.solve_files import write_states

        write_states(Path(folder), self.case, list(self.states), list(self.accuracy), self.selected_by, plot=plot)
        return Path(folder)


def states(case: Case, *, theta_deg=None, H_over_d=None, flow_rate=None, grid_points=None,
           progress=False) -> StatesResult:
    """Every state on the traced curves of one inclination at a depth, or carrying a feed rate.

    Give ``H_over_d`` (default: ``flow.H_over_d``) or ``flow_rate`` (ṁ*, then
    the depth of each state is found).

    Raises
    ------
    SolverError
        When no state is found.
    """
    from .analysis.inclination import states_at_depth, states_at_feed

    case = checked_arguments("states", case, theta_deg=theta_deg, H_over_d=H_over_d, grid_points=grid_points)
    if flow_rate is not None:
        if isinstance(flow_rate, bool) or not isinstance(flow_rate, numbers.Real):
            raise ArgumentTypeError(f"states: flow_rate: expected a number or None, got {type(flow_rate).__name__} "
                                    f"{flow_rate!r}")
        if not (np.isfinite(flow_rate) and flow_rate > 0):
            raise ArgumentError(f"states: flow_rate: must be a positive number, got {flow_rate!r}")
        if H_over_d is not None:
            raise ArgumentError("states: give H_over_d or flow_rate, not both")
    note = _reporter(progress)
    th = case.flow.theta_deg
    if flow_rate is not None:
        found = states_at_feed(case, th, float(flow_rate), grid_points=grid_points, progress=note)
        selected, what = {"mdot_star": float(flow_rate)}, f"ṁ* = {float(flow_rate):g}"
    else:
        found = states_at_depth(case, th, case.flow.H_over_d, grid_points=grid_points, progress=note)
        selected, what = {"H_over_d": case.flow.H_over_d}, f"H/d = {case.flow.H_over_d:g}"
    if not found:
        raise SolverError(f"no steady solution with {what} at θ = {th:g}° was found on the traced curves "
                          f"(H/d range {case.sweep.H_over_d_min:g}–{case.sweep.H_over_d_max:g})")
    accuracy = tuple(discretisation_error(case, s.solution, grid_points, traced=True) for s in found)
    return StatesResult(case=case, states=tuple(found), accuracy=accuracy, selected_by=selected)


# ---------------------------------------------------------------------------
# chute compare
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class CompareResult(_FormerNames):
    """Measured points (and profiles) against the computed curves (``chute compare``).

    Attributes
    ----------
    case : Case
    data : chutecli.data.DataSet
    points : pandas.DataFrame
        comparison.csv: one row per measured point.
    metrics : dict
        metrics.json's errors: overall, per θ, per base, per entry.
    curves : dict θ → InclinationResult or None
    H_over_d_range : (float, float)
    grid_points : int
    profile_data : DataSet or None
    profile_results : tuple of dict
        Per measured profile: the stable states at its hold-up or feed, and how each compares.
    """

    case: Case
    data: Any
    points: Any
    metrics: dict
    curves: dict
    H_over_d_range: tuple
    grid_points: int
    profile_data: Any = None
    profile_results: tuple = ()

    @property
    def missing(self) -> list[float]:
        """Inclinations [degrees] at which no curve could be traced."""
        return [t for t, r in self.curves.items() if r is None]

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute compare``; returns their names."""
        from .output.compare_files import write_compare

        return write_compare(Path(folder), self.case, self.data, self.points, self.metrics, self.curves,
                             self.H_over_d_range, self.grid_points, plot=plot,
                             profile_results=list(self.profile_results) if self.profile_data is not None else None,
                             profile_data=self.profile_data)

    def plot(self):
        """One panel per θ: stable branches solid, unstable dashed, the data on top."""
        from .output.compare_files import _title, curves_with_data_figure, data_label

        return curves_with_data_figure(self.points, [self.curves], ["computed"],
                                       _title("compare", self.case, data_label(self.data.frame)))


def _data_hd_range(function, H_over_d_range, case, holdups):
    from .analysis.curves import hd_range_for

    return _hd_range(function, H_over_d_range, case) if H_over_d_range is not None else hd_range_for(holdups, case)


def compare(case: Case, data, profiles=None, H_over_d_range=None, grid_points=None, jobs: int = 1,
            progress=False, scheduler=None, *, hd_range=None) -> CompareResult:
    """Compare measured (m_T*, ṁ*) points, and optionally velocity profiles, with the computed curves.

    Parameters
    ----------
    case : Case
    data : path or chutecli.data.DataSet
        Measured points (see :mod:`chutecli.data` for the columns).
    profiles : path or DataSet, optional
        Measured velocity profiles.
    H_over_d_range : (float, float), optional
        H/d range to trace. Default: from the data's hold-ups.
    grid_points : int, optional
    jobs : int
        Inclinations traced in parallel processes.
    scheduler : str, optional
        A dask.distributed scheduler to trace on (see :func:`sweep`).

    Raises
    ------
    DataError
        A bad data file.
    SolverError
        No curve could be traced at any inclination of the data.
    """
    H_over_d_range = _renamed("compare", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from .analysis.compare import compare_points, compare_profile, metrics
    from .analysis.curves import curves_for, states_at_levels

    case = checked_arguments("compare", case, grid_points=grid_points)
    jobs = _positive_int("compare", "jobs", jobs)
    measured = _data("compare", data, case)
    prof = _data("compare", profiles, case, profiles=True) if profiles is not None else None
    n = _grid("compare", case, grid_points)
    holdups = list(measured.frame["m_T_star"])
    if prof is not None and (prof.frame["key"] == "m_T_star").any():
        holdups += list(prof.frame["key_value"])
    hd = _data_hd_range("compare", H_over_d_range, case, holdups)
    note = _reporter(progress)
    thetas = measured.thetas
    note(f"tracing {case.name} at {len(thetas)} inclination(s)")
    results = curves_for(case, thetas, hd, n, jobs=jobs, scheduler=_scheduler("compare", scheduler, case),
                         progress=lambda th, done, total: note(Step(f"traced θ = {th:g}° ({done} of {total})",
                                                                    done, total)))
    if all(r is None for r in results.values()):
        raise SolverError(f"no computed curve could be traced at θ = {', '.join(f'{t:g}' for t in thetas)}° "
                          f"(H/d {hd[0]:g}–{hd[1]:g}, N = {n}); nothing written")
    note(f"compare {case.name}: comparing {len(measured.frame)} points with the traced curves")
    rows = compare_points(measured.frame, results, case.base.wall_friction_angle_deg)
    metric = metrics(rows)

    profile_results = []
    if prof is not None:
        groups = list(prof.frame.groupby(["theta_deg", "key", "key_value"], sort=True))
        name = {"m_T_star": "holdup", "mdot_star": "flow_rate"}
        note("locating the computed states of the measured profiles")
        by_theta: dict = {}
        for (th, key, value), _ in groups:
            by_theta.setdefault((th, key), []).append(value)
        located = {}
        for (th, key), values in by_theta.items():
            found = states_at_levels(case, th, name[key], values, hd, n)
            for v in values:
                located[(th, key, v)] = found[v]
        for (th, key, value), g in groups:
            st = located[(th, key, value)]
            profile_results.append({"theta_deg": th, "key": key, "key_value": value, "measured": g,
                                    "states": st, "summary": compare_profile(g, st)})
    return CompareResult(case=case, data=measured, points=rows, metrics=metric, curves=results, H_over_d_range=hd,
                         grid_points=n, profile_data=prof, profile_results=tuple(profile_results))


# ---------------------------------------------------------------------------
# chute fit
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FitResult(_FormerNames):
    """A weighted least-squares fit of uncertain parameters to measured points (``chute fit``).

    Attributes
    ----------
    case : Case
        The case the fit started from.
    fitted_case : Case
        The case with the fitted values (``fitted-case.toml``).
    data : chutecli.data.DataSet
    estimate : chutecli.analysis.fit.FitEstimate
        Values, standard errors, 95 % intervals, χ², covariance, the runs.
    points_start, points_best : pandas.DataFrame
        Per-point comparison at the start and at the fitted values.
    curves_start, curves_best : dict θ → InclinationResult or None
    H_over_d_range : (float, float)
    grid_points : int
    settings : dict
        The options of the fit (recorded in fit.json).
    """

    case: Case
    fitted_case: Case
    data: Any
    estimate: Any
    points_start: Any
    points_best: Any
    curves_start: dict
    curves_best: dict
    H_over_d_range: tuple
    grid_points: int
    settings: dict

    @property
    def parameters(self):
        """One row per fitted parameter: name, symbol, start, best, stderr (scaled), the 95 % interval of the
        summary (ci95: the profile one when computed), the Jacobian and profile 95 % intervals, bounds."""
        rows = []
        for p in self.estimate.parameters:
            jac = p.get("ci95_jacobian", p["ci95"])
            prof = p.get("ci95_profile", [math.nan, math.nan])
            rows.append({"name": p["name"], "symbol": p["symbol"], "start": p["start"], "best": p["best"],
                         "stderr": p["stderr_scaled"], "ci95_lo": p["ci95"][0], "ci95_hi": p["ci95"][1],
                         "ci95_jacobian_lo": jac[0], "ci95_jacobian_hi": jac[1],
                         "ci95_profile_lo": prof[0], "ci95_profile_hi": prof[1],
                         "lo": p["lo"], "hi": p["hi"], "at_bound": p["at_bound"]})
        return _frame(rows)

    @property
    def poor(self) -> bool:
        """True when the fit was flagged (p < 1e-3, no minimum, inconsistent Jacobian, a search failure)."""
        return bool(self.estimate.warnings)

    @property
    def best(self) -> dict:
        """{parameter name: fitted value}."""
        return {p["name"]: p["best"] for p in self.estimate.parameters}

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute fit``; returns their names."""
        from .output.compare_files import write_fit

        return write_fit(Path(folder), self.case, self.fitted_case, self.data, self.estimate, self.points_start,
                         self.points_best, self.curves_start, self.curves_best, self.H_over_d_range, self.grid_points,
                         self.settings, plot=plot)

    def plot(self):
        """The curves at the start and at the fitted values over the data."""
        from .output.compare_files import _title, curves_with_data_figure, data_label

        return curves_with_data_figure(self.points_best, [self.curves_start, self.curves_best], ["start", "fitted"],
                                       _title("fit", self.case, data_label(self.data.frame)))


def fit(case: Case, data, vary: Sequence[str] | str = ("specularity", "e_w"), bounds=(), grid: int = 3,
        starts: int = 2, max_evals: int = 25, residual: str = "distance", grid_points: int = 41, H_over_d_range=None,
        jobs: int = 1, progress=False, scheduler=None, design: int = 8, profile: bool = True,
        warm: bool = False, derivatives: str = "branch", *, hd_range=None) -> FitResult:
    """Fit uncertain parameters (φ′, e_w, Fr, α) to measured points by weighted least squares (``chute fit``).

    Parameters
    ----------
    case : Case
    data : path or chutecli.data.DataSet
    vary : sequence of str or str
        Parameters to fit: ``specularity`` (φ′), ``e_w``, ``Fr`` (log scale), ``alpha``.
    bounds : sequence of str
        Narrower bounds, each ``"name=lo:hi"``.
    grid : int
        Coarse-grid points per parameter (stage 1), 0–9.
    design : int
        Scrambled Sobol points over the bounds added to stage 1 (space-filling), 0–256.
    starts : int
        Local least-squares runs from the best points of stage 1 in distinct basins, 1–10 (more are
        added when a run stops before a minimum or a design point beats the answer).
    profile : bool
        Also compute profile-likelihood 95 % intervals (χ² re-minimised along each parameter).
    warm : bool
        Evaluate parameter sets within ``local_curves.RADIUS`` of a traced one from its states
        (analysis/local_curves.py: each point's nearest stable branches corrected at the new
        parameters) instead of tracing again; where that cannot vouch for the answer (the branch
        structure changed near a point, ...) the set is traced in full (``evaluation_counts``
        counts both).  The ``distance`` residual only; the answer is always from a full trace.
        Opt-in: on the bundled data it saves 13 of 52 full traces but costs as much CPU as it saves.
    derivatives : {"branch", "differences"}
        How the local runs get ∂r/∂u: ``branch`` (default), the derivative of each point's distance
        along its nearest stable branch, computed with every full trace (no extra parameter sets;
        rows whose nearest point is a fold end are differenced); ``differences``: branch-aware
        finite differences (two more parameter sets per Jacobian).  The answer's Jacobian (the
        intervals) is the central difference either way.
    max_evals : int
        Misfit evaluations per local run.
    residual : {"distance", "mdot"}
    grid_points : int
        Grid points for every traced curve.
    H_over_d_range : (float, float), optional
    jobs : int
        Parallel processes.
    scheduler : str, optional
        A dask.distributed scheduler to trace the parameter sets on (see :func:`sweep`).

    Raises
    ------
    DataError, SolverError
    """
    H_over_d_range = _renamed("fit", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    from .analysis.fit import DERIVATIVES, RESIDUALS, Fitter, overrides_for, parse_vary
    from .case import apply_overrides

    case = checked_arguments("fit", case, grid_points=grid_points)
    if residual not in RESIDUALS:
        raise ArgumentError(f"fit: residual: must be one of {', '.join(RESIDUALS)}; got {residual!r}")
    if derivatives not in DERIVATIVES:
        raise ArgumentError(f"fit: derivatives: must be one of {', '.join(DERIVATIVES)}; got {derivatives!r}")
    grid = _positive_int("fit", "grid", grid, lo=0, hi=9)
    design = _positive_int("fit", "design", design, lo=0, hi=256)
    starts = _positive_int("fit", "starts", starts, lo=1, hi=10)
    max_evals = _positive_int("fit", "max_evals", max_evals)
    jobs = _positive_int("fit", "jobs", jobs)
    if isinstance(bounds, str):
        bounds = [bounds]
    try:
        params = parse_vary(vary if isinstance(vary, str) else ",".join(vary), list(bounds or ()))
    except (ValueError, TypeError) as exc:
        raise ArgumentError(f"fit: vary/bounds: {exc}") from None
    measured = _data("fit", data, case)
    if len(measured.frame) <= len(params):
        raise ArgumentError(f"fit: data: {len(measured.frame)} point(s) cannot determine {len(params)} parameter(s)")
    hd = _data_hd_range("fit", H_over_d_range, case, measured.frame["m_T_star"])
    note = _reporter(progress)
    with Fitter(case, measured.frame, params, hd, grid_points, jobs=jobs, residual=residual, warm=warm,
                derivatives=derivatives,
                progress=lambda msg: note(f"fit: {msg}"), scheduler=_scheduler("fit", scheduler, case)) as fitter:
        estimate = fitter.run(grid=grid, starts=starts, max_nfev=max_evals, design=design, profile=bool(profile))
        start_values = [p["start"] for p in estimate.parameters]
        best_values = [p["best"] for p in estimate.parameters]
        before, after = fitter.curves([start_values, best_values])
        rows_start, rows_best = fitter.rows(start_values), fitter.rows(best_values)
    if all(r is None for r in after.values()):
        raise SolverError(f"no computed curve could be traced at the fitted values at θ = "
                          f"{', '.join(f'{t:g}' for t in measured.thetas)}°; nothing written")
    fitted_case = apply_overrides(case, overrides_for(params, best_values), source="fit")
    settings = {"vary": [p.name for p in params], "grid": grid, "design": design, "starts": starts,
                "max_evals": max_evals, "jobs": jobs, "residual": residual, "diff_step_unit_box": fitter.diff_step,
                "profile": bool(profile), "warm_starts": fitter.warm, "derivatives": fitter.derivatives}
    return FitResult(case=case, fitted_case=fitted_case, data=measured, estimate=estimate, points_start=rows_start,
                     points_best=rows_best, curves_start=before, curves_best=after, H_over_d_range=hd,
                     grid_points=int(grid_points), settings=settings)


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
        from .output.transient_files import xt_frame

        return xt_frame(self.run)

    @property
    def outflow(self):
        """outflow.csv: ``t, mdot_in, mdot_out, holdup_total``."""
        from .output.transient_files import outflow_frame

        return outflow_frame(self.run)

    @property
    def fronts(self):
        """fronts.csv: each discontinuity in each snapshot, with its speed and the states either side."""
        from .output.transient_files import fronts_frame

        return fronts_frame(self.run)

    def to_files(self, folder, plot: bool = True) -> list[str]:
        """Write exactly the files of ``chute transient``; returns their names."""
        from .output.transient_files import write_transient

        return write_transient(Path(folder), self.case, self.run, self.trace, plot=plot)

    def plot(self):
        """The space–time picture of the hold-up (branches marked) and the outflow: two figures."""
        from .output.transient_files import outflow_figure, xt_figure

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
    from .analysis.curves import curves_for
    from .analysis.transient import TransientError, law_from_curves, settings_from_case, simulate

    from .analysis.transient import ENTRY_CONDITIONS, INITIAL_CONDITIONS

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


# ---------------------------------------------------------------------------
# chute study
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyResult:
    """A parameter study written as a Parquet dataset (``chute study``).

    Attributes
    ----------
    folder : Path
        Where ``study.json`` and ``rows/`` are.
    computed, kept, total : int
        Rows computed by this call, reused from an earlier one (``resume``), in the study.
    """

    folder: Path
    computed: int
    kept: int
    total: int

    @property
    def rows(self):
        """Every row (one per parameter set and inclination) as a pandas DataFrame (read from rows/)."""
        import pandas as pd

        return pd.read_parquet(self.folder / "rows")


def study(study_file, out, jobs: int = 1, scheduler=None, resume: bool = False, progress=False) -> StudyResult:
    """Trace every inclination of every parameter set of a study file into a Parquet dataset (``chute study``).

    Parameters
    ----------
    study_file : path
        The study (TOML; the format is in :mod:`chutecli.studies`).
    out : path
        The folder for ``study.json`` and ``rows/``.
    jobs : int
        Local processes.
    scheduler : str, optional
        A dask.distributed scheduler (see :func:`sweep`).
    resume : bool
        Keep the rows already written in ``out`` for the same study.
    """
    from .studies import load_study, run_study

    if not isinstance(study_file, (str, Path)):
        raise ArgumentTypeError(f"study: study_file: expected a path, got {type(study_file).__name__}")
    jobs = _positive_int("study", "jobs", jobs)
    spec = load_study(study_file)
    counts = run_study(spec, Path(out), jobs=jobs, scheduler=_scheduler("study", scheduler, spec.case),
                       resume=resume, progress=_reporter(progress))
    return StudyResult(folder=Path(out), **counts)


# Solution.to_dataframe() / plot() are output/'s table and figure; solution.py sits below output/
# and cannot import it, so the layer above both hands them down (solution.PRESENTERS).
def _solution_frame(sol):
    from .output.tables import profile_frame

    return profile_frame(sol)


def _solution_figure(sol, title):
    from .output.figures import profile_figure

    return profile_figure(sol, title)


_solution.PRESENTERS.update(frame=_solution_frame, figure=_solution_figure)


# ---------------------------------------------------------------------------
# chute map
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class MapResult(_FormerNames):
    """Fold loci continued in a second parameter, their cusps, and the stable-state regions (``chute map``).

    Attributes
    ----------
    case : Case
    parameter : str
        ``"theta"`` or the second parameter varied at fixed θ (specularity, e_w, Fr, alpha).
    q_range : (float, float)
        Its range (degrees for θ).
    theta_deg_fixed : float or None
        The inclination when the second parameter is not θ.
    H_over_d_range, grid_points
        As for :func:`sweep`.
    map, cusps, regions, check : DataFrame
        map.csv, cusps.csv, regions.csv and (with ``check``) check.csv.
    loci_summary : list of dict
        Per locus: its start, number of points and why each end stopped.
    skipped : list of dict
        Folds of the starting sweeps found to lie on a locus already traced.
    start_values : tuple
        The parameter values of the starting sweeps.
    sweeps : tuple of chutecli.analysis.inclination.InclinationResult
        The starting (and check) sweeps, and any region value the loci could not carry a sweep to.
    seconds : float
    shading : DataFrame
        The feed intervals with 2 or more stable states on a fine grid of the range (analysis.regime_map
        .shading_rows), carried along the loci: what map.png fills.
    regions_derived : tuple
        The region values whose regions.csv rows were carried along the loci from a sweep (not swept).
    """

    case: Case
    parameter: str
    q_range: tuple
    theta_deg_fixed: Any
    H_over_d_range: tuple
    grid_points: int
    map: Any
    cusps: Any
    regions: Any
    check: Any
    loci_summary: list
    skipped: list
    start_values: tuple
    sweeps: tuple
    seconds: float = 0.0
    shading: Any = None
    regions_derived: tuple = ()

    def to_files(self, folder, plot: bool = True) -> Path:
        """Write exactly the files of ``chute map`` (map.csv, cusps.csv, regions.csv, map.json, map.png and,
        with a check, check.csv) into ``folder``."""
        from .output.map_files import write_map

        write_map(self, Path(folder), plot=plot)
        return Path(folder)

    def plot(self):
        """The (parameter, ṁ*) and (parameter, H/d) planes with the fold loci: a new figure."""
        from .output.figures import map_figure

        return map_figure(self)


#: Values of the map's range at which regions.csv counts stable states (by a sweep each; see map).
MAP_REGIONS = 9

#: Rounds of sweeps at region values the loci cannot carry to, each continuing the folds they find on no
#: traced locus (a curve none of the starts sees: at smooth 17° the deep fast states' isolas).
MAP_SEED_ROUNDS = 2

#: Second parameters of `chute map --vary` (θ is the default).
MAP_PARAMETERS = ("theta", "specularity", "e_w", "Fr", "alpha")


def _map_range(function, name, value, lo_limit, hi_limit):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{function}: {name}: expected (min, max), got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo_limit <= lo < hi <= hi_limit):
        raise ArgumentError(f"{function}: {name}: need {lo_limit:g} <= min < max <= {hi_limit:g}; got {value!r}")
    return lo, hi


def map(case: Case, theta_deg=None, H_over_d_range=None, vary: str | None = None, vary_range=None, starts: int = 3,
        check: int = 0, grid_points=None, jobs: int = 1, progress=False, scheduler=None, *, hd_range=None,
        regions: int = MAP_REGIONS) -> MapResult:
    """Continue the folds of the ṁ*–m_T* curves in θ (or in a base/material parameter) (``chute map``).

    Parameters
    ----------
    case : Case
    theta_deg : (float, float), str "14:18", or float
        With ``vary`` None: the θ range of the map [degrees].  With ``vary``:
        the fixed inclination (default ``flow.theta_deg``).
    H_over_d_range : (float, float), optional
        H/d range; default the case's [sweep] range.
    vary : str, optional
        One of specularity, e_w, Fr [dyn/cm²], alpha: continue in it at fixed θ.
    vary_range : (float, float)
        Its range (needed with ``vary``).
    starts : int
        Number of starting sweeps spread evenly over the range (both ends included when ≥ 2): the folds
        they locate are continued; a fold already on a traced locus is not traced again.
    check : int
        Number of ordinary sweeps across the range whose folds are compared with the map's (check.csv).
    regions : int
        Number of values spread evenly over the range (both ends included when ≥ 2) at which regions.csv
        counts the stable states of each feed interval (the starting and check sweeps count too).  A value is
        carried along the loci from the nearest sweep with no event between (analysis.regime_map.Carrier), or,
        where an event is in the way, swept on the same executor, and the folds that sweep finds on no traced
        locus are continued (up to :data:`MAP_SEED_ROUNDS` rounds).  At each of them every locus's crossing is
        added to map.csv (point = sweep or region).  stable_states is carried to every locus point.
    grid_points, jobs, progress, scheduler
        As for :func:`sweep`.
    """
    H_over_d_range = _renamed("map", "H_over_d_range", H_over_d_range, "hd_range", hd_range)
    import time

    from .analysis import regime_map as rm
    from .parallel import executor

    t0 = time.perf_counter()
    case = checked_arguments("map", case)
    hd = _hd_range("map", H_over_d_range, case)
    n = _grid("map", case, grid_points)
    jobs = _positive_int("map", "jobs", jobs)
    starts = _positive_int("map", "starts", starts, 1, 50)
    check = _positive_int("map", "check", check, 0, 200)
    regions = _positive_int("map", "regions", regions, 0, 400)
    note = _reporter(progress)
    if vary is None or vary == "theta":
        parameter, fixed = "theta", None
        if theta_deg is None:
            raise ArgumentError("map: theta_deg: give the θ range, e.g. (14, 18) or '14:18'")
        if isinstance(theta_deg, str):
            parts = theta_deg.split(":")
            if len(parts) != 2:
                raise ArgumentError(f"map: theta_deg: expected MIN:MAX, e.g. '14:18'; got {theta_deg!r}")
            theta_deg = parts
        q_range = _map_range("map", "theta_deg", theta_deg, 1e-6, 89.999)
        delta = case.base.wall_friction_angle_deg
    else:
        if vary not in MAP_PARAMETERS:
            raise ArgumentError(f"map: vary: expected one of {', '.join(MAP_PARAMETERS)}, got {vary!r}")
        if vary_range is None:
            raise ArgumentError(f"map: vary_range: give the range of {vary}")
        parameter = vary
        limits = {"specularity": (0.0, 1.0), "e_w": (0.0, 1.0), "Fr": (1e-12, 1e12), "alpha": (1e-12, 1e6)}[vary]
        q_range = _map_range("map", "vary_range", vary_range, *limits)
        fixed = float(case.flow.theta_deg if theta_deg is None else theta_deg)
        checked_arguments("map", case, theta_deg=fixed)
        delta = None
    setup = rm.MapSetup(case, parameter, q_range, hd, n, fixed)
    qs = [float(v) for v in np.linspace(q_range[0], q_range[1], starts)] if starts > 1 else [0.5 * sum(q_range)]
    checks = [float(v) for v in np.linspace(q_range[0], q_range[1], check + 2)[1:-1]] if check else []
    region_qs = [float(v) for v in np.linspace(q_range[0], q_range[1], regions)] if regions > 1 else \
        [0.5 * sum(q_range)] * regions
    below = []  # region values at θ ≤ δ: no steady flow, nothing to sweep
    if delta is not None:  # at θ ≤ δ there is no steady flow: nothing to trace
        qs = [q for q in qs if q > delta] or [max(q_range[1], delta + 1e-3)]
        below = [q for q in region_qs if q <= delta]
        region_qs = [q for q in region_qs if q > delta]
    label = (lambda q: f"θ = {q:g}°") if parameter == "theta" else (lambda q: f"{parameter} = {q:g}")

    with executor(jobs, _scheduler("map", scheduler, case)) as ex:
        sweeps = {}
        todo = qs + [q for q in checks if q not in qs]
        note(Step(f"map {case.name}: sweeping {len(todo)} values ({', '.join(label(q) for q in todo)})", 0,
                  len(todo)))
        # The sweeps are all submitted at once; the loci of the first start are submitted as soon as its sweep
        # is in, behind the other sweeps (a worker would otherwise idle while the last sweep runs).
        running = ex.map_unordered(rm.initial_sweep, [(setup, q) for q in todo])

        def sweep_at(q):
            while q not in sweeps:
                i, res = next(running)
                sweeps[todo[i]] = res
                note(Step(f"map {case.name}: sweep at {label(todo[i])} done: {len(res[1])} folds", len(sweeps),
                          len(todo)))
            return sweeps[q]

        loci, skipped = [], []
        conts = {name: setup.continuation(name)[1] for name in ("parameter", "flow_rate", "holdup")}

        def untraced(folds, q):
            out = []
            for st in folds:
                on = next((L.index for L in loci if rm.lies_on(setup, L, st, conts[st.name])), None)
                if on is None:
                    out.append(st)
                else:
                    skipped.append({"kind": st.kind, "at": q, "H_over_d": float(np.exp(st.p)), "on_locus": on})
            return out

        def continue_from(q, rounds=False):
            """Continue the folds of the sweep at q that lie on no traced locus.  With ``rounds``, ``jobs`` at a
            time, folds of different functionals first, the rest checked against the new loci after each round:
            the folds of a sweep that is not a start are mostly on few new loci (an isola's ṁ* maximum and
            minimum at one θ are one locus), and each one continued twice was a locus's cost wasted."""
            pending = untraced(sweeps[q][1], q)
            while pending:
                if rounds:
                    by_name = {}
                    for st in pending:
                        by_name.setdefault(st.name, []).append(st)
                    order = [st for k in range(len(pending)) for group in by_name.values() if k < len(group)
                             for st in [group[k]]]
                    batch, pending = order[:jobs], order[jobs:]
                else:
                    batch, pending = pending, []
                note(Step(f"map {case.name}: continuing {len(batch)} folds from {label(q)}", 0, len(batch)))
                new = []
                for k, (i, L) in enumerate(ex.map_unordered(rm.continue_locus, [(setup, st, 0) for st in batch]),
                                           start=1):
                    new.append((i, L))
                    note(Step(f"map {case.name}: locus of the {batch[i].kind} at {label(q)}: {len(L.points)} "
                              f"points, {len(L.cusps)} cusps", k, len(batch)))
                for i, L in sorted(new, key=lambda t: t[0]):
                    on = next((K.index for K in loci if rm.lies_on(setup, K, L.start, conts[L.start.name])), None)
                    if on is not None:
                        skipped.append({"kind": L.start.kind, "at": q, "H_over_d": float(np.exp(L.start.p)),
                                        "on_locus": on})
                        continue
                    L.index = len(loci)
                    loci.append(L)
                pending = untraced(pending, q)

        for q in qs:
            sweep_at(q)
            continue_from(q)
        for q in todo:
            sweep_at(q)

        # Regions at the --regions values: carried from the nearest swept value along the loci where no event
        # lies between (rm.Carrier); a value that cannot be carried is swept (and its untraced folds continued).
        def carrier():
            return rm.Carrier(setup, loci, {q: sweeps[q][0].stable_branches for q in sweeps}, conts,
                              rm.map_events(loci, q_range), exact_at=region_qs)

        # New loci bring new events, which may stop a value carried before: again until none is left (the
        # last round only sweeps).
        for round_ in range(MAP_SEED_ROUNDS + 1):
            carry = carrier()
            more = [q for q in region_qs if q not in sweeps and carry.branches_at(q, exact=True) is None]
            if not more:
                break
            note(Step(f"map {case.name}: sweeping {len(more)} values the loci cannot carry to "
                      f"({', '.join(label(q) for q in more)})", 0, len(more)))
            for i, res in ex.map_unordered(rm.initial_sweep, [(setup, q) for q in more]):
                sweeps[more[i]] = res
            if round_ < MAP_SEED_ROUNDS:
                for q in more:
                    continue_from(q, rounds=True)
        carry = carrier()

    start_results = {q: sweeps[q][0] for q in sweeps}
    region_list = []
    pname = "" if parameter == "theta" else parameter
    xname = "theta_deg" if parameter == "theta" else "parameter_value"
    for q in sorted(below):
        region_list += rm.region_rows(None, q, pname, np.nan, delta)
    derived_at = []
    for q in sorted(set(start_results) | set(region_qs)):
        th = q if parameter == "theta" else fixed
        base = {"theta_deg": th, "parameter": pname, "parameter_value": np.nan if parameter == "theta" else q}
        if q in start_results:
            region_list += rm.region_rows(start_results[q], th, pname, base["parameter_value"], delta)
        elif carry.branches_at(q, exact=True) is not None:  # (always, after the rounds above)
            region_list += rm.interval_rows(base, [b[:3] for b in carry.branches_at(q, exact=True)])
            derived_at.append(q)
    from .output import map_files as mf

    regions_frame = _frame(region_list, mf.REGION_COLUMNS)
    # every locus's crossing of every swept or region value is a map point (one Newton solve of the fold system)
    swept = sorted(set(start_results) - set(qs))
    rows = []
    for L in loci:
        extra = rm.crossings(setup, L, swept, conts[L.start.name])
        extra += rm.crossings(setup, L, derived_at, conts[L.start.name], point="region")
        rows += rm.locus_rows(setup, L, extra)
    for r in rows:  # stable_states at every point whose value the loci carry a sweep's branches to
        q = r[xname]
        stable = carry.branches_at(q, exact=q in derived_at or q in start_results) if r["point"] != "cusp" else None
        if stable is not None:
            r["stable_states"] = rm.count_carrying(stable, r["mdot_star"])
    shading = _frame(rm.shading_rows(carry, q_range), rm.SHADING_COLUMNS)
    cusp_rows = rm.classify_cusps([r for L in loci for r in rm.cusp_rows(setup, L)])
    check_rows = []
    for q in checks:
        check_rows += rm.check_rows(setup, loci, sweeps[q][1], q, conts)
    summary = [{"locus": L.index, "kind_at_start": L.start.kind, "start": L.start.q,
                "start_H_over_d": float(np.exp(L.start.p)), "points": len(L.points), "cusps": len(L.cusps),
                "end_low": rm.near_singular_point(L, L.ends[0], L.points[0], cusp_rows, parameter),
                "end_high": rm.near_singular_point(L, L.ends[1], L.points[-1], cusp_rows, parameter),
                "seconds": L.seconds} for L in loci]

    return MapResult(case=case, parameter=parameter, q_range=q_range, theta_deg_fixed=fixed, H_over_d_range=hd,
                     grid_points=n, map=_frame(rows, mf.MAP_COLUMNS), cusps=_frame(cusp_rows, mf.CUSP_COLUMNS),
                     regions=regions_frame, check=_frame(check_rows, mf.CHECK_COLUMNS), loci_summary=summary,
                     skipped=skipped, start_values=tuple(qs), sweeps=tuple(sweeps[q][0] for q in sorted(sweeps)),
                     seconds=time.perf_counter() - t0, shading=shading, regions_derived=tuple(derived_at))


