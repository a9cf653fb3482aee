"""Switching the compiled kernels on and off in a test (shared by the kernel test files)."""

from __future__ import annotations

from contextlib import contextmanager

import pytest

from chutecli.numerics import compiled

needs_numba = pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba is not installed")


@contextmanager
def kernels(on):
    """Kernels on (True) or off (False) inside the block, the previous setting restored after."""
    old = compiled.set_enabled(on)
    try:
        yield
    finally:
        compiled.set_enabled(old)
