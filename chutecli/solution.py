"""The result of one steady chute-flow computation, with derived quantities."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import equations as eq
from .model import free_surface
from .model.parameters import FlowParameters
from .numerics import discretisation as disc

#: Regime labels, from loosest to most rigid (docs/model.md §9).
REGIMES = ("loose, collisional", "dense, sheared", "block on shear layer", "sliding block")


def locked_length(x, Y):
    """Length of [0, 1] on which the piecewise-linear interpolant of x is ≤ 0.

    ``x`` = Σ − N_f* sinφ/B at the nodes: negative where the frictional shear
    the grains can carry exceeds the driving stress, i.e. where the material
    is locked (docs/model.md §4).
    """
    x0, x1 = x[:-1], x[1:]
    h = np.diff(Y)
    both = (x0 <= 0) & (x1 <= 0)
    cross = (x0 <= 0) != (x1 <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(x0 <= 0, x0 / (x0 - x1), x1 / (x1 - x0))
    return float(np.sum(h[both]) + np.sum((h * frac)[cross]))


def classify_regime(locked_fraction, frictional_share):
    """Name the flow regime of a solution.

    Parameters
    ----------
    locked_fraction : float
        Fraction of the depth that moves as a rigid block [dimensionless].
    frictional_share : float
        ∫ N_f* dY / ∫ Σ dY, the share of the normal stress carried by
        friction [dimensionless].
    """
    if locked_fraction >= 0.999:
        return REGIMES[3]
    if locked_fraction > 0.0:
        return REGIMES[2]
    if frictional_share > 0.5:
        return REGIMES[1]
    return REGIMES[0]


#: The table and the figure of a Solution, {"frame": f(sol), "figure": f(sol, title)}.  Their one
#: definition is output/'s, a higher layer: :mod:`chutecli.workflows` (imported with the package)
#: registers functions that delegate to it, so this module imports nothing above itself.
PRESENTERS: dict = {}


def _trapezium(y, Y):
    """∫ y dY by the trapezium rule on 1-D arrays: np.trapezoid's arithmetic, term for term (the same
    bits), without its generic set-up, which costs more than the sum at the paper's N."""
    return ((Y[1:] - Y[:-1]) * (y[1:] + y[:-1]) / 2.0).sum()


def _presenter(kind: str):
    try:
        return PRESENTERS[kind]
    except KeyError:
        raise RuntimeError(f"Solution.{'to_dataframe' if kind == 'frame' else 'plot'}: no presenter registered "
                           f"(import chutecli, which registers chutecli.output's)") from None


@dataclass(frozen=True)
class Solution:
    """One converged steady, fully developed chute flow.

    All fields are in the paper's dimensionless variables (docs/model.md §3, §6)
    unless the name says otherwise.

    Attributes
    ----------
    case_name : str
        Name of the case it was computed for.
    theta_deg : float
        Inclination θ [degrees].
    H_over_d : float
        Depth A = H/d [particle diameters].
    Y : ndarray
        Grid, y/H [dimensionless] (also :attr:`y_over_H`).
    nu : ndarray
        Solids volume fraction ν(Y) [dimensionless].
    u_star : ndarray
        u* = u/(g H sinθ)^½.
    T_star : ndarray
        T* = T/(g d cosθ).
    Sigma_star : ndarray
        Σ: total normal stress / (ρp g d cosθ) (= total shear stress / B).
    flux_star : ndarray
        F = f3 T*^½ dT*/dY + f4 T*^{3/2} dν/dY: minus the upward flux of
        pseudo-thermal energy, in units of ρp (g d cosθ)^{3/2} d/H.
    parameters : FlowParameters
        The dimensionless groups used.
    start : str
        How the solver was started ("loose", "dense", "warm", …).
    n_solutions_found : int
        How many distinct solutions the surface-temperature scan found at
        this depth (0 when the solve was warm-started and no scan was run).
    converged, residual_norm, iterations :
        Newton's outcome: max-norm of the scaled residual, steps taken.
    model : dict
        The model options (kinetic_pressure, f4, free_surface, …).
    richardson : dict or None
        Set by a default solve (``numerics.richardson = true``): m_T*, ṁ* and
        u*_slip extrapolated from the two finest grids of the solve
        (:func:`chutecli.api.solve`); ``holdup``, ``flow_rate`` and
        ``slip_velocity`` return these values, while the profiles (and every
        other derived number) are those of the finest grid, ``grid_points``.
        Keys: ``holdup``, ``flow_rate``, ``slip_velocity`` (extrapolated),
        ``on_profile_grid`` (the same three from the profiles),
        ``grid_points`` (the point counts of the three grids: base, 2n − 1,
        4n − 3), ``observed_order`` and ``estimated_error`` (per quantity).
        None: every number is the profile grid's own.
    """

    case_name: str
    theta_deg: float
    H_over_d: float
    Y: np.ndarray
    nu: np.ndarray
    u_star: np.ndarray
    T_star: np.ndarray
    Sigma_star: np.ndarray
    flux_star: np.ndarray
    parameters: FlowParameters
    start: str
    converged: bool
    residual_norm: float
    iterations: int
    model: dict = field(default_factory=dict)
    n_solutions_found: int = 0
    state: np.ndarray | None = field(default=None, repr=False)
    richardson: dict | None = field(default=None, repr=False)

    # --- headline numbers (docs/model.md §6) -----------------------------------
    def to_dataframe(self):
        """profile.csv as a pandas DataFrame: one row per grid point (and tail point), columns and units as
        :data:`chutecli.output.tables.PROFILE_COLUMNS`."""
        return _presenter("frame")(self)

    def plot(self, title: str | None = None):
        """Velocity, volume fraction and grain temperature against y/d (locked layers shaded): a figure."""
        return _presenter("figure")(self, title if title is not None else self.case_name)

    @property
    def surface(self):
        """The free-surface condition object (:mod:`chutecli.model.free_surface`)."""
        return free_surface.condition(self.parameters)

    @property
    def holdup(self) -> float:
        """m_T* = m_T/(ρp d) = A ∫₀¹ ν dY (trapezium rule), plus the tail above
        the matching height with the asymptotic free surface (exact, ν⁰ T∞*)."""
        if self.richardson is not None:
            return self.richardson["holdup"]
        tail = self.surface.tail_holdup(self.nu[-1], self.T_star[-1], self.parameters)
        return float(self.H_over_d * _trapezium(self.nu, self.Y) + tail)

    @property
    def flow_rate(self) -> float:
        """ṁ* = ṁ/(ρp d (g d)^½) = A^{3/2} (sinθ)^½ ∫ ν u* dY, over the layer and
        (asymptotic free surface) the exact integral of the tail (5.4)–(5.5)."""
        if self.richardson is not None:
            return self.richardson["flow_rate"]
        prm = self.parameters
        tail = self.surface.tail_flow_rate(self.nu[-1], self.T_star[-1], self.u_star[-1], prm)
        return float(self.H_over_d**1.5 * np.sqrt(prm.sin_theta) * _trapezium(self.nu * self.u_star, self.Y) + tail)

    @property
    def slip_velocity(self) -> float:
        """u*(0), the slip velocity at the base (3.13)."""
        if self.richardson is not None:
            return self.richardson["slip_velocity"]
        return float(self.u_star[0])

    @property
    def nu_mean(self) -> float:
        """Depth-averaged volume fraction ∫₀¹ ν dY."""
        return float(_trapezium(self.nu, self.Y))

    @property
    def nu_top(self) -> float:
        return float(self.nu[-1])

    @property
    def nu_base(self) -> float:
        return float(self.nu[0])

    @property
    def ln_T_top(self) -> float:
        """ln T*(1), the coordinate along which the shooting scan finds solutions."""
        return float(np.log(self.T_star[-1]))

    # --- stresses -----------------------------------------------------------
    @property
    def collisional_normal_stress(self) -> np.ndarray:
        """f1 T*: collisional (and kinetic) normal stress / (ρp g d cosθ)."""
        return eq.pressure(self.nu, self.parameters) * self.T_star

    @property
    def frictional_normal_stress(self) -> np.ndarray:
        """N_f*: frictional normal stress / (ρp g d cosθ)."""
        return eq.friction(self.nu, self.parameters)

    @property
    def shear_stress(self) -> np.ndarray:
        """Total shear stress / (ρp g d cosθ) = B Σ."""
        return self.parameters.B * self.Sigma_star

    @property
    def collisional_shear_stress(self) -> np.ndarray:
        """Collisional shear stress / (ρp g d cosθ) = B max(0, Σ − N_f* sinφ/B)."""
        prm = self.parameters
        return prm.B * eq.collisional_shear(self.Sigma_star, self.nu, self.T_star, prm)

    @property
    def frictional_shear_stress(self) -> np.ndarray:
        """Frictional shear stress / (ρp g d cosθ): the rest of B Σ.

        Equal to N_f* sinφ where the material shears, and to the whole driving
        stress B Σ (< N_f* sinφ) where it is locked.
        """
        return self.shear_stress - self.collisional_shear_stress

    @property
    def lock_margin(self) -> np.ndarray:
        """Σ − N_f* sinφ/B: negative where the material is locked."""
        prm = self.parameters
        return self.Sigma_star - self.frictional_normal_stress * prm.friction_ratio

    @property
    def locked(self) -> np.ndarray:
        """True at nodes inside a rigid (locked) region."""
        return self.lock_margin <= 0.0

    @property
    def locked_fraction(self) -> float:
        """Fraction of the depth moving as a rigid block."""
        return locked_length(self.lock_margin, self.Y)

    @property
    def frictional_share(self) -> float:
        """∫ N_f* dY / ∫ Σ dY: share of the normal stress carried by friction."""
        return float(_trapezium(self.frictional_normal_stress, self.Y) / _trapezium(self.Sigma_star, self.Y))

    @property
    def regime(self) -> str:
        return classify_regime(self.locked_fraction, self.frictional_share)

    # --- profiles in the units users plot (docs/model.md §6) ---------------------
    @property
    def y_over_H(self) -> np.ndarray:
        """Y = y/H, the grid (3.9) (the field :attr:`Y`)."""
        return self.Y

    @property
    def y_over_d(self) -> np.ndarray:
        return self.H_over_d * self.Y

    @property
    def u_over_sqrt_gd(self) -> np.ndarray:
        """u/(g d)^½ = u* (A sinθ)^½."""
        return self.u_star * np.sqrt(self.H_over_d * self.parameters.sin_theta)

    @property
    def T_over_gd(self) -> np.ndarray:
        """T/(g d) = T* cosθ."""
        return self.T_star * self.parameters.cos_theta

    @property
    def grid_points(self) -> int:
        """Points of the profile grid (the finest grid of a Richardson solve)."""
        return int(self.Y.size)

    @property
    def grid_note(self) -> str:
        """Which grid the numbers come from, e.g. for the "converged" row of ``chute solve``."""
        if self.richardson is None:
            return f"N = {self.grid_points}"
        _, mid, fine = self.richardson["grid_points"]
        return (f"profiles N = {fine}; m_T*, ṁ*, u*_slip Richardson-extrapolated "
                f"from N = {mid} and {fine}")

    # --- above Y = 1 (e.g. the asymptotic free surface's tail, docs/model.md §4) ----
    @property
    def has_tail(self) -> bool:
        return self.surface.has_tail

    def tail(self, nu_end=1e-6, points=60):
        """What lies above Y = 1 (the asymptote (5.4)–(5.6) above the matching height), up to ν = ``nu_end``.

        Returns a dict of arrays (Y, y_over_d, nu, u_star, T_star) and the
        asymptote's scalars T_infinity, u_infinity, or None for a sharp surface.
        """
        if not self.has_tail:
            return None
        prm = self.parameters
        surface = self.surface
        Y = surface.tail_heights(self.T_star[-1], prm, nu_end, points)
        tail = surface.tail_profile(Y, self.nu[-1], self.T_star[-1], self.u_star[-1], prm)
        tail.update(Y=Y, y_over_d=prm.A * Y)
        return tail

    @property
    def T_infinity(self) -> float:
        """T∞*, the grain temperature of the asymptote far above (nan for a sharp surface)."""
        return float(self.tail(points=2).get("T_infinity", np.nan)) if self.has_tail else float("nan")

    @property
    def u_infinity(self) -> float:
        """u∞*, the velocity of the asymptote far above (nan for a sharp surface)."""
        return float(self.tail(points=2).get("u_infinity", np.nan)) if self.has_tail else float("nan")

    @property
    def tail_efolding_d(self) -> float:
        """e-folding height of ν in the tail, in particle diameters: T∞* (s = (y − H)/(d T∞*))."""
        return self.T_infinity

    @property
    def surface_sharpness_d(self) -> float:
        """Height [diameters] over which ν falls from 90 % to 10 % of its maximum, going up.

        Small (≲ 1) for a sharp surface, comparable with the depth for a
        diffuse layer; the tail above the matching height counts (exactly)
        when the fall is not complete below it.
        """
        y, nu = self.y_over_d, self.nu
        tail = self.tail(nu_end=1e-9, points=400)
        if tail is not None:
            y = np.concatenate([y, tail["y_over_d"]])
            nu = np.concatenate([nu, tail["nu"]])
        i = int(np.argmax(nu))
        y, nu = y[i:], nu[i:]
        top = nu[0]

        def crossing(level):
            k = np.nonzero(nu <= level * top)[0]
            if k.size == 0:
                return np.nan
            k = k[0]
            return y[k - 1] + (y[k] - y[k - 1]) * (nu[k - 1] - level * top) / (nu[k - 1] - nu[k])

        return float(crossing(0.1) - crossing(0.9))

    @property
    def dense_thickness_d(self) -> float:
        """Thickness [diameters] of the part of the layer with ν ≥ ν_min (friction active)."""
        dense = self.nu >= self.parameters.nu_min
        h = np.diff(self.y_over_d)
        return float(np.sum(h * (dense[:-1] & dense[1:])))

    def headline(self) -> dict:
        """The numbers a summary reports, as plain floats."""
        return {**self.surface.headline(self),
            "m_T_star": self.holdup,
            "mdot_star": self.flow_rate,
            "u_slip_star": self.slip_velocity,
            "nu_mean": self.nu_mean,
            "nu_base": self.nu_base,
            "nu_top": self.nu_top,
            "locked_fraction": self.locked_fraction,
            "regime": self.regime,
            "surface_sharpness_d": self.surface_sharpness_d,
            "dense_thickness_d": self.dense_thickness_d,
        }


def solution_from_state(x, grid: disc.Grid, prm: FlowParameters, **meta) -> Solution:
    """Build a :class:`Solution` from a discrete state vector."""
    u, lnT, G, Sigma, z = disc.split(np.asarray(x, float))
    nu = eq.volume_fraction_from_logit(z, prm.nu0)
    T = np.exp(lnT)
    return Solution(
        Y=grid.Y.copy(),
        nu=nu,
        u_star=u.copy(),
        T_star=T,
        Sigma_star=Sigma.copy(),
        flux_star=G * T**1.5,
        parameters=prm,
        theta_deg=float(np.degrees(prm.theta)),
        H_over_d=prm.A,
        state=np.array(x, float),
        **meta,
    )
