"""Continuation of a fold point in a second parameter (two-parameter continuation).

A one-parameter family G(y, μ, q) = 0, y ∈ ℝᴺ, has a *fold* (turning point)
in μ where the Jacobian G_y is singular.  Holding a fold while a second
parameter q changes traces a *fold locus*; where two folds of the locus meet
and vanish (a cusp, the end of a hysteresis loop) q has an extremum along the
locus.

The fold is defined by the minimally augmented system (Govaerts 2000, §4.2;
Griewank & Reddien 1984):

    [[G_y, b], [cᵀ, 0]] (v, g) = (0, 1),

whose last unknown g(y, μ, q) vanishes exactly where G_y is singular (b and c
are approximations of the left and right null vectors, updated after every
step, which keep the bordered matrix regular near the fold).  Its gradient is

    g_z = −wᵀ (∂G_y/∂z) v,   [[G_y, b], [cᵀ, 0]]ᵀ (w, h) = (0, 1),

and by the symmetry of second derivatives (∂G_y/∂y_k) v = (∂G_y/∂v) e_k, so
the whole row (g_y, g_μ, g_q) is −wᵀ times the directional derivative of the
analytic Jacobian [G_y, G_μ, G_q] along v — one central difference of two
Jacobian evaluations.  The locus is then followed by pseudo-arclength
continuation (Keller) of the N + 1 equations G = 0, g = 0 in the N + 2
unknowns (y, μ, q), with the arclength condition as the last row.

Two kinds of fold are put in this form by the caller:

- a turning point of the parameter p of F(x, p, q) = 0: y = x, μ = p, G = F;
- an extremum of a functional m(x, p, q) along the curve F(x, p, q) = 0
  (dm/ds = 0): y = (x, p), μ a level, G = (F, m − μ).  A curve of G = 0 in μ
  is the curve of F = 0 parametrised by its value of m, so a turning point of
  G in μ is a point of the curve where dm/ds = 0 (and G_y =
  [[F_x, F_p], [m_x, m_p]] is singular there, with the curve's tangent as its
  null vector).

Jacobians are "band plus borders" (:class:`BorderedBand`): a banded block
(LAPACK storage, the chute's box scheme) with k dense rows and columns.  The
augmented systems add borders to it.  They are solved by block elimination
through the band's LU (LAPACK dgbtrf, shared by every matrix with the same
band) followed by iterative refinement with the exact bordered product: the
band is singular at the fold, so block elimination alone loses accuracy
there in proportion to the band's condition number, but while the bordered
matrix is well conditioned each refinement step multiplies the error by
about eps·cond(band) (Govaerts & Pryce, BIT 30, 1990: block elimination
with one refinement is accurate).  When the refinement does not converge
(the band singular to round-off, or exactly) the assembled matrix is
factored by a sparse LU instead, the method of the first version (about
twenty times slower on the chute).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import banded
from .continuation import adapted_step, illinois

FOLD_DEFAULTS = {
    "ds": 0.05,
    "ds_min": 1e-6,
    "ds_max": 0.2,
    "max_steps": 400,
    "tol": 1e-10,
    "corrector_maxiter": 8,
    "target_iterations": 3,
    "max_turn_deg": 25.0,
    "event_tol": 1e-10,
    "mu_weight": 1.0,
    "q_weight": 1.0,
    "difference_step": 1e-6,
}


# ---------------------------------------------------------------------------
# Band plus borders
# ---------------------------------------------------------------------------

class BorderedBand:
    """The matrix [[A, C], [R, D]]: A banded (n×n, LAPACK band storage ``ab``),
    C (n×k), R (k×n), D (k×k) dense."""

    def __init__(self, ab, lower, upper, cols=None, rows=None, corner=None, _band_lu=None):
        self.ab = np.asarray(ab, dtype=float)
        # the band's LU, computed once and shared with every matrix extend() makes from this one
        self._band_lu = [None] if _band_lu is None else _band_lu
        self.lower, self.upper = int(lower), int(upper)
        self.n_band = self.ab.shape[1]
        n = self.n_band
        self.cols = np.zeros((n, 0)) if cols is None else np.asarray(cols, dtype=float).reshape(n, -1)
        k = self.cols.shape[1]
        self.rows = np.zeros((k, n)) if rows is None else np.asarray(rows, dtype=float).reshape(k, n)
        self.corner = np.zeros((k, k)) if corner is None else np.asarray(corner, dtype=float).reshape(k, k)

    @property
    def k(self):
        return self.cols.shape[1]

    @property
    def size(self):
        return self.n_band + self.k

    def extend(self, cols, rows, corner):
        """[[M, cols], [rows, corner]]: this matrix with j more border columns and rows."""
        n = self.n_band
        cols = np.asarray(cols, dtype=float).reshape(self.size, -1)
        j = cols.shape[1]
        rows = np.asarray(rows, dtype=float).reshape(j, self.size)
        corner = np.asarray(corner, dtype=float).reshape(j, j)
        D = np.block([[self.corner, cols[n:]], [rows[:, n:], corner]])
        return BorderedBand(self.ab, self.lower, self.upper, np.hstack([self.cols, cols[:n]]),
                            np.vstack([self.rows, rows[:, :n]]), D, _band_lu=self._band_lu)

    def matvec(self, z):
        n = self.n_band
        out = np.empty(self.size)
        out[:n] = banded.matvec(self.ab, self.lower, self.upper, z[:n]) + self.cols @ z[n:]
        out[n:] = self.rows @ z[:n] + self.corner @ z[n:]
        return out

    def rmatvec(self, z):
        """Mᵀ z."""
        n = self.n_band
        out = np.empty(self.size)
        out[:n] = _band_rmatvec(self.ab, self.lower, self.upper, z[:n]) + self.rows.T @ z[n:]
        out[n:] = self.cols.T @ z[:n] + self.corner.T @ z[n:]
        return out

    def dense(self):
        """The assembled matrix (for tests and tiny problems)."""
        M = np.zeros((self.size, self.size))
        r, c, v = _band_entries(self.ab, self.lower, self.upper)
        M[r, c] = v
        n = self.n_band
        M[:n, n:] = self.cols
        M[n:, :n] = self.rows
        M[n:, n:] = self.corner
        return M

    def factor(self):
        """A solver of this matrix and its transpose: block elimination with refinement, or a sparse LU."""
        return _BlockLU(self)

    def band_lu(self):
        """(lu, piv) of the band by LAPACK dgbtrf, or None when it has an exactly zero pivot."""
        if self._band_lu[0] is None:
            from scipy.linalg.lapack import dgbtrf

            work = np.zeros((2 * self.lower + self.upper + 1, self.n_band), order="F")
            work[self.lower:] = self.ab
            lu, piv, info = dgbtrf(work, self.lower, self.upper, overwrite_ab=1)
            self._band_lu[0] = (lu, piv) if info == 0 else False
        return self._band_lu[0] or None


def _band_entries(ab, lower, upper):
    """(row, column, value) of every stored entry of a band matrix."""
    n = ab.shape[1]
    rows, cols, vals = [], [], []
    for k in range(ab.shape[0]):
        off = upper - k  # band row k holds A[i, i + off]
        j = np.arange(max(off, 0), n + min(off, 0))
        rows.append(j - off)
        cols.append(j)
        vals.append(ab[k, j])
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _band_rmatvec(ab, lower, upper, x):
    """Aᵀ x for A in band storage."""
    n = ab.shape[1]
    y = np.zeros(n)
    for k in range(ab.shape[0]):
        off = upper - k
        if abs(off) >= n:
            continue
        if off >= 0:  # A[i, i + off] contributes A[i, j] x_i to y_j, j = i + off
            y[off:] += ab[k, off:] * x[: n - off]
        else:
            y[: n + off] += ab[k, : n + off] * x[-off:]
    return y


#: Block elimination's refinement stops when the componentwise backward error max_i |r_i| / (|M||z| + |rhs|)_i
#: is at round-off (LAPACK's dgerfs criterion: ≤ eps, or no longer halving) …
REFINE_STEPS = 6
#: … and the solution is accepted when it is then below this (a backward-stable LU gives ~1e-16; above,
#: the sparse LU solves the system instead).
REFINE_ACCEPT = 1e-13
#: The backward error accepted for a Newton step of the corrector (its residual is what is converged).
NEWTON_ACCEPT = 1e-9
#: The backward error's denominator of a row is at least this times the largest (see _BlockLU._refined).
BERR_FLOOR = 1e-8


#: A band whose LU has pivots smaller than this relative to the largest is treated as singular and deflated.
DEFLATE_PIVOT = 1e-7


def _pivot_ratio(band, lower, upper):
    d = np.abs(band[0][lower + upper])
    return float(np.min(d) / np.max(d)) if np.max(d) > 0 else 0.0


class _BlockLU:
    """Solves with a :class:`BorderedBand` M = [[A, C], [R, D]] and Mᵀ by block elimination through the
    band's LU, refined with the exact product until converged; a sparse LU when that fails (see the module
    docstring).

    At a fold the band A is singular to round-off (cond ~1e17 at a converged H/d turning point) and
    refinement cannot converge.  Then the band is *deflated*: A' = A + σ e_j e_jᵀ, with j where the
    product of A's approximate right and left null vectors (one inverse iteration each) is largest, is
    regular, and M is solved as the bordered system with band A' and one more border,
    [[A', C, −σ e_j], [R, D, 0], [e_jᵀ, 0, −1]] (x, y, t) = (f, g, 0), whose t = x_j restores A x.
    """

    def __init__(self, M: BorderedBand):
        import scipy.linalg as sl

        self.M = self.E = M
        self.sparse = None
        self.pad = 0
        self.X = self.XT = self.S = None
        band = M.band_lu()
        if band is not None and _pivot_ratio(band, M.lower, M.upper) < DEFLATE_PIVOT:
            self.E, self.pad = self._deflated(M, band), 1
            band = self.E.band_lu()
            if band is not None and _pivot_ratio(band, M.lower, M.upper) < DEFLATE_PIVOT:
                band = None
        self.band = band
        if band is None:
            return
        E = self.E
        if E.k:
            with np.errstate(all="ignore"):
                self.X = self._band_solve(E.cols)
                S = E.corner - E.rows @ self.X
            if not np.all(np.isfinite(S)):
                self.band = None
                return
            self.S = sl.lu_factor(S, check_finite=False)

    def _deflated(self, M, band):
        from scipy.linalg.lapack import dgbtrs

        n = M.n_band
        lu, piv = band
        r = np.random.default_rng(0).standard_normal(n)  # fixed: the same matrix always deflates alike
        with np.errstate(all="ignore"):
            v = dgbtrs(lu, M.lower, M.upper, r, piv)[0]
            w = dgbtrs(lu, M.lower, M.upper, r, piv, trans=1)[0]
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
            return M
        j = int(np.argmax(np.abs(v / np.max(np.abs(v)) * w / np.max(np.abs(w)))))
        sigma = float(np.max(np.abs(M.ab)))
        ab = M.ab.copy()
        ab[M.upper, j] += sigma  # A[j, j]
        e = np.zeros(n)
        e[j] = 1.0
        k = M.k
        cols = np.column_stack([M.cols, -sigma * e])
        rows = np.vstack([M.rows, e])
        corner = np.zeros((k + 1, k + 1))
        corner[:k, :k] = M.corner
        corner[k, k] = -1.0
        return BorderedBand(ab, M.lower, M.upper, cols, rows, corner)

    def _band_solve(self, rhs, trans=0):
        from scipy.linalg.lapack import dgbtrs

        lu, piv = self.band
        return dgbtrs(lu, self.E.lower, self.E.upper, rhs, piv, trans=trans)[0]

    def _eliminate(self, rhs, transpose):
        import scipy.linalg as sl

        E, n = self.E, self.E.n_band
        f, g = rhs[:n], rhs[n:]
        if not E.k:
            return self._band_solve(f, 1 if transpose else 0)
        if not transpose:
            u = self._band_solve(f)
            y = sl.lu_solve(self.S, g - E.rows @ u, check_finite=False)
            return np.concatenate([u - self.X @ y, y])
        if self.XT is None:
            self.XT = self._band_solve(np.ascontiguousarray(E.rows.T), 1)
        u = self._band_solve(f, 1)
        y = sl.lu_solve(self.S, g - E.cols.T @ u, trans=1, check_finite=False)
        return np.concatenate([u - self.XT @ y, y])

    def _refined(self, rhs, transpose, accept=None):
        """Block elimination refined with the exact product; None when the backward error stays above
        ``accept`` (default :data:`REFINE_ACCEPT`)."""
        accept = REFINE_ACCEPT if accept is None else accept
        E = self.E
        if not hasattr(self, "_abs"):
            self._abs = BorderedBand(np.abs(E.ab), E.lower, E.upper, np.abs(E.cols), np.abs(E.rows),
                                     np.abs(E.corner))
        product = E.rmatvec if transpose else E.matvec
        size = self._abs.rmatvec if transpose else self._abs.matvec
        eps = np.finfo(float).eps
        best, last = None, np.inf
        with np.errstate(all="ignore"):
            z = self._eliminate(rhs, transpose)
            for _ in range(REFINE_STEPS):
                if not np.all(np.isfinite(z)):
                    return None
                r = rhs - product(z)
                scale = size(np.abs(z)) + np.abs(rhs)
                # rows whose scale is round-off next to the largest (measured: 1e-19 against 1) are judged
                # against that floor, else their residual's last bits decide
                scale = scale + BERR_FLOOR * np.max(scale)
                berr = float(np.max(np.abs(r) / np.where(scale > 0, scale, 1.0)))
                if berr < last:
                    best = (berr, z)
                if berr <= max(eps, accept if accept > REFINE_ACCEPT else 0.0) or berr > 0.5 * last:
                    break
                last = berr
                z = z + self._eliminate(r, transpose)
        return best[1] if best is not None and best[0] <= accept else None

    def solve(self, rhs, transpose=False, accept=None):
        """M⁻¹ rhs (or M⁻ᵀ rhs); ``accept`` a larger backward error to accept (a Newton step needs no more
        than a few digits: the residual decides convergence)."""
        rhs = np.asarray(rhs, dtype=float)
        if self.sparse is None and self.band is not None:
            z = self._refined(np.concatenate([rhs, np.zeros(self.pad)]) if self.pad else rhs, transpose, accept)
            if z is not None:
                return z[:rhs.size]
        if self.sparse is None:
            self.sparse = _SparseLU(self.M)
        return self.sparse.solve(rhs, transpose)


class _SparseLU:
    """Sparse LU of an assembled :class:`BorderedBand` (solves with it and its transpose)."""

    def __init__(self, M: BorderedBand):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        r, c, v = _band_entries(M.ab, M.lower, M.upper)
        n, k = M.n_band, M.k
        if k:
            br, bc = np.meshgrid(np.arange(n), np.arange(n, n + k), indexing="ij")  # the border columns
            rr, rc = np.meshgrid(np.arange(n, n + k), np.arange(n), indexing="ij")  # the border rows
            cr, cc = np.meshgrid(np.arange(n, n + k), np.arange(n, n + k), indexing="ij")
            r = np.concatenate([r, br.ravel(), rr.ravel(), cr.ravel()])
            c = np.concatenate([c, bc.ravel(), rc.ravel(), cc.ravel()])
            v = np.concatenate([v, M.cols.ravel(), M.rows.ravel(), M.corner.ravel()])
        A = sp.csc_matrix((v, (r, c)), shape=(M.size, M.size))
        try:
            self.lu = splu(A, permc_spec="NATURAL")
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise np.linalg.LinAlgError(str(exc)) from None

    def solve(self, rhs, transpose=False):
        return self.lu.solve(np.asarray(rhs, dtype=float), trans="T" if transpose else "N")


# ---------------------------------------------------------------------------
# The fold condition
# ---------------------------------------------------------------------------

@dataclass
class FoldCondition:
    """g and its gradient at (y, μ, q) for the borders b, c; v, w the null vector approximations."""

    g: float
    g_y: np.ndarray
    g_mu: float
    g_q: float
    v: np.ndarray
    w: np.ndarray


def _unit(a):
    a = np.asarray(a, dtype=float)
    return a / np.linalg.norm(a)


def fold_condition(problem, y, mu, q, b, c, jac=None, step=FOLD_DEFAULTS["difference_step"]):
    """The minimally augmented fold condition g(y, μ, q) and its gradient (see the module docstring)."""
    if jac is None:
        jac = problem.evaluate(y, mu, q)
    _, Gy, _, _ = jac
    N = Gy.size
    e = np.zeros(N + 1)
    e[-1] = 1.0
    M = Gy.extend(b, c, [[0.0]]).factor()
    vg = M.solve(e)
    wh = M.solve(e, transpose=True)
    v, g, w = vg[:N], float(vg[N]), wh[:N]
    eps = step * (1.0 + np.max(np.abs(y))) / max(np.max(np.abs(v)), 1e-300)
    _, Gp, Gmu_p, Gq_p = problem.evaluate(y + eps * v, mu, q)
    _, Gm, Gmu_m, Gq_m = problem.evaluate(y - eps * v, mu, q)
    g_y = -(Gp.rmatvec(w) - Gm.rmatvec(w)) / (2.0 * eps)
    g_mu = -float(w @ (Gmu_p - Gmu_m)) / (2.0 * eps)
    g_q = -float(w @ (Gq_p - Gq_m)) / (2.0 * eps)
    return FoldCondition(g, g_y, g_mu, g_q, v, w)


# ---------------------------------------------------------------------------
# Points, events, the tracer
# ---------------------------------------------------------------------------

@dataclass
class FoldPoint:
    """One converged point of a fold locus."""

    y: np.ndarray
    mu: float
    q: float
    tangent: np.ndarray  # (ẏ, μ̇, q̇), unit in the weighted norm
    s: float
    b: np.ndarray
    c: np.ndarray
    values: dict = field(default_factory=dict)
    iterations: int = 0
    kind: str = "regular"  # "start", "cusp" (an extremum of q), "boundary"

    @property
    def slope_q(self):
        return float(self.tangent[-1])


@dataclass
class FoldTrace:
    points: list
    cusps: list  # FoldPoints where q has an extremum along the locus
    stop_reason: str


class FoldContinuation:
    """Follow a fold of G(y, μ, q) = 0 in q by pseudo-arclength; see the module docstring.

    The problem supplies ``evaluate(y, μ, q)`` → (G, G_y as :class:`BorderedBand`,
    G_μ, G_q), and optionally ``weights(y, μ, q)`` (arclength weights of y,
    default 1/N each) and ``values(y, μ, q)`` (named scalars recorded with
    each point and usable as bounds).
    """

    def __init__(self, problem, **options):
        self.problem = problem
        self.opts = {**FOLD_DEFAULTS, **options}

    # --- pieces ---------------------------------------------------------------
    def _weights(self, y, mu, q):
        wy = self.problem.weights(y, mu, q) if hasattr(self.problem, "weights") else np.full(y.size, 1.0 / y.size)
        return np.concatenate([wy, [self.opts["mu_weight"], self.opts["q_weight"]]])

    def _values(self, y, mu, q):
        out = {"mu": float(mu), "q": float(q)}
        if hasattr(self.problem, "values"):
            out.update(self.problem.values(y, mu, q))
        return out

    def _system(self, y, mu, q, b, c, border_row):
        """(residual (G, g), Jacobian with the extra row ``border_row``, fold condition)."""
        jac = self.problem.evaluate(y, mu, q)
        G, Gy, Gmu, Gq = jac
        fc = fold_condition(self.problem, y, mu, q, b, c, jac, self.opts["difference_step"])
        N = Gy.size
        cols = np.column_stack([Gmu, Gq])
        rows = np.vstack([np.concatenate([fc.g_y, [fc.g_mu, fc.g_q]]), border_row])
        K = Gy.extend(cols, rows[:, :N], rows[:, N:])
        return np.concatenate([G, [fc.g]]), K, fc

    def _unit_tangent(self, t, w, ref=None):
        t = t / np.sqrt(np.sum(w * t * t))
        if ref is not None and np.sum(w * t * ref) < 0:
            t = -t
        return t

    def tangent(self, y, mu, q, b, c, ref=None):
        """Unit tangent of the locus at a point; ``ref`` the previous tangent (border and orientation);
        without it, the direction of increasing q."""
        N = y.size
        w = self._weights(y, mu, q)
        row = np.zeros(N + 2)
        if ref is None:
            row[-1] = 1.0
        else:
            row = w * ref
        _, K, _ = self._system(y, mu, q, b, c, row)
        rhs = np.zeros(N + 2)
        rhs[-1] = 1.0
        return self._unit_tangent(K.factor().solve(rhs), w, ref)

    def refine(self, y, mu, q, b=None, c=None, maxiter=20):
        """Newton on G = 0, g = 0 at fixed q, from an approximate fold (y, μ).

        ``c`` is an approximation of the null vector of G_y (for a fold found
        by tracing: the tangent of the curve there); b defaults to c.  Both
        are first improved by two bordered solves.  Returns (y, μ, b, c) or
        raises numpy.linalg.LinAlgError when Newton does not converge.
        """
        y = np.array(y, dtype=float)
        c = _unit(c)
        b = c.copy() if b is None else _unit(b)
        for _ in range(2):
            fc = fold_condition(self.problem, y, mu, q, b, c, step=self.opts["difference_step"])
            b, c = _unit(fc.w), _unit(fc.v)
        N = y.size
        for it in range(maxiter):
            G, Gy, Gmu, _ = jac = self.problem.evaluate(y, mu, q)
            fc = fold_condition(self.problem, y, mu, q, b, c, jac, self.opts["difference_step"])
            if it > 0 and max(np.max(np.abs(G)), abs(fc.g)) <= self.opts["tol"]:
                return y, float(mu), _unit(fc.w), _unit(fc.v)
            K = Gy.extend(Gmu[:, None], fc.g_y[None, :], [[fc.g_mu]])
            d = K.factor().solve(-np.concatenate([G, [fc.g]]))
            if not np.all(np.isfinite(d)):
                break
            y, mu = y + d[:N], mu + d[N]
            b, c = _unit(fc.w), _unit(fc.v)
        raise np.linalg.LinAlgError("the fold did not converge at the starting parameter")

    def correct(self, pt: FoldPoint, ds, fix=None):
        """Newton on (G, g, arclength) from the predictor; a new FoldPoint or None.

        ``fix`` = (i, value): the last equation is z_i = value instead (the point of the locus where
        unknown i — q, μ or a linear value of the problem — crosses ``value``); its arclength is the
        step's projection on the tangent, as an arclength step would have measured it.
        """
        opts = self.opts
        N = pt.y.size
        w = self._weights(pt.y, pt.mu, pt.q)
        z0 = np.concatenate([pt.y, [pt.mu, pt.q]])
        tw = w * pt.tangent
        if fix is not None:
            i, value = fix
            ds = (value - z0[i]) / pt.tangent[i]
            row = np.zeros(N + 2)
            row[i] = 1.0
        else:
            row = tw
        z = z0 + ds * pt.tangent
        b, c = pt.b, pt.c
        K = fc = None
        for it in range(opts["corrector_maxiter"] + 1):
            try:
                with np.errstate(all="ignore"):
                    E, K, fc = self._system(z[:N], z[N], z[N + 1], b, c, row)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                return None
            arc = float(z[fix[0]] - fix[1]) if fix is not None else float(np.sum(row * (z - z0))) - ds
            if not np.all(np.isfinite(E)):
                return None
            if it > 0 and np.max(np.abs(E)) <= opts["tol"] and abs(arc) <= opts["tol"]:
                break
            if it == opts["corrector_maxiter"]:
                return None
            try:
                dz = K.factor().solve(-np.concatenate([E, [arc]]), accept=NEWTON_ACCEPT)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(dz)):
                return None
            z = z + dz
        rhs = np.zeros(N + 2)
        rhs[-1] = 1.0
        try:
            t = self._unit_tangent(K.factor().solve(rhs), w, pt.tangent)
        except np.linalg.LinAlgError:
            return None
        y, mu, q = z[:N], float(z[N]), float(z[N + 1])
        if fix is not None:
            ds = float(np.sum(tw * (z - z0)))
        return FoldPoint(y, mu, q, t, pt.s + ds, _unit(fc.w), _unit(fc.v), self._values(y, mu, q), it)

    def start(self, y, mu, q, b, c, direction=+1):
        """The first point of a locus at a converged fold (y, μ, q), heading towards ±q."""
        t = self.tangent(y, mu, q, b, c)
        if direction * t[-1] < 0:
            t = -t
        return FoldPoint(np.asarray(y, dtype=float), float(mu), float(q), t, 0.0, b, c, self._values(y, mu, q),
                         0, "start")

    # --- the loop -------------------------------------------------------------
    def trace(self, first: FoldPoint, bounds=None, stop=None, progress=None) -> FoldTrace:
        """Follow the locus from ``first`` along its tangent.

        ``bounds`` = {name: (lo, hi)} of entries of the points' ``values``
        (``"q"``, ``"mu"`` and the problem's): the locus ends where it leaves
        one, the crossing located.  ``stop(point)`` → reason or None.  Cusps
        (extrema of q along the locus) are located and kept as points.
        """
        opts = self.opts
        bounds = bounds or {}
        pt, points, cusps = first, [first], []
        ds = opts["ds"]
        cos_max = np.cos(np.radians(opts["max_turn_deg"]))
        reason = "maximum number of steps"
        for _ in range(opts["max_steps"]):
            new = self.correct(pt, ds)
            if new is not None:
                w = self._weights(pt.y, pt.mu, pt.q)
                if float(np.sum(w * new.tangent * pt.tangent)) < cos_max:
                    new = None  # turned too sharply: probably a jump to another locus
            if new is None:
                ds *= 0.5
                if ds < opts["ds_min"]:
                    reason = "step collapse (the corrector failed at ever smaller steps)"
                    break
                continue
            out = [(name, lo, hi) for name, (lo, hi) in bounds.items() if not lo <= new.values[name] <= hi]
            if out:
                name, lo, hi = out[0]
                edge = hi if new.values[name] > hi else lo
                end = self._crossing(pt, new, name, edge)
                if end is not None:
                    end.kind = "boundary"
                    points.append(end)
                reason = f"left the range of {name}"
                break
            if pt.slope_q * new.slope_q < 0:
                # |dq/ds| ≤ 1e-2 event_tol puts the extremum within ~event_tol of arclength (|q''| ≥ 0.01 in
                # the weighted norm at the chute's cusps): regula falsi stops there rather than shrinking its
                # bracket to event_tol on both sides, which took twice the corrector solves
                cusp = self._root(pt, new, lambda p: p.slope_q, opts["event_tol"], ftol=1e-2 * opts["event_tol"])
                if cusp is not None:
                    cusp.kind = "cusp"
                    cusps.append(cusp)
                    if pt.s < cusp.s < new.s:
                        points.append(cusp)
            points.append(new)
            if progress is not None:
                progress(new)
            why = stop(new) if stop is not None else None
            if why:
                reason = why
                break
            pt = new
            ds = adapted_step(ds, new.iterations, opts)
        points.sort(key=lambda p: p.s)
        return FoldTrace(points, cusps, reason)

    def _crossing(self, left: FoldPoint, right: FoldPoint, name, edge):
        """The point between two points of the locus where value ``name`` equals ``edge``: one Newton solve
        with that value fixed when it is an unknown (q, μ, or the problem's ``linear_values``), else regula
        falsi in arclength."""
        N = left.y.size
        index = {"q": N + 1, "mu": N}
        if hasattr(self.problem, "linear_values"):
            index.update({k: (i if i >= 0 else N + 2 + i) for k, i in self.problem.linear_values(N).items()})
        i = index.get(name)
        if i is not None and abs(left.tangent[i]) > 1e-8:
            hit = self.correct(left, None, fix=(i, edge))
            if hit is not None and left.s - 1e-12 <= hit.s <= right.s + 1e-9 * (1 + abs(right.s - left.s)):
                return hit
        return self._root(left, right, lambda p: p.values[name] - edge, 1e-12, ftol=1e-12 * (1 + abs(edge)))

    def _root(self, left: FoldPoint, right: FoldPoint, fn, tol, ftol=0.0):
        """Illinois secant in arclength for fn(point) = 0 between two points of the locus."""
        return illinois(lambda c: self.correct(left, c), fn, right.s - left.s, fn(left), fn(right), tol, ftol)


def trace_both_ways(cont: FoldContinuation, y, mu, q, b, c, bounds=None, stop=None, progress=None):
    """A locus through a converged fold, followed towards −q and +q and joined (arclength from the start,
    negative on the −q side).  Returns (points, cusps, (reason at the −q end, reason at the +q end))."""
    up = cont.trace(cont.start(y, mu, q, b, c, +1), bounds, stop, progress)
    down = cont.trace(cont.start(y, mu, q, b, c, -1), bounds, stop, progress)

    def flipped(p):
        return FoldPoint(p.y, p.mu, p.q, -p.tangent, -p.s, p.b, p.c, p.values, p.iterations, p.kind)

    points = [flipped(p) for p in reversed(down.points[1:])] + up.points
    cusps = [flipped(p) for p in down.cusps] + up.cusps
    return points, sorted(cusps, key=lambda p: p.s), (down.stop_reason, up.stop_reason)
