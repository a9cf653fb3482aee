"""chutecli: steady, fully developed frictional–collisional granular chute flow.

The model is that of Johnson, Nott & Jackson, J. Fluid Mech. 210 (1990); see
docs/model.md.  The Python API (one function per ``chute`` command):

- :func:`chutecli.solve` — one steady flow for a case → :class:`Solution`
- :func:`chutecli.find_solutions` — every flow the surface scan finds at one depth
- :func:`chutecli.states` — every state on the traced curves at a depth or a feed (``chute solve --all``)
- :func:`chutecli.sweep` — the curves of each inclination, folds and jumps (``chute sweep``)
- :func:`chutecli.profiles` — solutions at several depths (``chute profiles``)
- :func:`chutecli.compare`, :func:`chutecli.fit` — against measurements (``chute compare``, ``chute fit``)
- :func:`chutecli.transient` — a chute of finite length in time (``chute transient``)
- :func:`chutecli.study` — many parameter sets and inclinations into a Parquet dataset (``chute study``)
- :func:`chutecli.load_case`, :func:`chutecli.default_case`, :func:`chutecli.presets` — cases
- :class:`chutecli.ChuteError` and its subclasses — every error raised on purpose
"""

from ._version import __version__  # noqa: E402,F401

from .api import find_solutions, solve  # noqa: E402
from .case import default_case, load_case, presets  # noqa: E402
from .errors import (ArgumentError, ArgumentTypeError, CaseError, ChuteError, DataError, OutputError,  # noqa: E402
                     SolverError)
from .solution import Solution  # noqa: E402
from .workflows import (CompareResult, FitResult, ProfilesResult, StatesResult, SweepResult,  # noqa: E402
                        StudyResult, TransientResult, compare, fit, profiles, states, study, sweep, transient)

__all__ = ["solve", "find_solutions", "states", "sweep", "profiles", "compare", "fit", "transient", "study",
           "Solution", "StatesResult", "SweepResult", "ProfilesResult", "CompareResult", "FitResult", "TransientResult", "StudyResult",
           "load_case", "default_case", "presets",
           "ChuteError", "CaseError", "DataError", "SolverError", "ArgumentError", "ArgumentTypeError", "OutputError",
           "__version__"]
