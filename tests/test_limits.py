"""Limits and properties a physicist would check on converged solutions."""

from __future__ import annotations

import numpy as np
import pytest

import chutecli
from chutecli.case import apply_overrides
from chutecli.model import equations as eq


def test_fully_locked_layer_slides_as_a_rigid_block(smooth_case):
    """Smooth base, 13°, H/d = 10: friction locks the whole depth, so u* is
    uniform and equal to the slip velocity, and no shear is collisional."""
    sol = chutecli.solve(smooth_case, theta_deg=13.0, H_over_d=10.0, grid_points=161)
    assert sol.regime == "sliding block"
    assert sol.locked_fraction == pytest.approx(1.0)
    assert sol.slip_velocity > 0.05
    assert np.max(np.abs(sol.u_star - sol.u_star[0])) < 1e-12 * sol.u_star[0]  # the profile is flat
    assert np.all(sol.collisional_shear_stress == 0.0)
    # ṁ* of a block: A^{3/2} (sinθ)^½ u_slip ∫ν = (A sinθ)^½ u_slip m_T*
    prm = sol.parameters
    assert sol.flow_rate == pytest.approx(np.sqrt(prm.A * prm.sin_theta) * sol.slip_velocity * sol.holdup, rel=1e-12)


def test_slip_condition_scales_as_one_over_specularity():
    """(3.13) at a fixed base state: u*(0) ∝ 1/φ′, unbounded as φ′ → 0."""
    case = chutecli.default_case()
    values = []
    for D in (0.4, 0.1, 0.025, 0.00625):
        prm = apply_overrides(case, [f"base.specularity={D}"]).flow_parameters()
        values.append(D * eq.slip_velocity(0.3, 0.5, prm))
    assert np.allclose(values, values[0], rtol=1e-13)


def test_slip_velocity_grows_as_specularity_falls_until_no_steady_flow_remains():
    """Along the family of solutions at smooth 13°, H/d = 10 (dense start), the
    slip velocity grows faster than 1/φ′ as φ′ falls; below a critical φ′
    (between 0.04 and 0.06 here) the scan finds no steady flow at all — the
    wall can no longer hold the layer back, which is the unbounded limit."""
    base = chutecli.default_case()
    slips, speculars = [], (0.25, 0.15, 0.1, 0.06)
    for D in speculars:
        sol = chutecli.solve(apply_overrides(base, [f"base.specularity={D}"]), theta_deg=13.0,
                             H_over_d=10.0, start="dense", grid_points=81)
        slips.append(sol.slip_velocity)
    slips = np.array(slips)
    print("phi' =", speculars, "u_slip* =", np.round(slips, 4))
    assert np.all(np.diff(slips) > 0)
    assert np.all(np.diff(slips * np.array(speculars)) > 0)  # faster than 1/φ′
    with pytest.raises(chutecli.SolverError, match="no steady solution"):
        chutecli.solve(apply_overrides(base, ["base.specularity=0.04"]), theta_deg=13.0, H_over_d=10.0,
                       grid_points=81)


def test_no_steady_flow_below_the_wall_friction_angle(smooth_case):
    """θ = 12° < δ = 12.3° on the smooth base: the scan brackets no solution,
    and the error says why."""
    with pytest.raises(chutecli.SolverError, match="wall friction angle"):
        chutecli.solve(smooth_case, theta_deg=12.0, H_over_d=10.0, grid_points=81)


def test_lock_treatment_does_not_change_the_answer(smooth_case):
    """The exact cell-averaged kink (default) and the rounded kink
    (lock_smoothing = ε) converge to the same solution: at fixed N the rounded
    result converges as ε → 0, and what remains is a difference between two
    second-order schemes, which falls 4× when h halves (plain n-point solves)."""
    smooth_case = apply_overrides(smooth_case, ["numerics.richardson=false"])
    gaps = []
    for n in (161, 321):
        exact = chutecli.solve(smooth_case, grid_points=n)
        rounded = {
            eps: chutecli.solve(apply_overrides(smooth_case, [f"numerics.lock_smoothing={eps}"]), grid_points=n,
                                initial=exact).flow_rate
            for eps in (1e-2, 1e-4, 1e-6)
        }
        assert abs(rounded[1e-4] - rounded[1e-6]) < 0.02 * abs(rounded[1e-2] - rounded[1e-6])
        gaps.append(abs(rounded[1e-6] - exact.flow_rate))
        print(f"N={n}: mdot* exact kink {exact.flow_rate:.8f}, rounded ε=1e-6 {rounded[1e-6]:.8f}")
    assert gaps[1] < gaps[0] / 3.5
    assert gaps[1] / exact.flow_rate < 1e-3


def test_grain_temperature_spans_many_decades_in_a_thick_block(smooth_case):
    """A thick locked layer: T* at the surface is orders of magnitude below its
    base value (solving for ln T* keeps Newton well scaled there)."""
    sol = chutecli.solve(smooth_case, theta_deg=16.0, H_over_d=40.0, grid_points=161)
    assert sol.T_star[-1] / sol.T_star[0] < 1e-6
    assert sol.converged and sol.residual_norm < 1e-10


@pytest.mark.parametrize("overrides", [["model.kinetic_pressure=false"], ["model.f4=true"]],
                         ids=["p_k=0", "f4"])
def test_model_variants_converge_and_differ(smooth_case, overrides):
    full = chutecli.solve(smooth_case, theta_deg=17.0, H_over_d=10.0)
    variant = chutecli.solve(apply_overrides(smooth_case, overrides), theta_deg=17.0, H_over_d=10.0)
    rel = abs(variant.flow_rate - full.flow_rate) / full.flow_rate
    print(overrides, f"mdot* {full.flow_rate:.4f} -> {variant.flow_rate:.4f} ({100 * rel:.2f} %)")
    key, value = overrides[0].removeprefix("model.").split("=")
    assert variant.converged and variant.model[key] is (value == "true")
    if overrides == ["model.f4=true"]:
        # docs/model.md §3: f4 changes a loose, fast flow by a few per cent, not < 1 %
        assert 0.01 < rel < 0.1
    else:
        assert rel > 0.5  # dropping the kinetic pressure changes this loose flow completely


def test_several_solutions_at_one_depth_are_distinct_and_ordered(rough_case):
    """Rough 19°, H/d = 10: a dense block, an intermediate and a loose flow (n-point solves, as
    find_solutions returns them)."""
    rough_case = apply_overrides(rough_case, ["numerics.richardson=false"])
    sols = chutecli.find_solutions(rough_case, theta_deg=19.0, H_over_d=10.0, grid_points=81)
    assert len(sols) == 3
    means = [s.nu_mean for s in sols]
    assert means == sorted(means, reverse=True)
    assert sols[0].locked_fraction > 0.9 and sols[-1].regime == "loose, collisional"
    loose = chutecli.solve(rough_case, theta_deg=19.0, H_over_d=10.0, start="loose", grid_points=81)
    dense = chutecli.solve(rough_case, theta_deg=19.0, H_over_d=10.0, start="dense", grid_points=81)
    assert loose.flow_rate == pytest.approx(sols[-1].flow_rate) and dense.flow_rate == pytest.approx(sols[0].flow_rate)
    assert loose.n_solutions_found == dense.n_solutions_found == 3


# Cold starts across the paper's range (docs/model.md §9): smooth 12°–18°, rough
# 17°–21°, H/d 1–60.  A sample runs by default, the full grid with -m slow.
SAMPLE = [("smooth", 15.0, 1.0), ("smooth", 17.0, 60.0), ("smooth", 18.0, 40.0), ("rough", 17.0, 60.0),
          ("rough", 20.0, 5.0), ("rough", 21.0, 20.0)]
FULL = [("smooth", th, hd) for th in (13, 14, 15, 16, 17, 18) for hd in (1, 2, 5, 10, 20, 40, 60)] + \
       [("rough", th, hd) for th in (17, 18, 19, 20, 21) for hd in (1, 2, 5, 10, 20, 40, 60)]
VARIANTS = {"full": [], "p_k=0": ["model.kinetic_pressure=false"], "f4": ["model.f4=true"]}


def _cold(smooth_case, rough_case, which, theta, hd, variant):
    case = smooth_case if which == "smooth" else rough_case
    if VARIANTS[variant]:
        case = apply_overrides(case, VARIANTS[variant])
    return case, chutecli.find_solutions(case, theta_deg=theta, H_over_d=hd, grid_points=81)


@pytest.mark.parametrize("which, theta, hd", SAMPLE)
def test_cold_start_sample(smooth_case, rough_case, which, theta, hd):
    case, sols = _cold(smooth_case, rough_case, which, theta, hd, "full")
    assert sols, f"no solution found at {which} {theta}°, H/d = {hd}"
    assert all(s.converged and s.residual_norm <= case.numerics.tolerance for s in sols)


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("which, theta, hd", FULL)
def test_cold_start_full_range(smooth_case, rough_case, which, theta, hd, variant):
    case, sols = _cold(smooth_case, rough_case, which, theta, hd, variant)
    assert sols, f"no solution found at {which} {theta}°, H/d = {hd}, {variant}"
    assert all(s.converged and s.residual_norm <= case.numerics.tolerance for s in sols)
