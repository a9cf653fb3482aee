"""What a case is: the frozen dataclasses of its sections, the allowed values and the bounds.

The values of paper table 2 are in :mod:`.table2`; the key table that
validates a file into these classes is in :mod:`.validation`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import tomli_w

from chutecli.model.free_surface import FREE_SURFACES
from chutecli.model.parameters import FlowParameters, make_flow_parameters


# ---------------------------------------------------------------------------
# Allowed values and presets.  Validation looks these up at call time, so a
# solver that adds a method only has to extend the tuple.
# ---------------------------------------------------------------------------

#: The free-surface registry itself (name → condition): a condition registered later is valid too.
FREE_SURFACE_CONDITIONS: Mapping[str, Any] = FREE_SURFACES
START_STRATEGIES: tuple[str, ...] = ("loose", "dense")
SOLVER_METHODS: tuple[str, ...] = ("newton", "picard")
TRANSIENT_ENTRIES: tuple[str, ...] = ("dense", "loose")
TRANSIENT_INITIAL: tuple[str, ...] = ("empty", "steady")

# Appended to a preset's name when explicit keys change one of its values; it
# is stripped again when the case is written out, so the file stays loadable.
_MODIFIED = " (modified)"
_CUSTOM_BASE = "custom"
_BUILTIN_SOURCE = "<built-in>"

# Densest packing of equal spheres (FCC/HCP), π/(3√2): no ν0 can exceed it.
_FCC_PACKING = 0.7405

# A range such as "0:90:1e-9" would otherwise try to build a huge tuple.
_MAX_ANGLES = 10_000

#: Limits of the numerical options (README "Limits"): beyond them an answer is no longer an answer
#: (a tolerance that stops Newton before it converges), or the run cannot finish (memory, round-off).
#: 20001 points: 4 s for one Newton solve, residual round-off floor ~5e-11 (≈ N × 2e-15), under the
#: default tolerance with room; the scaled residual of the box scheme stops meaning "converged"
#: above 1e-6 (Newton converges quadratically: every converged default solve is below 1e-10).
GRID_POINTS_RANGE = (3, 20001)
TOLERANCE_RANGE = (1e-13, 1e-6)
MAX_ITERATIONS_RANGE = (1, 10_000)
#: ε of the smoothed kink is relative to the collisional pressure; 0.1 already rounds it visibly.
LOCK_SMOOTHING_RANGE = (0.0, 0.1)
#: Depths: H/d above 1e4 (10 m of 1 mm beads) overflows the surface scan's exponentials.
H_OVER_D_RANGE = (0.0, 1e4)
#: A case name is a label that also names the default output folder ./chute-out/<name>/.
NAME_MAX_LENGTH = 100
#: Case files above this size are refused before they are read (a case is a few hundred bytes).
MAX_CASE_FILE_BYTES = 1 << 20


# ---------------------------------------------------------------------------
# The resolved case.
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    """The granular material (paper table 2; docs/model.md §2).

    Attributes
    ----------
    diameter_cm : float
        Particle diameter d [cm].
    particle_density_g_cm3 : float
        Particle (solid) density ρp [g/cm³].
    internal_friction_angle_deg : float
        Internal angle of friction φ [deg].
    restitution : float
        Particle–particle coefficient of restitution e_p [-].
    anisotropy : float
        Anisotropy constant α in f2 [-].
    close_packing : float
        Random close packing ν0 [-].
    friction_onset : float
        Solids fraction ν_min at which friction starts, (2.18) [-].
    friction_coefficient_dyn_cm2 : float
        Fr of (2.18) [dyn/cm² = g/(cm·s²)].
    friction_exponent_n, friction_exponent_p : float
        Exponents n and p of (2.18) [-].
    gravity_cm_s2 : float
        Gravitational acceleration g [cm/s²].
    preset : str or None
        Name of the preset the values came from, with " (modified)" appended
        when explicit keys changed any of them; None when no preset was used.
    """

    diameter_cm: float
    particle_density_g_cm3: float
    internal_friction_angle_deg: float
    restitution: float
    anisotropy: float
    close_packing: float
    friction_onset: float
    friction_coefficient_dyn_cm2: float
    friction_exponent_n: float
    friction_exponent_p: float
    gravity_cm_s2: float
    preset: str | None = None


@dataclass(frozen=True)
class Base:
    """The chute base (paper table 2; docs/model.md §2).

    Attributes
    ----------
    name : str
        Preset name, the preset name with " (modified)" when explicit keys
        changed it, or "custom".
    wall_friction_angle_deg : float
        Wall angle of friction δ [deg].
    wall_restitution : float
        Particle–wall coefficient of restitution e_w [-].
    specularity : float
        Specularity coefficient φ′ [-].
    """

    name: str
    wall_friction_angle_deg: float
    wall_restitution: float
    specularity: float


@dataclass(frozen=True)
class ModelOptions:
    """Which variant of the equations to solve (docs/model.md §3–§4).

    Attributes
    ----------
    kinetic_pressure : bool
        Full f1 (True) or the paper's "p_k = 0" variant (False).
    f4 : bool
        Keep the ∇ν-driven energy flux f4 (the paper drops it).
    free_surface : str
        Condition at Y = 1, one of :data:`FREE_SURFACE_CONDITIONS`.
    matching_volume_fraction : float
        ν⁰ at the matching height, with ``free_surface = "asymptotic"``.
    """

    kinetic_pressure: bool = True
    f4: bool = False
    free_surface: str = "force-balance"
    matching_volume_fraction: float = 0.001


@dataclass(frozen=True)
class Flow:
    """The flow to compute.

    Attributes
    ----------
    theta_deg : float
        Chute inclination θ [deg], in (0, 90).
    H_over_d : float
        Layer depth A = H/d [-], > 0.
    """

    theta_deg: float
    H_over_d: float


@dataclass(frozen=True)
class Numerics:
    """Discretisation and solver settings.

    Attributes
    ----------
    grid_points : int
        Number of grid points across the layer (≥ 3).
    tolerance : float
        Newton stopping tolerance on the scaled residual [-].
    max_iterations : int
        Newton iteration limit.
    lock_smoothing : float
        Width of the smoothed max(0, ·) in the locking rule [-]; 0 is sharp.
    start : str
        Initial-guess strategy, one of :data:`START_STRATEGIES`.
    method : str
        Solver, one of :data:`SOLVER_METHODS`.
    richardson : bool
        A solve (Newton) also converges on 2n − 1 and 4n − 3 points and
        reports m_T*, ṁ*, u*_slip extrapolated from the two (Richardson,
        second order); profiles are those of the 4n − 3 grid.  False: every
        number is the n-point grid's own.  A sweep (true) extrapolates its
        curve points, folds and jumps from the trace grid and the grid with
        every cell halved (:mod:`chutecli.analysis.sweep_accuracy`).
    """

    grid_points: int = 161
    tolerance: float = 1e-10
    max_iterations: int = 60
    lock_smoothing: float = 0.0
    start: str = "loose"
    method: str = "newton"
    richardson: bool = True


@dataclass(frozen=True)
class Output:
    """Where results go.

    Attributes
    ----------
    directory : str
        Output directory, as given (relative paths are relative to the
        working directory of the run, not to the case file).
    plot : bool
        Whether to draw figures.
    """

    directory: str = "chute-out"
    plot: bool = True


@dataclass(frozen=True)
class Sweep:
    """A family of solutions: inclinations, each traced over a range of depth.

    Attributes
    ----------
    theta_deg : tuple of float
        Inclinations θ [deg], each in (0, 90); empty for no sweep.
    H_over_d_min, H_over_d_max : float
        Range of A = H/d [-] traced at each inclination.
    """

    theta_deg: tuple[float, ...] = ()
    H_over_d_min: float = 1.0
    H_over_d_max: float = 60.0


@dataclass(frozen=True)
class Parallel:
    """Where parallel work runs.

    Attributes
    ----------
    scheduler : str
        Address of a dask.distributed scheduler (``"tcp://host:8786"``) for
        ``sweep``, ``compare`` and ``fit``; empty: local processes (``--jobs``).
        ``--scheduler`` and ``$CHUTECLI_SCHEDULER`` are the other ways to give it.
    """

    scheduler: str = ""


@dataclass(frozen=True)
class Transient:
    """A transient run along a chute (``chute transient``).

    Lengths are in particle diameters d and times in (d/g)^½, or in metres
    and seconds with the ``_m``/``_s`` spellings, converted with the case's d
    and g when the run is set up (give one spelling of each).  None: the
    command's default.

    Attributes
    ----------
    length, length_m : float or None
        Chute length [d] or [m].
    duration, duration_s : float or None
        Simulated time [(d/g)^½] or [s].
    output_interval, output_interval_s : float or None
        Time between snapshots in xt.csv [(d/g)^½] or [s].
    feed : str or None
        Feed steps ``"TIME:FEED, ..."``: ṁ* from each time [(d/g)^½] on.
    entry : str
        One of :data:`TRANSIENT_ENTRIES`.
    initial : str
        One of :data:`TRANSIENT_INITIAL`.
    cells : int
        Finite-volume cells along the chute.
    """

    length: float | None = None
    length_m: float | None = None
    duration: float | None = None
    duration_s: float | None = None
    output_interval: float | None = None
    output_interval_s: float | None = None
    feed: str | None = None
    entry: str = "dense"
    initial: str = "empty"
    cells: int = 1000


@dataclass(frozen=True)
class Case:
    """A fully resolved and validated chute problem.

    Attributes
    ----------
    name : str
        Case name (default: the file stem).
    source : str
        Path of the file as given, or "<built-in>"; used in error messages.
    description : str
        Free text.
    material, base, model, flow, numerics, output, sweep, transient
        The sections of the case file.
    """

    name: str
    source: str
    description: str
    material: Material
    base: Base
    model: ModelOptions
    flow: Flow
    numerics: Numerics
    output: Output
    sweep: Sweep
    transient: Transient = field(default_factory=Transient)
    parallel: Parallel = field(default_factory=Parallel)

    def flow_parameters(
        self, theta_deg: float | None = None, H_over_d: float | None = None
    ) -> FlowParameters:
        """Dimensionless groups (3.9)–(3.10) of this case.

        Parameters
        ----------
        theta_deg : float, optional
            Inclination θ [deg] to use instead of ``flow.theta_deg``.
        H_over_d : float, optional
            Depth A = H/d [-] to use instead of ``flow.H_over_d``.

        Returns
        -------
        FlowParameters
            With ``kinetic_pressure`` and ``include_f4`` taken from ``model``.

        Raises
        ------
        CaseError
            If an override is out of range (see :meth:`with_flow`).
        """
        case = self.with_flow(theta_deg, H_over_d)
        m, b = case.material, case.base
        return make_flow_parameters(
            H_over_d=case.flow.H_over_d,
            theta_deg=case.flow.theta_deg,
            e_p=m.restitution,
            e_w=b.wall_restitution,
            specularity=b.specularity,
            alpha=m.anisotropy,
            nu0=m.close_packing,
            nu_min=m.friction_onset,
            fr_dyn_cm2=m.friction_coefficient_dyn_cm2,
            n=m.friction_exponent_n,
            p=m.friction_exponent_p,
            phi_deg=m.internal_friction_angle_deg,
            delta_deg=b.wall_friction_angle_deg,
            rho_p_g_cm3=m.particle_density_g_cm3,
            d_cm=m.diameter_cm,
            g_cm_s2=m.gravity_cm_s2,
            kinetic_pressure=case.model.kinetic_pressure,
            include_f4=case.model.f4,
            free_surface=case.model.free_surface,
            matching_volume_fraction=case.model.matching_volume_fraction,
        )

    def with_flow(
        self, theta_deg: float | None = None, H_over_d: float | None = None,
        names: tuple[str, str] = ("--theta", "--hd"),
    ) -> "Case":
        """A copy with another inclination and/or depth, validated as in a file.

        Parameters
        ----------
        theta_deg : float, optional
            Inclination θ [deg], in (0, 90).
        H_over_d : float, optional
            Depth A = H/d [-], > 0.

        Raises
        ------
        CaseError
            Messages name ``names``: by default the command-line options
            ``--theta`` and ``--hd``, since that is where these values usually
            come from; the Python API names its arguments.
        """
        from .validation import _SECTIONS, _validated

        keys = _SECTIONS["flow"].keys
        flow = self.flow
        if theta_deg is not None:
            flow = dataclasses.replace(
                flow, theta_deg=_validated(keys["theta_deg"], theta_deg, names[0])
            )
        if H_over_d is not None:
            flow = dataclasses.replace(
                flow, H_over_d=_validated(keys["H_over_d"], H_over_d, names[1])
            )
        return self if flow is self.flow else dataclasses.replace(self, flow=flow)

    def replace(self, **assignments: Any) -> "Case":
        """A copy with some keys changed, validated exactly as ``--set`` is.

        Keys are ``"section.key"`` (pass them with ``**{...}``) or the
        top-level ``name``/``description``; values are Python values::

            case.replace(**{"base.specularity": 0.3, "model.f4": True})

        Raises
        ------
        CaseError
            ``"replace base.specularity: must be in [0, 1], got 2"``.
        """
        from chutecli.errors import ArgumentTypeError

        from .validation import apply_overrides

        texts = []
        for key, value in assignments.items():
            try:
                literal = tomli_w.dumps({"v": value}).partition("=")[2].strip()
            except (TypeError, ValueError):
                raise ArgumentTypeError(f"replace {key}: a value a case file could hold is needed, got "
                                        f"{type(value).__name__}") from None
            texts.append(f"{key}={literal}")
        return apply_overrides(self, texts, source="replace")

    def to_dict(self) -> dict[str, Any]:
        """The resolved case in the TOML schema (CGS keys), ready for TOML/JSON.

        Presets are recorded by name (without " (modified)") next to every
        resolved value, so loading the result gives this case back.
        """
        from .validation import _SECTIONS

        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for section, spec in _SECTIONS.items():
            obj = getattr(self, section)
            table: dict[str, Any] = {}
            if spec.presets is not None:
                label = getattr(obj, spec.label_field)
                if label is not None and label != spec.no_preset_label:
                    table["preset"] = label.removesuffix(_MODIFIED)
            for key, kspec in spec.keys.items():
                value = getattr(obj, key)
                if value is None:  # an optional key left to the command's default: TOML has no null
                    continue
                table[key] = list(value) if kspec.kind == "angles" else value
            out[section] = table
        return out
