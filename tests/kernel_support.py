"""Switching the compiled kernels on and off in a test (shared by the kernel test files)."""

from __future__ import annotations

from contextlib import contextmanager
from typing import ClassVar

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


# ---------------------------------------------------------------------------
# The two backends of the pointwise physics (the ``backend`` fixture, conftest.py)
# ---------------------------------------------------------------------------

BACKENDS = ("numpy", "compiled")


def _elementwise(fn):
    """``fn`` (a numba dispatcher taking scalars) applied elementwise over its array arguments,
    with a FlowParameters argument passed as the kernels pass it (compiled.physics.params)."""
    import numpy as np

    from chutecli.model.parameters import FlowParameters
    from chutecli.numerics.compiled.physics import params

    def scalar(a):
        if isinstance(a, FlowParameters):
            return params(a)
        if isinstance(a, np.generic) or (isinstance(a, np.ndarray) and a.ndim == 0):
            return a.item()
        return a

    def call(*args, **kwargs):
        args = [scalar(a) for a in args]
        kwargs = {k: scalar(v) for k, v in kwargs.items()}
        arrays = [i for i, a in enumerate(args) if isinstance(a, np.ndarray)]
        if not arrays:
            return fn(*args, **kwargs)
        shape = np.broadcast_shapes(*(args[i].shape for i in arrays))
        spread = [np.broadcast_to(args[i], shape) for i in arrays]
        outs = []
        for idx in np.ndindex(shape):
            for i, b in zip(arrays, spread):
                args[i] = b[idx].item()
            outs.append(fn(*args, **kwargs))
        if isinstance(outs[0], tuple):
            return tuple(np.array([o[k] for o in outs]).reshape(shape) for k in range(len(outs[0])))
        return np.array(outs).reshape(shape)

    return call


class _Compiled:
    """A model module's functions as the compiled kernels run them (numba, one value at a time).

    Functions with no compiled twin (numpy-only: the wall functions f6–f8, the
    dilute limits, the vectorised root finders) are the numpy ones here too,
    except the surface ν(1), whose twin is compiled/scan.py's.
    """

    def __init__(self, module, compiled_space):
        self._module = module
        self._space = compiled_space

    def __getattr__(self, name):
        if name == "surface_volume_fraction" and self._module.__name__.endswith("equations"):
            return _compiled_surface_volume_fraction
        if hasattr(self._space, name) and callable(getattr(self._space, name)):
            return _elementwise(getattr(self._space, name))
        return getattr(self._module, name)


def _compiled_surface_volume_fraction(T_top, prm):
    import numpy as np

    from chutecli.numerics.compiled.scan import (
        depthless_parameters,
        surface_volume_fractions,
    )

    T_top = np.asarray(T_top, float)
    return surface_volume_fractions(np.ascontiguousarray(T_top.reshape(-1)), depthless_parameters(prm)).reshape(
        T_top.shape)


class Backend:
    """The pointwise physics of one backend (``c``: constitutive, ``eq``: equations), and its name."""

    def __init__(self, name):
        from chutecli.model import constitutive, equations

        self.name = name
        if name == "numpy":
            self.c, self.eq = constitutive, equations
        else:
            from chutecli.numerics.compiled import physics

            self.c = _Compiled(constitutive, physics.c)
            self.eq = _Compiled(equations, physics.eq)

    def __repr__(self):
        return f"Backend({self.name!r})"


class BackendProxy:
    """Module-level stand-in for ``c`` or ``eq`` in a test file: the backend the test runs on."""

    current: ClassVar[dict] = {"backend": None}

    def __init__(self, which):
        self._which = which

    def __getattr__(self, name):
        backend = BackendProxy.current["backend"]
        if backend is None:
            raise RuntimeError("use the `backend` fixture (an autouse fixture in this file should set it)")
        return getattr(getattr(backend, self._which), name)
