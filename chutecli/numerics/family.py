"""The chute equations as a one-parameter family for continuation.

F(x, p) = 0 with p = ln(H/d) at fixed inclination, material and grid.  The
parameter is the logarithm of the depth because the paper's range, H/d from 1
to 60, spans nearly two decades: equal steps in ln(H/d) resolve thin and thick
layers alike.
"""

from __future__ import annotations

import numpy as np

from ..model import equations as eq
from ..model import free_surface
from ..model.parameters import FlowParameters
from . import discretisation as disc

class ChuteFamily:
    """Residual, Jacobian and monitored functionals in (x, p = ln H/d)."""

    bandwidth = disc.BANDWIDTH

    def __init__(self, prm: FlowParameters, grid: disc.Grid, smoothing: float = 0.0):
        self.prm = prm
        self.grid = grid
        self.smoothing = smoothing
        self.n = disc.NFIELDS * grid.n_points
        scale = np.array([1.0, 1.0, 0.0, 0.0, 1.0])
        # Each node counts with its local spacing max(h_left, h_right), so the
        # many nodes of a grid clustered at the top (a sliver of the depth) do
        # not dominate the arclength; on a uniform grid every node gets 1/N.
        h = grid.h
        q = np.maximum(np.concatenate([[h[0]], h]), np.concatenate([h, [h[-1]]]))
        node = np.repeat(q / q.sum(), disc.NFIELDS) / disc.NFIELDS
        self._field_scale = np.tile(scale, grid.n_points) * node
        self._is_depth_scaled = np.tile(1.0 - scale, grid.n_points) * node

    def parameters(self, p) -> FlowParameters:
        # at_depth() rather than with_depth(): p may carry a complex step
        return self.prm.at_depth(np.exp(p))

    def residual(self, x, p):
        return disc.residual(x, self.grid, self.parameters(p), self.smoothing)

    def jacobian(self, x, p):
        """(F, F_x in band storage, F_p) at real (x, p); see :func:`disc.residual_and_jacobian`."""
        return disc.residual_and_jacobian(x, self.grid, self.parameters(p), self.smoothing)

    def weights(self, x, p):
        """Arclength weights: G and Σ grow like H/d, so they are measured relative to it."""
        A = float(np.exp(np.real(p)))
        return self._field_scale + self._is_depth_scaled / (A * A)

    def functionals(self, x, p):
        """m_T* and ṁ* (docs/model.md §6), complex-safe for directional derivatives."""
        u, lnT, G, Sigma, z = disc.split(x)
        nu = eq.volume_fraction_from_logit(z, self.prm.nu0)
        A = np.exp(p)
        Y = self.grid.Y
        prm = self.parameters(p)
        surface = free_surface.condition(prm)
        T_top = np.exp(lnT[..., -1])
        return {
            "holdup": A * np.trapezoid(nu, Y) + surface.tail_holdup(nu[..., -1], T_top, prm),
            "flow_rate": A**1.5 * np.sqrt(self.prm.sin_theta) * np.trapezoid(nu * u, Y)
            + surface.tail_flow_rate(nu[..., -1], T_top, u[..., -1], prm),
            "ln_T_top": lnT[..., -1],
        }

    def max_volume_fraction(self, x):
        z = disc.split(x)[4]
        return float(np.max(eq.volume_fraction_from_logit(z, self.prm.nu0)))
