"""Parameter studies: many traced inclinations, one row each, in a Parquet dataset (``chute study``).

A study file (TOML) names a case, the inclinations and the parameter values::

    case = "cases/jnj1990-smooth.toml"      # relative to the study file
    theta_deg = [16, 17]                    # or "15:18:0.5"
    hd_range = [1, 30]                      # optional: the case's [sweep] range
    grid_points = 41                        # optional: the case's numerics.grid_points

    [vary]                                  # every combination of these values (a product)
    "base.specularity" = [0.2, 0.3, 0.4]
    "base.wall_restitution" = [0.8, 0.9]

or, instead of ``[vary]``, an explicit list of parameter sets::

    [[sets]]
    "base.specularity" = 0.25
    [[sets]]
    "base.specularity" = 0.35

Each (parameter set, inclination) is one task (local processes or a dask
cluster, :func:`chutecli.parallel.executor`) and one row of the dataset,
written as it arrives to ``<out>/rows/theta_deg=<θ>/set-<k>.parquet``
(partitioned by inclination; ``pandas.read_parquet(out / "rows")`` reads them
all).  A row holds the set's values, the traced curves as lists (``m_T_star``,
``mdot_star``, ``H_over_d``, ``stable``), and the folds, jumps and hysteresis
intervals (as JSON text).  A rerun with ``resume`` skips the rows already
written for the same study.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import numbers
from dataclasses import dataclass
from pathlib import Path

from .case import Case, load_case, parse_theta_values, read_small_file
from .errors import ArgumentError, CaseError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

#: At most this many (parameter set, inclination) tasks in one study.
MAX_TASKS = 100_000


@dataclass(frozen=True)
class Study:
    """A validated study: the base case, the inclinations and the parameter sets (``{"section.key": value}``)."""

    source: str
    case: Case
    theta_deg: tuple
    H_over_d_range: tuple
    grid_points: int
    sets: tuple

    def fingerprint(self) -> str:
        """What the rows depend on (not where they are computed)."""
        d = self.case.to_dict()
        for section in ("output", "sweep", "flow", "name", "description", "parallel"):
            d.pop(section, None)
        # "rows": 2 since the rows follow numerics.richardson (extrapolated by default): rows of a folder written
        # before, the trace grid's own values, are not mixed with them on --resume; 3 since rows failing the order
        # check are Romberg-extrapolated on a third grid (folds and jumps gain grids)
        key = json.dumps({"case": d, "hd": list(self.H_over_d_range), "n": self.grid_points, "rows": 3},
                         sort_keys=True, default=str)
        return hashlib.sha256(key.encode()).hexdigest()[:16]


def load_study(path) -> Study:
    """Read and validate a study file; every problem is one ``CaseError`` line naming the file and key."""
    path = Path(path)
    source = str(path)
    data = read_small_file(path, 1 << 20, lambda why: CaseError(f"{source}: {why}"), "a study file")
    try:
        raw = tomllib.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise CaseError(f"{source}: not valid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise CaseError(f"{source}: not valid TOML for a study: nested too deeply") from None
    known = {"case", "theta_deg", "hd_range", "grid_points", "vary", "sets"}
    for key in raw:
        if key not in known:
            raise CaseError(f"{source}: {key}: unknown key (valid: {', '.join(sorted(known))})")
    if not isinstance(raw.get("case"), str):
        raise CaseError(f"{source}: case: expected the path of a case file (a string)")
    case = load_case(path.parent / raw["case"])
    theta = raw.get("theta_deg")
    try:
        thetas = parse_theta_values(theta) if isinstance(theta, str) else tuple(float(t) for t in theta) \
            if isinstance(theta, list) else (float(theta),) if isinstance(theta, numbers.Real) \
            and not isinstance(theta, bool) else None
    except (ValueError, TypeError) as exc:
        raise CaseError(f"{source}: theta_deg: {exc}") from None
    if not thetas:
        raise CaseError(f"{source}: theta_deg: expected a list of inclinations, a range '15:18:0.5' or a number")
    for th in thetas:
        case.with_flow(theta_deg=th, names=(f"{source}: theta_deg", ""))
    hd = raw.get("hd_range", [case.sweep.H_over_d_min, case.sweep.H_over_d_max])
    try:
        lo, hi = (float(v) for v in hd)
    except (TypeError, ValueError):
        raise CaseError(f"{source}: hd_range: expected [min, max]") from None
    case.with_flow(H_over_d=hi, names=("", f"{source}: hd_range"))
    if not 0 < lo < hi:
        raise CaseError(f"{source}: hd_range: need 0 < min < max, got [{lo:g}, {hi:g}]")
    n = raw.get("grid_points", case.numerics.grid_points)
    try:
        case = case.replace(**{"numerics.grid_points": n})
    except CaseError as exc:
        raise CaseError(f"{source}: grid_points: {str(exc).split(': ', 2)[-1]}") from None
    if ("vary" in raw) == ("sets" in raw):
        raise CaseError(f"{source}: give either [vary] (a product of values) or [[sets]] (a list), not "
                        f"{'both' if 'vary' in raw else 'neither'}")
    if "vary" in raw:
        vary = raw["vary"]
        if not isinstance(vary, dict) or not vary or not all(isinstance(v, list) and v for v in vary.values()):
            raise CaseError(f"{source}: vary: expected a table of 'section.key' = [values]")
        keys = list(vary)
        sets = [dict(zip(keys, combo)) for combo in itertools.product(*(vary[k] for k in keys))]
    else:
        sets = raw["sets"]
        if not isinstance(sets, list) or not sets or not all(isinstance(s, dict) for s in sets):
            raise CaseError(f"{source}: sets: expected a list of tables [[sets]]")
    if len(sets) * len(thetas) > MAX_TASKS:
        raise CaseError(f"{source}: {len(sets)} parameter sets × {len(thetas)} inclinations is more than "
                        f"{MAX_TASKS} tasks")
    for k, s in enumerate(sets):
        try:
            case.replace(**s)
        except CaseError as exc:
            raise CaseError(f"{source}: set {k}: {str(exc).removeprefix('replace ')}") from None
    return Study(source, case, tuple(thetas), (lo, hi), int(n), tuple(sets))


def _task(case, set_values, theta_deg, H_over_d_range, grid_points):
    """One row: trace one inclination of one parameter set (a pure function, for workers)."""
    from .analysis.curves import curve_at

    case = case.replace(**set_values)
    res = curve_at(case, theta_deg, H_over_d_range, grid_points, richardson=case.numerics.richardson)
    row = {"theta_deg": float(theta_deg), "traced": res is not None}
    if res is None:
        return {**row, "n_curves": 0, "n_branches": 0, "n_stable_branches": 0, "n_jumps": 0, "m_T_star": [],
                "mdot_star": [], "H_over_d": [], "stable": [], "curve": [], "folds": "[]", "jumps": "[]",
                "hysteresis": "[]"}
    from .output.files import to_json

    pts = res.points
    return {**row, "n_curves": len(res.curves), "n_branches": len(res.branches),
            "n_stable_branches": sum(bool(b["stable"]) for b in res.branches), "n_jumps": len(res.jumps),
            "m_T_star": [float(p["m_T_star"]) for p in pts], "mdot_star": [float(p["mdot_star"]) for p in pts],
            "H_over_d": [float(p["H_over_d"]) for p in pts], "stable": [bool(p["stable"]) for p in pts],
            "curve": [int(p["curve"]) for p in pts], "folds": to_json(res.events).strip(),
            "jumps": to_json(res.jumps).strip(),
            "hysteresis": json.dumps([list(v) for v in res.intervals])}


def _part(out: Path, theta_deg: float, k: int) -> Path:
    return out / "rows" / f"theta_deg={repr(float(theta_deg)).removesuffix('.0')}" / f"set-{k:06d}.parquet"


def run_study(study: Study, out, jobs: int = 1, scheduler=None, resume: bool = False, progress=None) -> dict:
    """Compute every (set, θ) row not yet written and write each as it arrives; returns counts.

    ``progress(message)`` is called after each row.  The rows are Parquet files
    (pyarrow); ``study.json`` beside them records the study.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .output.files import staged_directory, to_json, write_atomic
    from .parallel import executor, scheduler_address

    out = Path(out)
    fp = study.fingerprint()
    meta = out / "study.json"
    if resume and meta.exists():
        try:
            if json.loads(meta.read_text(encoding="utf-8")).get("fingerprint") != fp:
                raise ArgumentError(f"resume: {out} holds another study (other case, range or grid); use another "
                                    f"output folder")
        except ValueError:
            raise ArgumentError(f"resume: {meta} is not a study record") from None
    todo, kept = [], 0
    for k, values in enumerate(study.sets):
        for th in study.theta_deg:
            if resume and _part(out, th, k).exists():
                kept += 1
            else:
                todo.append((k, values, th))
    with staged_directory(out) as stage:
        write_atomic(stage / "study.json", to_json({
            "fingerprint": fp, "source": study.source, "theta_deg": list(study.theta_deg),
            "hd_range": list(study.H_over_d_range), "grid_points": study.grid_points,
            "sets": [dict(s) for s in study.sets], "case_parameters": study.case.to_dict(),
            "rows": "rows/theta_deg=<θ>/set-<k>.parquet: one row per (parameter set k, inclination); "
                    "pandas.read_parquet(folder / 'rows')"}))
    keys = sorted({key for s in study.sets for key in s})
    done = 0
    with executor(jobs, scheduler_address(scheduler, study.case)) as ex:
        args = [(study.case, values, th, study.H_over_d_range, study.grid_points) for _, values, th in todo]
        for i, row in ex.map_unordered(_task, args):
            k, values, th = todo[i]
            record = {"set": k, **{key: values.get(key) for key in keys}, **row}
            record.pop("theta_deg")  # the partition key is in the folder name
            table = pa.Table.from_pylist([record])
            part = _part(out, th, k)
            with staged_directory(part.parent) as stage:
                pq.write_table(table, stage / part.name)
            done += 1
            if progress:
                progress(f"study: θ = {th:g}°, set {k} done ({done} of {len(todo)})")
    return {"computed": done, "kept": kept, "total": len(study.sets) * len(study.theta_deg)}
