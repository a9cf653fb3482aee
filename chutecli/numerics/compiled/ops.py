"""The operations of :mod:`chutecli.model.ops`, for numba (scalars, real or complex).

Same names and, on real values, the same bits as the numpy versions: the
pointwise physics is one text compiled against this module
(:mod:`.physics`).  ``where`` evaluates both branches, as ``np.where`` does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types
from numba.extending import overload

from ._jit import jit


@jit(inline="always")
def where(condition, if_true, if_false):
    return if_true if condition else if_false


@jit(inline="always")
def positive(x):
    return x.real > 0.0


@jit(inline="always")
def isfinite(x):
    return np.isfinite(x)


def cbrt(x):
    """Cube root: np.cbrt for real x, the principal branch in polar form for complex x (as numpy's)."""
    raise NotImplementedError("compiled code only")


@overload(cbrt, inline="always")
def _cbrt(x):
    if isinstance(x, types.Complex):
        return lambda x: np.cbrt(abs(x)) * np.exp(complex(0.0, math.atan2(x.imag, x.real) / 3.0))
    return lambda x: np.cbrt(x)


@jit(inline="always")
def power(x, e):
    """x**e for a scalar exponent, as numpy computes ``array ** e``: numpy replaces the
    exponents 2, 0.5 and −1 by x·x, √x and 1/x, where pow() can differ in the last bit."""
    if e == 2.0:
        return x * x
    if e == 0.5:
        return np.sqrt(x)
    if e == -1.0:
        return 1.0 / x
    return x**e
