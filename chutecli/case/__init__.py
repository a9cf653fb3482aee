"""Case files: one chute problem described in TOML, validated into frozen dataclasses.

A case names the material (paper table 2, docs/model.md §2), the base, the model
variant, the flow (θ and H/d), the numerics, the output and an optional sweep.
Dimensional inputs are CGS, as in the paper; the unit is part of every key name
(``diameter_cm``), and a few keys accept an SI spelling (``diameter_mm``) that is
converted on reading.

Validation is driven by the table :data:`~chutecli.case.validation._SECTIONS`: each key is one
:class:`~chutecli.case.validation._Key` line (type, default, check). Every violation raises
:class:`CaseError` with a one-line message ``"<source>: <section.key>: <why>"``
so that a user can go straight to the offending line.

The package: :mod:`.schema` (the dataclasses, the allowed values and the bounds),
:mod:`.table2` (paper table 2, the only place its values are written),
:mod:`.validation` (the key table, the checks, building and overriding a case) and
:mod:`.io` (reading a case file, the built-in case, writing TOML).  Every name is
imported from here (``from chutecli.case import load_case``).

Reference: P. C. Johnson, P. Nott & R. Jackson, J. Fluid Mech. 210 (1990) 501–535.
"""

from __future__ import annotations

from chutecli.errors import CaseError

from .schema import (FREE_SURFACE_CONDITIONS, GRID_POINTS_RANGE, H_OVER_D_RANGE,  # noqa: F401
                     LOCK_SMOOTHING_RANGE, MAX_CASE_FILE_BYTES, MAX_ITERATIONS_RANGE, NAME_MAX_LENGTH, SOLVER_METHODS,
                     START_STRATEGIES, TOLERANCE_RANGE, TRANSIENT_ENTRIES, TRANSIENT_INITIAL, Base, Case, Flow,
                     Material, ModelOptions, Numerics, Output, Parallel, Sweep, Transient)
from .validation import (_SECTIONS, _TOP_LEVEL, FREE_SURFACE_NEEDS, apply_overrides, parse_feed_steps,  # noqa: F401
                         parse_theta_values, safe_name, validate_case, with_free_surface)
from .table2 import BASE_PRESETS, MATERIAL_PRESETS, PRESET_SOURCE, presets  # noqa: F401
from .io import default_case, dump_case_toml, load_case, read_small_file  # noqa: F401

__all__ = [
    "BASE_PRESETS",
    "Base",
    "Case",
    "CaseError",
    "FREE_SURFACE_CONDITIONS",
    "FREE_SURFACE_NEEDS",
    "Flow",
    "MATERIAL_PRESETS",
    "Material",
    "ModelOptions",
    "Numerics",
    "Output",
    "SOLVER_METHODS",
    "START_STRATEGIES",
    "Sweep",
    "TRANSIENT_ENTRIES",
    "TRANSIENT_INITIAL",
    "Transient",
    "apply_overrides",
    "default_case",
    "dump_case_toml",
    "load_case",
    "parse_feed_steps",
    "parse_theta_values",
    "presets",
    "validate_case",
    "with_free_surface",
]
