"""A free-surface condition is one class and one registry entry (issue 12, item 2).

A third condition lives in this file only: a sharp surface at a fixed volume
fraction ν(1) = ν_s with zero energy flux (3.6) — the force-balance surface
with its load condition (3.7)–(3.8) replaced by a prescribed ν(1).  It is
registered through :func:`chutecli.model.free_surface.register` and needs no
other file: the case key accepts it and checks its requirement, the scan
shoots from its surface values, Newton solves its rows and, because the
compiled kernels do not implement it, runs the numpy loop and says so.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
import pytest

import chutecli
from chutecli import case as case_mod
from chutecli.case import apply_overrides
from chutecli.errors import CaseError
from chutecli.model.free_surface import FREE_SURFACES, FreeSurface, register
from chutecli.numerics import discretisation as disc
from chutecli.numerics.steady import DiscreteProblem
from kernel_support import kernels, needs_numba


class FixedVolumeFraction(FreeSurface):
    """ν(1) = ν_s and zero flux F(1) = 0 at a sharp surface."""

    name = "fixed-volume-fraction"
    requires = MappingProxyType({"f4": False})
    requires_why = ("f4 off", "this test condition is only tried with f4 = 0")
    #: A dense surface: at 16°, H/d = 20 (smooth base) the force-balance
    #: surface has ν(1) ≈ 0.55 on a dense layer.  Above it, ν falls smoothly to
    #: ν_s; well below it (0.3) ν jumps within the top cell, which no grid
    #: resolves (the scan's guesses then fail on finer grids).
    nu_s = 0.58

    def top_residuals(self, nu, T, G, Sigma, prm):
        return G / prm.A, np.log(nu) - np.log(self.nu_s)

    def surface_values(self, T_top, prm):
        T_top = np.asarray(T_top, float)
        return np.full_like(T_top, self.nu_s), np.zeros_like(T_top)


NAME = FixedVolumeFraction.name
FIXED = [f"model.free_surface={NAME}"]


@pytest.fixture
def fixed():
    cond = register(FixedVolumeFraction())
    yield cond
    del FREE_SURFACES[cond.name]


@pytest.fixture
def fixed_case(smooth_case, fixed):
    """The smooth case at 16°, H/d = 20 under the test condition; a solve answers on its own grid (no
    Richardson refinement), so that grids can be compared one by one."""
    return apply_overrides(smooth_case, FIXED + ["numerics.richardson=false"])


def test_the_case_key_takes_its_names_and_checks_from_the_registry(smooth_case, fixed):
    assert apply_overrides(smooth_case, FIXED).model.free_surface == NAME
    with pytest.raises(CaseError, match=f"must be one of 'force-balance', 'asymptotic', '{NAME}', got 'open'"):
        apply_overrides(smooth_case, ["model.free_surface=open"])
    with pytest.raises(CaseError, match=f"'{NAME}' needs f4 off \\(f4 = false\\): this test condition") as err:
        apply_overrides(smooth_case, FIXED + ["model.f4=true"])
    assert "model.free_surface" in str(err.value) and "\n" not in str(err.value)
    # switching to it (--compare-free-surface) sets what it needs
    assert case_mod.FREE_SURFACE_NEEDS[NAME] == {"f4": False}
    switched = case_mod.with_free_surface(apply_overrides(smooth_case, ["model.f4=true"]), NAME)
    assert (switched.model.free_surface, switched.model.f4) == (NAME, False)


def test_registering_twice_or_a_nameless_condition_is_refused(fixed):
    with pytest.raises(ValueError, match="already registered"):
        register(FixedVolumeFraction())
    with pytest.raises(TypeError, match="named FreeSurface"):
        register(object())


def test_unregistered_it_is_an_unknown_value(smooth_case):
    with pytest.raises(CaseError, match=f"must be one of 'force-balance', 'asymptotic', got '{NAME}'"):
        apply_overrides(smooth_case, FIXED)


def test_a_solve_meets_its_surface_conditions_and_balances_momentum(fixed_case):
    sol = chutecli.solve(fixed_case, grid_points=41)
    prm = sol.parameters
    assert sol.converged and sol.residual_norm <= fixed_case.numerics.tolerance
    # the two top rows: log ν(1) − log ν_s and G(1)/A, each within the tolerance
    assert abs(np.log(sol.nu_top / FixedVolumeFraction.nu_s)) <= fixed_case.numerics.tolerance
    assert abs(sol.flux_star[-1] / sol.T_star[-1] ** 1.5) <= prm.A * fixed_case.numerics.tolerance
    # (3.3) Σ′ = −Aν with the cell-midpoint ν: Σ(0) − Σ(1) is the trapezium hold-up, no tail above
    assert sol.Sigma_star[0] - sol.Sigma_star[-1] == pytest.approx(sol.holdup, rel=1e-9)
    assert not sol.has_tail and sol.tail() is None and np.isnan(sol.T_infinity)
    assert "H_over_d_is" not in sol.headline() and len(sol.to_dataframe()) == 41
    # not the force-balance layer in disguise: its surface is looser
    fb = chutecli.solve(apply_overrides(fixed_case, ["model.free_surface=force-balance"]), grid_points=41)
    assert sol.nu_top - fb.nu_top > 0.02


def test_it_converges_at_second_order(fixed_case):
    """Observed order of m_T* and ṁ* on 41, 81, 161 uniform points (each solved from the scan)."""
    sols = [chutecli.solve(fixed_case, grid_points=n) for n in (41, 81, 161)]
    for name in ("holdup", "flow_rate"):
        v = [getattr(s, name) for s in sols]
        order = np.log2(abs(v[0] - v[1]) / abs(v[1] - v[2]))
        print(f"{name}: {v}, observed order {order:.2f}")
        assert 1.8 < order < 2.2


@needs_numba
def test_newton_runs_the_numpy_loop_and_says_why(fixed_case, smooth_case, monkeypatch):
    from chutecli.numerics.compiled import newton as cn

    sol = chutecli.solve(fixed_case, grid_points=41)
    problem = DiscreteProblem(sol.parameters, disc.Grid(sol.Y))
    x0 = sol.state + 1e-3  # a few steps away from the solution

    def boom(*a, **k):
        raise AssertionError("the compiled loop must not run for this surface")

    with kernels(True):
        monkeypatch.setattr(cn, "solve", boom)
        on = problem.solve(x0)
        monkeypatch.undo()
        assert on.converged and on.iterations > 0
        assert on.backend == f"numpy (the compiled kernels do not implement the free surface '{NAME}')"
        fb = chutecli.solve(smooth_case, grid_points=41)
        assert DiscreteProblem(fb.parameters, disc.Grid(fb.Y)).solve(fb.state).backend == "compiled"
    with kernels(False):
        off = problem.solve(x0)
    # kernels on: the box kernel with this condition's two numpy rows; off: numpy throughout
    assert off.backend == "numpy (compiled kernels off)" and off.converged
    np.testing.assert_allclose(on.x, off.x, rtol=1e-9, atol=1e-12)


def test_picard_is_declined_by_the_protocol(fixed_case):
    case = apply_overrides(fixed_case, ["numerics.method=picard"])
    with pytest.raises(CaseError, match=f"'picard' is the paper's scheme for the force-balance surface .*"
                                        f"free_surface = '{NAME}'"):
        chutecli.solve(case, grid_points=41)
