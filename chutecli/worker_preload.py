"""Imported once by the fork server of :func:`chutecli.parallel.process_pool`.

Everything a worker needs is imported, and the compiled kernels are loaded
(from numba's disk cache, or compiled on a first run) by one small solve, so
that the forked workers share these pages instead of building them each.
Nothing here may raise: the fork server ignores only ImportError, and a
worker that finds something missing simply loads it itself.
"""

import gc

try:
    import scipy.integrate  # noqa: F401  (solve_ivp: the adaptive shot of api._refine_root)
    import scipy.optimize  # noqa: F401  (brentq: same)

    from . import sweep  # noqa: F401
except Exception:  # noqa: BLE001
    pass

try:
    from .numerics.compiled import enabled

    if enabled():
        from .api import find_solutions
        from .case import default_case

        # One depth of the default case runs every kernel a sweep uses
        # (scan, surface ν(1), box residual/Jacobian, band LU).
        find_solutions(default_case(), theta_deg=16.0, H_over_d=10.0, grid_points=41)
except Exception:  # noqa: BLE001
    pass

# Objects that exist now are shared with every worker; a collection in a
# worker would write to all of them and so copy their pages.
gc.collect()
gc.freeze()
