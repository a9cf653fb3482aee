"""Compiled (numba) assembly kernels for the hot loops; the physics they evaluate is the model's own.

The pointwise physics (table 1, the slip law (3.13), the base flux (3.5),
the cell moments of the locking kink, the shooting ODE, the ν(1) equation)
is written once, in :mod:`chutecli.model`, in plain arithmetic plus the few
operations of :mod:`chutecli.model.ops`; :mod:`.physics` compiles those very
functions with numba (against :mod:`.ops`, the numba twin of model.ops).
This package adds only the loops that dominate the run time, because at the
grid sizes of the paper (N = 81–321) the numpy versions spend most of their
time in per-call overhead, not arithmetic: the RK4 surface scan
(:mod:`.scan`), the box residual with its analytic banded Jacobian
(:mod:`.box`), the banded LU (:mod:`.band`) and the whole damped Newton
iteration on the box equations (:mod:`.newton`, the loop of
:mod:`chutecli.numerics.newton` step for step, for the force-balance free
surface; at N = 81 the Python loop cost as much as the arithmetic it drives).

The scan kernel covers every option of the numpy scan.  The box kernel covers
every model option and free-surface condition with the exact locking kink;
``lock_smoothing > 0``, complex or batched inputs fall back to numpy
automatically.  The physics tests run on both backends (the ``backend``
fixture of tests/conftest.py); tests/test_compiled*.py check the assembly
against the numpy assembly, and :mod:`.band` against LAPACK.

Compiled code is cached on disk (numba's ``cache=True``): the first run on a
machine compiles for ~30 s, later processes load it in ~1 s.  numba keys each
cache on the source file of the function only, while a kernel has its callees
compiled into it: :func:`jit` therefore stamps every cache entry with one
digest of all the sources (:func:`source_files`), so that editing any of them
makes the whole cache stale (no hand-kept digests).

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

    A first run (numba's cache does not hold today's kernels, :func:`ready`)
    compiles them for ~30 s on the first kernel call, unless
    ``CHUTECLI_FIRST_RUN=background`` (what the ``chute`` command sets,
    :func:`compile_in_background_when_cold`): then this process runs on the
    numpy path (the same answer to round-off) and a detached process
    (:mod:`chutecli.warm_kernels`) fills the cache for the next one.
    """
    if _state["on"] and not _state["checked"]:
        _state["checked"] = True
        if _first_run() == "background" and _cold_in_tree():
            # cold for certain, seen without numba: importing it and the kernel modules only to
            # learn that cost a first run ~0.6 s CPU (issue 15); the compile process checks numba
            _start_warm_process()
            _state["on"] = False
            os.environ["CHUTECLI_KERNELS"] = "numpy"
            return False
        try:
            from . import band, box, newton, physics, scan  # noqa: F401  (decorating compiles nothing yet)
        except (ImportError, RuntimeError, OSError) as exc:
            import warnings

            warnings.warn(f"chutecli: compiled kernels unavailable ({type(exc).__name__}: {exc}); "
                          "using the numpy path", RuntimeWarning, stacklevel=2)
            _state["on"] = False
            return False
        if _first_run() == "background" and ready_mark() is not None and not ready():
            _start_warm_process()
            _state["on"] = False
            # Processes started from here on (--jobs workers, a local dask cluster) take the same path,
            # so one run never mixes the two (they agree only to round-off).
            os.environ["CHUTECLI_KERNELS"] = "numpy"
    return _state["on"]


def _first_run() -> str:
    return os.environ.get("CHUTECLI_FIRST_RUN", "compile").strip().lower()


def compile_in_background_when_cold() -> None:
    """Make a first run answer on the numpy path while a detached process compiles (see :func:`enabled`).

    Through the environment, so that worker processes do the same.  An
    explicit ``CHUTECLI_FIRST_RUN=compile`` is kept.
    """
    os.environ.setdefault("CHUTECLI_FIRST_RUN", "background")


def ready_mark():
    """The file whose presence says numba's cache holds today's kernels (None: numba caches nothing here).

    Beside the cache of the box kernel (where numba's cache locator put it:
    ``NUMBA_CACHE_DIR``, the package's ``__pycache__`` or the user's cache
    folder), named after :func:`sources_digest` and the numba version; written
    by :mod:`chutecli.warm_kernels` after it compiled everything.
    """
    import numba

    from . import box

    folder = getattr(box.box._cache, "cache_path", None)
    if folder is None:
        return None
    return os.path.join(folder, f"chutecli-kernels-{sources_digest()[:16]}-numba{numba.__version__}.ready")


def _mark_beside_sources():
    """Where the ready mark is if numba caches in the package's own ``__pycache__``, found without
    importing numba (None: no metadata or unreadable sources)."""
    try:
        from importlib.metadata import version

        name = f"chutecli-kernels-{sources_digest()[:16]}-numba{version('numba')}.ready"
    except Exception:  # noqa: BLE001  (no metadata, unreadable sources: ask numba instead)
        return None
    return os.path.join(os.path.dirname(__file__), "__pycache__", name)


def _ready_beside_sources() -> bool:
    """Whether the ready mark is in the package's own ``__pycache__`` (where numba caches an ordinary install),
    found without importing numba: True only when it is there; False says nothing."""
    path = _mark_beside_sources()
    return path is not None and os.path.exists(path)


def _in_tree_mark():
    """:func:`ready_mark` without importing numba, where that can be known: numba caches beside the
    sources (its in-tree locator) when no cache folder is configured (``NUMBA_CACHE_DIR``, a
    ``.numba_config.yaml`` in the working folder) and the ``__pycache__`` there is writable — an
    ordinary install.  None: only numba can say."""
    if os.environ.get("NUMBA_CACHE_DIR") or os.path.exists(".numba_config.yaml"):
        return None
    folder = os.path.join(os.path.dirname(__file__), "__pycache__")
    if not os.access(folder if os.path.isdir(folder) else os.path.dirname(folder), os.W_OK):
        return None
    return _mark_beside_sources()


def _cold_in_tree() -> bool:
    """True when the kernels are certainly not compiled (:func:`ready` False), seen without numba."""
    path = _in_tree_mark()
    return path is not None and not os.path.exists(path)


def enabled_for_workers() -> bool:
    """The kernel setting worker processes are started with (:func:`chutecli.parallel.process_pool`).

    The same decision :func:`enabled` takes, without importing numba here when
    that is not needed to take it: a ``chute sweep --jobs 2`` parent runs no
    kernel itself, and importing numba and the kernel modules before the
    first worker starts cost it ~1 s (the local pool was 18 % slower than
    before the first-run change on the benchmark sweep, issue 16).  Only a
    background first run with a cold cache must switch the workers off, so
    numba is asked only when the ready mark is not where an ordinary install
    keeps it.  A worker whose numba fails still falls back on its own.
    """
    if _state["checked"] or not _state["on"]:
        return _state["on"]
    if _first_run() != "background" or _ready_beside_sources():
        return True
    return enabled()


def ready() -> bool:
    """Whether the kernels are compiled into numba's disk cache (by :mod:`chutecli.warm_kernels`), so loading them takes ~1 s."""
    mark = ready_mark()
    return mark is not None and os.path.exists(mark)


def _start_warm_process() -> None:
    """Start :mod:`chutecli.warm_kernels` detached (own session, no terminal, output discarded); it outlives this process."""
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[3])  # the folder holding this chutecli package
    env = {**os.environ, "CHUTECLI_FIRST_RUN": "compile",
           "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)}
    env.pop("CHUTECLI_KERNELS", None)
    try:
        subprocess.Popen([sys.executable, "-m", "chutecli.warm_kernels", "--background"], env=env, cwd=root,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True, close_fds=True)
    except OSError:
        pass  # the next run tries again; this one is on the numpy path either way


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
    line, never to decide anything.  Also True when a cold cache would be
    compiled in the background (``CHUTECLI_FIRST_RUN=background``, see
    :func:`enabled`): no compile is ahead of this process then.
    """
    if _state["on"] and _first_run() == "background":
        return True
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


from ._jit import dispatchers, jit, source_files, sources_digest  # noqa: F401  (the package's API)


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
