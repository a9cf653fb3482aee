"""The paper's figure 17: how the profiles change along the smooth-base curve at 16°.

Solves the smooth-aluminium case of table 2 at θ = 16° at several depths and
draws velocity, volume fraction and grain temperature against y/d on one
figure.  Along the dense part of the curve the profile becomes a thick rigid
block sliding on a thin shear layer at the base (the locked part is shaded).

Run:  python examples/figure17_profiles.py [--grid-points 161] [--out runs/figure17]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import chutecli

CASE = Path(__file__).resolve().parents[1] / "cases" / "jnj1990-smooth.toml"
DEPTHS = (4.0, 10.0, 20.0, 40.0)


def main(grid_points: int = 161, out: Path | None = None) -> dict:
    """Solve at each depth; returns {H/d: locked fraction of the depth}."""
    case = chutecli.load_case(CASE)
    result = chutecli.profiles(case, theta_deg=16.0, H_over_d=DEPTHS, start="dense", grid_points=grid_points)
    print(result.table.to_string(index=False))
    if out is not None:
        result.to_files(out)
        print(f"wrote {out}/")
    return {s.H_over_d: s.locked_fraction for s in result.solutions}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid-points", type=int, default=161)
    parser.add_argument("--out", type=Path, default=Path("runs/figure17"))
    args = parser.parse_args()
    main(args.grid_points, args.out)
