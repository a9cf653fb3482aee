"""``chute study``: every inclination of every parameter set of a study file, into a Parquet dataset."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer

from ..case import CaseError
from ..errors import ChuteError
from ._app import EXIT_INTERRUPTED, app, err, out
from ._common import _fail, _first_run_hint, _override, _stage, _writing
from .options import SchedulerOpt, jobs_opt, out_opt, resume_opt


@app.command()
def study(
    study_path: Annotated[Path, typer.Argument(help="Study file (TOML): a case, inclinations, and [vary] values or "
                                                    "[[sets]] of parameters (see chutecli/studies.py).",
                                               show_default=False)],
    jobs: jobs_opt("Tasks run in parallel local processes.") = 1,
    scheduler: SchedulerOpt = None,
    resume: resume_opt("Keep the rows already written for the same study.") = False,
    out_dir: out_opt("<study-name>-study") = None,
):
    """Trace every inclination of every parameter set; one row each in a Parquet dataset (rows/).

    Rows are written as they arrive, partitioned by inclination
    (rows/theta_deg=<θ>/set-<k>.parquet; pandas.read_parquet(out/'rows') reads
    them), with study.json beside them; --resume continues an interrupted study.
    """
    from ..studies import load_study, run_study

    try:
        spec = load_study(study_path)
    except CaseError as exc:
        _fail(str(exc))
    if scheduler is not None:
        spec = dataclasses.replace(spec, case=_override(spec.case, "--scheduler", f"parallel.scheduler={scheduler}"))
    from ..case import safe_name

    target = out_dir if out_dir is not None else Path(spec.case.output.directory) / f"{safe_name(study_path.stem)}-study"
    where = f"--out {out_dir}" if out_dir is not None else f"output folder {target}"
    total = len(spec.sets) * len(spec.theta_deg)
    with _writing(target, where) as folder:
        if resume and (target / "rows").exists():
            for part in (target / "rows").rglob("set-*.parquet"):  # the rows a resumed study reuses
                folder.keep(part.parent, names=(part.name,))
        with err.status(f"study {study_path.name}: {len(spec.sets)} parameter sets × {len(spec.theta_deg)} "
                        f"inclinations …{_first_run_hint()}") as st:
            def note(msg):
                st.update(msg)
                _stage(msg)
            try:
                counts = run_study(spec, target, jobs=jobs, resume=resume, progress=note)
            except ChuteError as exc:
                _fail(str(exc))
            except KeyboardInterrupt:
                err.print(f"interrupted: finished rows are kept in {target}/rows; rerun with --resume", highlight=False)
                raise typer.Exit(EXIT_INTERRUPTED)
    out.print(f"study {study_path.name}: {counts['computed']} rows computed, {counts['kept']} kept, of {total}; "
              f"wrote {target}/ (study.json, rows/ — pandas.read_parquet('{target}/rows'))", highlight=False)
