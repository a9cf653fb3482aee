"""Fold continuation (chutecli.numerics.folds) on problems whose fold loci are known exactly.

1. The cusp normal form x³ − a x − b = 0: folds in b where 3x² = a, i.e. on
   a = 3x², b = −2x³, the curve 27 b² = 4 a³, with the cusp (where the two
   folds meet and vanish) at the origin.  Followed twice through the same
   code: as a turning point of b (y = x, μ = b), and as an extremum of the
   functional m(x) = x³ − a x along the trivial curve x = p (y = (x, p),
   G = (x − p, m − μ)), the form the chute's ṁ* folds take.
2. The 1-D Bratu problem u'' + λ eᵘ = 0 on (0, L), u(0) = u(L) = 0, with N
   interior points: the discrete equations depend on λ and L only through
   h²λ = (L/(N+1))² λ, so the discrete fold satisfies λ_fold(L) L² =
   λ_fold(1) exactly (to round-off), whatever N; and λ_fold(1) → λ_c =
   3.5138307191... as O(h²).
"""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.numerics.continuation import Continuation
from chutecli.numerics.folds import BorderedBand, FoldContinuation, fold_condition, trace_both_ways


class CuspTurning:
    """x³ − a x − b = 0: y = x, μ = b, q = a."""

    def evaluate(self, y, mu, q):
        x = y[0]
        G = np.array([x**3 - q * x - mu])
        return G, BorderedBand([[3 * x**2 - q]], 0, 0), np.array([-1.0]), np.array([-x])

    def values(self, y, mu, q):
        return {"x": float(y[0])}


class CuspExtremum:
    """The extremum of m = x³ − a x along x = p: y = (x, p), G = (x − p, m − μ), q = a."""

    def evaluate(self, y, mu, q):
        x, p = y
        G = np.array([x - p, x**3 - q * x - mu])
        Gy = BorderedBand([[1.0]], 0, 0, cols=[[-1.0]], rows=[[3 * x**2 - q]], corner=[[0.0]])
        return G, Gy, np.array([0.0, -1.0]), np.array([0.0, -x])

    def values(self, y, mu, q):
        return {"x": float(y[0])}


def test_bordered_band_products_and_solves_match_the_assembled_matrix():
    rng = np.random.default_rng(3)
    n, lower, upper = 9, 2, 1
    ab = rng.normal(size=(lower + upper + 1, n))
    M = BorderedBand(ab, lower, upper, rng.normal(size=(n, 2)), rng.normal(size=(2, n)), rng.normal(size=(2, 2)))
    M = M.extend(rng.normal(size=(M.size, 1)), rng.normal(size=(1, M.size)), [[0.3]])
    A = M.dense()
    # the band part against scipy's convention A[i, j] = ab[upper + i − j, j]
    for i in range(n):
        for j in range(max(0, i - lower), min(n, i + upper + 1)):
            assert A[i, j] == ab[upper + i - j, j]
    z = rng.normal(size=M.size)
    assert np.allclose(M.matvec(z), A @ z, rtol=0, atol=1e-13)
    assert np.allclose(M.rmatvec(z), A.T @ z, rtol=0, atol=1e-13)
    lu = M.factor()
    assert np.allclose(A @ lu.solve(z), z, atol=1e-11)
    assert np.allclose(A.T @ lu.solve(z, transpose=True), z, atol=1e-11)


def test_fold_condition_gradient_matches_differences_of_g():
    """g_z from one directional difference of the Jacobian against central differences of g itself."""
    prob = CuspTurning()
    y, mu, q = np.array([0.8]), -0.3, 1.5
    b = c = np.array([1.0])
    fc = fold_condition(prob, y, mu, q, b, c)
    # for this 1×1 problem g = −(3x² − a) exactly (M = [[J, 1], [1, 0]], g = −J)
    assert fc.g == pytest.approx(-(3 * 0.8**2 - 1.5), abs=1e-14)
    h = 1e-6
    num = [(fold_condition(prob, y + h, mu, q, b, c).g - fold_condition(prob, y - h, mu, q, b, c).g) / (2 * h),
           (fold_condition(prob, y, mu + h, q, b, c).g - fold_condition(prob, y, mu - h, q, b, c).g) / (2 * h),
           (fold_condition(prob, y, mu, q + h, b, c).g - fold_condition(prob, y, mu, q - h, b, c).g) / (2 * h)]
    assert np.allclose([fc.g_y[0], fc.g_mu, fc.g_q], num, atol=1e-7)
    assert fc.g_y[0] == pytest.approx(-6 * 0.8, rel=1e-8)


@pytest.mark.parametrize("form", ["turning point", "functional extremum"])
def test_cusp_normal_form_fold_locus_and_cusp(form):
    """From the fold at x = 1 (a = 3, b = −2): every point on 27 b² = 4 a³, the cusp at the origin,
    the locus on to the other fold x = −1, and its ends where a leaves [−1, 3.5]."""
    if form == "turning point":
        prob, y0, c0 = CuspTurning(), np.array([1.05]), np.array([1.0])
    else:
        prob, y0, c0 = CuspExtremum(), np.array([1.05, 1.05]), np.array([1.0, 1.0])
    cont = FoldContinuation(prob, ds=0.05, ds_max=0.1, tol=1e-13, event_tol=1e-12)
    y, mu, b, c = cont.refine(y0, -2.1, 3.0, c=c0)  # from a perturbed guess
    assert y[0] == pytest.approx(1.0, abs=1e-12) and mu == pytest.approx(-2.0, abs=1e-12)
    points, cusps, ends = trace_both_ways(cont, y, mu, 3.0, b, c, bounds={"q": (-1.0, 3.5)})
    a = np.array([p.q for p in points])
    m = np.array([p.mu for p in points])
    x = np.array([p.values["x"] for p in points])
    assert len(points) > 20
    assert np.max(np.abs(27 * m**2 - 4 * a**3)) < 1e-10
    assert np.max(np.abs(a - 3 * x**2)) < 1e-12 and np.max(np.abs(m + 2 * x**3)) < 1e-12
    assert len(cusps) == 1
    cusp = cusps[0]
    assert abs(cusp.q) < 1e-10 and abs(cusp.mu) < 1e-12 and abs(cusp.values["x"]) < 1e-6
    # a has a minimum at the cusp: the locus comes back up the other side to the other edge
    assert ends == ("left the range of q", "left the range of q")
    assert {round(p.values["x"], 6) for p in (points[0], points[-1])} == {round(np.sqrt(3.5 / 3), 6),
                                                                          -round(np.sqrt(3.5 / 3), 6)}
    assert points[0].q == pytest.approx(3.5, abs=1e-12) and points[-1].q == pytest.approx(3.5, abs=1e-12)


class BratuLength:
    """u'' + λ eᵘ = 0 on (0, L), N interior points, rows scaled by h²: y = u, μ = λ, q = L."""

    def __init__(self, n):
        self.n = n

    def h(self, L):
        return L / (self.n + 1)

    def evaluate(self, u, lam, L):
        h2 = self.h(L) ** 2
        up = np.concatenate([u[1:], [0.0]])
        um = np.concatenate([[0.0], u[:-1]])
        G = um - 2.0 * u + up + h2 * lam * np.exp(u)
        ab = np.zeros((3, self.n))
        ab[0, 1:] = 1.0
        ab[1] = -2.0 + h2 * lam * np.exp(u)
        ab[2, :-1] = 1.0
        return G, BorderedBand(ab, 1, 1), h2 * np.exp(u), 2.0 * h2 * lam * np.exp(u) / L

    def values(self, u, lam, L):
        return {"lambda_L2": float(lam * L * L)}


class BratuLambda:
    """The same problem at L = 1 for the one-parameter tracer (p = λ)."""

    bandwidth = (1, 1)

    def __init__(self, n):
        self.two = BratuLength(n)

    def residual(self, u, lam):
        return self.two.evaluate(u, lam, 1.0)[0] if np.isrealobj(u) and np.isrealobj(lam) else None

    def jacobian(self, u, lam):
        G, M, Gl, _ = self.two.evaluate(u, lam, 1.0)
        return G, M.ab, Gl


def bratu_fold_by_tracing(n):
    """λ_fold at L = 1 located by the ordinary continuation's event search."""
    prob = BratuLambda(n)
    cont = Continuation(prob, ds=0.1, ds_max=0.2, tol=1e-12, event_tol=1e-12)
    tr = cont.trace(np.zeros(n), 0.0, direction=+1, p_bounds=(-1.0, 3.6), events=("parameter",))
    (ev,) = [e for e in tr.events if e.name == "parameter"]
    return ev.point


@pytest.mark.parametrize("n", [20, 40])
def test_bratu_fold_continued_in_the_length_scales_as_one_over_L_squared(n):
    pt = bratu_fold_by_tracing(n)
    prob = BratuLength(n)
    cont = FoldContinuation(prob, ds=0.05, ds_max=0.2, tol=1e-12, mu_weight=1.0, q_weight=1.0)
    y, lam1, b, c = cont.refine(pt.x, pt.p, 1.0, c=pt.tangent_x)
    assert lam1 == pytest.approx(pt.p, rel=1e-9)  # the same discrete fold as the one-parameter tracer's
    points, cusps, ends = trace_both_ways(cont, y, lam1, 1.0, b, c, bounds={"q": (0.5, 2.0)})
    L = np.array([p.q for p in points])
    scaled = np.array([p.values["lambda_L2"] for p in points])
    assert L.min() == pytest.approx(0.5, abs=1e-11) and L.max() == pytest.approx(2.0, abs=1e-11)
    assert len(points) > 10 and not cusps
    # exact scaling of the discrete problem: λ_fold(L) L² = λ_fold(1), to solver tolerance
    assert np.max(np.abs(scaled / lam1 - 1.0)) < 1e-9
    # and every point is a fold: the state is L-independent (u depends on h²λ only)
    assert all(np.max(np.abs(p.y - y)) < 1e-7 for p in points)


def test_bratu_fold_converges_to_the_continuum_value_at_second_order():
    from tests.test_continuation import exact_bratu_fold

    exact = exact_bratu_fold()
    folds = {}
    for n in (19, 39, 79):
        pt = bratu_fold_by_tracing(n)
        cont = FoldContinuation(BratuLength(n), tol=1e-12)
        folds[n] = cont.refine(pt.x, pt.p, 1.0, c=pt.tangent_x)[1]
    e = [abs(folds[n] - exact) for n in (19, 39, 79)]
    order = np.log2(e[0] / e[1]), np.log2(e[1] / e[2])
    assert all(1.9 < o < 2.1 for o in order), order
    assert abs((4 * folds[79] - folds[39]) / 3 - exact) < 1e-6


@pytest.mark.parametrize("shift", [0.0, 1.0])
def test_block_elimination_solves_bordered_systems_whose_band_is_singular(shift):
    """A = tridiag(−1, 2, −1) − (λ₁ − shift) I: singular to round-off for shift 0 (λ₁ = 2 − 2 cos(π/(n+1)) its
    smallest eigenvalue), regular for shift 1.  Bordered by two dense rows and columns, the system is well
    conditioned either way; block elimination (deflated when the band is singular) with refinement solves it
    and its transpose as accurately as a dense LU, without the sparse fallback."""
    from chutecli.numerics.folds import _BlockLU

    n = 300
    lam = 2.0 - 2.0 * np.cos(np.pi / (n + 1))
    ab = np.zeros((3, n))
    ab[0, 1:], ab[1], ab[2, :-1] = -1.0, 2.0 - lam + shift, -1.0
    rng = np.random.default_rng(3)
    M = BorderedBand(ab, 1, 1, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), rng.standard_normal((2, 2)))
    D = M.dense()
    assert np.linalg.cond(D) < 1e8 and (shift or np.linalg.cond(D[:n, :n]) > 1e12)
    F = _BlockLU(M)
    assert F.pad == (0 if shift else 1)  # deflated only when singular
    rhs = rng.standard_normal(n + 2)
    for transpose in (False, True):
        z = F.solve(rhs, transpose)
        ref = np.linalg.solve(D.T if transpose else D, rhs)
        assert np.max(np.abs(z - ref)) <= 1e-10 * np.max(np.abs(ref))
    assert F.sparse is None
