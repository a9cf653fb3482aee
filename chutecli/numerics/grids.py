"""Grid policy: which grid every solve, trace and error estimate uses.

One module owns the choice so that a solve, its refinements, a traced curve
and the grid-error estimate of each always take members of the same grid
*family*, in which every cell halves when n − 1 doubles.  On such a family
the box scheme (:mod:`.discretisation`) converges at second order, so
Richardson extrapolation between two members is valid (docs/model.md §7).

Families
--------
- uniform: n equally spaced points (the force-balance surface);
- :func:`clustered_grid`: uniform, with a geometric cluster of cells under
  the matching height Y = 1 of the asymptotic free surface, sized from the
  tail's e-folding length T∞*/A of one solution (a solve);
- :func:`trace_grid`: the same cluster with a fixed first cell
  :data:`TRACE_TOP_CELL` (a trace: its grid cannot change along the curve).

Refinement
----------
:func:`refined_counts` gives the point counts 2n − 1 and 4n − 3 of the two
refinements a default solve converges on; :func:`richardson` combines two
values of one quantity from grids whose cells differ by a factor r.
"""

from __future__ import annotations

import numpy as np

from ..model.free_surface import FREE_SURFACES, condition
from .discretisation import Grid

#: Cells of the base of the top cluster on 161 points: the first cell is this
#: fraction of the tail's e-folding length T∞*/A (:func:`tail_cell`).
TAIL_CELL_FRACTION = 0.1

#: Growth ratio of the top cluster's cells on 161 points (raised to 160/(n − 1) on n points).
CLUSTER_RATIO = 1.15

#: First cell below the matching height on the (fixed) grid of an asymptotic
#: trace: the tail's e-folding length T∞*/A falls to ~1e-12 for thick, cold
#: blocks, and the grid of a trace cannot change along it.
TRACE_TOP_CELL = 1e-12

#: Growth ratio of the cells of the top cluster of a trace grid.
TRACE_CLUSTER_RATIO = 1.15

#: Order of the box scheme's leading error term (observed 2.00 ± 0.02, tests/integration/test_convergence.py).
ORDER = 2


def tail_cell(prm, T_top, n_uniform):
    """First cell below the matching height: a tenth of the tail's e-folding length
    T∞*/A on 161 points, and proportionally smaller on finer grids."""
    T_inf = float(np.real(condition(prm).top_scale_d(T_top, prm)))
    return min(TAIL_CELL_FRACTION * T_inf / prm.A * 160.0 / (n_uniform - 1), 0.5 / (n_uniform - 1))


def clustered_grid(prm, T_top, n_uniform):
    """The grid for one solution under the asymptotic surface.

    Every cell halves when ``n_uniform`` − 1 doubles (the first cell and the
    growth ratio 1.15^(160/(n−1)) of the cluster included), so the
    discretisation converges at second order on these grids too.
    """
    return Grid.top_clustered(n_uniform, tail_cell(prm, T_top, n_uniform),
                              CLUSTER_RATIO ** (160.0 / (n_uniform - 1)))


def solve_grid(prm, n_points, T_top=None):
    """The grid of a solve with ``n_points`` (uniform points) for a flow whose
    surface temperature is (about) ``T_top``: clustered under the asymptotic
    surface, uniform otherwise (and when T_top is not known yet)."""
    if condition(prm).thin_top_layer and T_top is not None:
        return clustered_grid(prm, T_top, n_points)
    return Grid.uniform(n_points)


def trace_grid(case, n, cell_scale=1.0):
    """The grid a trace uses: uniform, or clustered at the matching height.

    ``cell_scale`` r > 1 gives the member of the same family whose every cell
    is r times larger (the top cell r times, the growth ratio raised to r), as
    :func:`clustered_grid` does with n: the coarse grid of the
    grid-error estimate of a traced state, with (n − 1)/r + 1 uniform points.
    """
    if FREE_SURFACES[case.model.free_surface].thin_top_layer:
        return Grid.top_clustered(n, TRACE_TOP_CELL * cell_scale, TRACE_CLUSTER_RATIO**cell_scale)
    return Grid.uniform(n)


def refined_counts(n_points):
    """(2n − 1, 4n − 3): the two refinements of an n-point solve (every cell halved, then quartered)."""
    n = int(n_points)
    return 2 * n - 1, 4 * n - 3


def richardson(fine, coarse, ratio=2.0, order=ORDER):
    """q∞ ≈ q_f + (q_f − q_c)/(r^p − 1): Richardson's extrapolation of a quantity
    computed on two grids of one family whose cells differ by the factor r."""
    return fine + (fine - coarse) / (ratio**order - 1.0)
