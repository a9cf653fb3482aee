"""The chute equations as two-parameter problems for fold continuation (:mod:`chutecli.numerics.folds`).

F(x, p, q) = 0 with p = ln(H/d) and q a second parameter: the inclination θ
[degrees], or a material/base constant with θ fixed.  Two kinds of fold:

- :class:`DepthTurning`: a turning point of H/d along the curve (y = x, μ = p);
- :class:`FunctionalExtremum`: an extremum of ṁ* or m_T* along the curve
  (y = (x, p), G = (F, ln m − μ)), which is where dm/ds = 0; μ = ln m so
  that the arclength measures ṁ*, which spans three decades over the
  paper's range, relatively.

F_x and F_p are the discretisation's analytic ones; F_q is a central
difference in q (it only enters the Newton matrix: the folds found are zeros
of the exact residual and fold condition).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..model import equations as eq
from ..model import free_surface
from ..model.parameters import FlowParameters
from . import discretisation as disc
from .family import ChuteFamily
from .folds import BorderedBand

#: Second parameters: name → what it is.  ``theta`` is the inclination in degrees.
SECOND_PARAMETERS = {
    "theta": "inclination θ [degrees]",
    "specularity": "specularity coefficient φ′ (docs/model.md §3)",
    "e_w": "particle–wall restitution e_w",
    "Fr": "friction coefficient Fr of (2.18) [dyn/cm²]",
    "alpha": "anisotropy constant α of f2",
}

#: The case key of each second parameter other than θ.
CASE_KEYS = {"specularity": "base.specularity", "e_w": "base.wall_restitution",
             "Fr": "material.friction_coefficient_dyn_cm2", "alpha": "material.anisotropy"}


def case_key(name: str) -> str:
    return CASE_KEYS[name]


def case_value(case, name: str) -> float:
    """The second parameter's value in a case (a chutecli.case.Case)."""
    section, key = CASE_KEYS[name].split(".")
    return float(getattr(getattr(case, section), key))


def parameters_at(prm: FlowParameters, name: str, q: float, fr_dyn_cm2: float | None = None) -> FlowParameters:
    """``prm`` with the second parameter ``name`` set to q, as :func:`make_flow_parameters` would form it.

    θ changes fr* = Fr/(ρp g d cos θ) as well; Fr needs the case's value
    ``fr_dyn_cm2`` to which ``prm.fr_star`` corresponds.
    """
    q = float(q)
    if name == "theta":
        th = math.radians(q)
        return dataclasses.replace(prm, theta=th, fr_star=prm.fr_star * math.cos(prm.theta) / math.cos(th))
    if name == "specularity":
        return dataclasses.replace(prm, D=q)
    if name == "e_w":
        return dataclasses.replace(prm, C=1.0 - q * q)
    if name == "Fr":
        return dataclasses.replace(prm, fr_star=prm.fr_star * q / float(fr_dyn_cm2))
    if name == "alpha":
        return dataclasses.replace(prm, alpha=q)
    raise ValueError(f"unknown second parameter {name!r}; expected one of {', '.join(SECOND_PARAMETERS)}")


class ChuteTwoParameters:
    """F(x, p, q) for the chute on one grid: a :class:`ChuteFamily` per value of q."""

    bandwidth = disc.BANDWIDTH

    def __init__(self, prm: FlowParameters, grid: disc.Grid, smoothing: float, name: str,
                 fr_dyn_cm2: float | None = None, q_step: float = 1e-5):
        self.prm, self.grid, self.smoothing, self.name = prm, grid, smoothing, name
        self.fr_dyn_cm2 = fr_dyn_cm2
        self.q_step = q_step
        self._cache = {}

    def family(self, q) -> ChuteFamily:
        q = float(q)
        fam = self._cache.pop(q, None)
        if fam is None:
            fam = ChuteFamily(parameters_at(self.prm, self.name, q, self.fr_dyn_cm2), self.grid, self.smoothing)
            if len(self._cache) >= 12:  # least recently used out: a point needs q and q ± h, a root several q
                del self._cache[next(iter(self._cache))]
        self._cache[q] = fam  # (re)inserted last: dicts keep insertion order
        return fam

    def _h(self, q):
        return self.q_step * max(1.0, abs(q))

    def jacobian(self, x, p, q):
        """(F, F_x band, F_p, F_q)."""
        F, ab, Fp = self.family(q).jacobian(x, p)
        h = self._h(q)
        Fq = (self.family(q + h).residual(x, p) - self.family(q - h).residual(x, p)) / (2.0 * h)
        return F, ab, Fp, Fq

    def functional(self, name, x, p, q):
        return float(np.real(self.family(q).functionals(x, p)[name]))

    def functional_gradient(self, name, x, p, q, step=1e-30):
        """(m, m_x, m_p, m_q) of m = m_T* or ṁ* (docs/model.md §6); m_x in O(N).

        m is a trapezoid sum of pointwise integrands plus a tail that depends
        only on the top point, so ∂m/∂x is the trapezoid weight times the
        integrand's pointwise derivative (a complex step in each field, all
        points at once) plus the tail's derivative at the top point.  Forming
        it by complex steps of the whole functional, one row per unknown, cost
        O(N²) and dominated the map.  m itself and m_p (a complex step in p)
        come from :meth:`ChuteFamily.functionals`; m_q is a difference in q.
        tests/test_folds.py checks m_x against the row-by-row complex step.
        """
        fam = self.family(q)
        m = float(np.real(fam.functionals(x, p)[name]))
        m_p = float(np.imag(fam.functionals(x.astype(complex), p + 1j * step)[name])) / step
        m_x = self._functional_x(fam, name, x, p, step)
        h = self._h(q)
        m_q = (self.functional(name, x, p, q + h) - self.functional(name, x, p, q - h)) / (2.0 * h)
        return m, m_x, m_p, m_q

    @staticmethod
    def _functional_x(fam: ChuteFamily, name, x, p, step=1e-30):
        """∂m/∂x for m = ``holdup`` or ``flow_rate`` (the integrands of :meth:`ChuteFamily.functionals`)."""
        u, lnT, _, _, z = disc.split(x)
        nu0 = fam.prm.nu0
        Y = fam.grid.Y
        w = np.zeros(Y.size)  # trapezoid weights: Σ w_i f_i = np.trapezoid(f, Y)
        dY = np.diff(Y)
        w[:-1] += 0.5 * dY
        w[1:] += 0.5 * dY
        nu = eq.volume_fraction_from_logit(z, nu0)
        dnu = np.imag(eq.volume_fraction_from_logit(z + 1j * step, nu0)) / step
        A = float(np.exp(p))
        prm = fam.parameters(p)
        surface = free_surface.condition(prm)
        g = np.zeros((Y.size, disc.NFIELDS))
        nu_t, lnT_t, u_t = nu[-1], lnT[-1], u[-1]
        dnu_t = dnu[-1]
        if name == "holdup":
            g[:, 4] = A * w * dnu

            def tail(a, b, c):
                return surface.tail_holdup(a, np.exp(b), prm)
        elif name == "flow_rate":
            c0 = A**1.5 * np.sqrt(fam.prm.sin_theta)
            g[:, 0] = c0 * w * nu
            g[:, 4] = c0 * w * u * dnu

            def tail(a, b, c):
                return surface.tail_flow_rate(a, np.exp(b), c, prm)
        else:
            raise ValueError(f"no gradient for the functional {name!r}")
        # the tail: complex steps in ν, ln T and u of the top point (ν through z)
        g[-1, 4] += float(np.imag(tail(nu_t + 1j * step, lnT_t, u_t))) / step * dnu_t
        g[-1, 1] += float(np.imag(tail(nu_t, lnT_t + 1j * step, u_t))) / step
        g[-1, 0] += float(np.imag(tail(nu_t, lnT_t, u_t + 1j * step))) / step
        return g.reshape(-1)

    def values(self, x, p, q):
        f = self.family(q).functionals(x, p)
        return {"p": float(p), "H_over_d": float(np.exp(p)), "holdup": float(np.real(f["holdup"])),
                "flow_rate": float(np.real(f["flow_rate"])),
                "nu_max": self.family(q).max_volume_fraction(x)}


class DepthTurning:
    """A turning point of H/d along the curve: y = x, μ = p = ln(H/d)."""

    def __init__(self, chute: ChuteTwoParameters):
        self.chute = chute

    def evaluate(self, y, mu, q):
        F, ab, Fp, Fq = self.chute.jacobian(y, mu, q)
        return F, BorderedBand(ab, *self.chute.bandwidth), Fp, Fq

    def weights(self, y, mu, q):
        return self.chute.family(q).weights(y, mu)

    def values(self, y, mu, q):
        return self.chute.values(y, mu, q)

    def split(self, y, mu):
        """(x, p) of a point."""
        return y, float(mu)

    def linear_values(self, n):
        """Values that are unknowns: index in (y, μ, q) (y of size n)."""
        return {"p": n}


class FunctionalExtremum:
    """An extremum of functional ``name`` (``flow_rate`` = ṁ*, ``holdup`` = m_T*) along the curve:
    y = (x, p), G = (F, ln m − μ)."""

    def __init__(self, chute: ChuteTwoParameters, name: str):
        self.chute, self.name = chute, name

    def evaluate(self, y, mu, q):
        x, p = y[:-1], float(y[-1])
        F, ab, Fp, Fq = self.chute.jacobian(x, p, q)
        m, m_x, m_p, m_q = self.chute.functional_gradient(self.name, x, p, q)
        s = m  # d(ln m) = dm/m
        G = np.concatenate([F, [np.log(m) - mu]])
        Gy = BorderedBand(ab, *self.chute.bandwidth, cols=Fp[:, None], rows=m_x[None, :] / s, corner=[[m_p / s]])
        Gmu = np.zeros(y.size)
        Gmu[-1] = -1.0
        return G, Gy, Gmu, np.concatenate([Fq, [m_q / s]])

    def weights(self, y, mu, q):
        return np.concatenate([self.chute.family(q).weights(y[:-1], y[-1]), [1.0]])

    def values(self, y, mu, q):
        return self.chute.values(y[:-1], y[-1], q)

    def split(self, y, mu):
        return y[:-1], float(y[-1])

    def linear_values(self, n):
        """Values that are unknowns: index in (y, μ, q) (y of size n)."""
        return {"p": n - 1}


def fixed_depth_track(chute: ChuteTwoParameters, x, p, q0, targets, tol=1e-10, max_dq=None, maxiter=8,
                      jump=0.05):
    """The state of F(x, p, q) = 0 at fixed p = ln(H/d), carried from (x, q0) to each of ``targets`` (sorted
    away from q0) by natural continuation in q: a tangent predictor dx/dq = −F_x⁻¹ F_q, then Newton in x.

    Steps are at most ``max_dq`` (default: the whole gap) and halve where Newton fails or moves the state
    further than ``jump`` (:func:`chutecli.tracing.state_distance`: a step onto another branch) from the
    predictor.  Where F_x becomes singular (a turning point of H/d at this depth, i.e. a turning-point
    locus crossing p) the steps collapse and the track ends.  Returns [(q, x, values)] at the targets
    reached, in order.
    """
    from . import banded

    def state_distance(a, b):  # as chutecli.tracing.state_distance (which sits above numerics)
        return float(max(np.max(np.abs(u - v)) / (1.0 + max(np.max(np.abs(u)), np.max(np.abs(v))))
                         for u, v in zip(disc.split(a), disc.split(b))))

    x = np.array(x, dtype=float)
    q = float(q0)
    out = []
    at_x = None  # F_x at (x, q), kept from the Newton iteration that converged there (the same evaluation)
    slope = None
    for target in targets:
        target = float(target)
        while q != target:
            dq = target - q
            if max_dq is not None and abs(dq) > max_dq:
                dq = math.copysign(max_dq, dq)
            ok = False
            while abs(dq) > 1e-6 * (max_dq or abs(target - q0) or 1.0):
                try:
                    if slope is None:  # dx/dq at (x, q), the same for every step tried from there
                        if at_x is None:
                            at_x = chute.jacobian(x, p, q)[1]
                        h = chute._h(q)
                        Fq = (chute.family(q + h).residual(x, p) - chute.family(q - h).residual(x, p)) / (2.0 * h)
                        slope = banded.solve(at_x, chute.bandwidth, Fq)
                    guess = x - dq * slope
                    y, qn = guess.copy(), q + dq
                    fam = chute.family(qn)
                    for _ in range(maxiter):
                        F, ab, _ = fam.jacobian(y, p)
                        if np.max(np.abs(F)) <= tol:
                            ok = True
                            break
                        y = y - banded.solve(ab, chute.bandwidth, F)
                        if not np.all(np.isfinite(y)):
                            break
                except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                    ok = False
                if ok and state_distance(y, guess) <= jump:
                    x, q, at_x, slope = y, qn, ab, None
                    break
                ok = False
                dq *= 0.5
            if not ok:
                return out
        out.append((q, x, chute.values(x, p, q)))
    return out
