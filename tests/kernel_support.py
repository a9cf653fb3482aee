"""Switching the compiled kernels on and off in a test (shared by the kernel test files)."""

from __future__ import annotations

from contextlib import contextmanager

import pytest

from chutecli.numerics import compiled

needs_numba = pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="numba is not installed")


@contextmanager
def _setting(setter, value):
    old = setter(value)
    try:
        yield
    finally:
        setter(old)


def kernels(on):
    """Kernels on (True) or off (False) inside the block, the previous setting restored after."""
    return _setting(compiled.set_enabled, on)


def scan_threads(n):
    """The scan's thread count fixed at n (None: numba's) inside the block, restored after."""
    return _setting(compiled.set_scan_threads, n)
