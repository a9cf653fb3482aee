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

Each command's function and result live in a module of their own (``_sweep``, ``_profiles``,
``_steady`` for ``solve``, ``_compare``, ``_fit``, ``_transient``, ``_study``, ``_map``; what they share
in ``_common``); import them from here, the package is the API.
"""

from ._sweep import SweepResult, free_surface_comparison_folder, write_free_surface_comparison, sweep  # noqa: F401  (for the command line)
from ._profiles import MAX_PROFILE_DEPTHS, ProfilesResult, profiles  # noqa: F401  (for the command line)
from ._steady import SteadyResult, steady, StatesResult, states
from ._compare import CompareResult, compare
from ._fit import FitResult, fit
from ._transient import TransientResult, TRANSIENT_LIMITS, transient  # noqa: F401  (for the command line)
from ._study import StudyResult, study
from ._map import MapResult, MAP_REGIONS, MAP_PARAMETERS, map, MAP_SEED_ROUNDS  # noqa: F401  (for the command line)
from ._common import Step

__all__ = ["steady", "SteadyResult", "sweep", "profiles", "states", "compare", "fit", "transient", "SweepResult", "ProfilesResult",
           "StatesResult", "CompareResult", "FitResult", "TransientResult", "study", "StudyResult", "Step", "map",
           "MapResult"]
