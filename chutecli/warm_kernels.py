"""Compile every kernel into numba's disk cache, then mark the cache ready: ``python -m chutecli.warm_kernels``.

Started, detached, by a first ``chute`` run that found the cache cold
(:func:`chutecli.numerics.compiled.enabled`), with ``--background``: at a
lower CPU priority (niceness +10) than that run, which answers on the numpy
path meanwhile; later runs load the kernels.  Safe to run at any time,
several at once or killed half-way:

- one compiles at a time: the others find the lock (``fcntl.flock``, released
  by the kernel when its holder dies, so a killed compile leaves no stale lock)
  taken and exit;
- numba writes each cache file to a temporary name and renames it into place,
  so a reader sees a whole file or none; an index entry whose data file is
  missing (killed between the two) is compiled again when used;
- the ready mark (:func:`chutecli.numerics.compiled.ready_mark`) is written,
  the same way, only after everything compiled, so a killed compile leaves
  the cache "cold" and the next run starts another.
"""

from __future__ import annotations

import os
import sys

#: Added to the niceness of a compile started by a first run (``--background``): a lower CPU priority than that run's.
BACKGROUND_NICENESS = 10


def warm() -> None:
    """Run every kernel once, with the signatures chutecli uses (all of them fixed: float64 arrays, Params)."""
    import numpy as np

    import chutecli
    from chutecli.numerics import banded, compiled, shooting
    from chutecli.numerics.compiled import newton as compiled_newton
    from chutecli.tracing import trace_inclination

    case = chutecli.default_case()
    chutecli.solve(case, grid_points=41)                       # scan, surface ν(1), compiled Newton
    trace = trace_inclination(case, 16.0, (9.0, 11.0), 21)      # box residual/Jacobian, band LU in continuation
    pt = trace.curves[0].points[0]                              # the sweep extrapolation's compiled corrector
    compiled_newton.bordered_correct(pt.x, pt.p, pt.tangent_x, pt.tangent_p, np.full(pt.x.size, 1.0 / pt.x.size), 1.0,
                                     0.0, None, trace.grid, trace.prm, 1e-10, 8, want_tangent=True)
    shooting.shoot(case.flow_parameters(16.0, 10.0), -1.0)      # LSODA's right-hand side
    old = compiled.set_scan_threads(2)
    try:                                                        # the threaded scan
        shooting.scan(case.flow_parameters(), np.linspace(-10.0, 5.0, 40), n_steps=20)
    finally:
        compiled.set_scan_threads(old)
    ab = np.zeros((13, 20))
    ab[6] = 1.0
    banded.matvec(ab, 6, 6, np.ones(20))


def main(background: bool = False) -> int:
    import fcntl

    os.environ["CHUTECLI_FIRST_RUN"] = "compile"  # this process compiles, whatever it inherited
    if background:
        try:
            # behind the run that started it: on a 2-core machine the compile otherwise competes for
            # the core the answer (numpy path, files, plot) is waiting for (issue 15)
            os.nice(BACKGROUND_NICENESS)
        except (AttributeError, OSError):
            pass
    from chutecli.numerics import compiled

    compiled.set_enabled(True)
    if not compiled.enabled() or compiled.ready_mark() is None:
        return 1
    if compiled.ready():
        return 0
    path = compiled.ready_mark()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path + ".lock", "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return 0  # another process is compiling
        if compiled.ready():
            return 0
        warm()
        tmp = f"{path}.tmp.{os.getpid()}"
        with open(tmp, "w") as f:
            f.write(f"{compiled.sources_digest()}\n")
        os.replace(tmp, path)
    return 0


if __name__ == "__main__":
    sys.exit(main(background="--background" in sys.argv[1:]))
