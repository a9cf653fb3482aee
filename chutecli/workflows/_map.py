"""``chute map``: the regime map by continuation of folds (:func:`map`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..api import checked_arguments
from ..case import Case
from ..errors import ArgumentError, ArgumentTypeError
from ._common import Step, _FormerNames, _frame, _grid, _hd_range, _positive_int, _renamed, _reporter, _scheduler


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
        from ..output.map_files import write_map

        write_map(self, Path(folder), plot=plot)
        return Path(folder)

    def plot(self):
        """The (parameter, ṁ*) and (parameter, H/d) planes with the fold loci: a new figure."""
        from ..output.figures import map_figure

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

    from ..analysis import regime_map as rm
    from ..parallel import executor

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
        tracks = {}  # the fixed-depth tracks, shared by every round's Carrier

        def carrier():
            c = rm.Carrier(setup, loci, {q: sweeps[q][0].stable_branches for q in sweeps}, conts,
                           rm.map_events(loci, q_range), exact_at=region_qs, tracks=tracks)
            if jobs > 1:  # the fixed-depth tracks on the workers, all at once (else one by one, as wanted)
                missing = c.missing_tracks()
                for i, res in ex.map_unordered(rm.boundary_track, [args for _, args in missing]):
                    tracks[missing[i][0]] = res
            return c

        # New loci bring new events, which may stop a value carried before: again until none is left (the
        # last round only sweeps).
        carry = None
        for round_ in range(MAP_SEED_ROUNDS + 1):
            carry = carrier()
            more = [q for q in region_qs if q not in sweeps and carry.branches_at(q, exact=True) is None]
            if not more:
                break  # nothing new since this Carrier was made: it is the final one (what it carried is kept)
            carry = None
            note(Step(f"map {case.name}: sweeping {len(more)} values the loci cannot carry to "
                      f"({', '.join(label(q) for q in more)})", 0, len(more)))
            for i, res in ex.map_unordered(rm.initial_sweep, [(setup, q) for q in more]):
                sweeps[more[i]] = res
            if round_ < MAP_SEED_ROUNDS:
                for q in more:
                    continue_from(q, rounds=True)
        if carry is None:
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
    from ..output import map_files as mf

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
