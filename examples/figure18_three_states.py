"""The paper's figure 18: three steady states of the same layer (rough base, 19°, H/d = 10).

On the 160-grit base at θ = 19° a layer ten diameters deep can flow in three
ways: a loose, fast, collisional flow, a dense flow, and a state between them
on the unstable branch.  ``chutecli.states`` finds every state on the traced
curves at that depth, with its branch and its kinematic stability.

Run:  python examples/figure18_three_states.py [--grid-points 161] [--out runs/figure18]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import chutecli

CASE = Path(__file__).resolve().parents[1] / "cases" / "jnj1990-rough.toml"


def main(grid_points: int = 161, out: Path | None = None):
    """Every state at H/d = 10; returns the table (solutions.csv) as a DataFrame."""
    case = chutecli.load_case(CASE)
    result = chutecli.states(case, theta_deg=19.0, H_over_d=10.0, grid_points=grid_points)
    table = result.table
    print(table[["branch", "m_T_star", "mdot_star", "nu_mean", "regime", "stable"]].to_string(index=False))
    if out is not None:
        result.to_files(out)
        print(f"wrote {out}/")
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid-points", type=int, default=161)
    parser.add_argument("--out", type=Path, default=Path("runs/figure18"))
    args = parser.parse_args()
    main(args.grid_points, args.out)
