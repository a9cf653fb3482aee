"""Shared fixtures: the bundled case files."""

from __future__ import annotations

import os
import warnings
from importlib.metadata import PackageNotFoundError, version


def _numpy_math_as_libm():
    """Make numpy's exp/log/pow the C library's, as the compiled kernels' are.

    Several tests check that a numba kernel and the numpy code it mirrors give
    the same bits (and so, e.g., LSODA the same steps).  On a CPU with AVX-512
    numpy ≥ 2 evaluates float64 exp, log and pow with its own SIMD code, which
    differs from libm in the last bit for a few per cent of arguments; numba
    calls libm.  numpy reads NPY_DISABLE_CPU_FEATURES when it is first
    imported, which is after this line: plugins do not import it.  The
    package itself is not changed: its two paths agree to round-off anyway.
    """
    if "NPY_DISABLE_CPU_FEATURES" in os.environ:
        return
    try:
        major, minor = (int(v) for v in version("numpy").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return
    # numpy 2.4 groups the AVX-512 targets as X86_V4; older releases name them one by one.
    os.environ["NPY_DISABLE_CPU_FEATURES"] = "X86_V4" if (major, minor) >= (2, 4) else "AVX512F AVX512_SKX"


_numpy_math_as_libm()
# The CLI reports an unexpected exception in one line (exit 70); the tests want to see it raised.
os.environ.setdefault("CHUTECLI_DEBUG", "1")
from pathlib import Path

import pytest  # noqa: E402

from chutecli.case import load_case  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


@pytest.fixture(scope="session")
def smooth_case():
    """Glass beads on smooth aluminium, table 2 of the paper (16°, H/d = 20)."""
    return load_case(CASES / "jnj1990-smooth.toml")


@pytest.fixture(scope="session")
def rough_case():
    """Glass beads on 160-grit sandpaper, table 2 of the paper (19°, H/d = 10)."""
    return load_case(CASES / "jnj1990-rough.toml")


@pytest.fixture(params=["numpy", "compiled"])
def backend(request):
    """The test runs twice: on the numpy path and on the compiled kernels (skipped without numba).

    Switches the kernels off or on for the test (so solvers and residuals take that path) and
    gives the pointwise physics of that backend as ``backend.c`` and ``backend.eq``
    (tests/kernel_support.py: the compiled functions are the model's own, compiled by
    chutecli/numerics/compiled/physics.py, run one value at a time).
    """
    from kernel_support import Backend, BackendProxy, kernels

    from chutecli.numerics import compiled

    if request.param == "compiled" and not compiled.HAVE_NUMBA:
        pytest.skip("numba is not installed")
    b = Backend(request.param)
    old = BackendProxy.current["backend"]
    BackendProxy.current["backend"] = b
    try:
        with kernels(request.param == "compiled"):
            yield b
    finally:
        BackendProxy.current["backend"] = old


@pytest.fixture(autouse=True)
def _quiet_numpy_overflow():
    # The surface-temperature scan deliberately shoots through states that
    # overflow (trajectories that freeze or blow up); those are caught and
    # discarded, and the RuntimeWarnings they raise are noise in test output.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        yield
