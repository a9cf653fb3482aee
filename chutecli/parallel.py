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
import sys
from concurrent.futures import ProcessPoolExecutor

#: Imported by the fork server before it forks the first worker.
PRELOAD = "chutecli.worker_preload"


def die_with_parent() -> None:
    """Have the kernel end this process when its parent dies (Linux; elsewhere nothing).

    A ``chute sweep --jobs 2`` killed with SIGKILL cannot stop its workers
    itself: without this the fork server and the workers ran on for minutes.
    The fork server calls it (its parent is the ``chute`` process) and so does
    each worker (its parent is the fork server), so the whole tree goes.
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


def _worker_init(kernels_on) -> None:
    from .numerics.compiled import one_thread_per_process

    die_with_parent()
    one_thread_per_process(kernels_on)


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers, one thread each, with the caller's kernel setting."""
    from .numerics.compiled import wanted

    if sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([PRELOAD])
    else:
        ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(wanted(),))
