"""Imported once by the fork server of :func:`chutecli.parallel.process_pool`.

Everything a worker needs is imported, and the compiled kernels are loaded
(from numba's disk cache, or compiled on a first run) by a short trace and
one adaptive shot, so that the forked workers share these pages instead of
building them each.
Nothing here may raise: the fork server ignores only ImportError, and a
worker that finds something missing simply loads it itself.
"""

import gc
import warnings

try:
    import os

    from .parallel import SERVER_DEATHSIG_ENV, die_with_parent

    # The server's parent is the chute process: go when it dies, however it dies (SIGKILL included;
    # without this the server finished its preload and went on forking workers for a dead parent).
    # The signal fires when the parent *thread* that started the server ends, so it is only taken when
    # that thread was the caller's main thread (parallel.process_pool says which).
    if os.environ.get(SERVER_DEATHSIG_ENV) == "1":
        die_with_parent()
except Exception:  # noqa: BLE001
    pass
# Overflow warnings of trajectories the scan discards on purpose would reach the user's terminal.
warnings.simplefilter("ignore", RuntimeWarning)

try:
    import scipy.integrate  # noqa: F401  (solve_ivp: the adaptive shot of shooting.refine_root)
    import scipy.optimize  # noqa: F401  (brentq: same)

    from . import tracing, workflows  # noqa: F401  (what a worker runs, and the API that submits it)
except Exception:  # noqa: BLE001
    pass

try:
    from .numerics.compiled import enabled, set_scan_threads

    # The workers scan on one thread each; the server must not start numba's
    # thread pool either (forking a process that runs threads is unsafe).
    set_scan_threads(1)
    if enabled():
        from .case import default_case
        from .numerics import shooting
        from .tracing import sweep_inclination

        # A short trace runs every kernel a sweep uses (scan, surface ν(1),
        # the compiled Newton, box residual/Jacobian and band LU in the
        # continuation); one adaptive shot loads LSODA's right-hand side.
        case = default_case()
        sweep_inclination(case, 16.0, (9.0, 11.0), 21)
        shooting.shoot(case.flow_parameters(16.0, 10.0), -1.0)
except Exception:  # noqa: BLE001
    pass

# Objects that exist now are shared with every worker; a collection in a
# worker would write to all of them and so copy their pages.
gc.collect()
gc.freeze()
