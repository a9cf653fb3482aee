"""Synthetic "measurements" sampled from the model itself (for tests and demonstrations).

Nothing here is measured data.  :func:`make_synthetic` locates exact states
(to solver tolerance, on the trace grid) on the stable branches of the
model's own curves at chosen or random hold-ups (or flow rates), then adds
seeded Gaussian noise of relative standard deviation ``noise`` to m_T* and
ṁ* independently.  Every row carries ``source = "synthetic"`` and the
noise-free values (``m_T_star_true``, ``mdot_star_true``, ``branch_true``),
and the uncertainty columns say ``noise`` (or 5 % when ``noise`` = 0) of the
noisy value, as an experimenter would quote them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..data import DEFAULT_REL_ERROR
from .curves import states_at_levels

SYNTHETIC_COLUMNS = ["theta_deg", "m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err", "depth_over_d", "base",
                     "entry", "source", "m_T_star_true", "mdot_star_true", "H_over_d_true", "branch_true"]


def make_synthetic(case, thetas, n_per_theta=8, noise=0.05, seed=0, *, grid_points=41, H_over_d_range=(1.0, 30.0),
                   by="holdup", targets=None, window=None):
    """A synthetic data table (DataFrame, columns :data:`SYNTHETIC_COLUMNS`).

    Parameters
    ----------
    case : Case
        Model and parameters the data are generated with.
    thetas : iterable of float
        Inclinations [degrees].
    n_per_theta : int
        Number of targets per inclination when ``targets`` is not given;
        drawn log-uniformly over the stable branches' range (of m_T* when
        ``by="holdup"``, of ṁ* when ``by="flow_rate"``), within ``window``
        if given.
    noise : float
        Relative standard deviation of the Gaussian noise on m_T* and ṁ*.
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    grid_points, H_over_d_range :
        The grid and H/d range of the trace the states are located on.
    by : "holdup" or "flow_rate"
        Which quantity the targets are.
    targets : dict θ → list of float, optional
        Explicit targets per inclination.  At a target carried by several
        stable states every one of them is a data point.
    window : (lo, hi), optional
        Range of the random targets.
    """
    if by not in ("holdup", "flow_rate"):
        raise ValueError(f"by must be 'holdup' or 'flow_rate', got {by!r}")
    rng = np.random.default_rng(seed)
    rows = []
    for th in thetas:
        th = float(th)
        if targets is not None:
            wanted = [float(v) for v in targets.get(th, targets.get(str(th), []))]
        else:
            wanted = _random_targets(case, th, n_per_theta, by, grid_points, H_over_d_range, window, rng)
        found = states_at_levels(case, th, by, wanted, H_over_d_range, grid_points)
        for t in wanted:
            for st in found[t]:
                rows.append({"theta_deg": th, "m_T_star_true": st["m_T_star"], "mdot_star_true": st["mdot_star"],
                             "H_over_d_true": st["H_over_d"], "branch_true": st["branch"]})
    frame = pd.DataFrame(rows, columns=SYNTHETIC_COLUMNS)
    if frame.empty:
        return frame
    return add_noise(frame, noise, rng, case.base.name)


def add_noise(frame, noise, seed_or_rng, base=""):
    """Noisy copy of a synthetic table: m_T*, ṁ* and H/d × (1 + noise·z), z standard normal (seeded)."""
    rng = seed_or_rng if isinstance(seed_or_rng, np.random.Generator) else np.random.default_rng(seed_or_rng)
    frame = frame.copy()
    n = len(frame)
    z = rng.standard_normal((n, 3))
    frame["m_T_star"] = frame["m_T_star_true"] * (1 + noise * z[:, 0])
    frame["mdot_star"] = frame["mdot_star_true"] * (1 + noise * z[:, 1])
    frame["depth_over_d"] = frame["H_over_d_true"] * (1 + noise * z[:, 2])
    rel = noise if noise > 0 else DEFAULT_REL_ERROR
    frame["m_T_star_err"] = rel * frame["m_T_star"]
    frame["mdot_star_err"] = rel * frame["mdot_star"]
    if base or "base" not in frame:
        frame["base"] = base
    frame["entry"] = frame["entry"].astype(object).where(frame["entry"].notna(), "") if "entry" in frame else ""
    frame["source"] = "synthetic"
    return frame[SYNTHETIC_COLUMNS]


def _random_targets(case, theta, k, by, grid_points, H_over_d_range, window, rng):
    from .compare import branch_curves
    from .curves import curve_at

    res = curve_at(case, theta, H_over_d_range, grid_points)
    spans = []
    for c in branch_curves(res):
        if c.stable and not c.negligible and c.usable:
            lo, hi = c.m_range if by == "holdup" else c.q_range
            if window is not None:
                lo, hi = max(lo, window[0]), min(hi, window[1])
            if hi > lo * 1.02:
                spans.append((np.log(lo * 1.01), np.log(hi / 1.01)))
    if not spans:
        return []
    widths = np.array([b - a for a, b in spans])
    pick = rng.choice(len(spans), size=k, p=widths / widths.sum())
    return sorted(float(np.exp(rng.uniform(*spans[i]))) for i in pick)


def write_synthetic(frame: pd.DataFrame, path, description: str):
    """Write a synthetic table with a comment header saying so (data readers skip ``#`` lines)."""
    from pathlib import Path

    lines = ["# SYNTHETIC DATA - generated from the chutecli model itself, not measured.",
             *[f"# {line}" for line in description.splitlines()]]
    text = "\n".join(lines) + "\n" + frame.to_csv(index=False, float_format="%.10g")
    Path(path).write_text(text, encoding="utf-8")


def main(argv=None):
    """``python -m chutecli.analysis.synthetic``: write a synthetic data file (labelled as such)."""
    import argparse
    import shlex
    import sys

    from ..case import CaseError, apply_overrides, default_case, load_case
    from ..case import parse_theta_values

    ap = argparse.ArgumentParser(prog="python -m chutecli.analysis.synthetic",
                                 description="Write SYNTHETIC (m_T*, mdot*) data sampled from the model's own stable "
                                             "branches with seeded Gaussian noise. Not measured data.")
    ap.add_argument("case", nargs="?", help="case file (default: the bundled jnj1990-smooth)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="case override")
    ap.add_argument("--theta", required=True, help="inclinations, e.g. 16,17")
    ap.add_argument("--points", type=int, default=8, help="random targets per inclination")
    ap.add_argument("--by", choices=("holdup", "flow_rate"), default="holdup")
    ap.add_argument("--noise", type=float, default=0.05, help="relative standard deviation of the noise")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-n", "--grid-points", type=int, default=41)
    ap.add_argument("--hd", default="1:30", help="H/d range MIN:MAX of the trace")
    ap.add_argument("--out", required=True, help="CSV file to write")
    args = ap.parse_args(argv)
    try:
        case = load_case(args.case) if args.case else default_case()
        if args.set:
            case = apply_overrides(case, args.set)
    except CaseError as exc:
        sys.exit(f"error: {exc}")
    lo, hi = (float(v) for v in args.hd.split(":"))
    frame = make_synthetic(case, parse_theta_values(args.theta), args.points, args.noise, args.seed,
                           grid_points=args.grid_points, H_over_d_range=(lo, hi), by=args.by)
    command = "python -m chutecli.analysis.synthetic " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    write_synthetic(frame, args.out,
                    f"Generated by: {command}\n"
                    f"Case {case.name}: specularity {case.base.specularity:g}, wall restitution "
                    f"{case.base.wall_restitution:g}, Fr {case.material.friction_coefficient_dyn_cm2:g} dyn/cm2, "
                    f"alpha {case.material.anisotropy:g}; N = {args.grid_points}, H/d {lo:g}-{hi:g}.\n"
                    f"Noise: Gaussian, relative sd {args.noise:g} on m_T* and mdot* (seed {args.seed}); "
                    f"*_true columns are noise-free.")
    print(f"wrote {args.out} ({len(frame)} synthetic points)")


if __name__ == "__main__":
    main()
