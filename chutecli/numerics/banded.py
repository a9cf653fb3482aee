"""Banded linear algebra: LU factorisation, solves and products in LAPACK band storage.

A band matrix with ``lower`` sub- and ``upper`` super-diagonals is held as
``ab`` of shape (lower + upper + 1, n) with A[i, j] = ab[upper + i − j, j]
(scipy's ``solve_banded`` layout).  The compiled kernels of
:mod:`chutecli.numerics.compiled.band` are used when available, scipy's
LAPACK wrappers (dgbtrf/dgbtrs) otherwise; both give the same factorisation.
"""

from __future__ import annotations

import numpy as np

from . import compiled


class BandLU:
    """LU factorisation with partial pivoting of a band matrix.

    ``info`` is 0, or the 1-based index of the first exactly zero pivot (the
    matrix is singular and :meth:`solve` would divide by zero).
    """

    def __init__(self, ab, lower, upper):
        self.lower, self.upper = int(lower), int(upper)
        self.n = ab.shape[1]
        self.compiled = compiled.enabled()
        if self.compiled:
            from .compiled import band

            self.lu = np.empty((2 * self.lower + self.upper + 1, self.n), order="F")
            self.piv = np.empty(self.n, dtype=np.int64)
            self.info = int(band.factor(np.ascontiguousarray(ab, dtype=float), self.lower, self.upper,
                                        self.lu, self.piv))
        else:
            from scipy.linalg.lapack import dgbtrf

            work = np.zeros((2 * self.lower + self.upper + 1, self.n), order="F")
            work[self.lower:] = ab
            self.lu, self.piv, info = dgbtrf(work, self.lower, self.upper, overwrite_ab=1)
            self.info = int(info)

    def solve(self, rhs):
        """A⁻¹ rhs for one right-hand side (a new array)."""
        if self.compiled:
            from .compiled import band

            x = np.array(rhs, dtype=float)
            band.solve(self.lu, self.lower, self.upper, self.piv, x)
            return x
        from scipy.linalg.lapack import dgbtrs

        x, _ = dgbtrs(self.lu, self.lower, self.upper, rhs, self.piv)
        return x


def matvec(ab, lower, upper, x):
    """A x for A in band storage."""
    if compiled.enabled():
        from .compiled import band

        y = np.empty(ab.shape[1])
        band.matvec(np.ascontiguousarray(ab, dtype=float), int(lower), int(upper),
                    np.ascontiguousarray(x, dtype=float), y)
        return y
    n = ab.shape[1]
    y = np.zeros(n)
    for k in range(ab.shape[0]):
        off = upper - k  # this band row holds A[i, i + off]
        if abs(off) >= n:
            continue
        if off >= 0:
            y[: n - off] += ab[k, off:] * x[off:]
        else:
            y[-off:] += ab[k, : n + off] * x[: n + off]
    return y


def solve(ab, bandwidth, rhs):
    """Solve A x = rhs; raises numpy.linalg.LinAlgError if A is singular (a zero pivot)."""
    lu = BandLU(ab, *bandwidth)
    if lu.info != 0:
        raise np.linalg.LinAlgError(f"singular band matrix (zero pivot in column {lu.info})")
    return lu.solve(rhs)
