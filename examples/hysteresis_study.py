"""Where a chute on the smooth base shows hysteresis: the feeds with two stable states, 15°–17°.

Under feed control a state persists only where dṁ*/dm_T* > 0.  Where two
stable states carry the same feed, the one the chute takes depends on its
history (dense or loose entry), and a feed beyond the end of a stable branch
makes the flow jump.  This traces the curves at 15°, 16° and 17° and lists
the feed intervals with more than one stable state, and the jumps.

Run:  python examples/hysteresis_study.py [--grid-points 161] [--jobs 2] [--out runs/hysteresis]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import chutecli

CASE = Path(__file__).resolve().parents[1] / "cases" / "jnj1990-smooth.toml"


def main(grid_points: int = 161, jobs: int = 1, out: Path | None = None, H_over_d_range=(1.0, 60.0)):
    """Returns the SweepResult; prints its hysteresis intervals and jumps."""
    case = chutecli.load_case(CASE)
    result = chutecli.sweep(case, theta_deg=[15.0, 16.0, 17.0], H_over_d_range=H_over_d_range, grid_points=grid_points,
                            jobs=jobs, progress=True)
    print("feed intervals with several stable states:")
    print(result.hysteresis.to_string(index=False))
    print("jumps:")
    print(result.jumps[["theta_deg", "kind", "mdot_star", "m_T_star_from", "m_T_star_to", "front_speed"]]
          .to_string(index=False))
    if out is not None:
        result.to_files(out)
        print(f"wrote {out}/")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid-points", type=int, default=161)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("runs/hysteresis"))
    args = parser.parse_args()
    main(args.grid_points, args.jobs, args.out)
