"""The few non-arithmetic operations of the pointwise physics, numpy version.

The formulas of :mod:`chutecli.model.constitutive` and
:mod:`chutecli.model.equations` are written in plain arithmetic plus the
functions below, so that one text serves two backends: numpy evaluates them
on (real or complex) arrays, and :mod:`chutecli.numerics.compiled.ops` gives
the same names for numba, which compiles the very same functions for scalars
(:mod:`chutecli.numerics.compiled.physics`).  Anything else a formula needs
is arithmetic, ``.real``, or ``np.sqrt``/``np.exp``/``np.log`` (which numba
compiles for scalars as they are).

Each function here must keep the numpy semantics its numba twin reproduces
bit for bit on real values: that is what makes the two backends give the same
numbers (tests/test_backends.py runs the physics tests on both).
"""

from __future__ import annotations

import numpy as np


def where(condition, if_true, if_false):
    """``if_true`` where ``condition`` holds, else ``if_false`` (both are evaluated)."""
    return np.where(condition, if_true, if_false)


def positive(x):
    """x > 0 on the real part: the branch a complex step must not change."""
    return x.real > 0.0


def isfinite(x):
    return np.isfinite(x)


def cbrt(x):
    """Cube root, real (``np.cbrt``) or complex (principal branch, in polar form).

    The polar form ∛|x| e^{i arg(x)/3} takes the real cube root of the
    modulus, so at a complex step ν + i·h its real part is ``np.cbrt(ν)``
    to the bit: the real part of a complex-step evaluation is then the real
    evaluation (complex ``x**(1/3)`` goes through exp and log and is a few
    ulps off, which g0 ≈ 2000 near packing amplifies).
    """
    if np.iscomplexobj(x):
        return np.cbrt(np.abs(x)) * np.exp(1j * (np.angle(x) / 3.0))
    return np.cbrt(x)


def power(x, e):
    """x**e for a scalar exponent e, as numpy computes ``array ** e``."""
    return x**e
