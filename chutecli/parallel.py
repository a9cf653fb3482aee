"""Worker processes for the parallel sweep and fit (``--jobs``).

Each worker needs numpy, scipy, numba and the compiled kernels: ~200 MB, of
which ~110 MB is anonymous memory that every spawned process would build
again.  On Linux the workers are therefore forked from a fork server
(:mod:`multiprocessing` "forkserver") that has imported all of that and run
a short trace to load the kernels (:mod:`chutecli.worker_preload`): the
children share those pages copy on write, and only their own work is
private.  The server is a fresh process started for the purpose, running no
threads of the caller (OpenBLAS stops its own thread pool across a fork), so
forking from it is safe whatever threads the calling program runs — forking
the caller itself would not be.

Elsewhere the workers are spawned: on macOS CPython makes "spawn" the
default because forking a process that has used the system frameworks
(numpy/scipy may link Accelerate) is unsafe, and Windows has no fork.

Two things the server cannot know: a fork server already started in this
process (by other code, or by a pool before this one) keeps the preload it
was started with, so its workers load the kernels themselves; and the
server loads the kernels even when the caller switched them off with
:func:`chutecli.numerics.compiled.set_enabled` (the workers then still run
numpy, as asked — only the server's time is spent).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor

#: Imported by the fork server before it forks the first worker.
PRELOAD = "chutecli.worker_preload"


def die_with_parent() -> None:
    """Have the kernel end this process when its parent dies (Linux; elsewhere nothing).

    A ``chute sweep --jobs 2`` killed with SIGKILL cannot stop its workers
    itself: without this they ran on for minutes.  Each worker calls it (its
    parent is the fork server, which leaves when the pipe from its own
    parent closes), so the whole tree goes.  The signal is tied to the
    parent *thread*: the server, started by whichever thread of the caller
    first asks for a pool, does not take it.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import os
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before the call: nobody will signal
        os._exit(1)


def _worker_init(kernels_on, conditions=()) -> None:
    from .numerics.compiled import one_thread_per_process

    die_with_parent()
    one_thread_per_process(kernels_on)
    _register(conditions)


def registered_conditions() -> tuple:
    """The free-surface conditions registered in this process beyond the built-in ones, to be registered in
    every worker too (:func:`chutecli.model.free_surface.register` in a user's program reaches only the
    registry of that program's process; a worker imports the package afresh).

    They travel pickled, by reference to their class: a class defined in ``__main__`` cannot be found by a
    worker, so it is left out with a warning (define it in an importable module to use it with ``--jobs``).
    """
    from .model.free_surface import BUILTIN_FREE_SURFACES, FREE_SURFACES

    out = []
    for name, cond in FREE_SURFACES.items():
        if name in BUILTIN_FREE_SURFACES:
            continue
        if type(cond).__module__ == "__main__":
            import warnings

            warnings.warn(f"free-surface condition {name!r} is defined in __main__ and cannot reach worker "
                          "processes; define it in an importable module to use it with --jobs or a cluster",
                          RuntimeWarning, stacklevel=3)
            continue
        out.append(cond)
    return tuple(out)


def _register(conditions) -> None:
    from .model.free_surface import FREE_SURFACES, register

    for cond in conditions:
        if cond.name not in FREE_SURFACES:
            register(cond)


#: Tells the fork server whether it was started by the caller's main thread (see worker_preload).
SERVER_DEATHSIG_ENV = "CHUTECLI_FORKSERVER_DEATHSIG"


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers, one thread each, with the caller's kernel setting.

    The fork server, started by the thread that first submits work (this
    one, in the package), takes a parent-death signal only when that is the
    main thread: from another thread the signal would end the server with
    that thread.
    """
    import threading

    from .numerics.compiled import enabled_for_workers

    os.environ[SERVER_DEATHSIG_ENV] = "1" if threading.current_thread() is threading.main_thread() else "0"
    if sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([PRELOAD])
    else:
        ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init,
                               # decided here, once: on a first run, every worker takes the numpy path with
                               # this process even if the background compile finishes during the run
                               initargs=(enabled_for_workers(), registered_conditions()))


# ---------------------------------------------------------------------------
# One executor interface: local processes, or a dask.distributed cluster
# ---------------------------------------------------------------------------

#: Environment variable naming a dask scheduler, used when neither the option nor the case names one.
SCHEDULER_ENV = "CHUTECLI_SCHEDULER"


def scheduler_address(explicit=None, case=None):
    """The dask scheduler to use: ``explicit`` (``--scheduler``), else the case's ``[parallel] scheduler``,
    else ``$CHUTECLI_SCHEDULER``; None for the local executor."""
    for value in (explicit, getattr(getattr(case, "parallel", None), "scheduler", None),
                  os.environ.get(SCHEDULER_ENV)):
        if value:
            return str(value)
    return None


def _run_task(fn, args, conditions=()):
    """A task on a dask worker: one scan thread (the cluster spreads the work), a log line on a first compile,
    the caller's registered free-surface conditions (:func:`registered_conditions`)."""
    import logging

    from .numerics import compiled

    compiled.set_scan_threads(1)
    _register(conditions)
    # Asked once per worker process: looking at the on-disk cache costs milliseconds, a task's whole overhead.
    if not _run_task.__dict__.get("checked"):
        _run_task.checked = True
        if compiled.wanted() and not compiled.cached():
            logging.getLogger("distributed.worker").warning(
                "chutecli: compiling the numba kernels on this worker (first task; cached on disk for the next)")
    return fn(*args)


class LocalExecutor:
    """Tasks in this process (``jobs = 1``) or in a pool of ``jobs`` local processes (:func:`process_pool`)."""

    def __init__(self, jobs: int = 1):
        self.jobs = int(jobs)
        self._pool = None

    def __enter__(self):
        if self.jobs > 1:
            self._pool = process_pool(self.jobs)
        return self

    def __exit__(self, *exc):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        return False

    def map_unordered(self, fn, arg_tuples):
        """Yield (index, fn(*args)) for each args of ``arg_tuples``, as each finishes."""
        arg_tuples = list(arg_tuples)
        if self._pool is None or len(arg_tuples) == 1:
            for i, args in enumerate(arg_tuples):
                yield i, fn(*args)
            return
        from concurrent.futures import as_completed

        futures = {self._pool.submit(fn, *args): i for i, args in enumerate(arg_tuples)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


class DaskExecutor:
    """Tasks on a running dask.distributed cluster (``dask scheduler`` / ``dask worker ADDRESS``).

    Tasks are pure functions of their arguments (a case and an inclination or
    a parameter set); a task whose worker dies is run again elsewhere
    (``retries``).  Workers need chutecli installed.
    """

    def __init__(self, address: str, retries: int = 3, timeout: float = 10.0):
        self.address, self.retries, self.timeout = str(address), int(retries), float(timeout)
        self.client = None

    def __enter__(self):
        from .errors import ChuteError

        try:
            from distributed import Client
        except ImportError:
            raise ChuteError(f"scheduler {self.address}: dask.distributed is not installed "
                             f"(pip install 'chutecli[cluster]')") from None
        try:
            self.client = Client(self.address, timeout=self.timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ChuteError(f"scheduler {self.address}: cannot connect ({type(exc).__name__}: {exc})") from None
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
            self.client = None
        return False

    def map_unordered(self, fn, arg_tuples):
        from distributed import as_completed

        arg_tuples = list(arg_tuples)
        conditions = registered_conditions()
        futures = [self.client.submit(_run_task, fn, tuple(args), conditions, pure=False, retries=self.retries)
                   for args in arg_tuples]
        index = {f.key: i for i, f in enumerate(futures)}
        with self.client.as_current():  # as_completed looks for a current client; this one is not the default
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()


def executor(jobs: int = 1, scheduler=None):
    """The executor for ``jobs`` local processes, or for the dask cluster at ``scheduler`` (then ``jobs`` is the
    cluster's business)."""
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(jobs)
