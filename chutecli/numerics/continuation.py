"""Pseudo-arclength continuation of F(x, p) = 0 through folds.

A small, general tracer for a family of solutions of a banded system
F(x, p) = 0, x ∈ ℝⁿ, with one parameter p (for the chute, p = ln(H/d)).

Each step (Keller's method):

- predictor along the unit tangent (ẋ, ṗ): (x, p) + Δs (ẋ, ṗ);
- corrector: Newton's method on the bordered system
      F(x, p) = 0,   ⟨(ẋ, ṗ), (x − x₀, p − p₀)⟩_w = Δs,
  whose Jacobian [[F_x, F_p], [w ẋᵀ, w_p ṗ]] stays regular at a fold in p
  (where F_x alone is singular); it is solved by sparse LU;
- the new tangent solves [[F_x, F_p], [w ẋ₀ᵀ, w_p ṗ₀]] (ẋ, ṗ) = (0, 1),
  normalised in the weighted norm and oriented along the old one;
- adaptive step: grow when the corrector needs few iterations, shrink when
  it needs many; reject (halve Δs and retry) when it fails or the tangent
  turns by more than ``max_turn``; stop when Δs falls below ``ds_min``.

Events: for each monitored functional g(x, p) (the parameter itself, and
e.g. ṁ* and m_T*), the directional derivative dg/ds along the tangent is
computed by a complex step; where it changes sign between two points the
extremum (a fold when g = p) is located by the Illinois secant method on
dg/ds, each trial point being a corrector solve at arclength s* from the
left point, until the bracket is below ``event_tol`` in s.

The problem object supplies:

- ``residual(x, p)`` → F (complex-safe in x and p);
- ``jacobian(x, p)`` → (F, F_x as LAPACK band storage, F_p);
- ``bandwidth`` = (lower, upper);
- ``functionals(x, p)`` → dict of scalars (complex-safe), optional.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import banded

CONTINUATION_DEFAULTS = {
    "ds": 0.05,
    "ds_min": 1e-7,
    "ds_max": 0.2,
    "max_steps": 2000,
    "tol": 1e-10,
    "corrector_maxiter": 8,
    "target_iterations": 3,
    "max_turn_deg": 20.0,
    "event_tol": 1e-9,
    "parameter_weight": 1.0,
}


@dataclass
class Point:
    """One converged point of the family with its unit tangent."""

    x: np.ndarray
    p: float
    tangent_x: np.ndarray
    tangent_p: float
    s: float  # arclength from the start
    values: dict = field(default_factory=dict)  # functionals g(x, p)
    slopes: dict = field(default_factory=dict)  # dg/ds along the tangent
    iterations: int = 0
    kind: str = "regular"  # or "start", "event:<name>", "boundary"

    @property
    def state(self) -> np.ndarray:
        """x, the discrete state of the family at this point (the field :attr:`x`)."""
        return self.x

    @property
    def log_H_over_d(self) -> float:
        """p = ln A = ln(H/d), the continuation parameter (the field :attr:`p`)."""
        return self.p

    @property
    def arclength(self) -> float:
        """s, the pseudo-arclength from the start of the curve (the field :attr:`s`)."""
        return self.s


@dataclass
class Event:
    """A located extremum of a functional along the curve (a fold if g = p)."""

    name: str
    point: Point
    kind: str  # "max" or "min" of the functional along increasing s


@dataclass
class Trace:
    points: list
    events: list
    stop_reason: str


class _Bordered:
    """Solve [[F_x, F_p], [c_xᵀ, c_p]] (x, y) = (f, g) with F_x banded.

    Block elimination (Keller's bordering) with the banded LU of F_x from
    LAPACK, followed by one step of iterative refinement on the whole
    bordered system; Govaerts & Pryce (1990) show that this is accurate even
    when F_x is nearly singular, as it is at a fold.  If the LU meets an
    exactly zero pivot, a sparse LU of the whole bordered matrix is used.
    """

    def __init__(self, ab, bandwidth, Fp, cx, cp):
        lower, upper = bandwidth
        n = ab.shape[1]
        self.n, self.lower, self.upper = n, lower, upper
        self.ab, self.b, self.c, self.d = ab, Fp, cx, float(cp)
        self.lu = banded.BandLU(ab, lower, upper)
        self.sparse = None
        if self.lu.info != 0:
            self.sparse = _SparseBordered(ab, bandwidth, Fp, cx, cp)
            return
        self.v = self._solve_band(Fp)
        self.delta = self.d - float(cx @ self.v)
        if not np.isfinite(self.delta) or self.delta == 0.0:
            self.sparse = _SparseBordered(ab, bandwidth, Fp, cx, cp)

    def _solve_band(self, rhs):
        return self.lu.solve(rhs)

    def _matvec(self, x):
        """F_x x from the band storage."""
        return banded.matvec(self.ab, self.lower, self.upper, x)

    def _eliminate(self, f, g):
        w = self._solve_band(f)
        y = (g - float(self.c @ w)) / self.delta
        return w - y * self.v, y

    def solve(self, rhs):
        if self.sparse is not None:
            return self.sparse.solve(rhs)
        f, g = rhs[: self.n], float(rhs[self.n])
        x, y = self._eliminate(f, g)
        r1 = f - self._matvec(x) - self.b * y
        r2 = g - float(self.c @ x) - self.d * y
        dx, dy = self._eliminate(r1, r2)
        return x + dx, float(y + dy)


class _SparseBordered:
    """Sparse LU of [[F_x, F_p], [c_xᵀ, c_p]] built from banded F_x (the fallback).

    The CSC pattern (band plus the border row and column) depends only on n
    and the bandwidth, so it is built once and cached; with the border last,
    natural ordering adds no fill outside the band.
    """

    _patterns: dict = {}

    @classmethod
    def _pattern(cls, n, lower, upper):
        key = (n, lower, upper)
        if key not in cls._patterns:
            cols = np.arange(n)
            first = np.maximum(cols - upper, 0)
            last = np.minimum(cols + lower, n - 1)
            counts = last - first + 1
            rows = np.concatenate([np.arange(a, b + 1) for a, b in zip(first, last)])
            colidx = np.repeat(cols, counts)
            band_row = upper + rows - colidx
            # each band column gets the border row n appended; then the last column
            per_col = counts + 1
            indptr = np.concatenate([[0], np.cumsum(per_col), [np.sum(per_col) + n + 1]])
            indices = np.empty(indptr[-1], dtype=np.int32)
            slot_band = np.empty(rows.size, dtype=np.int64)
            slot_border = indptr[1:n + 1] - 1
            pos = 0
            k = 0
            for j in range(n):
                c = counts[j]
                indices[pos:pos + c] = rows[k:k + c]
                slot_band[k:k + c] = np.arange(pos, pos + c)
                indices[pos + c] = n
                pos += c + 1
                k += c
            indices[pos:] = np.arange(n + 1)
            cls._patterns[key] = (indptr, indices, band_row, colidx, slot_band, slot_border, pos)
        return cls._patterns[key]

    def __init__(self, ab, bandwidth, Fp, cx, cp):
        lower, upper = bandwidth
        n = ab.shape[1]
        indptr, indices, band_row, colidx, slot_band, slot_border, last = self._pattern(n, lower, upper)
        data = np.empty(indptr[-1])
        data[slot_band] = ab[band_row, colidx]
        data[slot_border] = cx
        data[last:last + n] = Fp
        data[last + n] = cp
        import scipy.sparse as sp  # only for the rare exactly singular band: not imported otherwise
        from scipy.sparse.linalg import splu

        M = sp.csc_matrix((data, indices, indptr), shape=(n + 1, n + 1))
        self.lu = splu(M, permc_spec="NATURAL")
        self.n = n

    def solve(self, rhs):
        sol = self.lu.solve(rhs)
        return sol[: self.n], float(sol[self.n])


class Continuation:
    """Trace a one-parameter family of solutions; see the module docstring."""

    def __init__(self, problem, weights=None, **options):
        self.problem = problem
        self.opts = {**CONTINUATION_DEFAULTS, **options}
        self.weights = weights
        self.fd_step = 1e-30

    # --- small pieces -------------------------------------------------------
    def _w(self, x, p):
        """Weights of the arclength norm at (x, p): the problem's, or uniform 1/n."""
        if self.weights is not None:
            return self.weights
        if hasattr(self.problem, "weights"):
            return self.problem.weights(x, p)
        return np.full(x.size, 1.0 / x.size)

    def _dot(self, ax, ap, bx, bp, w):
        return float(np.sum(w * ax * bx) + self.opts["parameter_weight"] * ap * bp)

    def _normalise(self, tx, tp, w, ref=None):
        norm = np.sqrt(self._dot(tx, tp, tx, tp, w))
        tx, tp = tx / norm, tp / norm
        if ref is not None and self._dot(tx, tp, ref[0], ref[1], w) < 0:
            tx, tp = -tx, -tp
        return tx, tp

    def _values(self, x, p):
        f = getattr(self.problem, "functionals", None)
        out = {"parameter": float(p)}
        if f is not None:
            out.update({k: float(np.real(v)) for k, v in f(x, p).items()})
        return out

    def _slopes(self, x, p, tx, tp):
        """dg/ds along the tangent for every functional, by one complex step."""
        h = self.fd_step
        out = {"parameter": float(tp)}
        f = getattr(self.problem, "functionals", None)
        if f is not None:
            vals = f(x + 1j * h * tx, p + 1j * h * tp)
            out.update({k: float(np.imag(v)) / h for k, v in vals.items()})
        return out

    def tangent(self, x, p, ref=None):
        """Unit tangent at a solution; ``ref`` = previous tangent (orientation, border)."""
        F, ab, Fp = self.problem.jacobian(x, p)
        n = x.size
        w = self._w(x, p)
        if ref is None:
            # Start: the direction of increasing p.  Border row e_p.
            cx, cp = np.zeros(n), 1.0
        else:
            cx, cp = w * ref[0], self.opts["parameter_weight"] * ref[1]
        lin = _Bordered(ab, self.problem.bandwidth, Fp, cx, cp)
        rhs = np.zeros(n + 1)
        rhs[-1] = 1.0
        tx, tp = lin.solve(rhs)
        return self._normalise(tx, tp, w, ref)

    def correct(self, x0, p0, tx, tp, ds, w, start=None):
        """Newton on the bordered system from the predictor (or from ``start`` = (x, p), a better guess).

        Returns (x, p, iterations, lin) or None; ``lin`` is the factorised
        bordered matrix of the last iteration (its border is the old tangent),
        which serves for the new tangent: the Jacobian it holds was taken one
        quadratically convergent step before the end.
        """
        opts = self.opts
        x, p = (x0 + ds * tx, p0 + ds * tp) if start is None else start
        lin = None
        for it in range(opts["corrector_maxiter"] + 1):
            with np.errstate(all="ignore"):
                F = self.problem.residual(x, p)
            g = self._dot(tx, tp, x - x0, p - p0, w) - ds
            if not np.all(np.isfinite(F)):
                return None
            if it > 0 and np.max(np.abs(F)) <= opts["tol"] and abs(g) <= opts["tol"]:
                return x, p, it, lin
            if it == opts["corrector_maxiter"]:
                return None
            with np.errstate(all="ignore"):
                F, ab, Fp = self.problem.jacobian(x, p)
            if not (np.all(np.isfinite(ab)) and np.all(np.isfinite(Fp))):
                return None
            try:
                lin = _Bordered(ab, self.problem.bandwidth, Fp, w * tx, opts["parameter_weight"] * tp)
                dx, dp = lin.solve(-np.concatenate([F, [g]]))
            except RuntimeError:
                return None
            if not np.all(np.isfinite(dx)) or not np.isfinite(dp):
                return None
            x, p = x + dx, p + dp
        return None

    def point(self, x, p, tx, tp, s, iterations=0, kind="regular"):
        return Point(x, float(p), tx, float(tp), float(s), self._values(x, p), self._slopes(x, p, tx, tp),
                     iterations, kind)

    def step_from(self, pt: Point, ds):
        w = self._w(pt.x, pt.p)
        res = self.correct(pt.x, pt.p, pt.tangent_x, pt.tangent_p, ds, w)
        if res is None:
            return None
        x, p, its, lin = res
        rhs = np.zeros(x.size + 1)
        rhs[-1] = 1.0
        tx, tp = self._normalise(*lin.solve(rhs), w, (pt.tangent_x, pt.tangent_p))
        return self.point(x, p, tx, tp, pt.s + ds, its)

    # --- events -------------------------------------------------------------
    def _locate(self, left: Point, right: Point, name):
        """Illinois secant on dg/ds between two points; returns the event point."""
        best = self._root_along(left, right, lambda pt: pt.slopes[name], self.opts["event_tol"])
        best.kind = f"event:{name}"
        return best

    def locate_level(self, left: Point, right: Point, name, target, tol=None, ftol=0.0):
        """The point between two traced points where functional ``name`` equals ``target``.

        Stops when the bracket in arclength is below ``tol`` or the functional
        is within ``ftol`` of the target.
        """
        best = self._root_along(left, right, lambda pt: pt.values[name] - target, tol or self.opts["event_tol"],
                                ftol)
        best.kind = f"level:{name}"
        return best

    def _root_along(self, left: Point, right: Point, fn, tol, ftol=0.0):
        """Illinois secant in arclength for fn(point) = 0, fn changing sign from left to right.

        Each trial is a corrector solve at arclength c from ``left``; the
        bracket [a, b] shrinks until it is below ``tol``.
        """
        return illinois(lambda c: self.step_from(left, c), fn, right.s - left.s, fn(left), fn(right), tol, ftol,
                        best=right, retry_midpoint=True)

    # --- the loop -----------------------------------------------------------
    def trace(self, x0, p0, direction=+1, p_bounds=(-np.inf, np.inf), stop=None, events=("parameter",),
              tangent=None, progress=None):
        """Follow the family from a solution (x0, p0).

        Parameters
        ----------
        direction : +1 or −1
            Start towards increasing (+1) or decreasing p.
        p_bounds : (p_min, p_max)
            Stop when the curve leaves this range; the crossing is located.
        stop : callable(Point) → str or None
            Extra stopping test (returns the reason, e.g. "ν → ν0").
        events : names of functionals whose extrema along s are located.
        tangent : (ẋ, ṗ), optional
            Initial tangent (its sign is kept); default: along ±p.
        """
        opts = self.opts
        if tangent is None:
            tx, tp = self.tangent(x0, p0)
            if direction * tp < 0:
                tx, tp = -tx, -tp
        else:
            tx, tp = tangent
        pt = self.point(x0, p0, tx, tp, 0.0, 0, "start")
        points, found = [pt], []
        ds = opts["ds"]
        cos_max = np.cos(np.radians(opts["max_turn_deg"]))
        reason = "maximum number of steps"
        for _ in range(opts["max_steps"]):
            new = self.step_from(pt, ds)
            if new is not None and self._dot(new.tangent_x, new.tangent_p, pt.tangent_x, pt.tangent_p,
                                             self._w(pt.x, pt.p)) < cos_max:
                new = None  # turned too sharply: probably jumped to another branch
            if new is None:
                ds *= 0.5
                if ds < opts["ds_min"]:
                    reason = "step collapse (the corrector failed at ever smaller steps)"
                    break
                continue
            lo, hi = p_bounds
            if not (lo <= new.p <= hi):
                edge = hi if new.p > hi else lo
                end = self._boundary(pt, new, edge)
                if end is not None:
                    points.append(end)
                reason = "left the parameter range"
                break
            for name in events:
                if name in new.slopes and pt.slopes.get(name, 0.0) * new.slopes[name] < 0:
                    ev = self._locate(pt, new, name)
                    kind = "max" if pt.slopes[name] > 0 else "min"
                    found.append(Event(name, ev, kind))
                    if ev.s > pt.s and ev.s < new.s:
                        points.append(ev)
            points.append(new)
            if progress is not None:
                progress(new)
            why = stop(new) if stop is not None else None
            if why:
                reason = why
                break
            pt = new
            ds = adapted_step(ds, new.iterations, opts)
        points.sort(key=lambda q: q.s)
        return Trace(points, found, reason)

    def _boundary(self, inside: Point, outside: Point, edge):
        """The point where the curve crosses p = edge, between two points (secant in s)."""
        a, b = 0.0, outside.s - inside.s
        fa, fb = inside.p - edge, outside.p - edge
        best = None
        for _ in range(40):
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not (a < c < b):
                c = 0.5 * (a + b)
            pt = self.step_from(inside, c)
            if pt is None:
                return best
            best = pt
            fc = pt.p - edge
            if abs(fc) < 1e-12:
                break
            if np.sign(fc) == np.sign(fa):
                a, fa = c, fc
            else:
                b, fb = c, fc
            if b - a < 1e-12:
                break
        if best is not None:
            best.kind = "boundary"
        return best


def illinois(step, fn, length, f_left, f_right, tol, ftol=0.0, best=None, retry_midpoint=False):
    """Illinois regula falsi in arclength c ∈ (0, length) for fn(step(c)) = 0.

    ``step(c)`` is a corrector solve at arclength c from the left end (None
    when it fails); fn changes sign from ``f_left`` to ``f_right``.  Stops
    when the bracket is below ``tol`` or |fn| ≤ ``ftol``; returns the last
    point solved (``best`` if none).  ``retry_midpoint``: a failed trial is
    tried once more at the bracket's midpoint before giving up.  Used by the
    curve's events and by the fold loci's (:mod:`.folds`).
    """
    a, b, fa, fb = 0.0, length, f_left, f_right
    side = 0
    for _ in range(60):
        if b - a < tol:
            break
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (a < c < b):
            c = 0.5 * (a + b)
        pt = step(c)
        if pt is None and retry_midpoint:
            c = 0.5 * (a + b)
            pt = step(c)
        if pt is None:
            break
        fc = fn(pt)
        best = pt
        if abs(fc) <= ftol:
            break
        if np.sign(fc) == np.sign(fa):
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
    return best


def adapted_step(ds, iterations, opts):
    """The next arclength step: longer after an easy corrector solve, shorter after a hard one.

    ``opts``: ``target_iterations``, ``ds_min``, ``ds_max`` (the corrector's
    iteration count steers the step).
    """
    if iterations <= opts["target_iterations"] - 1:
        return min(ds * 1.5, opts["ds_max"])
    if iterations > opts["target_iterations"] + 1:
        return max(ds * 0.6, opts["ds_min"])
    return ds
