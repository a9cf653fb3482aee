"""Worker processes for the parallel sweep and fit (``--jobs``).

Each worker needs numpy, scipy, numba and the compiled kernels: ~140 MB of
which ~90 MB is anonymous memory that every spawned process would build
again.  The workers are therefore forked from a fork server
(:mod:`multiprocessing` "forkserver") that has imported all of that and run
one small solve to load the kernels: the children share those pages copy on
write, and only their own work is private.  The server is a fresh,
single-threaded process, so forking from it is safe whatever threads the
calling program runs (which forking the caller itself would not be).  Where
there is no fork server (Windows) the workers are spawned.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

#: Imported by the fork server before it forks the first worker.
PRELOAD = "chutecli.worker_preload"


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers, one thread each, with the caller's kernel setting."""
    from .numerics.compiled import one_thread_per_process, wanted

    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([PRELOAD])
    else:
        ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                               initializer=one_thread_per_process, initargs=(wanted(),))
