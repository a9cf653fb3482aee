"""Fit the specularity φ′ and the wall restitution e_w to the bundled SYNTHETIC data.

``tests/data/synthetic_smooth.csv`` was made from the model itself with
φ′ = 0.35 and e_w = 0.85 (table 2 has 0.25 and 0.91) and 5 % noise: it is not a
measurement.  A fit should give values whose 95 % intervals hold the truth.

Run:  python examples/fit_synthetic.py [--grid-points 41] [--jobs 2] [--out runs/fit]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import chutecli

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "jnj1990-smooth.toml"
DATA = ROOT / "tests" / "data" / "synthetic_smooth.csv"
TRUTH = {"specularity": 0.35, "e_w": 0.85}


def main(grid_points: int = 41, jobs: int = 1, out: Path | None = None, grid: int = 3, starts: int = 2,
         max_evals: int = 25):
    """Returns the FitResult; prints the fitted values beside the truth."""
    case = chutecli.load_case(CASE)
    result = chutecli.fit(case, DATA, vary=("specularity", "e_w"), grid=grid, starts=starts, max_evals=max_evals,
                          grid_points=grid_points, H_over_d_range=(1.0, 30.0), jobs=jobs, progress=True)
    table = result.parameters
    table["truth"] = [TRUTH[name] for name in table["name"]]
    print(table[["name", "start", "best", "ci95_profile_lo", "ci95_profile_hi", "ci95_jacobian_lo", "ci95_jacobian_hi",
                 "truth"]].to_string(index=False))
    print(f"chi2 {result.estimate.chi2_start:.4g} -> {result.estimate.chi2_best:.4g} "
          f"({result.estimate.n_points} points, p = {result.estimate.p_value:.3g})")
    for w in result.estimate.warnings:
        print(f"warning: {w}")
    if out is not None:
        result.to_files(out)
        print(f"wrote {out}/")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid-points", type=int, default=41)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("runs/fit"))
    args = parser.parse_args()
    main(args.grid_points, args.jobs, args.out)
