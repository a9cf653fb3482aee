"""Richardson-extrapolated curves, folds and jumps of one traced inclination (issue 15).

A sweep traces each inclination on one grid of n points (the trace grid,
:func:`chutecli.numerics.grids.trace_grid`).  The box scheme is second order
on every member of that grid family, so a quantity q read on the curve of the
n-point equations and on the curve of the (2n − 1)-point equations (every cell
halved) extrapolates to q∞ ≈ q_f + (q_f − q_n)/3 (docs/model.md §7) — provided
both values belong to *the same point* of the curve.  How a traced point is
matched with a point of the finer curve:

- a curve point is carried to the fine grid and re-converged at the same
  ln(H/d) where the curve moves with the depth (|dp/ds| ≥ :data:`FIXED_DEPTH_SLOPE`)
  and at a curve's end on the H/d range boundary,
  and on the hyperplane through it normal to its tangent near an H/d turning
  point (where a solve at fixed depth is ill-conditioned or has no solution);
  then H/d, m_T*, ṁ*, u*_slip and ν̄ are extrapolated (H/d is unchanged at fixed depth).
  Where the normal-plane corrector finds no state from any start (it is undamped; under the
  asymptotic surface it cycles on the clustered grids), the point is solved at its own depth by
  damped Newton instead, on every grid of its row, and gets its own order check;
- a fold or extremum (an event: dp/ds, dṁ*/ds or dm_T*/ds = 0) is located
  again on the fine curve, and its H/d, m_T*, ṁ* extrapolated;
- a jump is recomputed on the fine curve (the fold it starts from, the state
  at the same ṁ* on the branch it lands on, and the one at the overshoot
  feed for the front speed) and every one of its numbers extrapolated.

The observed order log₂((q_c − q_n)/(q_n − q_f)), with q_c on the grid of
(n + 1)/2 points, is checked at every event and jump and at every
:data:`ORDER_CHECK_EVERY`-th curve point, and there the error of the
extrapolation R(n, 2n − 1) is estimated from R((n + 1)/2, n) (the next term
of the expansion is h⁴, :data:`ROMBERG_ORDER`).  Where the order is outside
:data:`ORDER_RANGE` or the estimate above :data:`REFINE_ESTIMATE`, the row is
solved on a third grid of 4n − 3 points and, where n, 2n − 1 and 4n − 3 show
the order (the same check), its values are Romberg's second step
(:func:`romberg`: h² and h⁴ removed); where they do not, the values are the
4n − 3-point grid's, not extrapolated, and the row says so (``extrapolated``
false).  A row's ``grids`` names the grids its values come from ("161/321",
"161/321/641", or one grid's N).  The point's own locked fraction and regime
are the n-point state's.

Cost (issue 15): at fixed depth a damped Newton solve at that depth (the compiled loop of
:mod:`chutecli.numerics.compiled.newton`), on the normal plane and while locating, the
continuation's bordered corrector compiled (:class:`_Corrector`, the same iteration to round-off);
the carried states, the levels' functionals and a jump's overshoot state (located from that grid's
landing state, as on the trace grid) are arranged so that the Python around the kernels costs
little next to their arithmetic on the finer grid.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..model import free_surface
from ..model.equations import volume_fraction_from_logit
from ..numerics import discretisation as disc
from ..numerics.continuation import Continuation, Point, illinois
from ..numerics.family import ChuteFamily
from ..numerics.grids import ORDER, trace_grid
from ..numerics.newton import NEWTON_DEFAULTS
from ..numerics.steady import DiscreteProblem, NewtonOptions, max_step
from ..tracing import TRACE_DEFAULTS
from .branches import crossing, multiplicity_intervals, split_branches

#: A curve point is re-converged at fixed ln(H/d) where |dp/ds| of its unit tangent is at least this
#: (the curve moves mostly with the depth there); nearer an H/d turning point, on the normal plane.
FIXED_DEPTH_SLOPE = 0.3
#: The fixed-depth fallback of a point the normal-plane corrector finds no state for is taken only
#: where |dp/ds| is at least this: at an H/d turning point the depth does not fix the state (the
#: Jacobian at fixed depth is near singular, and the other arm is at the same depth).  The
#: asymptotic surface's rows that need it have |dp/ds| ≈ 0.115.
FALLBACK_MIN_SLOPE = 0.05

#: Observed orders accepted before an extrapolation is trusted (the box scheme's is 2).
ORDER_RANGE = (1.5, 3.0)

#: The order is checked on every this-many-th curve point (and on every event and jump).
ORDER_CHECK_EVERY = 8

#: The order of the box scheme's next error term: the expansion is in even powers (a centred scheme; the
#: cell moments keep it smooth as the lock point crosses nodes).  Measured on rough 19°, loose curve at
#: H/d 44–60, where R(161, 321) is up to 2.0e-4 off the truth: its error is 14–19 times R(321, 641)'s
#: (16 for h⁴, 8 for h³), and R(321, 641) + (R(321, 641) − R(161, 321))/15 is within 2e-6.
ROMBERG_ORDER = 4

#: A row is solved on the third grid (4n − 3 points) where the estimated error of R(n, 2n − 1),
#: |R(n, 2n − 1) − R((n + 1)/2, n)|/(2^4 − 1) relative, exceeds this (or the order check fails):
#: a fifth of the 1e-4 aimed at, as the estimate was up to 1.7× low where the (n + 1)/2-point grid is
#: not yet in the asymptotic range (rough 19°, H/d 44–60: estimated 1.2e-4, off by 2.0e-4).
REFINE_ESTIMATE = 2e-5

#: Residual to which a curve point is re-converged on the finer and coarser grids, instead of
#: numerics.tolerance: those values enter only the h² correction, and from the previous point's
#: shifted state one Newton step gets there (a residual of 4e-6 moved m_T*, ṁ*, H/d, u*_slip, ν̄ by
#: ≤ 5e-7 relative against full convergence, smooth 16°, H/d 1–60; tests/integration/test_sweep_accuracy.py
#: checks it), which halves the cost.  Events and jumps are located at numerics.tolerance.
POINT_TOL = 1e-5

#: An extrapolation whose correction |q_f − q_n|/3 is below this (relative) is accepted whatever the
#: observed order: the coarsest grid (81 points) is not always in the asymptotic range for the small
#: corrections (smooth 15.5°, H/d 27–36 on the normal plane: H/d and m_T* corrections 2–3e-5 show
#: orders 1.2–1.5 from 81/161/321 but 2.05 from 321/641/1281, and the extrapolation from 161/321 is
#: within 3e-7 there), and even a correction wrong by its whole size leaves the value 2× inside the
#: 1e-4 aimed at.
CORRECTION_EXEMPT = 5e-5

#: Differences q_c − q_n and q_n − q_f smaller than this (relative to |q|) are round-off, too small to
#: measure an order from; the order check passes on them.
ORDER_NOISE = 1e-9

#: A level g = target is located to |g − target| ≤ this × |target| (far below the 1e-4 aimed at).
LEVEL_TOL = 1e-12

#: The same for a jump's landing and overshoot states on the grids other than the trace grid: they enter
#: only differences between grids (≥ 1e-6 relative), and one Newton step fewer halves what locating costs.
JUMP_LEVEL_TOL = 1e-10

#: Iterations allowed to the damped Newton that re-converges a point at fixed depth on another grid
#: (:meth:`Level.at_depth`): the bordered corrector's 8 (TRACE_DEFAULTS), and a few for step halving.
#: Few on purpose: from the carried state Newton converges in 1–3; one that needs many has left the
#: point's neighbourhood (another state at the same depth may be there), and the row says so.
AT_DEPTH_MAXITER = 12

#: The quantities extrapolated at a curve point (CSV column → value on a level).
POINT_QUANTITIES = ("H_over_d", "m_T_star", "mdot_star", "u_slip_star", "nu_mean")


def carry(v, old: disc.Grid, new: disc.Grid):
    """A state or tangent carried to another grid, linear in each of the five fields (np.interp's values,
    to round-off)."""
    left, weight = _interpolation(old, new)
    f = v.reshape(-1, disc.NFIELDS)
    return (f[left] * (1.0 - weight) + f[left + 1] * weight).reshape(-1)


_INTERPOLATIONS = {}


def _interpolation(old: disc.Grid, new: disc.Grid):
    """(left node, weight of the right one) for every node of ``new`` in the cells of ``old``, kept per pair
    of grids: np.interp on five fields and the join cost more than a Newton step's arithmetic on the
    finer grid, once per carried point (issue 15)."""
    key = (id(old), id(new))
    hit = _INTERPOLATIONS.get(key)
    if hit is not None and hit[0] is old and hit[1] is new:
        return hit[2]
    Y0, Y = np.asarray(old.Y, dtype=float), np.asarray(new.Y, dtype=float)
    left = np.clip(np.searchsorted(Y0, Y, side="right") - 1, 0, Y0.size - 2)
    weight = np.clip((Y - Y0[left]) / (Y0[left + 1] - Y0[left]), 0.0, 1.0)[:, None]
    if len(_INTERPOLATIONS) > 64:
        _INTERPOLATIONS.clear()
    _INTERPOLATIONS[key] = (old, new, (left, weight))
    return left, weight


class _Family(ChuteFamily):
    """The chute family on one level, its functionals by the level's trapezium weights where the surface
    has no tail (ChuteFamily.functionals to round-off, complex-safe): every Point made while locating on
    a finer grid evaluates them twice, once with a complex step, and numpy's trapezoid with its
    differences and one ν per functional cost as much as a compiled Newton step there (issue 15)."""

    def __init__(self, prm, grid, smoothing=0.0):
        super().__init__(prm, grid, smoothing)
        h = np.diff(grid.Y)
        self.trapezium = np.concatenate([h, [0.0]]) / 2.0 + np.concatenate([[0.0], h]) / 2.0
        self.has_tail = free_surface.condition(prm).has_tail
        self.root_sin = float(np.sqrt(prm.sin_theta))

    def functionals(self, x, p):
        if self.has_tail:
            return super().functionals(x, p)
        nu = volume_fraction_from_logit(x[..., 4::disc.NFIELDS], self.prm.nu0)
        A = np.exp(p)
        return {"holdup": A * (nu @ self.trapezium),
                "flow_rate": A**1.5 * self.root_sin * ((nu * x[..., 0::disc.NFIELDS]) @ self.trapezium),
                "ln_T_top": x[..., -4]}


class _Corrector(Continuation):
    """The continuation on one level, its corrector compiled where the kernels cover the family
    (:func:`chutecli.numerics.compiled.newton.bordered_correct`: the force-balance surface, the
    exact kink): the same Newton iteration on the same bordered system, step for step, to
    round-off.  Re-converging a traced point on another grid and locating an event or a level
    there are a few corrector solves each, and in Python the loop around the kernels (dispatch,
    the bordered elimination's small arrays) cost as much as the kernels (issue 15).  Elsewhere,
    and where the kernel meets an exactly singular band, :class:`Continuation`'s own corrector.

    ``correct`` returns ``lin`` None from the compiled path: the new tangent is the kernel's
    (:meth:`step_from`), nothing else here reads it."""

    def __init__(self, problem, **options):
        super().__init__(problem, **options)
        from ..numerics import compiled

        self._compiled = (compiled.enabled() and free_surface.condition(problem.prm).compiled
                          and problem.smoothing == 0.0)

    def _kernel(self, x0, p0, tx, tp, ds, w, start, want_tangent):
        if not self._compiled:
            return NotImplemented
        from ..numerics.compiled.newton import bordered_correct

        opts = self.opts
        return bordered_correct(x0, p0, tx, tp, w, opts["parameter_weight"], ds, start, self.problem.grid,
                                self.problem.prm, opts["tol"], opts["corrector_maxiter"], want_tangent)

    def correct(self, x0, p0, tx, tp, ds, w, start=None):
        res = self._kernel(x0, p0, tx, tp, ds, w, start, False)
        if res is NotImplemented:
            return super().correct(x0, p0, tx, tp, ds, w, start)
        return None if res is None else (*res[:3], None)

    def step_from(self, pt, ds):
        w = self._w(pt.x, pt.p)
        res = self._kernel(pt.x, pt.p, pt.tangent_x, pt.tangent_p, ds, w, None, True)
        if res is NotImplemented:
            return super().step_from(pt, ds)
        if res is None:
            return None
        x, p, its, tangent = res
        tx, tp = self._normalise(*tangent, w, (pt.tangent_x, pt.tangent_p))
        return self.point(x, p, tx, tp, pt.s + ds, its)


class Level:
    """The family, corrector and grid of one member of the trace grid family."""

    def __init__(self, case, prm, n_trace, n_points, trace_options=None, tol=None):
        self.n_points = int(n_points)
        self.grid = trace_grid(case, self.n_points, (n_trace - 1) / (self.n_points - 1))
        self.family = _Family(prm, self.grid, case.numerics.lock_smoothing)
        self.cont = _Corrector(self.family, **{**TRACE_DEFAULTS, **(trace_options or {}),
                                                 "tol": case.numerics.tolerance if tol is None else tol})
        self._newton = NewtonOptions(self.cont.opts["tol"], AT_DEPTH_MAXITER, case.numerics.lock_smoothing)

    def _newton_solve(self, prm, x0, options):
        """DiscreteProblem(prm, grid, options).solve(x0), straight to the compiled loop where the surface is
        compiled (a DiscreteProblem builds the numpy path's Jacobian colouring for its N first: ~0.2 s
        once per grid size and process, which that loop does not use)."""
        if self.cont._compiled:
            from ..numerics.compiled import newton as compiled_newton

            res = compiled_newton.solve(x0, self.grid, prm, options.tol, options.maxiter, max_step(self.grid.n_points),
                                        NEWTON_DEFAULTS["min_damping"], backend="compiled")
            if res is not None:
                return res
        return DiscreteProblem(prm, self.grid, options).solve(x0)

    def at_depth(self, x0, p):
        """The state at fixed ln(H/d) = ``p`` on this level from ``x0``: (x, p, iterations), or None.

        Damped Newton at that depth (:meth:`chutecli.numerics.steady.DiscreteProblem.solve`: the
        compiled loop where it applies, step halving on the residual norm), to this level's
        tolerance on the same scaled residual as the corrector's.  The bordered corrector with the
        border row e_p solves the same equations undamped; this one converges where that cycles
        (the asymptotic surface's tail resolved on the clustered grid) and skips the border."""
        prm = self.family.parameters(float(p))
        res = self._newton_solve(prm, x0, self._newton)
        if res.converged and res.iterations == 0:
            # at least one Newton step, as the corrector takes (it tests convergence after a step): a start
            # already within POINT_TOL is the previous point's state when two rows are the same point (a
            # curve's start and its end on the range boundary); unrefined it was 1.8e-6 off in m_T*
            # (not below round-off: a start at ~1e-15 would fail the line search and lose the row)
            first = self._newton_solve(prm, x0, replace(self._newton, tol=max(0.5 * res.residual_norm, 1e-13)))
            res = first if first.converged else res
        if not res.converged:
            return None
        return res.x, float(p), res.iterations

    def quantities(self, x, p):
        """H/d, m_T*, ṁ*, u*_slip = u*(0) and ν̄ = ∫ν dY of state ``x`` at p = ln(H/d).

        m_T* = A ∫ν dY and ṁ* = A^{3/2} (sinθ)^½ ∫ν u* dY by the trapezium rule (ChuteFamily.functionals,
        to round-off: its weights once, one ν), plus the tail above Y = 1 of a surface that has one."""
        u, z = x[0::disc.NFIELDS], x[4::disc.NFIELDS]
        nu = volume_fraction_from_logit(z, self.family.prm.nu0)
        nu_mean = float(self.family.trapezium @ nu)
        A = float(np.exp(p))
        if self.family.has_tail:
            f = self.family.functionals(x, p)
            holdup, flow = float(f["holdup"]), float(f["flow_rate"])
        else:
            holdup, flow = A * nu_mean, float(A**1.5 * self.family.root_sin * (self.family.trapezium @ (nu * u)))
        return {"H_over_d": A, "m_T_star": holdup, "mdot_star": flow, "u_slip_star": float(u[0]), "nu_mean": nu_mean}

    @staticmethod
    def at_fixed_depth(pt) -> bool:
        """Whether a traced point is re-converged at its own ln(H/d) (else on the normal plane): where the
        curve moves with the depth, and a curve's end on the H/d range boundary (it stays on it) or a seed."""
        return abs(pt.tangent_p) >= FIXED_DEPTH_SLOPE or pt.kind in ("boundary", "start")

    def carried(self, pt, grid, with_tangent=False, shift=None, fixed_depth=None):
        """The traced point ``pt`` (on ``grid``) re-converged on this level: (x, p, iterations), or None.

        At fixed ln(H/d) where the curve moves with the depth, else on the hyperplane through the
        carried point normal to its carried tangent.  ``with_tangent``: a continuation Point with
        its tangent and slopes on this level (to locate an event from), instead.  ``shift`` = (δx, δp):
        Newton starts from the carried point + shift (the previous point's difference between this
        level and the trace grid, which changes little from one point to the next) rather than
        from the carried point itself; the point solved for is the same.  ``fixed_depth``: None
        (:meth:`at_fixed_depth` decides), True (at the point's depth wherever it is).
        """
        x0 = carry(pt.x, grid, self.grid)
        t0 = carry(pt.tangent_x, grid, self.grid), pt.tangent_p
        if fixed_depth is None:
            fixed_depth = self.at_fixed_depth(pt)
        if fixed_depth:
            res = self.at_depth(x0 if shift is None else x0 + shift[0], pt.p)
        else:
            start = None if shift is None else (x0 + shift[0], pt.p + shift[1])
            res = self.cont.correct(x0, pt.p, *t0, 0.0, self.family.weights(x0, pt.p), start)
        if res is None:
            return None
        x, p, its = res[:3]
        if not with_tangent:
            return x, p, its
        return self.cont.point(x, p, *self.cont.tangent(x, p, t0), pt.s, its)

    def located(self, pt, name, target=None, tol=1e-9, level_tol=None):
        """From ``pt`` (a Point of this level's curve), the nearby point where dg/ds = 0 (``target``
        None: the extremum of functional g = ``name``, a fold if g = p) or where g = ``target``.

        Newton's method in arclength (a level) or the secant method on dg/ds (an extremum) first;
        should it fail, a sign change is bracketed by steps ±h along the curve (h from 1e-3, ×4 up to 1 in arclength) and located
        by the Illinois method in arclength, as the tracer locates its events.
        """
        def fn(q):
            return q.slopes[name] if target is None else q.values[name] - target

        f0 = fn(pt)
        if f0 == 0.0:
            return pt
        ftol = 0.0 if target is None else (LEVEL_TOL if level_tol is None else level_tol) * abs(target)
        if target is not None and pt.slopes[name] != 0.0:
            # Newton in arclength along the curve: g is monotone on a branch
            q = pt
            for _ in range(12):
                q = self.cont.step_from(q, -fn(q) / q.slopes[name])
                if q is None or q.slopes[name] == 0.0:
                    break
                if abs(fn(q)) <= ftol:
                    return q
        if target is None:
            # the secant method on dg/ds in arclength: the event moves O(h²) between grids
            a, fa, b = 0.0, f0, 1e-3
            for _ in range(10):
                q = self.cont.step_from(pt, b)
                if q is None or q.slopes[name] == fa:
                    break
                fb = q.slopes[name]
                if abs(b - a) <= tol or fb == 0.0:
                    return q
                a, fa, b = b, fb, b - fb * (b - a) / (fb - fa)
        h = 1e-3
        while h <= 1.0:
            for c in (h, -h):
                q = self.cont.step_from(pt, c)
                if q is None or fn(q) * f0 > 0:
                    continue
                left, right = (pt, q) if c > 0 else (q, pt)
                f_left, f_right = fn(left), fn(right)
                return illinois(lambda s: self.cont.step_from(left, s), fn, right.s - left.s, f_left, f_right,
                                tol, ftol, best=right, retry_midpoint=True)
            h *= 4.0
        return None


def observed_order(coarse, mid, fine):
    """log₂((q_c − q_n)/(q_n − q_f)) on grids whose cells halve, or NaN when either difference is
    round-off (:data:`ORDER_NOISE`) or they differ in sign."""
    d1, d2 = coarse - mid, mid - fine
    scale = ORDER_NOISE * max(abs(mid), 1e-300)
    if abs(d1) <= scale or abs(d2) <= scale or d1 * d2 <= 0:
        return float("nan")
    return float(np.log2(d1 / d2))


def order_ok(coarse: dict, mid: dict, fine: dict, names) -> tuple[bool, dict]:
    """(all measurable orders of ``names`` in ORDER_RANGE, the orders); round-off-level differences pass,
    a sign change of the differences above round-off fails."""
    orders, ok = {}, True
    for k in names:
        d1, d2 = coarse[k] - mid[k], mid[k] - fine[k]
        scale = 1e-7 * max(abs(mid[k]), 1e-300)  # below this both differences are too small to matter
        o = observed_order(coarse[k], mid[k], fine[k])
        orders[k] = o
        if (abs(d1) <= scale and abs(d2) <= scale) or abs(d2) / (2.0**ORDER - 1.0) <= CORRECTION_EXEMPT * abs(mid[k]):
            continue
        if not (ORDER_RANGE[0] <= o <= ORDER_RANGE[1]):
            ok = False
    return ok, orders


def extrapolate(mid: dict, fine: dict, names=POINT_QUANTITIES) -> dict:
    """q∞ = q_f + (q_f − q_n)/(2^p − 1) for every quantity (docs/model.md §7).

    ν̄ is moved with m_T*/(H/d) instead, so that m_T* = (H/d) ν̄ (+ the tail above the matching
    height under the asymptotic surface, the finer grid's) holds for the extrapolated values as on
    every grid; extrapolating it on its own would break that at the h³ level (~1e-6)."""
    out = {k: float(fine[k] + (fine[k] - mid[k]) / (2.0**ORDER - 1.0)) for k in names}
    if {"nu_mean", "m_T_star", "H_over_d"} <= set(names):
        out["nu_mean"] = float(fine["nu_mean"] + out["m_T_star"] / out["H_over_d"]
                               - fine["m_T_star"] / fine["H_over_d"])
    return out


def romberg(mid: dict, fine: dict, finest: dict, names=POINT_QUANTITIES) -> dict:
    """Romberg's second step on grids whose cells halve twice: R₁ = R(q_n, q_f), R₂ = R(q_f, q_ff)
    (:func:`extrapolate`, h² removed), q∞ ≈ R₂ + (R₂ − R₁)/(2^4 − 1) (h⁴ removed, :data:`ROMBERG_ORDER`).

    ν̄ is moved with m_T*/(H/d) from the finest grid's, as in :func:`extrapolate`."""
    r1, r2 = extrapolate(mid, fine, names), extrapolate(fine, finest, names)
    out = {k: float(r2[k] + (r2[k] - r1[k]) / (2.0**ROMBERG_ORDER - 1.0)) for k in names}
    if {"nu_mean", "m_T_star", "H_over_d"} <= set(names):
        out["nu_mean"] = float(finest["nu_mean"] + out["m_T_star"] / out["H_over_d"]
                               - finest["m_T_star"] / finest["H_over_d"])
    return out


def error_estimate(coarse: dict, mid: dict, fine: dict, names) -> float:
    """The largest relative error of R(q_n, q_f) estimated as |R(q_n, q_f) − R(q_c, q_n)|/(2^4 − 1): what
    Romberg's second step would change, if the next term of the expansion is h⁴."""
    worst = 0.0
    for k in names:
        r_coarse = mid[k] + (mid[k] - coarse[k]) / (2.0**ORDER - 1.0)
        r_fine = fine[k] + (fine[k] - mid[k]) / (2.0**ORDER - 1.0)
        worst = max(worst, abs(r_fine - r_coarse) / (2.0**ROMBERG_ORDER - 1.0) / max(abs(r_fine), 1e-300))
    return worst


def _uniform_points(case, trace, grid_points=None):
    """n, the uniform point count the trace grid was made with (a clustered grid has its cluster on top)."""
    n = int(grid_points or case.numerics.grid_points)
    if trace_grid(case, n) != trace.grid:
        raise ValueError(f"the trace grid ({trace.grid.n_points} points) is not the {n}-point trace grid: "
                         f"pass the grid_points it was traced with")
    return n


def row_key(curve, s):
    """The key of a curve point's row (curves.csv): its curve and arclength, as the analysis dedups them."""
    return curve, round(float(s), 12)


class _Extrapolator:
    """The levels of one trace and the extrapolated values of its points, events and jumps."""

    def __init__(self, case, trace, trace_options=None, grid_points=None):
        n = _uniform_points(case, trace, grid_points)
        self.trace = trace
        self._make = lambda points, tol=None: Level(case, trace.prm, n, points, trace_options, tol)
        self.base = self._make(n)
        self.fine = self._make(2 * n - 1)
        self.coarse = self._make((n + 1) // 2)
        self.fine_points = self._make(2 * n - 1, POINT_TOL)
        self.coarse_points = self._make((n + 1) // 2, POINT_TOL)
        self._finest = {}
        self.counts = {"points": 0, "points_extrapolated": 0, "events": 0, "events_extrapolated": 0,
                       "jumps": 0, "jumps_extrapolated": 0, "points_third_grid": 0, "events_third_grid": 0,
                       "jumps_third_grid": 0, "points_at_depth": 0}
        self.reasons = []

    def finest(self, points=False):
        """The third level, 4n − 3 points (to POINT_TOL for curve points), made when a row first needs it."""
        if points not in self._finest:
            self._finest[points] = self._make(4 * self.base.n_points - 3, POINT_TOL if points else None)
        return self._finest[points]

    def grid_points(self):
        return [self.coarse.n_points, self.base.n_points, self.fine.n_points]

    def grids(self, *levels):
        """A row's ``grids``: the point counts its values come from, "161/321/641"."""
        return "/".join(str(lv.n_points) for lv in levels)

    def _judge(self, coarse, mid, fine, names):
        """Whether R(mid, fine) is trusted: the order check against ``coarse`` passes and the estimated
        error of the extrapolation is within REFINE_ESTIMATE (else the row gets the third grid)."""
        return order_ok(coarse, mid, fine, names)[0] and error_estimate(coarse, mid, fine, names) <= REFINE_ESTIMATE

    def _third(self, mid, fine, finest, names, what, checked=None):
        """(values, extrapolated, grids) of a row solved on the third grid too; the order is checked
        on ``checked`` (default ``names``)."""
        ff = self.finest()
        if order_ok(mid, fine, finest, checked or names)[0]:
            return romberg(mid, fine, finest, names), True, self.grids(self.base, self.fine, ff)
        self.reasons.append(f"{what}: observed order outside {ORDER_RANGE} on {self.grids(self.base, self.fine, ff)} "
                            f"points (values of N = {ff.n_points})")
        return dict(finest), False, self.grids(ff)

    # --- curve points ------------------------------------------------------
    def _carried(self, level, pt, shifts, fixed_depth=None):
        """``pt`` re-converged on ``level`` from the first start that converges, (x, p, iterations) or None:
        the carried point + each shift of ``shifts`` in turn (None: the carried point itself).  Newton
        from the carried point alone can cycle where the asymptotic surface's tail is resolved on the
        clustered grid (smooth 16°, H/d 25–30: a 2-cycle of residuals 0.2, 3.7), from a nearby point's
        shift it converges.  ``fixed_depth``: as :meth:`Level.carried`."""
        for i, shift in enumerate(shifts):
            if any(shift is s for s in shifts[:i]):
                continue  # tried already
            r = level.carried(pt, self.trace.grid, shift=shift, fixed_depth=fixed_depth)
            if r is not None:
                return r
        return None

    def _carried_or_at_depth(self, level, pt, shifts):
        """(:meth:`_carried` on ``level``, fixed) where ``fixed`` says the state is the one at the point's
        depth: the undamped corrector on the normal plane found none from any start, and damped Newton
        at fixed depth did (:meth:`Level.at_depth`).  Where the curve is not near an H/d turning point
        that is as good a parametrisation of the curve (not within |dp/ds| < FALLBACK_MIN_SLOPE of
        one: there the row is flagged instead), but another one: a row solved so keeps it on
        every grid (the order check, the third grid).  On the asymptotic surface's clustered grids
        (smooth 16°, H/d 26.5–30, |dp/ds| 0.115) the corrector failed from the carried point at 40 of
        86 points on 321 and at 67 on 641 nodes, Newton at fixed depth converged at each in 3–9 steps."""
        r = self._carried(level, pt, shifts)
        if r is not None or Level.at_fixed_depth(pt) or abs(pt.tangent_p) < FALLBACK_MIN_SLOPE:
            return r, False
        r = self._carried(level, pt, shifts, fixed_depth=True)
        if r is not None:
            self.counts["points_at_depth"] += 1
        return r, r is not None

    def curve(self, k, curve):
        """{key: (values, extrapolated, grids)} for every point of one curve."""
        grid = self.trace.grid
        rows, shift = [], None
        for i, pt in enumerate(curve.points):
            mid = self.base.quantities(pt.x, pt.p)
            fine_level, coarse_level = self.fine_points, self.coarse_points
            # the last shift that converged, kept across a failure (the shift changes slowly along a curve)
            r, fixed = self._carried_or_at_depth(fine_level, pt, [shift, None])
            if r is None:
                rows.append((pt, mid, None, None, None, False))
                continue
            shift = (r[0] - carry(pt.x, grid, fine_level.grid), r[1] - pt.p)
            fine = fine_level.quantities(r[0], r[1])
            check = None
            # a row at fixed depth off the normal plane is checked on its own, at its depth
            if fixed or i % ORDER_CHECK_EVERY == 0 or i == len(curve.points) - 1:
                c = coarse_level.carried(pt, grid, fixed_depth=fixed or None)
                check = False if c is None else self._judge(coarse_level.quantities(c[0], c[1]), mid, fine,
                                                            POINT_QUANTITIES)
            rows.append((pt, mid, fine, check, r, fixed))
        # a point between two checks is trusted only if both pass (its own check passing is not enough: next
        # to a failed one the coarse grid's estimate is not reliable, rough 19° at N = 41: estimated ≤ 2e-5,
        # 4e-5 from Romberg's value); the others get the third grid
        checks = [i for i, r in enumerate(rows) if r[3] is not None and not r[5]]
        out, shift = {}, None
        for i, (pt, mid, fine, check, r_fine, fixed) in enumerate(rows):
            self.counts["points"] += 1
            where = f"curve {k}, H/d {mid['H_over_d']:.6g}"
            if fine is None:
                out[row_key(k, pt.s)] = (mid, False, self.grids(self.base))
                self.reasons.append(f"{where}: no state on the {self.fine.n_points}-point "
                                    f"grid close by (values of N = {self.base.n_points})")
                continue
            if fixed:
                trusted = check
            else:
                before = max((j for j in checks if j <= i), default=None)
                after = min((j for j in checks if j >= i), default=None)
                trusted = all(rows[j][3] for j in (before, after) if j is not None)
            if trusted:
                out[row_key(k, pt.s)] = (extrapolate(mid, fine), True, self.grids(self.base, self.fine))
                self.counts["points_extrapolated"] += 1
                continue
            ff = self.finest(points=True)
            self.counts["points_third_grid"] += 1
            x0 = carry(pt.x, grid, ff.grid)
            # from the last point's shift on this grid, from the (2n − 1)-point state, from the carried point
            from_fine = (carry(r_fine[0], self.fine.grid, ff.grid) - x0, r_fine[1] - pt.p)
            starts = [shift, from_fine, None]
            if fixed:
                r = self._carried(ff, pt, starts, fixed_depth=True)
            else:
                r, fixed = self._carried_or_at_depth(ff, pt, starts)
                if fixed:
                    # the (2n − 1)-point state again at the point's depth, so that the three grids share it
                    x_f = carry(pt.x, grid, self.fine_points.grid)
                    r_f = self.fine_points.carried(pt, grid, shift=(r_fine[0] - x_f, 0.0), fixed_depth=True)
                    if r_f is None:
                        # keep the normal-plane (2n − 1)-point values: flagged, never None
                        out[row_key(k, pt.s)] = (fine, False, self.grids(self.fine))
                        self.reasons.append(f"{where}: no state at its depth on the {self.fine.n_points}-point "
                                            f"grid (values of N = {self.fine.n_points})")
                        continue
                    fine = self.fine_points.quantities(r_f[0], r_f[1])
            if r is None:
                out[row_key(k, pt.s)] = (fine, False, self.grids(self.fine))
                self.reasons.append(f"{where}: no state on the {ff.n_points}-point grid close by "
                                    f"(values of N = {self.fine.n_points})")
                continue
            shift = (r[0] - x0, r[1] - pt.p)
            row = self._third(mid, fine, ff.quantities(r[0], r[1]), POINT_QUANTITIES, where)
            out[row_key(k, pt.s)] = row
            self.counts["points_extrapolated"] += row[1]
        return out

    # --- events -----------------------------------------------------------
    def _locate(self, level, pt, name):
        q = level.carried(pt, self.trace.grid, with_tangent=True)
        return None if q is None else level.located(q, name)

    def event(self, k, ev):
        """(values, extrapolated, grids, located Points {level: Point}) of one located event of curve k."""
        self.counts["events"] += 1
        mid = self.base.quantities(ev.point.x, ev.point.p)
        c, f = self._locate(self.coarse, ev.point, ev.name), self._locate(self.fine, ev.point, ev.name)
        located = {"coarse": c, "fine": f, "name": ev.name}
        what = f"curve {k}: the {ev.name} {ev.kind} at H/d {mid['H_over_d']:.6g}"
        if f is None:
            self.reasons.append(f"{what} was not found on the {self.fine.n_points}-point grid "
                                f"(values of N = {self.base.n_points})")
            return mid, False, self.grids(self.base), located
        names = POINT_QUANTITIES[:3]
        fine = self.fine.quantities(f.x, f.p)
        if c is not None and self._judge(self.coarse.quantities(c.x, c.p), mid, fine, names):
            self.counts["events_extrapolated"] += 1
            return extrapolate(mid, fine), True, self.grids(self.base, self.fine), located
        self.counts["events_third_grid"] += 1
        ff = self._locate(self.finest(), ev.point, ev.name)
        located["finest"] = ff
        if ff is None:
            self.reasons.append(f"{what} was not found on the {self.finest().n_points}-point grid "
                                f"(values of N = {self.fine.n_points})")
            return fine, False, self.grids(self.fine), located
        values, ok, grids = self._third(mid, fine, self.finest().quantities(ff.x, ff.p), POINT_QUANTITIES, what,
                                        names)
        self.counts["events_extrapolated"] += ok
        return values, ok, grids, located

    # --- jumps ------------------------------------------------------------
    def _at_feed(self, level, pt, target):
        """(m_T*, H/d) on ``level``'s curve where ṁ* = ``target``, near the trace-grid point ``pt``."""
        if level is self.base:
            q = {"m_T_star": pt.values["holdup"], "mdot_star": pt.values["flow_rate"], "H_over_d": float(np.exp(pt.p))}
        else:
            r = level.carried(pt, self.trace.grid)
            if r is None:
                return None
            q = level.quantities(r[0], r[1])
        dq = target - q["mdot_star"]
        per_flow = 1.0 / pt.slopes["flow_rate"]
        return (q["m_T_star"] + dq * pt.slopes["holdup"] * per_flow,
                q["H_over_d"] * float(np.exp(dq * pt.slopes["parameter"] * per_flow)))

    def _located_at_feed(self, level, pt, target, after=None):
        """(m_T*, H/d, the Point) on ``level``'s curve where ṁ* = ``target``, located there from the trace-grid
        point ``pt`` (as the trace grid's own is: by Newton in arclength along the curve).

        Where from: ``after``, the state this level located at the feed before (the landing state, for
        the overshoot one: the trace grid locates it from its landing state too), else the carried
        ``pt`` corrected onto the normal plane with its tangent in one compiled call (a corrector step
        of arclength 0).  The point a level is located from only starts the search: the state found
        satisfies ṁ* = ``target`` to JUMP_LEVEL_TOL wherever it started.  Should that fail, from
        ``pt`` re-converged as a curve point (:meth:`Level.carried`)."""
        if level is self.base:
            return (*self._at_feed(level, pt, target), None)
        grid = self.trace.grid
        starts = [lambda: after] if after is not None else \
            [lambda: level.cont.step_from(Point(carry(pt.x, grid, level.grid), pt.p,
                                                carry(pt.tangent_x, grid, level.grid), pt.tangent_p, pt.s), 0.0)]
        starts.append(lambda: level.carried(pt, grid, with_tangent=True))
        for start in starts:
            q = start()
            q = None if q is None else level.located(q, "flow_rate", target, level_tol=JUMP_LEVEL_TOL)
            if q is not None:
                return q.values["holdup"], float(np.exp(q.p)), q
        return None

    def _jump_values(self, level, origin, landing, near, targets, exact=False):
        """A jump's numbers on ``level`` from its fold ``origin`` located there, or None.  The landing
        and overshoot states are moved to ``level``'s own feed by the trace grid's slopes, or with
        ``exact`` located there (near a fold of the branch landed on the linear move is poor: rough
        19°, ṁ* 332.8, H/d 44.1 → 44.0).  ``dm_beyond`` = m_T*_overshoot − m_T*, the front speed's
        denominator, is a quantity of its own: its relative error is the front speed's, which can be
        many times that of either hold-up."""
        q0 = origin.values["flow_rate"]
        v = {"mdot_star": q0, "m_T_star_from": origin.values["holdup"], "H_over_d_from": float(np.exp(origin.p))}
        at_feed = self._located_at_feed if exact else self._at_feed
        if landing is not None:
            states, after = [], None
            for pt, target in zip(landing, targets(q0)):
                if pt is None:
                    continue
                st = at_feed(level, pt, target, after) if exact else at_feed(level, pt, target)
                if st is None:
                    return None
                states.append(st)
                after = st[2] if exact else None
            v.update(m_T_star_to=states[0][0], H_over_d_to=states[0][1])
            if len(states) == 2:
                v["m_T_star_beyond"] = states[1][0]
                v["dm_beyond"] = states[1][0] - v["m_T_star_from"]
        elif near is not None:
            return None
        return v

    def jump(self, row, start, branches, overshoot):
        """The jump ``row`` (analysed on N points) recomputed on each level and extrapolated.

        ``start``: (N-point event Point, {level: located Point}) of the fold it starts from.
        On each level: the fold's ṁ*, m_T*, H/d; the state with the same ṁ* on the branch it lands
        on; the one at the overshoot feed ṁ*(1 ± overshoot) there, for the front speed
        (ṁ*_overshoot − ṁ*)/(m_T*_overshoot − m_T*).  Where the order check against the coarse grid
        or the error estimate fails, also on the third grid (:meth:`_third`).  Returns the updated row.
        """
        self.counts["jumps"] += 1
        out = dict(row)
        ev_pt, located = start
        c_from, f_from = located["coarse"], located["fine"]
        sign = 1.0 if row["kind"] == "feed increase" else -1.0
        what = f"jump at mdot* {row['mdot_star']:.6g}"
        if c_from is None or f_from is None:
            out.update(extrapolated=False, grids=self.grids(self.base))
            self.reasons.append(f"{what}: its fold was not found on every grid")
            return out
        to_branch = None if row["branch_to"] < 0 else branches[row["branch_to"]]
        near = None
        if to_branch is not None:
            at = crossing(to_branch, ev_pt.values["flow_rate"])
            near = None if at is None else to_branch.points[at[2]]
        targets = lambda q0: (q0, q0 * (1.0 + sign * overshoot))
        landing = None
        if near is not None:
            # on the trace grid, located exactly; on the others, carried there at the fixed depth
            # or on the normal plane (as a curve point) and moved along the curve to that grid's own
            # feed by the trace grid's slopes: the move is O(h²), so its linearisation error O(h⁴)
            to = self.base.located(near, "flow_rate", ev_pt.values["flow_rate"])
            # no front speed where the branch landed on ends before the overshoot feed (as analysed)
            speed = np.isfinite(row["front_speed"])
            beyond = None if (to is None or not speed) else self.base.located(to, "flow_rate",
                                                                              targets(ev_pt.values["flow_rate"])[1])
            landing = None if to is None or (speed and beyond is None) else (to, beyond)
        per_level = [self._jump_values(level, origin, landing, near, targets, exact=True)
                     for level, origin in ((self.coarse, c_from), (self.base, ev_pt), (self.fine, f_from))]
        if any(v is None for v in per_level):
            out.update(extrapolated=False, grids=self.grids(self.base))
            self.reasons.append(f"{what}: its landing state was not found on every grid")
            return out
        names = tuple(per_level[0])
        if self._judge(*per_level, names):
            best, ok, grids = extrapolate(per_level[1], per_level[2], names), True, self.grids(self.base, self.fine)
        else:
            self.counts["jumps_third_grid"] += 1
            if "finest" not in located:  # its fold was extrapolated from two grids
                located["finest"] = self._locate(self.finest(), ev_pt, located["name"])
            ff_from = located["finest"]
            v = None if ff_from is None else self._jump_values(self.finest(), ff_from, landing, near, targets,
                                                                exact=True)
            if v is None:
                best, ok, grids = per_level[2], False, self.grids(self.fine)
                self.reasons.append(f"{what}: not found on the {self.finest().n_points}-point grid "
                                    f"(values of N = {self.fine.n_points})")
            else:
                best, ok, grids = self._third(per_level[1], per_level[2], v, names, what)
        # the fold's numbers are its event's (folds_and_extrema, and the branch it ends), whichever grids each used
        fold = located.get("values")
        if fold is not None:
            best = {**best, "mdot_star": fold["mdot_star"], "m_T_star_from": fold["m_T_star"],
                    "H_over_d_from": fold["H_over_d"]}
            ok = ok and located["extrapolated"]
        out.update({k: best[k] for k in names if k not in ("m_T_star_beyond", "dm_beyond")})
        if near is not None:
            out["depth_ratio"] = best["H_over_d_to"] / best["H_over_d_from"]
            if "dm_beyond" in best:
                out["front_speed"] = sign * overshoot * best["mdot_star"] / best["dm_beyond"]
        out.update(extrapolated=bool(ok), grids=grids)
        self.counts["jumps_extrapolated"] += bool(ok)
        return out


class _CorrectedBranch:
    """A branch's stability and its extrapolated ṁ*, m_T*, H/d (for the multiplicity intervals)."""

    def __init__(self, branch, values):
        self.stable, self.negligible, self.index = branch.stable, branch.negligible, branch.index
        self._values = values

    def values(self, name):
        return np.array([v[{"flow_rate": "mdot_star", "holdup": "m_T_star"}[name]] for v in self._values])


def extrapolated_result(case, trace, result, overshoot, trace_options=None, grid_points=None):
    """``result`` (:func:`chutecli.analysis.inclination.analyse` of ``trace``) with every curve point,
    event, jump, branch range and multiplicity interval Richardson-extrapolated from the trace grid
    and the grid with every cell halved (this module's docstring).  Rows gain ``extrapolated``;
    ``result.accuracy`` says what was done.  ``grid_points``: the n the trace was made with
    (default the case's; under the asymptotic surface the trace grid has more points, its cluster)."""

    ex = _Extrapolator(case, trace, trace_options, grid_points)
    corrected = {}
    for k, c in enumerate(trace.curves):
        corrected.update(ex.curve(k, c))
    event_rows, starts = [], {}
    rows = iter(result.events)
    for k, c in enumerate(trace.curves):
        for e in c.events:
            row = dict(next(rows))
            values, ok, grids, located = ex.event(k, e)
            row.update(H_over_d=values["H_over_d"], m_T_star=values["m_T_star"], mdot_star=values["mdot_star"],
                       extrapolated=ok, grids=grids)
            event_rows.append(row)
            corrected[row_key(k, e.point.s)] = (values, ok, grids)  # its row in curves.csv: the located event itself
            located.update(values=values, extrapolated=ok)
            starts[(e.point.values["flow_rate"], e.point.values["holdup"])] = (e.point, located)
    point_rows = []
    for row in result.points:
        values, ok, grids = corrected[row_key(row["curve"], row["s"])]
        point_rows.append({**row, **{q: values[q] for q in POINT_QUANTITIES}, "extrapolated": ok, "grids": grids})
    branches = split_branches(trace.curves)
    by_index = {b.index: b for b in branches}
    jump_rows = []
    for row in result.jumps:
        start = starts.get((row["mdot_star"], row["m_T_star_from"]))
        if start is None:
            jump_rows.append({**row, "extrapolated": False, "grids": ex.grids(ex.base)})
            ex.reasons.append(f"jump at mdot* {row['mdot_star']:.6g}: not from a located event")
            continue
        jump_rows.append(ex.jump(row, start, by_index, overshoot))
    corrected_branches, branch_rows = [], []
    for b, row in zip(branches, result.branches):
        values = [corrected[row_key(b.curve, pt.s)][0] for pt in b.points]
        corrected_branches.append(_CorrectedBranch(b, values))
        m = [v["m_T_star"] for v in values]
        q = [v["mdot_star"] for v in values]
        A = [v["H_over_d"] for v in values]
        branch_rows.append({**row, "m_T_star_min": min(m), "m_T_star_max": max(m), "mdot_star_min": min(q),
                            "mdot_star_max": max(q), "H_over_d_min": min(A), "H_over_d_max": max(A)})
    accuracy = {
        "method": ("Richardson extrapolation, second order, from the trace grid and the grid with every cell halved; "
                   "observed order checked against the grid with every cell doubled, and the extrapolation's error "
                   f"estimated from it; rows failing either ({REFINE_ESTIMATE:g} relative) solved on the grid with "
                   "every cell quartered too and Romberg-extrapolated (h² and h⁴ removed) where those three grids "
                   "show the order (a row's grids column)"),
        "grid_points": ex.grid_points(),
        "third_grid_points": 4 * ex.base.n_points - 3,
        **ex.counts,
        "not_extrapolated": ex.reasons,
    }
    return replace(result, points=point_rows, events=event_rows, jumps=jump_rows, branches=branch_rows,
                   intervals=multiplicity_intervals(corrected_branches), accuracy=accuracy)


# ---------------------------------------------------------------------------
# The reference the extrapolation is tested and benchmarked against
# ---------------------------------------------------------------------------

def _rich_with_order(levels: list, names):
    """(Richardson from the two finest of three levels whose cells halve, {name: (observed order,
    relative spread |R(finest two) − R(coarsest two)|/|R|)})."""
    fine, coarse = extrapolate(levels[1], levels[2], names), extrapolate(levels[0], levels[1], names)
    return fine, {k: (observed_order(*(lv[k] for lv in levels)), abs(fine[k] - coarse[k]) / max(abs(fine[k]), 1e-300))
                  for k in names}


def fine_grid_truth(case, trace, plain, overshoot=0.01, point_indices=None, factors=(2, 4, 8), grid_points=None):
    """Reference values for the rows of ``plain`` (the trace grid's own analysis of ``trace``):
    the same points, events and jumps on grids with every cell halved, quartered, eighthed
    (``factors``; 321, 641, 1281 points from 161), Richardson-extrapolated from the two finest, with
    the observed order of the three.  Every level is solved to numerics.tolerance, and events and
    landing states are located exactly on each level (no linear moves).

    ``grid_points``: the n the trace was made with (default the case's).
    ``point_indices``: {curve: indices of its points} to check (default: every 10th and the last).
    Returns {"points": {(curve, s): (values, checks)}, "events": [(values, checks) or None],
    "jumps": [(values, checks) or None]}, ``checks`` = {name: (observed order, spread)} with the
    spread |R(641, 1281) − R(321, 641)|/|R|; jumps values include ``front_speed`` and ``depth_ratio``.
    For tests and benchmarks (it costs tens of solves on the finest grid per row).
    """
    n = _uniform_points(case, trace, grid_points)
    grid = trace.grid
    base = Level(case, trace.prm, n, n)
    levels = [Level(case, trace.prm, n, (n - 1) * k + 1) for k in factors]
    out = {"points": {}, "events": [], "jumps": []}
    for k, c in enumerate(trace.curves):
        idx = point_indices.get(k, ()) if point_indices is not None else \
            sorted(set(range(0, len(c.points), 10)) | {len(c.points) - 1})
        for i in idx:
            pt = c.points[i]
            vals = []
            for lv in levels:
                r = lv.carried(pt, grid)
                if r is None:
                    break
                vals.append(lv.quantities(r[0], r[1]))
            if len(vals) == len(levels):
                out["points"][row_key(k, pt.s)] = _rich_with_order(vals, POINT_QUANTITIES)
    located = {}
    for k, c in enumerate(trace.curves):
        for e in c.events:
            pts = []
            for lv in levels:
                q = lv.carried(e.point, grid, with_tangent=True)
                pts.append(None if q is None else lv.located(q, e.name))
            if any(q is None for q in pts):
                out["events"].append(None)
                continue
            located[(e.point.values["flow_rate"], e.point.values["holdup"])] = (e.point, pts)
            out["events"].append(_rich_with_order([lv.quantities(q.x, q.p) for lv, q in zip(levels, pts)],
                                                  POINT_QUANTITIES[:3]))
    by_index = {b.index: b for b in split_branches(trace.curves)}
    for row in plain.jumps:
        start = located.get((row["mdot_star"], row["m_T_star_from"]))
        if start is None or row["branch_to"] < 0:
            out["jumps"].append(None)
            continue
        _, pts = start
        sign = 1.0 if row["kind"] == "feed increase" else -1.0
        branch = by_index[row["branch_to"]]
        near = branch.points[crossing(branch, row["mdot_star"])[2]]
        to_n = base.located(near, "flow_rate", row["mdot_star"])
        speed = np.isfinite(row["front_speed"])
        beyond_n = base.located(to_n, "flow_rate", row["mdot_star"] * (1 + sign * overshoot)) if speed else None
        per_level = []
        for lv, f in zip(levels, pts):
            q0 = f.values["flow_rate"]
            v = {"mdot_star": q0, "m_T_star_from": f.values["holdup"], "H_over_d_from": float(np.exp(f.p))}
            to = lv.located(lv.carried(to_n, grid, with_tangent=True), "flow_rate", q0)
            v.update(m_T_star_to=to.values["holdup"], H_over_d_to=float(np.exp(to.p)))
            if speed:
                b = lv.located(lv.carried(beyond_n, grid, with_tangent=True), "flow_rate", q0 * (1 + sign * overshoot))
                v["m_T_star_beyond"] = b.values["holdup"]
            per_level.append(v)
        values, orders = _rich_with_order(per_level, tuple(per_level[0]))
        values["depth_ratio"] = values["H_over_d_to"] / values["H_over_d_from"]
        if speed:
            values["front_speed"] = sign * overshoot * values["mdot_star"] / (values["m_T_star_beyond"]
                                                                            - values["m_T_star_from"])
        out["jumps"].append((values, orders))
    return out
