"""``chute study``: a parameter study written as a Parquet dataset (:func:`study`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentTypeError
from ._common import _positive_int, _reporter, _scheduler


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
    from ..studies import load_study, run_study

    if not isinstance(study_file, (str, Path)):
        raise ArgumentTypeError(f"study: study_file: expected a path, got {type(study_file).__name__}")
    jobs = _positive_int("study", "jobs", jobs)
    spec = load_study(study_file)
    counts = run_study(spec, Path(out), jobs=jobs, scheduler=_scheduler("study", scheduler, spec.case),
                       resume=resume, progress=_reporter(progress))
    return StudyResult(folder=Path(out), **counts)
