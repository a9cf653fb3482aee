"""Compiled (numba) kernels for the hot loops, with the numpy code as reference.

The physics lives in :mod:`chutecli.model` as vectorised numpy functions; that
code is the reference and is always available.  This package mirrors the parts
that dominate the run time — the RK4 surface scan (:mod:`.scan`) and the box
residual with its analytic banded Jacobian (:mod:`.box`) — as scalar loops
compiled by numba, because at the grid sizes of the paper (N = 81–321) the
numpy versions spend most of their time in per-call overhead, not arithmetic.

The whole damped Newton iteration on the box equations is compiled too
(:mod:`.newton`, the loop of :mod:`chutecli.numerics.newton` step for step,
for the force-balance free surface), because at N = 81 the Python loop cost
as much as the arithmetic it drives.

The scan kernel covers every option of the numpy scan.  The box kernel covers
every model option and free-surface condition with the exact locking kink;
``lock_smoothing > 0``, complex or batched inputs fall back to numpy
automatically.  The tests check kernel
against numpy to round-off (``tests/test_compiled.py``,
``tests/test_compiled_scan.py``); the banded LU of :mod:`.band` against LAPACK.

Compiled code is cached on disk (``__pycache__``, numba's ``cache=True``): the
first run on a machine compiles for a few seconds, later processes load it in
~0.3 s.  numba keys each cache on the source file of the kernel only, and the
kernels inline ``scalar.py``: ``box.py`` and ``scan.py`` therefore carry the
digest of ``scalar.py`` (``SCALAR_SOURCE_SHA256``), which a test checks, so that
editing ``scalar.py`` changes them too and no stale compiled code is loaded.

The RK4 scan uses one thread per core (numba's thread pool, with the
threading layer numba chooses); ``CHUTECLI_SCAN_THREADS=1`` or
:func:`set_scan_threads` keeps it to one without touching numba's settings.
A process forked from one that has used the kernels scans on one thread.

Set the environment variable ``CHUTECLI_KERNELS=numpy`` to use the pure-numpy
path throughout (the kernels are also skipped when numba is not installed).
"""

from __future__ import annotations

import importlib.util
import os
import threading

# numba is optional: everything works (more slowly) without it.  It is only
# looked for here, not imported: importing it costs ~0.5 s and ~50 MB, which a
# process that never evaluates a kernel (the coordinator of a parallel sweep,
# a `chute compare` that only reads files) should not pay.
HAVE_NUMBA = importlib.util.find_spec("numba") is not None

_state = {"on": HAVE_NUMBA and os.environ.get("CHUTECLI_KERNELS", "numba").strip().lower() != "numpy",
          "checked": False, "threads": None}


def enabled() -> bool:
    """True when the compiled kernels are in use.

    The first call that finds them wanted imports the kernel modules (and so
    numba).  If that fails — a numba that does not match the installed numpy,
    no writable place for its cache — the kernels are switched off with a
    warning and everything runs on the numpy path.
    """
    if _state["on"] and not _state["checked"]:
        _state["checked"] = True
        try:
            from . import band, box, scalar, scan  # noqa: F401  (decorating compiles nothing yet)
        except (ImportError, RuntimeError, OSError) as exc:
            import warnings

            warnings.warn(f"chutecli: compiled kernels unavailable ({type(exc).__name__}: {exc}); "
                          "using the numpy path", RuntimeWarning, stacklevel=2)
            _state["on"] = False
    return _state["on"]


def wanted() -> bool:
    """Whether the kernels are asked for, without importing numba to check that they work."""
    return _state["on"]


#: The kernels a solve or a sweep compiles first (numba's cache index files name them).
_CACHED_KERNELS = ("box.box-", "scan.", "newton.newton_box-", "band.factor-")


def cached() -> bool:
    """Whether numba's disk cache seems to hold the main kernels (so that no long compile is ahead).

    Looks for numba's index files (``*.nbi``) beside the sources and in
    ``NUMBA_CACHE_DIR``; it cannot see a cache numba keeps elsewhere (for a
    read-only install), and then says False.  Used only to word a status
    line, never to decide anything.
    """
    import glob
    import sys

    tag = f"py{sys.version_info[0]}{sys.version_info[1]}"
    folders = [os.path.join(os.path.dirname(__file__), "__pycache__")]
    if os.environ.get("NUMBA_CACHE_DIR"):
        folders.append(os.environ["NUMBA_CACHE_DIR"])
    for folder in folders:
        names = {os.path.basename(f) for f in glob.glob(os.path.join(folder, "**", f"*.{tag}.nbi"), recursive=True)}
        if all(any(n.startswith(k) for n in names) for k in _CACHED_KERNELS):
            return True
    return False


def set_enabled(on: bool) -> bool:
    """Switch the kernels on or off (tests compare both paths); returns the old setting."""
    old = _state["on"]
    _state["on"] = bool(on) and HAVE_NUMBA
    _state["checked"] = False
    return old


def jit(fn=None, **kw):
    """numba.njit with the package's settings: cached on disk, IEEE arithmetic
    (no fastmath, so results match numpy to round-off) and numpy's error model
    (x/0 gives inf or nan, as in the numpy path, instead of raising)."""
    import numba

    opts = {"cache": True, "error_model": "numpy", **kw}
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)


def _threads_from_environment():
    raw = os.environ.get("CHUTECLI_SCAN_THREADS", "").strip()
    if not raw:
        return None
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        import warnings

        warnings.warn(f"chutecli: CHUTECLI_SCAN_THREADS={raw!r} is not a whole number >= 1; ignored",
                      RuntimeWarning, stacklevel=2)
        return None
    return n


_state["threads"] = _threads_from_environment()

#: Held while a scan runs on numba's thread pool.  numba's own "workqueue"
#: layer (used where neither TBB nor OpenMP is found) aborts the process if two
#: threads launch parallel kernels at once; a scan that finds the pool busy
#: runs serially instead.
scan_pool_lock = threading.Lock()


def scan_threads() -> int:
    """How many threads the compiled RK4 scan may use.

    ``CHUTECLI_SCAN_THREADS`` or :func:`set_scan_threads` if set; else numba's
    thread count (``NUMBA_NUM_THREADS``, by default one per core, or what
    ``numba.set_num_threads`` set in the calling thread).  1 in a child made
    by os.fork after this package was imported (see :func:`_forked_child`).
    Asking does not start numba's thread pool: only a threaded scan does.
    """
    if _state["threads"] is not None:
        return _state["threads"]
    if not _state["on"]:
        return 1
    import numba

    try:
        from numba.np.ufunc import parallel

        started = parallel._is_initialized
    except (ImportError, AttributeError):  # numba's internals moved: asking starts the pool
        started = True
    return numba.get_num_threads() if started else numba.config.NUMBA_NUM_THREADS


def set_scan_threads(n) -> object:
    """Fix the scan's thread count, at most numba's (None: follow numba's); returns the old setting."""
    old = _state["threads"]
    _state["threads"] = None if n is None else max(1, int(n))
    return old


def _forked_child() -> None:
    """After os.fork: scan on one thread.

    numba's thread pool, if the parent started it, may be unusable in the
    child (GNU OpenMP kills a forked child that uses it), and a forked child is
    usually one of several workers sharing the cores anyway.  The lock may have
    been copied while held by a thread that does not exist in the child.
    """
    global scan_pool_lock
    _state["threads"] = 1
    scan_pool_lock = threading.Lock()


os.register_at_fork(after_in_child=_forked_child)


def one_thread_per_process(kernels_on=None) -> None:
    """Initializer for worker processes: one thread each, and the parent's kernel setting.

    The work is already spread over one process per core (``--jobs``), so
    the scan (:func:`scan_threads`) and numba are kept to one thread.  Pass
    ``initargs=(wanted(),)`` so that a parent that switched the kernels off
    with :func:`set_enabled` has workers that do the same (a spawned worker
    otherwise reads only the environment).
    """
    import sys

    if kernels_on is not None:
        set_enabled(kernels_on)
    set_scan_threads(1)
    # Nothing here starts numba's thread pool (numba.set_num_threads would):
    # with the scan at one thread no kernel of the package uses it.  (In a
    # spawned worker, which has not imported numba yet, the pool that other
    # code might start gets one thread.)
    if "numba" not in sys.modules:
        os.environ["NUMBA_NUM_THREADS"] = "1"
