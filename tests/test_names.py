"""Issue 12 item 7: every public single-letter field has a long read-only name that returns it.

The single-letter fields stay (they are the paper's symbols in the formulas,
and the compiled kernels read FlowParameters' by name); the long names are
properties, so they add nothing to ``dataclasses.fields`` (``asdict``,
``replace``, result.json and the kernels' ``Params`` see the same fields).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from chutecli.analysis.compare import BranchCurve
from chutecli.analysis.transient import FluxLaw, PieceData, Result, assemble
from chutecli.model.parameters import FlowParameters
from chutecli.numerics.continuation import Point
from chutecli.numerics import discretisation as disc
from chutecli.numerics.picard import PicardResult
from chutecli.solution import Solution, solution_from_state

#: (class, single-letter field, long name) — the whole list of issue 12 item 7.
ALIASES = [
    (FlowParameters, "A", "H_over_d"),
    (FlowParameters, "C", "wall_inelasticity"),
    (FlowParameters, "D", "specularity"),
    (FlowParameters, "n", "friction_exponent_n"),
    (FlowParameters, "p", "friction_exponent_p"),
    (FlowParameters, "B", "tan_theta"),  # B is itself a property (tan θ), not a field
    (Point, "x", "state"),
    (Point, "p", "log_H_over_d"),
    (Point, "s", "arclength"),
    (PicardResult, "u", "u_star"),
    (PicardResult, "T", "T_star"),
    (BranchCurve, "s", "arclength"),
    (BranchCurve, "m", "holdup"),
    (BranchCurve, "q", "flow_rate"),
    (BranchCurve, "H", "H_over_d"),
    (FluxLaw, "M", "holdup"),
    (FluxLaw, "Q", "flow_rate"),
    (FluxLaw, "D", "slopes"),
    (PieceData, "m", "holdup"),
    (PieceData, "q", "flow_rate"),
    (Result, "x", "x_over_d"),
    (Result, "t", "time"),
    (Result, "m", "holdup"),
    (Solution, "Y", "y_over_H"),
    (disc.Grid, "Y", "y_over_H"),
]


def _instances(smooth_case):
    """One instance of each class, with distinct values in every aliased field."""
    rng = np.random.default_rng(12)
    prm = smooth_case.flow_parameters()
    point = Point(x=rng.random(10), p=np.log(20.0), tangent_x=rng.random(10), tangent_p=0.3, s=1.25)
    picard = PicardResult(u=rng.random(5), T=rng.random(5) + 1.0, nu=rng.random(5), Sigma=rng.random(5),
                          converged=True, iterations=3, max_change=1e-12)
    curve = BranchCurve(theta_deg=16.0, branch=0, curve=0, stable=True, negligible=False,
                        s=np.array([0.0, 0.5, 1.0]), m=np.array([2.0, 3.0, 4.0]), q=np.array([3.0, 5.0, 8.0]),
                        H=np.array([5.0, 7.0, 9.0]))
    piece = PieceData(m=np.array([1.0, 2.0, 3.0]), q=np.array([1.0, 4.0, 9.0]), slopes=np.array([2.0, 4.0, 6.0]))
    law = assemble([piece], theta_deg=16.0)
    snapshots = rng.random((4, 6))
    result = Result(law=law, settings=None, x=np.arange(6) + 0.5, t=np.linspace(0.0, 3.0, 4), m=snapshots,
                    seg=np.zeros((4, 6), dtype=np.int64), outflow={}, fronts=[], entries=[], steps=0,
                    mass_error=0.0)
    grid = disc.Grid.top_clustered(21, 1e-3)
    n = grid.n_points
    solution = solution_from_state(disc.join(*(rng.random(n) for _ in range(5))), grid, prm, case_name="x",
                                   start="test", converged=True, residual_norm=0.0, iterations=0)
    return {Solution: solution, disc.Grid: grid, FlowParameters: prm, Point: point, PicardResult: picard,
            BranchCurve: curve, FluxLaw: law, PieceData: piece, Result: result}


@pytest.mark.parametrize("cls, short, long", ALIASES, ids=[f"{c.__name__}.{s}-{l}" for c, s, l in ALIASES])
def test_long_name_returns_the_field(smooth_case, cls, short, long):
    obj = _instances(smooth_case)[cls]
    value = getattr(obj, short)
    if isinstance(value, np.ndarray):
        assert getattr(obj, long) is value  # the same array, not a copy
    else:
        assert getattr(obj, long) == value
    assert isinstance(getattr(cls, long), property)
    with pytest.raises(AttributeError):  # read-only: the field is the one place to set it
        setattr(obj, long, value)


def test_flow_parameters_long_names_have_the_paper_meaning(smooth_case):
    """Independent of the fields: from the case's dimensional inputs, (3.9)–(3.10) and (2.18)."""
    prm = smooth_case.flow_parameters()
    flow, base, material = smooth_case.flow, smooth_case.base, smooth_case.material
    assert prm.H_over_d == flow.H_over_d
    assert prm.tan_theta == pytest.approx(np.tan(np.radians(flow.theta_deg)), rel=1e-15)
    assert prm.wall_inelasticity == pytest.approx(1.0 - base.wall_restitution ** 2, rel=1e-15)
    assert prm.specularity == base.specularity
    assert (prm.friction_exponent_n, prm.friction_exponent_p) == (material.friction_exponent_n,
                                                                   material.friction_exponent_p)


def test_long_names_are_not_fields(smooth_case):
    """The aliases add no dataclass field: asdict, replace, at_depth and the kernels' Params are unchanged."""
    for cls, short, long in ALIASES:
        names = {f.name for f in dataclasses.fields(cls)}
        assert long not in names
        assert short in names or isinstance(getattr(cls, short), property)
    prm = smooth_case.flow_parameters()
    assert set(dataclasses.asdict(prm)) == {f.name for f in dataclasses.fields(FlowParameters)}
    deeper = prm.at_depth(33.0)
    assert deeper.H_over_d == deeper.A == 33.0 and prm.H_over_d == smooth_case.flow.H_over_d


def test_every_single_letter_field_of_these_classes_has_a_long_name():
    """The rule of item 7 on the classes listed: a new single-letter field needs its alias here."""
    covered = {(cls, short) for cls, short, _ in ALIASES}
    for cls in {cls for cls, _, _ in ALIASES}:
        for f in dataclasses.fields(cls):
            if len(f.name) == 1:
                assert (cls, f.name) in covered, f"{cls.__name__}.{f.name} has no long name"
