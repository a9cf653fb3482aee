"""Measured points against computed ṁ*–m_T* curves (pure: tables in, tables out).

Inputs are a validated data table (:mod:`chutecli.data`) and, per
inclination, the :class:`~chutecli.analysis.inclination.InclinationResult` of the sweep
engine.  Nothing here solves anything.

Per point (θ, m_T*, ṁ*, σ_m, σ_ṁ):

- *Scaled distance* d to each stable branch: the smallest
  √(((m − m_T*)/σ_m)² + ((q − ṁ*)/σ_ṁ)²) over the branch (m, q).  The branch
  is interpolated between traced points by monotone cubics (PCHIP) of ln m and
  ln q in the arclength s, sampled 8× finer than traced.
- *Nearest stable branch*: the one with the smallest d.  "Within error" means
  d ≤ 1: the point's error ellipse touches a stable branch.
- *Prediction*: ṁ* at the measured m_T* on the nearest stable branch that has
  a state at that hold-up (each branch is monotone in m_T*, so there is at
  most one; located on the interpolant by Brent's method).  Relative error
  (ṁ_pred − ṁ*)/ṁ*.  With it, the predicted H/d.
- *Every branch*: ṁ* at the measured hold-up on every branch there (stable
  or not), as ``branch:ṁ*:S|U`` items.
- *Multiplicity*: the number of stable states carrying the measured ṁ*; the
  point is in a hysteresis interval when that is ≥ 2 (the intervals of
  :func:`chutecli.analysis.branches.multiplicity_intervals`).

Points with no prediction (no stable branch reaches the measured hold-up,
or no curve at all at that θ) have no ṁ* error: they are left out of the
rms, max and bias of the ṁ* error and counted in ``n_no_prediction`` /
``n_no_curve``.  They still count in ``fraction_within_error``, which is the
share of *all* points with d ≤ 1 (a point with no curve is not within).

*Fit residuals* of a point (what :mod:`chutecli.analysis.fit` squares and
sums), both in units of the point's uncertainty:

- ``residual`` (the default of the fit): the *signed scaled distance* ±d to
  the nearest stable branch, positive when the nearest point of the branch
  carries more flow than measured.  It is continuous in the model parameters
  even where the nearest branch changes or a branch stops short of the
  measured hold-up, and it stays right near folds, where the branch is
  nearly vertical in the (m_T*, ṁ*) plane.
- ``residual_mdot``: the effective-variance ṁ* residual
  (ṁ_pred − ṁ*)/√(σ_ṁ² + (dṁ/dm σ_m)²) at the measured hold-up, dṁ/dm the
  branch's slope there; equal to ``residual`` to first order where the
  branch is straight on the scale of the error bars, but it jumps when the
  predicting branch changes and vanishes spuriously at a vertical tangent.
  Without a prediction it falls back to ``residual``.

With no stable branch at that θ both are :data:`NO_CURVE_RESIDUAL`.  Both
are capped at ±:data:`RESIDUAL_CAP` so that one far point (or a parameter
set where a branch is missing) does not swamp the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.interpolate import PchipInterpolator
from scipy.optimize import brentq

#: Residual of a point when its inclination has no stable branch at all.
NO_CURVE_RESIDUAL = 20.0
#: Largest |residual| of one point in the fit (in units of its uncertainty).
RESIDUAL_CAP = 30.0
#: Sub-samples per traced step for the distance to a branch.
REFINE = 8

POINT_COLUMNS = [
    "line", "theta_deg", "entry", "base", "source", "m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err",
    "mdot_pred", "rel_error_mdot", "H_over_d_pred", "branch_pred", "scaled_distance", "within_error",
    "branch_nearest", "m_T_star_nearest", "mdot_star_nearest", "n_stable_at_mdot", "in_multiplicity",
    "multiplicity_mdot_min", "multiplicity_mdot_max", "mdot_all_branches", "residual", "residual_mdot",
    "depth_over_d", "rel_error_depth", "flag",
]

POINT_NOTES = {
    "line": "line of the point in the data file",
    "theta_deg": "inclination [degrees]",
    "entry": "entry condition in the data (dense/loose), if given",
    "base": "base label in the data, if given",
    "source": "source label in the data (e.g. synthetic), if given",
    "m_T_star": "measured hold-up m_T/(rho_p d)", "mdot_star": "measured flow rate mdot/(rho_p d (g d)^0.5)",
    "m_T_star_err": "uncertainty of m_T* used (absolute)", "mdot_star_err": "uncertainty of mdot* used (absolute)",
    "mdot_pred": "computed mdot* at the measured m_T* on the nearest stable branch that has a state there",
    "rel_error_mdot": "(mdot_pred - mdot_star) / mdot_star",
    "H_over_d_pred": "computed depth H/d of that state",
    "branch_pred": "branch index of that state (-1: none)",
    "scaled_distance": "distance to the nearest stable branch in (m_T*/sigma_m, mdot*/sigma_mdot)",
    "within_error": "scaled_distance <= 1 (the error ellipse touches a stable branch)",
    "branch_nearest": "branch index of the nearest stable branch (-1: none)",
    "m_T_star_nearest": "the nearest point of that branch", "mdot_star_nearest": "the nearest point of that branch",
    "n_stable_at_mdot": "number of stable computed states carrying the measured mdot*",
    "in_multiplicity": "n_stable_at_mdot >= 2: the point lies in a multiplicity (hysteresis) interval",
    "multiplicity_mdot_min": "that interval of mdot*", "multiplicity_mdot_max": "that interval of mdot*",
    "mdot_all_branches": "mdot* at the measured m_T* on every branch there: branch:mdot*:S(table)|U(nstable)",
    "residual": "signed scaled distance to the nearest stable branch (> 0: the branch carries more flow there); "
                "the default fit residual",
    "residual_mdot": "(mdot_pred - mdot_star) / sqrt(sigma_mdot^2 + (slope sigma_m)^2), or residual without a "
                     "prediction",
    "depth_over_d": "measured depth H/d, if given", "rel_error_depth": "(H_over_d_pred - depth) / depth",
    "flag": "notes: theta<=delta (no steady flow expected), no curve, no stable state at this hold-up, hysteresis",
}


# ---------------------------------------------------------------------------
# One branch as a smooth curve
# ---------------------------------------------------------------------------

@dataclass
class BranchCurve:
    """One branch of a traced curve, interpolated in arclength.

    ``s, m, q, H`` are the continuation's arclength s, the hold-up m_T*, the
    flow rate ṁ* and the depth H/d at the traced points, sorted by s; their
    long names are :attr:`arclength`, :attr:`holdup`, :attr:`flow_rate`,
    :attr:`H_over_d`.
    """

    theta_deg: float
    branch: int
    curve: int
    stable: bool
    negligible: bool
    s: np.ndarray
    m: np.ndarray
    q: np.ndarray
    H: np.ndarray

    def __post_init__(self):
        order = np.argsort(self.s)
        s, m, q, H = (np.asarray(v, float)[order] for v in (self.s, self.m, self.q, self.H))
        keep = np.concatenate([[True], np.diff(s) > 1e-14])
        self.s, self.m, self.q, self.H = s[keep], m[keep], q[keep], H[keep]
        tiny = 1e-300
        self._lm = np.log(np.maximum(self.m, tiny))
        self._lq = np.log(np.maximum(self.q, tiny))
        if self.s.size >= 2:
            self._im = PchipInterpolator(self.s, self._lm)
            self._iq = PchipInterpolator(self.s, self._lq)
            self._iH = PchipInterpolator(self.s, np.log(self.H))

    @property
    def arclength(self) -> np.ndarray:
        """s, the continuation's pseudo-arclength at the traced points (the field :attr:`s`)."""
        return self.s

    @property
    def holdup(self) -> np.ndarray:
        """m_T* = A ∫ν dY at the traced points (the field :attr:`m`)."""
        return self.m

    @property
    def flow_rate(self) -> np.ndarray:
        """ṁ* = A^{3/2} (sin θ)^½ ∫ν u* dY at the traced points (the field :attr:`q`)."""
        return self.q

    @property
    def H_over_d(self) -> np.ndarray:
        """A = H/d at the traced points (the field :attr:`H`)."""
        return self.H

    @property
    def usable(self):
        return self.s.size >= 2

    @property
    def m_range(self):
        return float(self.m.min()), float(self.m.max())

    @property
    def q_range(self):
        return float(self.q.min()), float(self.q.max())

    def at_holdup(self, m):
        """(ṁ*, H/d, dṁ*/dm_T*) of the state with hold-up m on this branch, or None."""
        if not self.usable or m <= 0:
            return None
        t = math.log(m)
        v = self._lm - t
        idx = np.nonzero(v[:-1] * v[1:] <= 0.0)[0]
        if idx.size == 0:
            return None
        i = int(idx[0])
        if v[i] == 0.0:
            sc = self.s[i]
        elif v[i + 1] == 0.0:
            sc = self.s[i + 1]
        else:
            sc = brentq(lambda x: float(self._im(x)) - t, self.s[i], self.s[i + 1], xtol=1e-14, rtol=1e-14)
        q = math.exp(float(self._iq(sc)))
        H = math.exp(float(self._iH(sc)))
        dlm = float(self._im(sc, 1))
        dlq = float(self._iq(sc, 1))
        slope = (q / m) * dlq / dlm if dlm != 0.0 else math.inf
        return q, H, slope

    def dense(self, k=REFINE):
        """(m, q) sampled k times per traced step (on the interpolant)."""
        if not self.usable:
            return self.m, self.q
        ss = np.concatenate([np.linspace(a, b, k, endpoint=False) for a, b in zip(self.s[:-1], self.s[1:])]
                            + [self.s[-1:]])
        return np.exp(self._im(ss)), np.exp(self._iq(ss))

    def nearest(self, m0, q0, sm, sq):
        """(scaled distance, m, q of the nearest point) from (m0, q0) to this branch."""
        m, q = self.dense()
        X, Y = (m - m0) / sm, (q - q0) / sq
        if X.size == 1:
            return float(math.hypot(X[0], Y[0])), float(m[0]), float(q[0])
        d, px, py, _, _, _, _ = nearest_on_polyline(X, Y)
        return d, float(m0 + px * sm), float(q0 + py * sq)


def nearest_on_polyline(X, Y):
    """The point of the polyline (X, Y) (≥ 2 vertices) nearest the origin: (distance, x, y, segment index k,
    position t ∈ [0, 1] along it, segment direction dx, dy)."""
    ax, ay, bx, by = X[:-1], Y[:-1], X[1:], Y[1:]
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(L2 > 0, -(ax * dx + ay * dy) / L2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    px, py = ax + t * dx, ay + t * dy
    d = np.hypot(px, py)
    k = int(np.argmin(d))
    return float(d[k]), float(px[k]), float(py[k]), k, float(t[k]), float(dx[k]), float(dy[k])


def branch_curves(result):
    """Every branch of an InclinationResult as a :class:`BranchCurve`.

    The rows of ``result.points`` hold a point shared by two consecutive
    branches of a curve (the located extremum between them) only once, under
    the first; it is added back to the second here.
    """
    if result is None:
        return []
    rows = pd.DataFrame(result.points)
    if rows.empty:
        return []
    out = []
    prev_last = {}
    for b in sorted(result.branches, key=lambda r: r["branch"]):
        pts = rows[rows["branch"] == b["branch"]].sort_values("s")
        if b["curve"] in prev_last:
            pts = pd.concat([prev_last[b["curve"]], pts])
        if not pts.empty:
            prev_last[b["curve"]] = pts.iloc[[-1]]
        out.append(BranchCurve(result.theta_deg, int(b["branch"]), int(b["curve"]), bool(b["stable"]),
                               bool(b.get("negligible", False)), pts["s"].to_numpy(), pts["m_T_star"].to_numpy(),
                               pts["mdot_star"].to_numpy(), pts["H_over_d"].to_numpy()))
    return out


def _merged_intervals(intervals):
    """Touching multiplicity intervals joined: [(lo, hi)]."""
    out = []
    for lo, hi, _ in sorted(intervals):
        if out and lo <= out[-1][1] * (1 + 1e-12):
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


# ---------------------------------------------------------------------------
# Per point
# ---------------------------------------------------------------------------

def compare_points(frame: pd.DataFrame, results: dict, wall_friction_angle_deg=None) -> pd.DataFrame:
    """One row per measured point (columns :data:`POINT_COLUMNS`).

    Parameters
    ----------
    frame : DataFrame
        From :func:`chutecli.data.read_curve_data` (or the same columns).
    results : dict θ → InclinationResult or None
    wall_friction_angle_deg : float, optional
        δ of the case's base: points at θ ≤ δ are flagged (the model has no
        steady flow there; they are kept).
    """
    curves = {float(th): branch_curves(res) for th, res in results.items()}
    merged = {float(th): _merged_intervals(res.intervals) if res is not None else [] for th, res in results.items()}
    rows = []
    for rec in frame.to_dict("records"):
        rows.append(_one_point(rec, curves.get(float(rec["theta_deg"]), []),
                               merged.get(float(rec["theta_deg"]), []), wall_friction_angle_deg))
    return pd.DataFrame(rows, columns=POINT_COLUMNS)


def _one_point(rec, curves, intervals, delta):
    m0, q0 = float(rec["m_T_star"]), float(rec["mdot_star"])
    sm, sq = float(rec["m_T_star_err"]), float(rec["mdot_star_err"])
    flags = []
    if delta is not None and rec["theta_deg"] <= delta:
        flags.append("theta<=delta")
    row = {k: rec.get(k, "") for k in ("line", "theta_deg", "entry", "base", "source", "m_T_star", "mdot_star",
                                        "m_T_star_err", "mdot_star_err", "depth_over_d")}
    row.update(mdot_pred=np.nan, rel_error_mdot=np.nan, H_over_d_pred=np.nan, branch_pred=-1,
               scaled_distance=np.nan, within_error=False, branch_nearest=-1, m_T_star_nearest=np.nan,
               mdot_star_nearest=np.nan, n_stable_at_mdot=0, in_multiplicity=False, multiplicity_mdot_min=np.nan,
               multiplicity_mdot_max=np.nan, mdot_all_branches="", residual=NO_CURVE_RESIDUAL,
               residual_mdot=NO_CURVE_RESIDUAL, rel_error_depth=np.nan)
    usable = [c for c in curves if c.usable and not c.negligible]
    stable = [c for c in usable if c.stable]
    if not stable:
        flags.append("no stable curve at this theta" if usable else "no curve at this theta")
        row["flag"] = "; ".join(flags)
        return row
    near = [(c.nearest(m0, q0, sm, sq), c) for c in stable]
    (d, mn, qn), cn = min(near, key=lambda t: t[0][0])
    sign = 1.0 if (qn > q0 or (qn == q0 and mn < m0)) else -1.0
    row.update(scaled_distance=d, within_error=bool(d <= 1.0), branch_nearest=cn.branch, m_T_star_nearest=mn,
               mdot_star_nearest=qn, residual=sign * d, residual_mdot=sign * d)
    all_preds = []
    for c in usable:
        hit = c.at_holdup(m0)
        if hit is not None:
            all_preds.append((c, hit))
    row["mdot_all_branches"] = ";".join(f"{c.branch}:{h[0]:.6g}:{'S' if c.stable else 'U'}" for c, h in all_preds)
    covering = [(dist[0], c, h) for (dist, c) in near for (c2, h) in all_preds if c2 is c]
    if covering:
        _, c, (qp, Hp, slope) = min(covering, key=lambda t: t[0])
        rel = (qp - q0) / q0
        sigma = math.sqrt(sq * sq + (slope * sm) ** 2) if math.isfinite(slope) else math.inf
        if sigma > 0 and math.isfinite(sigma):
            row["residual_mdot"] = (qp - q0) / sigma
        row.update(mdot_pred=qp, rel_error_mdot=rel, H_over_d_pred=Hp, branch_pred=c.branch)
        depth = rec.get("depth_over_d", np.nan)
        if depth is not None and np.isfinite(depth):
            row["rel_error_depth"] = (Hp - depth) / depth
    else:
        flags.append("no stable state at this hold-up")
    for key in ("residual", "residual_mdot"):
        row[key] = float(np.clip(row[key], -RESIDUAL_CAP, RESIDUAL_CAP))
    n_stable = sum(1 for c in stable if c.q_range[0] <= q0 <= c.q_range[1])
    row["n_stable_at_mdot"] = n_stable
    if n_stable >= 2:
        row["in_multiplicity"] = True
        flags.append("hysteresis interval")
        for lo, hi in intervals:
            if lo <= q0 <= hi:
                row.update(multiplicity_mdot_min=lo, multiplicity_mdot_max=hi)
    row["flag"] = "; ".join(flags)
    return row


# ---------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------

METRIC_NOTES = {
    "n_points": "points in the group",
    "n_predicted": "points with a computed mdot* at their hold-up on a stable branch",
    "n_no_prediction": "points whose hold-up no stable branch reaches (left out of the mdot* error statistics)",
    "n_no_curve": "points at an inclination with no stable computed branch (not within error; residual "
                  f"{NO_CURVE_RESIDUAL:g} in the fit)",
    "n_in_multiplicity": "points whose mdot* is carried by two or more stable states",
    "rms_rel_error_mdot": "sqrt(mean(rel_error_mdot^2)) over predicted points",
    "max_rel_error_mdot": "max |rel_error_mdot| over predicted points",
    "bias_rel_mdot": "mean(rel_error_mdot) over predicted points (> 0: the model carries more than measured)",
    "fraction_within_error": "share of all points with scaled distance <= 1 to a stable branch",
    "median_scaled_distance": "median scaled distance to the nearest stable branch",
    "chi2": "sum of squared signed scaled distances (the column residual, the fit's default misfit)",
    "chi2_mdot": "sum of squared effective-variance mdot* residuals (the column residual_mdot)",
}


def _group_metrics(rows: pd.DataFrame) -> dict:
    pred = rows[rows["branch_pred"] >= 0]
    rel = pred["rel_error_mdot"].to_numpy(float)
    n = len(rows)
    no_curve = int(rows["branch_nearest"].lt(0).sum())
    return {
        "n_points": n,
        "n_predicted": int(len(pred)),
        "n_no_prediction": int(n - len(pred) - no_curve),
        "n_no_curve": no_curve,
        "n_in_multiplicity": int(rows["in_multiplicity"].sum()),
        "rms_rel_error_mdot": float(np.sqrt(np.mean(rel ** 2))) if rel.size else math.nan,
        "max_rel_error_mdot": float(np.max(np.abs(rel))) if rel.size else math.nan,
        "bias_rel_mdot": float(np.mean(rel)) if rel.size else math.nan,
        "fraction_within_error": float(rows["within_error"].mean()) if n else math.nan,
        "median_scaled_distance": float(np.nanmedian(rows["scaled_distance"])) if rows["scaled_distance"].notna().any()
        else math.nan,
        "chi2": float(np.sum(rows["residual"].to_numpy(float) ** 2)),
        "chi2_mdot": float(np.sum(rows["residual_mdot"].to_numpy(float) ** 2)),
    }


def metrics(rows: pd.DataFrame) -> dict:
    """Overall and per θ, per base and per entry condition (groups with a label only)."""
    out = {"overall": _group_metrics(rows), "by_theta": {}, "by_base": {}, "by_entry": {}}
    for th, g in rows.groupby("theta_deg", sort=True):
        out["by_theta"][f"{th:g}"] = _group_metrics(g)
    for col, key in (("base", "by_base"), ("entry", "by_entry")):
        labels = rows[col].fillna("").astype(str)
        for label in sorted(set(labels) - {""}):
            out[key][label] = _group_metrics(rows[labels == label])
    return out


# ---------------------------------------------------------------------------
# Velocity profiles
# ---------------------------------------------------------------------------

def compare_profile(measured: pd.DataFrame, states: list) -> list:
    """A measured profile (y_over_d, u_over_sqrt_gd, u_err) against each candidate state.

    Returns one dict per state: ``branch, m_T_star, mdot_star, H_over_d,
    n_compared, n_above_surface, rms_rel_error_u, rms_scaled_error_u,
    fraction_within_error_u, best`` (the state with the smallest scaled
    rms is ``best``).  Heights above the computed surface are not compared.
    """
    y = measured["y_over_d"].to_numpy(float)
    u = measured["u_over_sqrt_gd"].to_numpy(float)
    ue = measured["u_err"].to_numpy(float)
    out = []
    for st in states:
        sol = st["solution"]
        inside = y <= sol.y_over_d[-1] * (1 + 1e-9)
        up = np.interp(y[inside], sol.y_over_d, sol.u_over_sqrt_gd)
        err = up - u[inside]
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(u[inside] > 0, err / u[inside], np.nan)
        scaled = err / ue[inside]
        out.append({
            "branch": st["branch"], "stable": st["stable"], "m_T_star": st["m_T_star"],
            "mdot_star": st["mdot_star"], "H_over_d": st["H_over_d"], "regime": st["regime"],
            "n_compared": int(inside.sum()), "n_above_surface": int((~inside).sum()),
            "rms_rel_error_u": float(np.sqrt(np.nanmean(rel ** 2))) if np.isfinite(rel).any() else math.nan,
            "rms_scaled_error_u": float(np.sqrt(np.mean(scaled ** 2))) if scaled.size else math.nan,
            "fraction_within_error_u": float(np.mean(np.abs(scaled) <= 1.0)) if scaled.size else math.nan,
            "best": False,
        })
    finite = [r for r in out if np.isfinite(r["rms_scaled_error_u"])]
    if finite:
        min(finite, key=lambda r: r["rms_scaled_error_u"])["best"] = True
    return out
