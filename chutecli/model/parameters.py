"""The dimensionless groups of the chute problem (paper (3.9)–(3.10))."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FlowParameters:
    """Everything the dimensionless equations of docs/model.md §4 depend on.

    Attributes
    ----------
    A : float
        H/d, layer depth in particle diameters [dimensionless].
    theta : float
        Inclination θ of the chute [rad].
    eta : float
        η = (1 + e_p)/2, e_p the particle–particle restitution [dimensionless].
    C : float
        1 − e_w², e_w the particle–wall restitution [dimensionless].
    D : float
        φ′, the specularity coefficient [dimensionless].
    alpha : float
        α, anisotropy constant in f2 [dimensionless].
    nu0, nu_min : float
        Random close packing and onset of friction in (2.18) [dimensionless].
    fr_star : float
        Fr/(ρp g d cosθ), the dimensionless friction coefficient of (2.18).
    n, p : float
        Exponents of (2.18).
    sin_phi : float
        sin φ, φ the internal angle of friction.
    tan_delta : float
        tan δ, δ the wall angle of friction.
    kinetic_pressure : bool
        Full theory (True) or the "p_k = 0" variant of f1 (False).
    include_f4 : bool
        Keep the ∇ν-driven energy flux f4 (the paper's default is False).
    free_surface : str
        Condition at Y = 1: a name in :data:`chutecli.model.free_surface.FREE_SURFACES`
        (:mod:`chutecli.model.free_surface`).
    matching_volume_fraction : float
        ν⁰, the volume fraction at the matching height of the asymptotic
        free surface [dimensionless].

    The single-letter fields are the paper's symbols, read as such by the
    formulas of :mod:`chutecli.model` and by the compiled kernels (whose
    :class:`~chutecli.numerics.compiled.physics.Params` copies them by name);
    each has a read-only long name for other readers: :attr:`H_over_d` (A),
    :attr:`wall_inelasticity` (C), :attr:`specularity` (D),
    :attr:`friction_exponent_n`, :attr:`friction_exponent_p` (n, p),
    :attr:`tan_theta` (B).
    """

    A: float
    theta: float
    eta: float
    C: float
    D: float
    alpha: float
    nu0: float
    nu_min: float
    fr_star: float
    n: float
    p: float
    sin_phi: float
    tan_delta: float
    kinetic_pressure: bool = True
    include_f4: bool = False
    free_surface: str = "force-balance"
    matching_volume_fraction: float = 0.001

    @property
    def B(self) -> float:
        """tan θ [dimensionless]."""
        return math.tan(self.theta)

    @property
    def H_over_d(self):
        """A = H/d, the layer depth in particle diameters (3.9) [dimensionless]; the field :attr:`A`."""
        return self.A

    @property
    def wall_inelasticity(self) -> float:
        """C = 1 − e_w², e_w the particle–wall restitution [dimensionless]; the field :attr:`C`."""
        return self.C

    @property
    def specularity(self) -> float:
        """D = φ′, the specularity coefficient of the slip law (3.13) [dimensionless]; the field :attr:`D`."""
        return self.D

    @property
    def friction_exponent_n(self) -> float:
        """n, the exponent of (ν0 − ν) in N_f (2.18) [dimensionless]; the field :attr:`n`."""
        return self.n

    @property
    def friction_exponent_p(self) -> float:
        """p, the exponent of (ν − ν_min) in N_f (2.18) [dimensionless]; the field :attr:`p`."""
        return self.p

    @property
    def tan_theta(self) -> float:
        """B = tan θ [dimensionless]; the property :attr:`B`."""
        return self.B

    @property
    def sin_theta(self) -> float:
        return math.sin(self.theta)

    @property
    def cos_theta(self) -> float:
        return math.cos(self.theta)

    @property
    def friction_ratio(self) -> float:
        """sin φ / tan θ: the frictional shear a unit of N_f* can carry, over B."""
        return self.sin_phi / self.B

    def with_depth(self, A: float) -> "FlowParameters":
        """The same material and inclination at another depth H/d."""
        return self.at_depth(float(A))

    def at_depth(self, A) -> "FlowParameters":
        """Like :meth:`with_depth` but A is kept as given (complex step, array of depths).

        A field-for-field copy: ``dataclasses.replace`` costs ~25 µs, which
        is a third of a compiled residual evaluation in the continuation loop.
        It skips ``__init__``: keep this class free of ``__post_init__``,
        ``cached_property`` and ``slots`` (or make this ``replace`` again).
        """
        new = object.__new__(FlowParameters)
        new.__dict__.update(self.__dict__)
        new.__dict__["A"] = A
        return new


def make_flow_parameters(
    *,
    H_over_d: float,
    theta_deg: float,
    e_p: float,
    e_w: float,
    specularity: float,
    alpha: float,
    nu0: float,
    nu_min: float,
    fr_dyn_cm2: float,
    n: float,
    p: float,
    phi_deg: float,
    delta_deg: float,
    rho_p_g_cm3: float,
    d_cm: float,
    g_cm_s2: float,
    kinetic_pressure: bool = True,
    include_f4: bool = False,
    free_surface: str = "force-balance",
    matching_volume_fraction: float = 0.001,
) -> FlowParameters:
    """Form the dimensionless groups (3.9)–(3.10) from dimensional CGS inputs.

    ``fr_dyn_cm2`` is Fr of (2.18) in g/(cm·s²); it is scaled by the weight
    of one particle diameter of solid per unit area, ρp g d cosθ.
    """
    theta = math.radians(theta_deg)
    return FlowParameters(
        A=float(H_over_d),
        theta=theta,
        eta=0.5 * (1.0 + e_p),
        C=1.0 - e_w * e_w,
        D=float(specularity),
        alpha=float(alpha),
        nu0=float(nu0),
        nu_min=float(nu_min),
        fr_star=fr_dyn_cm2 / (rho_p_g_cm3 * g_cm_s2 * d_cm * math.cos(theta)),
        n=float(n),
        p=float(p),
        sin_phi=math.sin(math.radians(phi_deg)),
        tan_delta=math.tan(math.radians(delta_deg)),
        kinetic_pressure=bool(kinetic_pressure),
        include_f4=bool(include_f4),
        free_surface=str(free_surface),
        matching_volume_fraction=float(matching_volume_fraction),
    )
