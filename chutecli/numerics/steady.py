"""Steady solutions at one depth: seeds from shooting, Newton on the grid."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..model import equations as eq
from ..model import free_surface
from ..model.parameters import FlowParameters
from . import compiled
from . import discretisation as disc
from . import shooting
from .newton import NEWTON_DEFAULTS, NewtonResult, newton


@dataclass(frozen=True)
class NewtonOptions:
    """Options of the discrete Newton solve (``numerics`` section of a case)."""

    tol: float = 1e-10
    maxiter: int = 60
    lock_smoothing: float = 0.0


@lru_cache(maxsize=32)
def max_step(n_points: int) -> np.ndarray:
    """Per-unknown limits on one Newton step (read-only, built once per N).

    ln T* and z are logarithms: a step of more than a few units in one
    iteration is a jump of orders of magnitude and is shortened.
    """
    lim = np.tile(np.array([np.inf, 4.0, np.inf, np.inf, 3.0]), n_points)
    lim.flags.writeable = False
    return lim


class DiscreteProblem:
    """The discrete equations at fixed parameters on a fixed grid."""

    def __init__(self, prm: FlowParameters, grid: disc.Grid, options: NewtonOptions = NewtonOptions()):
        self.prm = prm
        self.grid = grid
        self.options = options
        self.jacobian = disc.banded_jacobian(grid.n_points)
        self._max_step = max_step(grid.n_points)
        self._last = None  # (x, F) of the last numpy residual

    def residual(self, x):
        F = disc.residual(x, self.grid, self.prm, self.options.lock_smoothing)
        if disc.chain_rule_applies(x, self.prm, self.options.lock_smoothing):
            # Newton evaluates the residual at the step it accepts and then the Jacobian there: keep F
            self._last = (x.copy(), F)
        return F

    def evaluate(self, x):
        """(residual, banded Jacobian) at real x."""
        last = self._last
        if last is not None and last[0].shape == x.shape and np.array_equal(last[0], x) \
                and disc.chain_rule_applies(x, self.prm, self.options.lock_smoothing):
            # the residual at x is known (the line search's accepted trial), so only ∂F/∂x is
            # computed: what residual_and_jacobian would return, without the second residual
            return last[1], disc.chain_rule_jacobian(x, self.grid, self.prm)
        F, ab, _ = disc.residual_and_jacobian(x, self.grid, self.prm, self.options.lock_smoothing,
                                          depth_derivative=False)
        return F, ab

    def solve(self, x0) -> NewtonResult:
        """Damped Newton from ``x0`` (:func:`chutecli.numerics.newton.newton`).

        The whole iteration runs compiled (:mod:`.compiled.newton`, the same
        algorithm and numbers) when the kernels are on and cover the problem;
        the result's ``backend`` says which loop ran and, for numpy, why.
        """
        why = self.compiled_newton_declined(x0)
        if not why:
            from .compiled import newton as compiled_newton

            result = compiled_newton.solve(x0, self.grid, self.prm, self.options.tol, self.options.maxiter,
                                           self._max_step, NEWTON_DEFAULTS["min_damping"], backend="compiled")
            if result is not None:
                return result
            why = "the compiled loop handed back (iteration limit above its own, or a division by zero)"
        result = newton(
            x0,
            self.evaluate,
            self.residual,
            disc.BANDWIDTH,
            tol=self.options.tol,
            maxiter=self.options.maxiter,
            max_step=self._max_step,
        )
        return replace(result, backend=f"numpy ({why})")

    def compiled_newton_declined(self, x0) -> str:
        """Why the compiled Newton loop does not apply to a solve from ``x0`` ("" if it does)."""
        if not compiled.enabled():
            return "compiled kernels off"
        surface = free_surface.condition(self.prm)
        if not surface.compiled:
            return f"the compiled kernels do not implement the free surface {surface.name!r}"
        from .compiled import box

        # compiled.newton.supports() without looking the surface up again
        if not box.supports(x0, self.prm, self.options.lock_smoothing):
            return "lock smoothing, a complex or batched state, or an array depth"
        return ""


def state_from_profiles(prm: FlowParameters, u, lnT, G, z):
    """Assemble a state vector, with Σ consistent with the equation of state."""
    if _real_profile(z) and _real_profile(lnT) and z.shape == lnT.shape and compiled.enabled():
        from .compiled import box, physics

        if box.supports(z, prm, 0.0):
            # the same formula compiled: in numpy it is ~40 small array operations, as much time
            # as a compiled Newton step at the paper's N
            Sigma = np.empty(z.size)
            box.node_normal_stress(z, lnT, physics.params(prm), Sigma)
            return disc.join(u, lnT, G, Sigma, z)
    nu = eq.volume_fraction_from_logit(z, prm.nu0)
    Sigma = eq.normal_stress(nu, np.exp(lnT), prm)
    return disc.join(u, lnT, G, Sigma, z)


def _real_profile(a) -> bool:
    # what the kernel is compiled for (another layout or a read-only array would be another signature)
    return (type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable)


def guess_from_shot(shot: shooting.ShotProfile, grid: disc.Grid, prm: FlowParameters):
    """Initial guess on the grid from an accurate surface-down integration."""
    z, lnT, G, u = shot.at(grid.Y)
    return state_from_profiles(prm, u, lnT, G, z)


def interpolate_state(x, old: disc.Grid, new: disc.Grid, prm: FlowParameters):
    """Carry a converged state to another grid (linear in each field)."""
    u, lnT, G, _, z = disc.split(x)
    fields = [np.interp(new.Y, old.Y, f) for f in (u, lnT, G, z)]
    return state_from_profiles(prm, *fields)


def refine(prm: FlowParameters, x, grid: disc.Grid, targets, options: NewtonOptions = NewtonOptions()):
    """The state ``x`` (on ``grid``) carried through the grids ``targets`` in turn, Newton on each.

    On each target: the previous grid's converged state, interpolated (:func:`interpolate_state`;
    as it is when the target is that grid), is the start of :meth:`DiscreteProblem.solve`.  Stops
    after the first target that does not converge.  Returns ``(results, functionals)``: a
    NewtonResult per target tried, and, when the whole chain ran compiled, the (k, 3) array of
    m_T*, ṁ*, u*_slip on each converged target (:func:`chutecli.numerics.compiled.newton.refine_box`,
    the numbers :class:`chutecli.solution.Solution` gives to round-off); None otherwise (the caller
    evaluates them from the states).

    Why one call: a default solve's refinements (n → 2n − 1 → 4n − 3) and a Richardson pair are
    Newton solves of ~0.3 ms each compiled, and the Python between them (interpolation, state
    assembly, dispatch, functionals) cost as much again (issue 15).
    """
    targets = list(targets)
    if targets and compiled.enabled() and not free_surface.condition(prm).has_tail \
            and not DiscreteProblem(prm, grid, options).compiled_newton_declined(x):
        from .compiled import newton as compiled_newton

        out = compiled_newton.refine(x, grid, targets, prm, options.tol, options.maxiter,
                                     NEWTON_DEFAULTS["min_damping"], backend="compiled")
        if out is not None:
            return out
    results = []
    for target in targets:
        start = x if target == grid else interpolate_state(x, grid, target, prm)
        result = DiscreteProblem(prm, target, options).solve(start)
        results.append(result)
        if not result.converged:
            break
        x, grid = result.x, target
    return results, None
