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

*Evaluations.*  A parameter set far from every traced one is traced in full
(scan, seeds, continuation over the H/d range: :mod:`chutecli.analysis.local_curves`
``trace_for_fit``, the sweep engine without the per-point solutions).  A set
within ``local_curves.SEEDED_RADIUS`` (0.05 of the bounds) of one traced with the
scan is traced in full too, but from that set's curves (``seeded=True``, the
default: :func:`local_curves.trace_seeded`, each curve's seed state corrected at
its depth and followed by the same continuation, no scan, about half the cost),
accepted only with the same branch structure (else traced with the scan); the
answer's χ² is always from a trace with the scan, but the Jacobian and the profile intervals'
sets are seeded traces (a curve born between two sets within the radius is not seen there).
Why: the local runs and profiles cost a third less CPU with the same answer (the numbers are in
benchmarks/README.md); wall time of ``--jobs 2`` barely moves (the design stage, 18 sets traced
with the scan, is untouched and is the largest stage).  The rest of this paragraph is
the opt-in ``warm=True`` (which turns ``seeded`` off): a set traced in full
becomes a *reference*.  A set within ``local_curves.RADIUS`` of a
reference (the finite-difference perturbations, small steps, the profiles) is
evaluated from the reference's states near the data points, continued to the
new parameters by Newton's method, with the folds located again; where that
cannot vouch for the answer (see that module) it is traced in full.  The
answer's χ² and fit-points.csv always come from a full trace.  ``warm=False`` (the
default) traces every set in full: measured side by side (benchmarks/fit_cpu.py, CPU time of
``Fitter(..., jobs=1)`` on the bundled command, both runs concurrently, load 10-13), the warm
fit took 39 full traces and 33 local evaluations (11 more local attempts fell back, all because
the branch structure changed near a point) against 52, with the same answer and χ² to every
digit, but 205 s of CPU against 195 s: a local evaluation, whose windows must follow nearest
points that slide many nodes along a branch near its folds, costs about as much as the full
traces it saves.  So warm starts stay opt-in (``evaluation_counts`` counts local evaluations,
fallbacks and their reasons).

*Search.*  The misfit has jumps where branches appear, vanish or swap as v
changes, so a local method alone can stall on the wrong side of one.
Stage 1 evaluates χ² at the case's own values, on a coarse grid (``grid``
cell centres per parameter, in the unit box of the bounds) and at ``design``
points of a scrambled Sobol sequence (space-filling).  Stage 2 runs
:func:`scipy.optimize.least_squares` (trust-region reflective, bounded) from
the ``starts`` best points in *distinct basins* (a point within ``BASIN`` of
a better chosen one is skipped); a run that comes within ``JOIN`` of an
earlier run's end with no lower χ² is stopped there (it can only reach the
same minimum).  Then, up to ``extra_starts`` times: a run
whose end fails the gradient test (a Gauss–Newton step would still lower χ²
by more than ``MIN_GAIN``) is continued from its end, and a design point with
a lower χ² than the best run is a new start.  Work runs in ``jobs``
processes: all full traces of stage 1 at once, and in stage 2 the
inclinations and the perturbed parameter sets of each Jacobian together.

*Derivatives.*  In the local runs and the profiles (``derivatives="branch"``,
the default) J = ∂r/∂u is the derivative of each point's distance along its
nearest stable branch, computed in the worker with every full trace
(:func:`local_curves.branch_sensitivities`: the envelope theorem, the two
traced nodes either side of the nearest point corrected at u + h e_k): it
cannot straddle a switch of the nearest branch, and it costs no parameter
set (finite differences cost p more per Jacobian, most of a fit's sets).  A
point whose nearest point is a fold end of its branch (the end moves along
the curve too) is differenced.  ``derivatives="differences"``: one-sided
differences (step ``diff_step`` = 1e-3 of the box), per point on a side
where the point's nearest stable branch is the same as at u (its identity:
reference, θ, branch): a difference across a switch of the nearest branch
measures a kink or a jump, not a slope (the old cause of standard errors
3–8× too small).  At the answer J is the central difference either way (both
sides computed; columns that differ by more than ``JACOBIAN_MISMATCH`` are
flagged), and the branch derivative is compared with it
(``jacobian_branch_vs_differences``).

The local runs stop when a step is below ``xtol`` = 1e-3 of the unit box
(relative) or χ² changes by less than ``ftol`` = 1e-6 relative: finer than
that is below the resolution the traced curves give the misfit and far
below the confidence intervals of any real data set.

*Flags* (``FitEstimate.warnings``; ``chute fit --strict`` exits 1 on any):
the χ² p-value P(χ²_dof ≥ χ²) below ``POOR_P`` = 1e-3 (the model does not
describe the data within their uncertainties); no minimum (the gradient
test at the answer); an inconsistent Jacobian; a design or profile point
with a lower χ² than the answer (a search failure).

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
intervals (``ci95_jacobian``): they mean little where a branch appears or
vanishes nearby.  The *profile-likelihood* interval (``ci95_profile``, what
``ci95`` and the summary report) is where χ² minimised over the other
parameters has risen by 3.84 × max(1, χ²_red) (Δχ² of a 95 % interval for
one parameter, 5.99 would be the joint region of two, not reported): it
follows the misfit itself, and it is found by the secant method on
√Δχ² (linear in the parameter for a quadratic misfit) from the Jacobian's
guess, clipped to the bounds; each profile point is re-minimised over the
other parameters by Gauss–Newton steps from the Jacobian's linear prediction
until a step promises less than ``PROFILE_GAIN`` (often none is needed).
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
from . import local_curves as lc
from .compare import compare_points, metrics
from .curves import curve_at

Z95 = 1.959963984540054
#: Δχ² of a 95 % profile interval for one parameter (χ²₁ quantile) and of the joint region of two.
CHI2_95_1 = 3.841458820694124
CHI2_95_2 = 5.991464547107979
#: A fit with a χ² p-value below this is flagged as poor.
POOR_P = 1e-3
#: A Gauss–Newton step from a minimum promises no decrease; more than this (χ² units) is "no minimum".
MIN_GAIN = 0.5
#: One-sided Jacobians either side of the answer differing by more than this (relative, per column).
JACOBIAN_MISMATCH = 0.5
#: Two design points closer than this (max norm in the unit box) are one basin for the starts.
BASIN = 0.15
#: A local run that comes this close (max norm, unit box) to an earlier run's end, with no lower χ²,
#: is stopped: it is in that run's basin (~1 standard error of φ′ on the bundled data).
JOIN = 0.01
PROFILE_ITERATIONS = 4
PROFILE_FTOL = 0.05
#: Gauss–Newton steps of each re-minimisation along a profile (it starts from the linear prediction) ...
PROFILE_NFEV = 6
#: ... which stops when a step promises less than this decrease of χ² (a tenth of the profile's
#: tolerance on √Δχ² ≈ 2: Δχ² to 0.05 × 2 √3.84 ≈ 0.2 is what PROFILE_FTOL asks for).
PROFILE_GAIN = 0.02
#: A profile point this much below the answer's χ² (more than the interpolation noise of local
#: evaluations, ~1e-3) means the answer is not the minimum.
PROFILE_BETTER = 0.01
#: Fit residuals: name → column of :func:`chutecli.analysis.compare.compare_points`.
RESIDUALS = {"distance": "residual", "mdot": "residual_mdot"}
#: How the local runs get ∂r/∂u: along each point's nearest branch, computed with every full trace
#: (:func:`local_curves.branch_sensitivities`, no extra parameter sets), or by finite differences.
DERIVATIVES = ("branch", "differences")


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


def _task(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options):
    """One (parameter set, inclination): a module-level function for worker processes."""
    return curve_at(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options)


def _trace_task(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options):
    """A full trace for the misfit (no per-point solutions): (lite result, branches)."""
    return lc.trace_for_fit(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options)


def _sens_task(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options, perturbed, steps,
               points, delta, keep_branches):
    """A full trace and the residuals' derivatives along the nearest branches (lite result, branches, J)."""
    return lc.trace_with_sensitivities(case, theta, H_over_d_range, grid_points, overrides, perturbed, steps, points,
                                       seed_depths, trace_options, delta, keep_branches)


def _seeded_task(case, theta, H_over_d_range, grid_points, overrides, seed_depths, trace_options, perturbed, steps,
                 points, delta, skeleton):
    """A trace from a nearby set's curves, or with the scan (see local_curves.trace_for_fit_seeded)."""
    return lc.trace_for_fit_seeded(case, theta, H_over_d_range, grid_points, overrides, perturbed, steps, points,
                                   seed_depths, trace_options, delta, skeleton)


def _local_task(case, frame, ref, overrides, grid_points, rows=None):
    """Residuals near a reference, or the reason (a str) why the local evaluation cannot vouch for them."""
    try:
        return lc.local_residuals(case, frame, ref, overrides, grid_points, rows)
    except lc.LocalFailure as exc:
        return str(exc)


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
    p_value: float = math.nan  # P(χ²_dof ≥ χ²_best): the chance of a misfit this large if the model is right
    warnings: list = field(default_factory=list)  # poor fit, no minimum, inconsistent Jacobian, search failures
    gauss_newton_gain: float = math.nan  # χ² decrease a Gauss–Newton step from the answer promises (≈ 0)
    straddled_points: list = field(default_factory=list)  # rows whose derivative avoided a branch switch
    profiles: list = field(default_factory=list)  # per parameter: the profile points computed
    evaluation_counts: dict = field(default_factory=dict)  # full traces, local evaluations, local failures
    #: per parameter ‖J_branch − J_central‖/‖J_central‖ at the answer (the two derivatives agree: ~1e-2)
    jacobian_branch_vs_differences: dict = field(default_factory=dict)


class Fitter:
    """Misfit of a parameter vector against a data table, with caching and optional processes.

    Use as a context manager when ``jobs > 1`` (the process pool is closed on exit).
    """

    def __init__(self, case, frame, params, H_over_d_range, grid_points=41, jobs=1, progress=None,
                 seed_depths=SEED_DEPTHS, trace_options=None, diff_step=1e-3, residual="distance", xtol=1e-3,
                 ftol=1e-6, scheduler=None, warm=False, derivatives="branch", seeded=True):
        if residual not in RESIDUALS:
            raise ValueError(f"residual must be one of {', '.join(RESIDUALS)}; got {residual!r}")
        self.column = RESIDUALS[residual]
        if derivatives not in DERIVATIVES:
            raise ValueError(f"derivatives must be one of {', '.join(DERIVATIVES)}; got {derivatives!r}")
        # the derivative along the branch is that of the distance residual; 'mdot' is differenced
        self.derivatives = derivatives if residual == "distance" else "differences"
        self.case, self.frame, self.params = case, frame.reset_index(drop=True), list(params)
        self.H_over_d_range, self.n = tuple(H_over_d_range), int(grid_points)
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
        # warm starts from nearby full traces (analysis/local_curves.py); the 'mdot' residual needs whole branches
        self.warm = bool(warm) and residual == "distance"
        self.refs: list = []  # local_curves.Reference, index = its id
        self.rcache: dict = {}  # key -> (residuals, nearest-branch identities, how: "full" | "local")
        self.counts = {"full": 0, "local": 0, "local_failed": 0, "jacobian_branch": 0, "jacobian_differences": 0,
                       "local_failed_because": {}}
        self.sens: dict = {}  # key -> ∂r/∂u along the nearest branches (NaN rows: differenced)
        # sets near one traced with the scan are traced from its curves (local_curves.trace_seeded)
        self.seeded = bool(seeded) and not self.warm
        self.skeletons: dict = {}  # (key, θ) -> local_curves.Skeleton of a trace with the scan
        self.counts.update(seeded=0, seeded_failed=0, seeded_failed_because={})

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
            args = [(self.case, th, self.H_over_d_range, self.n, overrides_for(self.params, k), self.seed_depths,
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

    def evaluate(self, value_sets, full=False):
        """[(residuals, nearest-branch identity per point)] for each parameter vector.

        Near a full trace (:data:`local_curves.RADIUS` in the unit box) the residuals come from the
        states there continued to the new parameters; elsewhere, or where that cannot vouch for
        them, from a full trace, which becomes a reference.  Identities are (reference, θ, branch).
        ``full=True``: from full traces only (what is reported at the answer: the same residuals as
        fit-points.csv).
        """
        keys = [self._key(v) for v in value_sets]
        todo = list(dict.fromkeys(k for k in keys if k not in self.rcache or (full and self.rcache[k][2] != "full")))
        force, full = full, []
        if self.warm and self.refs and not force:
            local, args = [], []
            for k in todo:
                u = self.unit_of(k)
                near = min(range(len(self.refs)), key=lambda j: lc.reference_distance(self.refs[j], u))
                if lc.reference_distance(self.refs[near], u) <= lc.RADIUS:
                    local.append((k, near))
                    # one task per inclination (the workers share a set's work), each with its curves only
                    for th in self.thetas:
                        args.append((self.case, self.frame, lc.reference_at(self.refs[near], th),
                                     overrides_for(self.params, k), self.n, self._rows[th]))
                else:
                    full.append(k)
            got = self._map(_local_task, args)
            nt = len(self.thetas)
            for n, (k, j) in enumerate(local):
                res = got[n * nt:(n + 1) * nt]
                failed = [x for x in res if isinstance(x, str)]
                if failed:
                    self.counts["local_failed"] += 1
                    why = self.counts["local_failed_because"]
                    for x in failed:
                        why[x] = why.get(x, 0) + 1
                    full.append(k)
                else:
                    self.counts["local"] += 1
                    r = np.empty(len(self.frame))
                    ids = [None] * len(self.frame)
                    for th, (rt, it) in zip(self.thetas, res):
                        r[self._rows[th]] = rt
                        for i, t in zip(self._rows[th], it):
                            ids[i] = (j, *t)
                    self.rcache[k] = (r, ids, "local")
        else:
            full = todo
        if full and self.seeded:
            self._trace_seeded(full, force)
        elif full:
            self.evaluations += len(full)
            pairs = [(k, th) for k in full for th in self.thetas]
            args = [(self.case, th, self.H_over_d_range, self.n, overrides_for(self.params, k), self.seed_depths,
                     self.trace_options) for k, th in pairs]
            if self.derivatives == "branch":
                args = [a + self._perturbations(k) + (self._points[th], self.delta, self.warm)
                        for a, (k, th) in zip(args, pairs)]
                got3 = dict(zip(pairs, self._map(_sens_task, args)))
                got = {kt: v[:2] for kt, v in got3.items()}
                for k in full:
                    J = np.full((len(self.frame), len(self.params)), np.nan)
                    for th in self.thetas:
                        Jt = got3[(k, th)][2]
                        if Jt is not None:
                            J[self._rows[th]] = Jt
                    self.sens[k] = J
            else:
                got = dict(zip(pairs, self._map(_trace_task, args)))
            for k in full:
                self.counts["full"] += 1
                by_theta = {th: got[(k, th)] for th in self.thetas}
                rows = compare_points(self.frame, {th: v[0] for th, v in by_theta.items()}, self.delta)
                rid = len(self.refs)
                if self.warm:
                    try:
                        self.refs.append(lc.build_reference(k, self.unit_of(k), self.frame, by_theta))
                    except lc.LocalFailure:
                        rid = -1
                ids = [(rid, float(th), int(b)) for th, b in zip(rows["theta_deg"], rows["branch_nearest"])]
                self.rcache[k] = (rows[self.column].to_numpy(float), ids, "full")
                self._note(f"{self.evaluations} parameter sets traced in full, {self.counts['local']} near them")
        return [self.rcache[k][:2] for k in keys]

    def _skeleton_near(self, key, th):
        """The skeleton of the nearest set traced with the scan at θ, within SEEDED_RADIUS, or None."""
        u = self.unit_of(key)
        best, dist = None, lc.SEEDED_RADIUS
        for (k, t), sk in self.skeletons.items():
            if t == th:
                d = float(np.max(np.abs(self.unit_of(k) - u)))
                if d <= dist:
                    best, dist = sk, d
        return best

    def _trace_seeded(self, keys, force):
        """Full traces of ``keys``: from the curves of a set traced with the scan nearby (SEEDED_RADIUS)
        where there is one and ``force`` is not set, else with the scan; the branch derivatives with them."""
        self.evaluations += len(keys)
        pairs = [(k, th) for k in keys for th in self.thetas]
        args = []
        for k, th in pairs:
            pert = self._perturbations(k) if self.derivatives == "branch" else ((), ())
            args.append((self.case, th, self.H_over_d_range, self.n, overrides_for(self.params, k), self.seed_depths,
                         self.trace_options, *pert, self._points[th], self.delta,
                         None if force else self._skeleton_near(k, th)))
        got = dict(zip(pairs, self._map(_seeded_task, args)))
        why = self.counts["seeded_failed_because"]
        for k in keys:
            J = np.full((len(self.frame), len(self.params)), np.nan)
            scanned = True
            for th in self.thetas:
                _, sk, Jt, how = got[(k, th)]
                if Jt is not None:
                    J[self._rows[th]] = Jt
                if how == "seeded":
                    self.counts["seeded"] += 1
                    scanned = False
                else:
                    if how != "scan":
                        self.counts["seeded_failed"] += 1
                        reason = how.split(": ", 1)[1]
                        why[reason] = why.get(reason, 0) + 1
                    if sk is not None:
                        self.skeletons[(k, th)] = sk
            if self.derivatives == "branch":
                self.sens[k] = J
            self.counts["full"] += 1
            rows = compare_points(self.frame, {th: got[(k, th)][0] for th in self.thetas}, self.delta)
            ids = [(0, float(th), int(b)) for th, b in zip(rows["theta_deg"], rows["branch_nearest"])]
            # "full": every inclination traced with the scan (what the answer is reported from)
            self.rcache[k] = (rows[self.column].to_numpy(float), ids, "full" if scanned else "seeded")
            self._note(f"{self.evaluations} parameter sets traced, {self.counts['seeded']} curves from a nearby set's")

    @property
    def _points(self):
        """θ → the data rows at θ (dicts), what a worker needs to differentiate their residuals."""
        if not hasattr(self, "_points_cache"):
            self._points_cache = {th: self.frame.iloc[self._rows[th]].to_dict("records") for th in self.thetas}
        return self._points_cache

    @property
    def _rows(self):
        return {th: np.flatnonzero(self.frame["theta_deg"].to_numpy(float) == th) for th in self.thetas}

    def _perturbations(self, key):
        """(overrides at u + h e_k for each k, the steps h): one-sided, inside the bounds."""
        u = self.unit_of(key)
        perturbed, steps = [], []
        for k in range(len(u)):
            h = self.diff_step if u[k] + self.diff_step <= 1.0 else -self.diff_step
            v = u.copy()
            v[k] += h
            perturbed.append(overrides_for(self.params, self.values_of(v)))
            steps.append(h)
        return perturbed, steps

    def _map(self, fn, args):
        """fn(*a) for each a, in order, in the pool when there is one and more than one task."""
        if self._pool is not None and len(args) > 1:
            out = [None] * len(args)
            for i, res in self._pool.map_unordered(fn, args):
                out[i] = res
            return out
        return [fn(*a) for a in args]

    def residuals_many(self, value_sets):
        return [r for r, _ in self.evaluate(value_sets)]

    def point_metrics(self, values):
        return metrics(self.rows(values))

    def residuals(self, values):
        return self.residuals_many([values])[0]

    def chi2(self, values, full=False):
        r = self.evaluate([values], full=full)[0][0]
        return float(r @ r)

    # --- unit box ------------------------------------------------------------
    def values_of(self, u):
        return [p.from_unit(x) for p, x in zip(self.params, u)]

    def unit_of(self, values):
        return np.array([p.to_unit(v) for p, v in zip(self.params, values)])

    def _r_unit(self, u):
        return self.residuals(self.values_of(u))

    def jacobian(self, u, central=False, info=None, cols=None):
        """∂r/∂u: along the nearest branches (``derivatives="branch"``, not ``central``), else differenced.

        The branch derivative comes with the full trace at u (no more parameter sets); rows it does
        not cover (a nearest point at a fold end of its branch) and ``central=True`` are differenced
        (:meth:`differenced_jacobian`): finite differences (step ``diff_step`` in the unit box),
        evaluated together.

        A difference must not straddle a switch of a point's nearest stable branch (the residual
        has a kink or a jump there): per point, a side on which the nearest branch is the one at u
        is used — both sides (central) when both are, the other side when one switches; when both
        switch, the side with the smaller change.  ``info`` (a dict) receives ``straddled`` (points
        whose derivative had to avoid a switch) and ``J_forward``/``J_backward``.  ``cols``: only
        these columns are computed (the others are zero).
        """
        u = np.asarray(u, float)
        cols = list(range(len(u))) if cols is None else list(cols)
        if self.derivatives == "branch" and not central:
            key = self._key(self.values_of(u))
            self.evaluate([list(key)])
            Jb = self.sens.get(key)
            if Jb is not None and self.rcache[key][2] in ("full", "seeded"):
                J = np.zeros_like(Jb)
                J[:, cols] = Jb[:, cols]
                bad = ~np.all(np.isfinite(J), axis=1)
                if not bad.any():
                    self.counts["jacobian_branch"] += 1
                    return J
                # a point whose nearest point is a fold end of its branch: differenced (its rows only)
                Jd = self.differenced_jacobian(u, central, info, cols)
                J[bad] = Jd[bad]
                self.counts["jacobian_differences"] += 1
                return J
        self.counts["jacobian_differences"] += 1
        return self.differenced_jacobian(u, central, info, cols)

    def differenced_jacobian(self, u, central=False, info=None, cols=None):
        """∂r/∂u by branch-aware finite differences (see :meth:`jacobian`)."""
        u = np.asarray(u, float)
        h = self.diff_step
        sets, steps = [], []
        cols = list(range(len(u))) if cols is None else list(cols)
        for k in range(len(u)):
            for sgn in (+1, -1):
                step = sgn * h
                if not 0.0 <= u[k] + step <= 1.0:
                    step = -step  # stay inside the bounds
                v = u.copy()
                v[k] += step
                sets.append(self.values_of(v))
                steps.append(step)
        if not central:
            # forward differences first; the other side only for the columns that need it
            base, ids0 = self.evaluate([self.values_of(u)])[0]
            fwd = {k: r for k, r in zip(cols, self.evaluate([sets[2 * k] for k in cols]))}
            need = [k for k in cols if any(a != b for a, b in zip(fwd[k][1], ids0))]
            bwd = dict(zip(need, self.evaluate([sets[2 * k + 1] for k in need])))
        else:
            base, ids0 = self.evaluate([self.values_of(u)])[0]
            got = self.evaluate([sets[2 * k + j] for k in cols for j in (0, 1)])
            fwd = {k: got[2 * i] for i, k in enumerate(cols)}
            bwd = {k: got[2 * i + 1] for i, k in enumerate(cols)}
        J = np.zeros((self.frame.shape[0], len(u)))
        Jf, Jb = np.full_like(J, np.nan), np.full_like(J, np.nan)
        straddled = set()
        for k in cols:
            rf, idf = fwd[k]
            hf = steps[2 * k]
            Jf[:, k] = (rf - base) / hf
            if k in bwd:
                rb = bwd[k][0]
                hb = steps[2 * k + 1]
                Jb[:, k] = (rb - base) / hb
            for i in range(J.shape[0]):
                same_f = idf[i] == ids0[i]
                same_b = k in bwd and bwd[k][1][i] == ids0[i]
                if k not in bwd:
                    J[i, k] = Jf[i, k]
                elif same_f and same_b:
                    J[i, k] = (rf[i] - rb[i]) / (hf - hb) if hf != hb else Jf[i, k]
                elif same_f or same_b:
                    J[i, k] = Jf[i, k] if same_f else Jb[i, k]
                    straddled.add(i)
                else:
                    J[i, k] = Jf[i, k] if abs(rf[i] - base[i]) <= abs(rb[i] - base[i]) else Jb[i, k]
                    straddled.add(i)
        if info is not None:
            info.update(straddled=sorted(straddled), J_forward=Jf, J_backward=Jb)
        return J

    # --- the search --------------------------------------------------------------
    def grid_stage(self, k, design=0, seed=0):
        """χ² at the case's values, on a k^p grid of cell centres of the unit box, and at ``design``
        points of a scrambled Sobol sequence (space-filling: no region of the box is left out)."""
        start = [p.value_of(self.case) for p in self.params]
        axes = [(np.arange(k) + 0.5) / k for _ in self.params] if k > 0 else []
        units = [np.array(u) for u in np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(self.params), -1).T] \
            if axes else []
        if design > 0:
            from scipy.stats import qmc

            units += list(qmc.Sobol(d=len(self.params), scramble=True, seed=seed).random(int(design)))
        sets = [start] + [self.values_of(u) for u in units]
        chi = [float(r @ r) for r in self.residuals_many(sets)]
        kinds = ["start"] + ["grid"] * (len(units) - max(design, 0)) + ["sobol"] * max(design, 0)
        return [{"values": [float(v) for v in s], "chi2": c, "is_start": i == 0, "kind": kind}
                for i, (s, c, kind) in enumerate(zip(sets, chi, kinds))]

    def local(self, values0, max_nfev=30, fixed=None, watch=None):
        """Bounded least squares from ``values0``; ``fixed`` = {index: unit value} holds parameters;
        ``watch(u, r)`` is called after each misfit evaluation (it may raise to stop the run)."""
        from scipy.optimize import least_squares

        u0 = np.clip(self.unit_of(values0), 1e-9, 1 - 1e-9)
        if not fixed:
            def fun(u):
                r = self._r_unit(u)
                if watch is not None:
                    watch(u, r)
                return r
            return least_squares(fun, u0, jac=lambda u: self.jacobian(u), bounds=(0.0, 1.0), method="trf",
                                 x_scale=1.0, max_nfev=max_nfev, ftol=self.ftol, xtol=self.xtol, gtol=1e-10)
        free = [k for k in range(len(u0)) if k not in fixed]

        def full(w):
            u = u0.copy()
            for k, val in fixed.items():
                u[k] = val
            u[free] = w
            return u

        sol = least_squares(lambda w: self._r_unit(full(w)), u0[free], jac=lambda w: self.jacobian(full(w), cols=free)[:, free],
                            bounds=(0.0, 1.0), method="trf", x_scale=1.0, max_nfev=max_nfev, ftol=self.ftol,
                            xtol=self.xtol, gtol=1e-10)
        sol.x = full(sol.x)
        return sol

    def _run_from(self, v0, max_nfev, why, others=()):
        """A local run from v0; it stops early where it comes within JOIN of the end of one of the
        ``others`` (earlier runs) with no lower χ²: from there it can only reach the same minimum."""
        self._note(f"least squares from {', '.join(f'{p.name}={v:.4g}' for p, v in zip(self.params, v0))} ({why})")
        ends = [(np.asarray(o["u"], float), o["chi2"], i) for i, o in enumerate(others)]
        seen = {"n": 0}

        def watch(u, r):
            seen["n"] += 1
            c = float(r @ r)
            for uo, co, i in ends:
                if np.max(np.abs(np.asarray(u) - uo)) <= JOIN and c >= co - 1e-9:
                    raise _Joined(np.array(u, float), c, i)

        try:
            sol = self.local(v0, max_nfev, watch=watch if ends else None)
        except _Joined as j:
            return {"start": list(v0), "end": self.values_of(j.u), "chi2": j.chi2, "nfev": seen["n"], "njev": 0,
                    "status": -10, "message": f"joined the basin of local run {j.run + 1} (within {JOIN:g} of its "
                                              f"end, no lower chi2): stopped", "why": why, "u": j.u}
        return {"start": list(v0), "end": self.values_of(sol.x), "chi2": float(2 * sol.cost), "nfev": int(sol.nfev),
                "njev": int(sol.njev or 0), "status": int(sol.status), "message": str(sol.message), "why": why,
                "u": sol.x}

    def minimum_test(self, u, J, r):
        """χ² decrease a Gauss–Newton step would promise from u (free directions only): ≈ 0 at a minimum."""
        g = J.T @ r
        free = [k for k in range(len(u)) if not ((u[k] <= 1e-6 and g[k] > 0) or (u[k] >= 1 - 1e-6 and g[k] < 0))]
        if not free:
            return 0.0
        Jf = J[:, free]
        step, *_ = np.linalg.lstsq(Jf, -r, rcond=None)
        return float(r @ r - np.sum((r + Jf @ step) ** 2))

    def run(self, grid=3, starts=2, max_nfev=30, design=8, profile=True, basin=BASIN, extra_starts=3):
        t0 = time.perf_counter()
        table = self.grid_stage(grid, design)
        ranked = sorted(table, key=lambda r: r["chi2"])
        # starts from the best *distinct* basins: a design point next to a better one is not another start
        chosen = []
        for row in ranked:
            u = self.unit_of(row["values"])
            if all(np.max(np.abs(u - self.unit_of(c))) > basin for c in chosen):
                chosen.append(row["values"])
            if len(chosen) >= max(1, starts):
                break
        runs = []
        for v0 in chosen:
            runs.append(self._run_from(v0, max_nfev, "design", others=runs))
        # a run that stopped before a minimum (the gradient test fails) is continued from where it stopped
        warnings = []
        for _ in range(extra_starts):
            best = min(runs, key=lambda r: r["chi2"])
            J = self.jacobian(best["u"], central=self.derivatives != "branch")
            gain = self.minimum_test(best["u"], J, self.residuals(best["end"]))
            best["gn_gain"] = gain
            if gain > MIN_GAIN:
                runs.append(self._run_from(best["end"], max_nfev, f"continued: a Gauss-Newton step promised "
                                                                  f"Δχ² = {gain:.3g}"))
                continue
            # the final check: no design point may be better than the answer
            lower = [row for row in ranked if row["chi2"] < best["chi2"] - 1e-9
                     and all(row["values"] != rr["start"] for rr in runs)]
            if not lower:
                break
            runs.append(self._run_from(lower[0]["values"], max_nfev, "a design point had a lower χ²"))
        best = min(runs, key=lambda r: r["chi2"])
        start_values = table[0]["values"]
        chi2_start = table[0]["chi2"]
        # the optimum may be a design point if no local run improved on it
        if ranked[0]["chi2"] < best["chi2"]:
            warnings.append(f"search: the design point {ranked[0]['values']} has χ² {ranked[0]['chi2']:.4g}, lower "
                            f"than every local run ({best['chi2']:.4g}); reporting it")
            best = {"end": ranked[0]["values"], "chi2": ranked[0]["chi2"], "u": self.unit_of(ranked[0]["values"])}
        u = np.asarray(best["u"], float)
        values = self.values_of(u)
        r = self.evaluate([values], full=True)[0][0]  # the answer's misfit from a full trace, as fit-points.csv
        chi2 = float(r @ r)
        info: dict = {}
        J = self.jacobian(u, central=True, info=info)
        # the derivative along the branches against the central differences at the answer
        branch_check = {}
        if self.sens.get(self._key(values)) is not None:
            Jbr = self.jacobian(u)
            with np.errstate(invalid="ignore", divide="ignore"):
                branch_check = {pp.name: float(np.linalg.norm(Jbr[:, k] - J[:, k]) / np.linalg.norm(J[:, k]))
                                for k, pp in enumerate(self.params)}
        n, p = J.shape
        dof = max(n - p, 1)
        red = chi2 / dof
        p_value = _chi2_sf(chi2, dof)
        gain = self.minimum_test(u, J, r)
        if p_value < POOR_P:
            warnings.append(f"poor fit: χ² = {chi2:.4g} for {dof} degrees of freedom, p = {p_value:.2g} < {POOR_P:g}: "
                            "the model with these parameters does not describe the data within their uncertainties")
        if gain > MIN_GAIN:
            warnings.append(f"no minimum: a Gauss-Newton step from the answer promises Δχ² = {gain:.3g} (> {MIN_GAIN:g}); "
                            "the search stopped before a minimum")
        jf, jb = info["J_forward"], info["J_backward"]
        with np.errstate(invalid="ignore", divide="ignore"):
            col = np.linalg.norm(jf - jb, axis=0) / np.maximum(np.linalg.norm(jf, axis=0), np.linalg.norm(jb, axis=0))
        if np.any(col > JACOBIAN_MISMATCH):
            warnings.append(f"inconsistent Jacobian: one-sided differences either side of the answer differ by "
                            f"{np.nanmax(col):.0%} (a branch switch or a jump next to the answer); "
                            "the Jacobian intervals are not reliable there")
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
                "ci95_jacobian": _interval(pp, v, su * math.sqrt(scale)),
                "at_bound": bool(u[k] < 1e-6 or u[k] > 1 - 1e-6), "note": pp.note,
            })
        profiles = []
        if profile:
            thr = CHI2_95_1 * scale
            self._prefetch_profiles(u, cov_u, math.sqrt(scale))
            for k, pp in enumerate(self.params):
                su = math.sqrt(cov_u[k, k]) if np.isfinite(cov_u[k, k]) and cov_u[k, k] > 0 else 0.05
                lo, hi, pts, better = self.profile(k, u, chi2, thr, su * math.sqrt(scale), cov_u, max_nfev)
                profiles.append(pts)
                params[k]["ci95_profile"] = [lo, hi]
                jl, jh = params[k]["ci95_jacobian"]
                width = max(hi - lo, jh - jl, 1e-300)
                params[k]["intervals_differ"] = bool(abs(lo - jl) > 0.1 * width or abs(hi - jh) > 0.1 * width)
                # the summary's interval: the profile one (it follows the misfit, not its linearisation)
                params[k]["ci95"] = [lo, hi]
                if better is not None and better[0] < chi2 - PROFILE_BETTER:
                    warnings.append(f"search: re-minimising along {pp.name} found χ² {better[0]:.4g} < {chi2:.4g} at "
                                    f"{better[1]}; the reported answer is not the global minimum")
        m_start, m_best = self.point_metrics(start_values), self.point_metrics(values)
        est = FitEstimate(
            parameters=params, chi2_start=chi2_start, chi2_best=chi2, n_points=n, dof=dof, reduced_chi2=red,
            covariance=cov_v.tolist(), correlation=corr.tolist(), condition_number=cond,
            singular_values=sv.tolist(), grid=table,
            starts=[{k2: v2 for k2, v2 in rr.items() if k2 != "u"} for rr in runs], evaluations=self.evaluations,
            seconds=time.perf_counter() - t0,
            ci_scaling=f"Jacobian: cov = (J^T J)^-1 x max(1, reduced chi2) = x {scale:.4g}; ci95_unscaled uses "
                       f"(J^T J)^-1; profile: chi2 re-minimised over the other parameters rises by "
                       f"{CHI2_95_1:g} x {scale:.4g}; ci95 is the profile interval",
            metrics_start=m_start, metrics_best=m_best, p_value=p_value, warnings=warnings, gauss_newton_gain=gain,
            straddled_points=[int(i) for i in info["straddled"]], profiles=profiles,
            evaluation_counts={**self.counts, "local_failed_because": dict(self.counts["local_failed_because"]),
                               "seeded_failed_because": dict(self.counts["seeded_failed_because"])},
            jacobian_branch_vs_differences=branch_check)
        return est

    def _profile_guess(self, k, u_best, t, cov_u):
        """The Jacobian's linear prediction of the profile of parameter k at u_k = t."""
        guess = np.asarray(u_best, float).copy()
        if np.isfinite(cov_u).all() and cov_u[k, k] > 0:
            guess = guess + cov_u[:, k] / cov_u[k, k] * (t - u_best[k])
        guess[k] = t
        return np.clip(guess, 0, 1)

    def _prefetch_profiles(self, u_best, cov_u, sqrt_scale):
        """The first point of every profile side and its first Gauss–Newton step, evaluated together
        (the profiles then find them cached): 2p parameter sets per batch instead of one at a time,
        so the workers are busy (the two inclinations' traces differ in cost ~2×)."""
        p = len(u_best)
        if p < 2:
            return
        guesses = []
        for k in range(p):
            su = math.sqrt(cov_u[k, k]) if np.isfinite(cov_u[k, k]) and cov_u[k, k] > 0 else 0.05
            for sgn in (-1, +1):
                su_s = su * sqrt_scale  # as the profile computes it: the same floats hit the cache
                t = float(np.clip(u_best[k] + sgn * Z95 * su_s, 0.0, 1.0))
                if t != u_best[k]:
                    guesses.append((k, self._profile_guess(k, u_best, t, cov_u)))
        self.evaluate([self.values_of(g) for _, g in guesses])
        steps = []
        for k, g in guesses:
            free = [j for j in range(p) if j != k]
            r = self.residuals(self.values_of(g))
            Jf = self.jacobian(g, cols=free)[:, free]
            step, *_ = np.linalg.lstsq(Jf, -r, rcond=None)
            new = g.copy()
            new[free] = np.clip(g[free] + step, 0.0, 1.0)
            if float(r @ r) - float(np.sum((r + Jf @ (new[free] - g[free])) ** 2)) >= PROFILE_GAIN:
                steps.append(new)
        if steps:
            self.evaluate([self.values_of(g) for g in steps])

    def _minimise_free(self, u, free):
        """χ² minimised over the ``free`` unit coordinates from u by Gauss–Newton (bounded by clipping).

        Each step costs one parameter set (the branch derivative comes with it; see :meth:`jacobian`);
        it stops when a step promises less than PROFILE_GAIN or does not lower χ².  From the Jacobian's
        linear prediction of the profile that is usually the first step: a quadratic misfit needs none.
        """
        u = np.asarray(u, float).copy()
        r = self.residuals(self.values_of(u))
        c = float(r @ r)
        for _ in range(PROFILE_NFEV):
            Jf = self.jacobian(u, cols=free)[:, free]
            step, *_ = np.linalg.lstsq(Jf, -r, rcond=None)
            new = u.copy()
            new[free] = np.clip(u[free] + step, 0.0, 1.0)
            gain = c - float(np.sum((r + Jf @ (new[free] - u[free])) ** 2))
            if gain < PROFILE_GAIN:
                break
            r2 = self.residuals(self.values_of(new))
            c2 = float(r2 @ r2)
            if c2 >= c:
                half = u.copy()
                half[free] = 0.5 * (u[free] + new[free])
                r2 = self.residuals(self.values_of(half))
                c2 = float(r2 @ r2)
                if c2 >= c:
                    break
                new = half
            u, r, c = new, r2, c2
        return u

    def profile(self, k, u_best, chi2_best, thr, su, cov_u, max_nfev):
        """Profile-likelihood interval of parameter k: where min over the others of χ² = χ²_best + thr.

        Each side: the crossing of √(χ²_prof − χ²_best) = √thr (linear in u_k for a quadratic misfit)
        by the secant method from the Jacobian's guess, bracketed, clipped to the bounds.
        Returns (lo, hi) in parameter values, the profile points, and a better point if one was found.
        """
        p = len(u_best)
        pts, better = [], None

        def prof(t):
            nonlocal better
            if p == 1:
                uu = np.array([t])
            else:
                uu = self._minimise_free(self._profile_guess(k, u_best, t, cov_u), [j for j in range(p) if j != k])
            c = self.chi2(self.values_of(uu))
            pts.append({"u": [float(x) for x in uu], "values": self.values_of(uu), "chi2": c})
            if better is None or c < better[0]:
                better = (c, self.values_of(uu))
            return math.sqrt(max(c - chi2_best, 0.0)) - math.sqrt(thr)

        ends = []
        for sgn in (-1, +1):
            edge = 0.0 if sgn < 0 else 1.0
            a, fa = u_best[k], -math.sqrt(thr)
            b = float(np.clip(u_best[k] + sgn * Z95 * su, 0.0, 1.0))
            fb = prof(b) if b != a else -math.sqrt(thr)
            grow = 0
            while fb < 0 and b != edge and grow < 4:  # not yet outside the interval: step further out
                a, fa = b, fb
                b = float(np.clip(b + sgn * max(abs(b - u_best[k]), 1e-3), 0.0, 1.0))
                fb = prof(b)
                grow += 1
            if fb < 0:
                ends.append(edge)  # χ² did not rise enough even ~30 σ out: not bounded on this side
                continue
            for _ in range(PROFILE_ITERATIONS):
                c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
                if not min(a, b) < c < max(a, b):
                    c = 0.5 * (a + b)
                fc = prof(c)
                if abs(fc) < PROFILE_FTOL or abs(b - a) < 1e-4:
                    a = b = c
                    break
                if fc < 0:
                    a, fa = c, fc
                else:
                    b, fb = c, fc
            ends.append(0.5 * (a + b) if a != b else a)
        pp = self.params[k]
        lo, hi = pp.from_unit(min(ends)), pp.from_unit(max(ends))
        return lo, hi, {"name": pp.name, "points": pts}, (better if better is not None else None)


class _Joined(Exception):
    """A local run reached the basin of an earlier one (see :meth:`Fitter._run_from`)."""

    def __init__(self, u, chi2, run):
        super().__init__(run)
        self.u, self.chi2, self.run = u, chi2, run


def _chi2_sf(x, dof):
    from scipy.stats import chi2

    return float(chi2.sf(x, dof))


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
