"""Banded LU with partial pivoting, its solve, and the band matrix–vector product.

Straight transcriptions of LAPACK's unblocked dgbtf2 and of dgbtrs (one
right-hand side, no transpose), in LAPACK's own storage, so that
:mod:`chutecli.numerics.banded` can use either these or scipy's LAPACK
wrappers interchangeably.  For the 5N × 5N systems of this package (bandwidth
6 + 6) LAPACK's per-call and per-column BLAS overhead is most of its cost;
these loops avoid it.  ``tests/test_compiled.py`` checks them against scipy.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit


@jit
def factor(ab, kl, ku, lu, piv):
    """LU of the band matrix ``ab`` ((kl+ku+1, n), A[i, j] = ab[ku+i−j, j]).

    Writes LAPACK dgbtrf storage into ``lu`` ((2kl+ku+1, n)) and the 0-based
    pivot rows into ``piv``; returns 0, or j+1 for the first zero pivot U[j, j]
    (as LAPACK's info).
    """
    n = ab.shape[1]
    kv = kl + ku
    lu[:, :] = 0.0
    for j in range(n):
        for r in range(kl + ku + 1):
            lu[kl + r, j] = ab[r, j]
    info = 0
    ju = 0
    # The multipliers of column j, copied: read from a separate array the
    # update loop below cannot alias its writes, which makes it ~20 % faster.
    mult = np.empty(kl + 1)
    for j in range(n):
        km = min(kl, n - 1 - j)
        p = 0
        big = abs(lu[kv, j])
        for r in range(1, km + 1):
            v = abs(lu[kv + r, j])
            if v > big:
                big = v
                p = r
        piv[j] = j + p
        if lu[kv + p, j] != 0.0:
            ju = max(ju, min(j + ku + p, n - 1))
            if p != 0:
                for c in range(j, ju + 1):
                    t = lu[kv + j + p - c, c]
                    lu[kv + j + p - c, c] = lu[kv + j - c, c]
                    lu[kv + j - c, c] = t
            if km > 0:
                d = 1.0 / lu[kv, j]
                for r in range(1, km + 1):
                    lu[kv + r, j] *= d
                    mult[r] = lu[kv + r, j]
                for c in range(j + 1, ju + 1):
                    a = lu[kv + j - c, c]
                    if a != 0.0:
                        for r in range(1, km + 1):
                            lu[kv + j + r - c, c] -= mult[r] * a
        elif info == 0:
            info = j + 1
    return info


@jit
def solve(lu, kl, ku, piv, b):
    """Solve A x = b in place from :func:`factor`'s output."""
    n = lu.shape[1]
    kv = kl + ku
    for j in range(n - 1):
        lm = min(kl, n - 1 - j)
        q = piv[j]
        if q != j:
            t = b[q]
            b[q] = b[j]
            b[j] = t
        bj = b[j]
        if bj != 0.0:
            for r in range(1, lm + 1):
                b[j + r] -= lu[kv + r, j] * bj
    for j in range(n - 1, -1, -1):
        b[j] /= lu[kv, j]
        bj = b[j]
        if bj != 0.0:
            for i in range(max(0, j - kv), j):
                b[i] -= lu[kv + i - j, j] * bj


@jit
def matvec(ab, kl, ku, x, y):
    """y = A x for the band matrix ``ab`` ((kl+ku+1, n), A[i, j] = ab[ku+i−j, j])."""
    n = ab.shape[1]
    for i in range(n):
        y[i] = 0.0
    for j in range(n):
        xj = x[j]
        for i in range(max(0, j - ku), min(n, j + kl + 1)):
            y[i] += ab[ku + i - j, j] * xj
