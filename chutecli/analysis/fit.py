"""Least-squares fit of uncertain model parameters to measured points.

The paper (JNJ 1990) compared theory with experiment by eye and did not fit
the specularity φ′, the wall restitution e_w, the friction multiplier Fr or
the anisotropy α.  Here:

*Misfit.*  For a parameter vector v, every inclination of the data is
traced with the sweep engine (:func:`chutecli.analysis.curves.curve_at`, a
coarse grid and an H/d range covering the data) and each point gets a fit
residual of :mod:`chutecli.analysis.compare`: by default the signed scaled
distance to the nearest stable branch (``residual="distance"``), or the
effective-variance ṁ* residual at the measured hold-up (``"mdot"``).
χ²(v) = Σ r².  Curves are cached per (θ, v).

*Search.*  The misfit has jumps where branches appear, vanish or swap as v
changes, so a local method alone can stall on the wrong side of one.
Stage 1 evaluates χ² on a coarse grid (``grid`` cell centres per parameter,
in the unit box of the bounds, plus the case's own values).  Stage 2 runs
:func:`scipy.optimize.least_squares` (trust-region reflective, bounded)
from the ``starts`` best of those; the best end point wins.  Work runs in
``jobs`` processes: all (grid point, θ) pairs of stage 1 at once, and in
stage 2 the inclinations of each evaluation and the perturbed parameter
sets of each finite-difference Jacobian together.

The local runs stop when a step is below ``xtol`` = 1e-3 of the unit box
(relative) or χ² changes by less than ``ftol`` = 1e-6 relative: finer than
that is below the resolution the traced curves give the misfit (the
finite-difference step is ``diff_step`` = 1e-3 of the box) and far below
the confidence intervals of any real data set.

*Parameters* are fitted in the unit box u ∈ [0, 1]ᵖ of their bounds (Fr on a
log scale).  Bounds are the physical limits, kept away from the values where
the model degenerates: φ′ ≥ 0.01 (at φ′ = 0 the base exerts no collisional
shear and only friction, which at θ > δ cannot hold a steady layer: no
steady flow), e_w ∈ [0.05, 1], Fr ∈ [1e-3, 1e2] dyn/cm², α ∈ [0, 10].

*Uncertainty.*  J = ∂r/∂u at the optimum by central differences; because
the residuals are already divided by the uncertainties, cov_u = (JᵀJ)⁻¹.
The reported 95 % intervals use cov_u × max(1, χ²_red), χ²_red = χ²/(n − p):
inflated when the fit is worse than the stated uncertainties allow, never
shrunk; the unscaled intervals are reported too.  Linear parameters get
v ± 1.96 σ; Fr gets exp(ln v ± 1.96 σ_ln).  These are local, linearised
intervals: they mean little where a branch appears or vanishes nearby.
Identifiability: the correlation matrix, and the condition number of J
with unit-norm columns, a scale-free measure of how collinear the
parameters' effects on the residuals are (for two parameters
cond = √((1 + |ρ|)/(1 − |ρ|)), ρ the cosine between the columns: 10 ↔ |ρ| ≈ 0.98,
30 ↔ 0.998).  Whether collinear parameters can still be told apart depends on
the noise and the number of points: read the intervals against the bounds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..tracing import SEED_DEPTHS
from .compare import compare_points, metrics
from .curves import curve_at

Z95 = 1.959963984540054
#: Fit residuals: name → column of :func:`chutecli.analysis.compare.compare_points`.
RESIDUALS = {"distance": "residual", "mdot": "residual_mdot"}


@dataclass(frozen=True)
class Parameter:
    """One fittable parameter: its ``--vary`` name, case key, symbol and bounds."""

    name: str
    key: str
    symbol: str
    lo: float
    hi: float
    log: bool = False
    note: str = ""

    def value_of(self, case):
        section, key = self.key.split(".")
        return float(getattr(getattr(case, section), key))

    def to_unit(self, v):
        if self.log:
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    def from_unit(self, u):
        u = float(u)
        if u <= 0.0:
            return self.lo
        if u >= 1.0:
            return self.hi
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    def dv_du(self, v):
        return v * (math.log(self.hi) - math.log(self.lo)) if self.log else self.hi - self.lo


PARAMETERS = {
    "specularity": Parameter("specularity", "base.specularity", "φ′", 0.01, 1.0,
                             note="φ′ → 0: no collisional wall shear, no steady flow; bounded at 0.01"),
    "e_w": Parameter("e_w", "base.wall_restitution", "e_w", 0.05, 1.0),
    "Fr": Parameter("Fr", "material.friction_coefficient_dyn_cm2", "Fr", 1e-3, 1e2, log=True,
                    note="fitted on a log scale; Fr = 0 would remove friction altogether"),
    "alpha": Parameter("alpha", "material.anisotropy", "α", 0.0, 10.0),
}


def parse_vary(text: str, bounds=()):
    """Parameters from ``"specularity,e_w"`` and ``["e_w=0.5:1", …]`` (ValueError with a message)."""
    names = [t.strip() for t in str(text).split(",")]
    if not any(names):
        raise ValueError(f"expected a comma list of {', '.join(PARAMETERS)}; got {text!r}")
    if not all(names):
        raise ValueError(f"empty item in {text!r}")
    out = []
    for n in names:
        if n not in PARAMETERS:
            raise ValueError(f"unknown parameter {n!r}: choose from {', '.join(PARAMETERS)}")
        if any(p.name == n for p in out):
            raise ValueError(f"parameter {n!r} given twice")
        out.append(PARAMETERS[n])
    for item in bounds or ():
        name, eq, rng = item.partition("=")
        name = name.strip()
        lo_hi = rng.split(":")
        if not eq or len(lo_hi) != 2:
            raise ValueError(f"expected NAME=LO:HI, e.g. e_w=0.5:1; got {item!r}")
        try:
            lo, hi = float(lo_hi[0]), float(lo_hi[1])
        except ValueError:
            raise ValueError(f"expected numbers in {item!r}") from None
        k = [i for i, p in enumerate(out) if p.name == name]
        if not k:
            raise ValueError(f"bounds for {name!r}, which is not in --vary")
        base = PARAMETERS[name]
        if not (base.lo <= lo < hi <= base.hi):
            raise ValueError(f"bounds for {name} must satisfy {base.lo:g} <= LO < HI <= {base.hi:g} "
                             f"(the physical limits); got {lo:g}:{hi:g}")
        out[k[0]] = replace(out[k[0]], lo=lo, hi=hi)
    return out


def overrides_for(params, values):
    return [f"{p.key}={v!r}" for p, v in zip(params, values)]


def _task(case, theta, hd_range, grid_points, overrides, seed_depths, trace_options):
    """One (parameter set, inclination): a module-level function for worker processes."""
    return curve_at(case, theta, hd_range, grid_points, overrides, seed_depths, trace_options)


@dataclass
class FitEstimate:
    """Everything a fit found (plain values, JSON-ready through output.files.to_json)."""

    parameters: list  # dicts: name, key, symbol, lo, hi, log, start, best, stderr, ci95, ci95_unscaled, at_bound
    chi2_start: float
    chi2_best: float
    n_points: int
    dof: int
    reduced_chi2: float
    covariance: list
    correlation: list
    condition_number: float
    singular_values: list
    grid: list  # dicts: values, chi2
    starts: list  # dicts: start, end, chi2, nfev, status, message
    evaluations: int
    seconds: float
    ci_scaling: str
    metrics_start: dict = field(default_factory=dict)
    metrics_best: dict = field(default_factory=dict)


class Fitter:
    """Misfit of a parameter vector against a data table, with caching and optional processes.

    Use as a context manager when ``jobs > 1`` (the process pool is closed on exit).
    """

    def __init__(self, case, frame, params, hd_range, grid_points=41, jobs=1, progress=None,
                 seed_depths=SEED_DEPTHS, trace_options=None, diff_step=1e-3, residual="distance", xtol=1e-3,
                 ftol=1e-6, scheduler=None):
        if residual not in RESIDUALS:
            raise ValueError(f"residual must be one of {', '.join(RESIDUALS)}; got {residual!r}")
        self.column = RESIDUALS[residual]
        self.case, self.frame, self.params = case, frame.reset_index(drop=True), list(params)
        self.hd_range, self.n = tuple(hd_range), int(grid_points)
        self.thetas = sorted(set(float(t) for t in self.frame["theta_deg"]))
        self.jobs, self.progress = int(jobs), progress
        self.seed_depths, self.trace_options = tuple(seed_depths), dict(trace_options or {})
        self.diff_step = float(diff_step)
        self.xtol, self.ftol = float(xtol), float(ftol)
        self.cache: dict = {}
        self.evaluations = 0
        self._pool = None
        self.scheduler = scheduler
        self.delta = case.base.wall_friction_angle_deg

    # --- process pool --------------------------------------------------------
    def __enter__(self):
        if self.jobs > 1 or self.scheduler:
            from ..parallel import executor

            self._pool = executor(self.jobs, self.scheduler).__enter__()
        return self

    def __exit__(self, *exc):
        if self._pool is not None:
            self._pool.__exit__(*exc)
            self._pool = None

    # --- evaluation ----------------------------------------------------------
    def _key(self, values):
        return tuple(float(v) for v in values)

    def curves(self, value_sets):
        """[{θ: InclinationResult or None}] for each parameter vector, computing what is not cached."""
        todo = []
        for values in value_sets:
            k = self._key(values)
            for th in self.thetas:
                if (k, th) not in self.cache and (k, th) not in todo:
                    todo.append((k, th))
        if todo:
            self.evaluations += len({k for k, _ in todo})
            args = [(self.case, th, self.hd_range, self.n, overrides_for(self.params, k), self.seed_depths,
                     self.trace_options) for k, th in todo]
            if self._pool is not None and len(todo) > 1:
                for i, res in self._pool.map_unordered(_task, args):
                    self.cache[todo[i]] = res
                    self._note(f"{len(self.cache)} curves traced")
            else:
                for (k, th), a in zip(todo, args):
                    self.cache[(k, th)] = _task(*a)
                    self._note(f"{len(self.cache)} curves traced")
        return [{th: self.cache[(self._key(v), th)] for th in self.thetas} for v in value_sets]

    def _note(self, msg):
        if self.progress:
            self.progress(msg)

    def rows(self, values):
        """Per-point comparison rows at this parameter vector."""
        return compare_points(self.frame, self.curves([values])[0], self.delta)

    def residuals_many(self, value_sets):
        out = []
        for res in self.curves(value_sets):
            out.append(compare_points(self.frame, res, self.delta)[self.column].to_numpy(float))
        return out

    def residuals(self, values):
        return self.residuals_many([values])[0]

    def chi2(self, values):
        r = self.residuals(values)
        return float(r @ r)

    # --- unit box ------------------------------------------------------------
    def values_of(self, u):
        return [p.from_unit(x) for p, x in zip(self.params, u)]

    def unit_of(self, values):
        return np.array([p.to_unit(v) for p, v in zip(self.params, values)])

    def _r_unit(self, u):
        return self.residuals(self.values_of(u))

    def jacobian(self, u, central=False):
        """∂r/∂u by finite differences (step ``diff_step`` in the unit box), evaluated together."""
        u = np.asarray(u, float)
        h = self.diff_step
        sets, signs = [], []
        for k in range(len(u)):
            for sgn in ((+1, -1) if central else (+1,)):
                step = sgn * h
                if not 0.0 <= u[k] + step <= 1.0:
                    step = -step  # stay inside the bounds
                v = u.copy()
                v[k] += step
                sets.append(self.values_of(v))
                signs.append(step)
        base = None if central else self._r_unit(u)
        rs = self.residuals_many(sets)
        J = np.empty((self.frame.shape[0], len(u)))
        for k in range(len(u)):
            if central:
                a, b = rs[2 * k], rs[2 * k + 1]
                J[:, k] = (a - b) / (signs[2 * k] - signs[2 * k + 1])
            else:
                J[:, k] = (rs[k] - base) / signs[k]
        return J

    # --- the two stages --------------------------------------------------------
    def grid_stage(self, k):
        """χ² at the case's values and on a k^p grid of cell centres of the unit box."""
        start = [p.value_of(self.case) for p in self.params]
        axes = [(np.arange(k) + 0.5) / k for _ in self.params] if k > 0 else []
        units = [np.array(u) for u in np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(self.params), -1).T] \
            if axes else []
        sets = [start] + [self.values_of(u) for u in units]
        chi = [float(r @ r) for r in self.residuals_many(sets)]
        return [{"values": [float(v) for v in s], "chi2": c, "is_start": i == 0}
                for i, (s, c) in enumerate(zip(sets, chi))]

    def local(self, values0, max_nfev=30):
        from scipy.optimize import least_squares

        u0 = np.clip(self.unit_of(values0), 1e-9, 1 - 1e-9)
        sol = least_squares(self._r_unit, u0, jac=lambda u: self.jacobian(u), bounds=(0.0, 1.0), method="trf",
                            x_scale=1.0, max_nfev=max_nfev, ftol=self.ftol, xtol=self.xtol, gtol=1e-10)
        return sol

    def run(self, grid=3, starts=2, max_nfev=30):
        t0 = time.perf_counter()
        table = self.grid_stage(grid)
        ranked = sorted(table, key=lambda r: r["chi2"])
        chosen = [r["values"] for r in ranked[:max(1, starts)]]
        runs = []
        for v0 in chosen:
            self._note(f"least squares from {', '.join(f'{p.name}={v:.4g}' for p, v in zip(self.params, v0))}")
            sol = self.local(v0, max_nfev)
            vend = self.values_of(sol.x)
            runs.append({"start": v0, "end": vend, "chi2": float(2 * sol.cost), "nfev": int(sol.nfev),
                         "njev": int(sol.njev or 0), "status": int(sol.status), "message": str(sol.message),
                         "u": sol.x})
        best = min(runs, key=lambda r: r["chi2"])
        start_values = table[0]["values"]
        chi2_start = table[0]["chi2"]
        # the optimum may be a grid point if no local run improved on it
        if ranked[0]["chi2"] < best["chi2"]:
            best = {"end": ranked[0]["values"], "chi2": ranked[0]["chi2"], "u": self.unit_of(ranked[0]["values"])}
        u = np.asarray(best["u"], float)
        values = self.values_of(u)
        r = self.residuals(values)
        chi2 = float(r @ r)
        J = self.jacobian(u, central=True)
        n, p = J.shape
        dof = max(n - p, 1)
        red = chi2 / dof
        cov_u, sv, cond = _covariance(J)
        scale = max(1.0, red)
        params = []
        D = np.array([pp.dv_du(v) for pp, v in zip(self.params, values)])
        cov_v = cov_u * np.outer(D, D)
        with np.errstate(invalid="ignore", divide="ignore"):
            sd = np.sqrt(np.diag(cov_v))
            corr = cov_v / np.outer(sd, sd)
        for k, (pp, v) in enumerate(zip(self.params, values)):
            su = math.sqrt(cov_u[k, k]) if np.isfinite(cov_u[k, k]) and cov_u[k, k] >= 0 else math.inf
            params.append({
                "name": pp.name, "key": pp.key, "symbol": pp.symbol, "lo": pp.lo, "hi": pp.hi, "log": pp.log,
                "start": start_values[k], "best": v, "stderr": su * abs(pp.dv_du(v)),
                "stderr_scaled": su * math.sqrt(scale) * abs(pp.dv_du(v)),
                "ci95": _interval(pp, v, su * math.sqrt(scale)), "ci95_unscaled": _interval(pp, v, su),
                "at_bound": bool(u[k] < 1e-6 or u[k] > 1 - 1e-6), "note": pp.note,
            })
        m_start = metrics(self.rows(start_values))
        m_best = metrics(self.rows(values))
        return FitEstimate(
            parameters=params, chi2_start=chi2_start, chi2_best=chi2, n_points=n, dof=dof, reduced_chi2=red,
            covariance=cov_v.tolist(), correlation=corr.tolist(), condition_number=cond,
            singular_values=sv.tolist(), grid=table,
            starts=[{k2: v2 for k2, v2 in rr.items() if k2 != "u"} for rr in runs], evaluations=self.evaluations,
            seconds=time.perf_counter() - t0,
            ci_scaling=f"cov = (J^T J)^-1 x max(1, reduced chi2) = x {scale:.4g}; ci95_unscaled uses (J^T J)^-1",
            metrics_start=m_start, metrics_best=m_best)


def _covariance(J):
    """(JᵀJ)⁻¹ by SVD (pseudo-inverse if rank-deficient), singular values, cond of unit-column J."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    tol = s.max() * 1e-12 if s.size and s.max() > 0 else 0.0
    inv = np.where(s > tol, 1.0 / np.where(s > 0, s, 1.0) ** 2, np.inf)
    cov = (Vt.T * inv) @ Vt if np.all(np.isfinite(inv)) else np.full((J.shape[1], J.shape[1]), np.inf)
    norms = np.linalg.norm(J, axis=0)
    if np.all(norms > 0):
        sn = np.linalg.svd(J / norms, compute_uv=False)
        cond = float(sn.max() / sn.min()) if sn.min() > 0 else math.inf
    else:
        cond = math.inf
    return cov, s, cond


def _interval(p: Parameter, v, su):
    if not np.isfinite(su):
        return [p.lo, p.hi]
    if p.log:
        w = su * (math.log(p.hi) - math.log(p.lo))
        return [math.exp(math.log(v) - Z95 * w), math.exp(math.log(v) + Z95 * w)]
    w = su * (p.hi - p.lo)
    return [v - Z95 * w, v + Z95 * w]
