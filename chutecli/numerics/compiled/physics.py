"""The pointwise physics of :mod:`chutecli.model`, compiled by numba: the same functions, not copies.

Each function named in :data:`FUNCTIONS` is taken from its module
(:mod:`chutecli.model.constitutive`, :mod:`chutecli.model.equations`) as it
is, code object and all, and compiled with the names it calls rebound: the
operations of :mod:`chutecli.model.ops` to their numba twins
(:mod:`.ops`), the other pointwise functions to their compiled versions.
So the slip law (3.13), the base flux (3.5), table 1, the cell moments of the
locking kink, the shooting ODE and the ν(1) equation are each written once,
in ``model/``, and the kernels (:mod:`.box`, :mod:`.scan`) call
``physics.eq.slip_velocity`` and the like.  Generic in the number type: with
float64 they give the value, with complex128 at ν + i·h the complex step.

In compiled code ``prm`` is a :class:`Params` (:func:`params`): a named tuple
with the attributes of :class:`~chutecli.model.parameters.FlowParameters`
that the functions read.
"""

from __future__ import annotations

import types
from collections import namedtuple
from functools import lru_cache

from ...model import constitutive, equations
from . import ops as compiled_ops
from ._jit import jit

#: The compiled functions of each model module.  A function listed here may
#: call only functions listed here (numba cannot call the others).
FUNCTIONS = {
    constitutive: ("radial_distribution", "radial_distribution_derivative", "pressure_function",
                   "viscosity_function", "_conductivity_prefactor", "conductivity_function",
                   "density_gradient_conductivity_function", "dissipation_function", "frictional_normal_stress"),
    equations: ("smooth_positive_part", "pressure", "pressure_derivative", "friction", "friction_derivative",
                "normal_stress", "collisional_shear", "velocity_gradient_from_shear", "velocity_gradient",
                "scaled_energy_source_from_shear", "scaled_energy_source", "cell_positive_part_moments",
                "lock_margin", "lock_margin_given_friction", "surface_normal_stress", "slip_velocity",
                "base_scaled_energy_flux", "profile_derivatives", "volume_fraction_from_logit",
                "surface_equation", "bracketed_newton_step"),
}


def _compile(module, rebind):
    """A module-like namespace of ``module``'s listed functions, compiled, calling each other."""
    space = types.ModuleType(module.__name__ + "[compiled]")
    space.__dict__.update({k: v for k, v in vars(module).items() if isinstance(v, float)})  # its constants
    namespace = dict(vars(module))
    namespace.update(rebind)
    for name in FUNCTIONS[module]:
        f = getattr(module, name)
        twin = types.FunctionType(f.__code__, namespace, f.__name__, f.__defaults__, f.__closure__)
        twin.__qualname__, twin.__module__, twin.__doc__ = f.__qualname__, f.__module__, f.__doc__
        dispatcher = jit(twin)
        namespace[name] = dispatcher
        setattr(space, name, dispatcher)
    return space


#: constitutive.py, compiled.
c = _compile(constitutive, {"ops": compiled_ops})
#: equations.py, compiled.
eq = _compile(equations, {"ops": compiled_ops, "c": c})


#: ``prm`` for compiled code: what the pointwise functions read of FlowParameters.
Params = namedtuple("Params", ("A", "B", "C", "D", "eta", "nu0", "alpha", "nu_min", "fr_star", "n", "p",
                               "friction_ratio", "tan_delta", "kinetic_pressure", "include_f4"))


@lru_cache(maxsize=256)
def params(prm) -> Params:
    """The :class:`Params` of a FlowParameters with a real scalar depth A (cached per parameter set)."""
    return Params(float(prm.A), float(prm.B), float(prm.C), float(prm.D), float(prm.eta), float(prm.nu0),
                  float(prm.alpha), float(prm.nu_min), float(prm.fr_star), float(prm.n), float(prm.p),
                  float(prm.friction_ratio), float(prm.tan_delta), bool(prm.kinetic_pressure),
                  bool(prm.include_f4))


@jit(inline="always")
def with_depth(P, a):
    """P at depth A = a (the scan integrates one depth per trajectory)."""
    return Params(a, P.B, P.C, P.D, P.eta, P.nu0, P.alpha, P.nu_min, P.fr_star, P.n, P.p,
                  P.friction_ratio, P.tan_delta, P.kinetic_pressure, P.include_f4)
