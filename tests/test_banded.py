"""numerics/banded.py: band LU, solves and products against dense numpy linear algebra."""

from __future__ import annotations

import numpy as np
import pytest

from chutecli.numerics import banded
from kernel_support import kernels


def _random_band(n, lower, upper, seed):
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(max(0, i - lower), min(n, i + upper + 1)):
            A[i, j] = rng.normal()
    ab = np.zeros((lower + upper + 1, n))
    for i in range(n):
        for j in range(max(0, i - lower), min(n, i + upper + 1)):
            ab[upper + i - j, j] = A[i, j]
    return A, ab


@pytest.mark.parametrize("on", [False, True], ids=["numpy", "kernels"])
@pytest.mark.parametrize("n, lower, upper", [(7, 1, 1), (40, 6, 6), (25, 2, 5), (5, 6, 6)])
def test_solve_matches_a_dense_solve(on, n, lower, upper):
    A, ab = _random_band(n, lower, upper, seed=n + lower)
    b = np.arange(1.0, n + 1)
    with kernels(on):
        x = banded.solve(ab, (lower, upper), b)
    # random entries: no diagonal dominance, so partial pivoting is exercised
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("on", [False, True], ids=["numpy", "kernels"])
def test_matvec_matches_a_dense_product(on):
    A, ab = _random_band(30, 6, 6, seed=3)
    x = np.linspace(-1.0, 2.0, 30)
    with kernels(on):
        np.testing.assert_allclose(banded.matvec(ab, 6, 6, x), A @ x, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("on", [False, True], ids=["numpy", "kernels"])
def test_a_singular_band_matrix_is_reported(on):
    A, ab = _random_band(10, 1, 1, seed=1)
    ab[:, 4] = 0.0  # column 5 is zero: A is singular
    with kernels(on):
        with pytest.raises(np.linalg.LinAlgError, match="singular"):
            banded.solve(ab, (1, 1), np.ones(10))
