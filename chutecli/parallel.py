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


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers, one thread each, with the caller's kernel setting."""
    from .numerics.compiled import one_thread_per_process, wanted

    if sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([PRELOAD])
    else:
        ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                               initializer=one_thread_per_process, initargs=(wanted(),))
