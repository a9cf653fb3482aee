"""``chute sweep``: hold-up/flow-rate curves, folds and jumps at each inclination (:func:`sweep`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..api import checked_arguments
from ..case import Case
from ..errors import ArgumentError, ArgumentTypeError, SolverError
from ._common import Step, _FormerNames, _frame, _grid, _hd_range, _positive_int, _renamed, _reporter, _scheduler, _thetas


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
        from ..output.sweep_files import CURVE_COLUMNS, curves_rows

        return _frame(curves_rows(self.inclinations), CURVE_COLUMNS)

    @property
    def jumps(self):
        """jumps.csv: one row per forced jump between branches."""
        from ..output.sweep_files import JUMP_COLUMNS, jumps_rows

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
        from ..output.sweep_files import fingerprint, write_combined, write_inclination

        folder = Path(folder)
        for r in self.inclinations if inclinations else ():
            write_inclination(r, folder, fingerprint(self.case, r.theta_deg, self.H_over_d_range, self.grid_points,
                                                     self.overshoot))
        write_combined(self.case, list(self.inclinations), folder, self.H_over_d_range, self.grid_points, plot=plot)
        return folder

    def plot(self, ax=None):
        """ṁ* against m_T* for every inclination: a new figure (the paper's axes beside a log–log view),
        or, given ``ax``, the curves drawn on it.  Returns the figure or the axes."""
        from ..output.figures import _draw_curves, curves_figure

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
    from ..output.figures import compare_curves_figure, save_figure
    from ..output.files import staged_directory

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
    from ..output.sweep_files import fingerprint, load_inclination, write_inclination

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
    from ..api import no_steady_state_hint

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

    from ..analysis.inclination import sweep_inclination

    if not todo:
        return
    if scheduler is None and (jobs == 1 or len(todo) == 1):
        for k, (th, fp) in enumerate(todo, start=1):
            note(Step(f"sweep {case.name}: tracing θ = {th:g}° ({k} of {len(todo)})", k - 1, len(todo)))
            finished(sweep_inclination(case, th, H_over_d_range, n, overshoot, progress=note,
                                       richardson=case.numerics.richardson), fp)
            note(Step(f"sweep {case.name}: θ = {th:g}° done ({k} of {len(todo)})", k, len(todo)))
        return
    from ..parallel import executor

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
