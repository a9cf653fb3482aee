"""Reading and validating measurement files for ``chute compare`` and ``chute fit``.

Two kinds of file, both CSV with a header line (lines starting with ``#`` and
blank lines are skipped; line numbers in messages are the file's own):

*Curve data* (:func:`read_curve_data`), one row per measured flow:

================  =========================================================
column            meaning
================  =========================================================
theta_deg         inclination [degrees], required, in (0, 90)
m_T_star          hold-up m_T/(ρp d)            } one of each pair is
holdup_kg_m2      hold-up per unit base area    } required; the
mdot_star         flow rate ṁ/(ρp d √(g d))     } dimensionless one is
flow_rate_kg_m_s  flow rate per unit width      } used when both are given
m_T_star_err      absolute uncertainty of m_T* (default 5 % of the value)
mdot_star_err     absolute uncertainty of ṁ*  (default 5 % of the value)
holdup_kg_m2_err, flow_rate_kg_m_s_err   the same in SI units
entry             "dense" (gate) or "loose" (free fall), optional
base              a label (e.g. "smooth"), optional, used to group metrics
depth_over_d      measured depth H/d, optional
source            free text, e.g. "synthetic" (kept and written back out)
================  =========================================================

Dimensional columns are converted with the case's material (docs/model.md §6):
m_T* = m_T/(ρp d), ṁ* = ṁ/(ρp d √(g d)), with d [cm → m], ρp [g/cm³ → kg/m³]
and g [cm/s² → m/s²].

*Profile data* (:func:`read_profile_data`), one row per measured velocity:
``theta_deg``, one of ``m_T_star`` / ``mdot_star`` (which flow the profile
belongs to: rows with the same θ and value form one profile), ``y_over_d``,
``u_over_sqrt_gd``, optional ``u_err`` (absolute, default 10 % of the value,
the paper's velocity uncertainty) and ``entry``.

Every problem is a :class:`DataError` with the one-line message
``"<file>: line <n>: column <c>: <why>"``.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .errors import DataError

#: Default relative uncertainty of m_T* and ṁ* (the paper's ±5 %, docs/model.md §9).
DEFAULT_REL_ERROR = 0.05
#: Default relative uncertainty of a measured velocity (the paper's ±10 %).
DEFAULT_REL_ERROR_VELOCITY = 0.10
ENTRIES = ("dense", "loose")

#: Limits of a measurement file (README "Limits"): larger inputs are refused before any work.  Each
#: distinct inclination is a whole sweep (seconds to a minute), and the comparison costs ~1 ms a row.
MAX_FILE_BYTES = 64 << 20
MAX_ROWS = 20_000
MAX_INCLINATIONS = 50

#: A number as a measurement file may write it: no '1_6' (which Python's float() reads as 16), no
#: 'nan'/'inf' words, no hexadecimal.
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")

CURVE_COLUMNS = ("theta_deg", "m_T_star", "mdot_star", "holdup_kg_m2", "flow_rate_kg_m_s", "m_T_star_err",
                 "mdot_star_err", "holdup_kg_m2_err", "flow_rate_kg_m_s_err", "entry", "base", "depth_over_d",
                 "source")
PROFILE_COLUMNS = ("theta_deg", "m_T_star", "mdot_star", "y_over_d", "u_over_sqrt_gd", "u_err", "entry", "source")


@dataclass
class DataSet:
    """A validated measurement table.

    Attributes
    ----------
    path : str
    frame : pandas.DataFrame
        Canonical columns (see :data:`FRAME_COLUMNS`), one row per point,
        with ``line`` the line number in the file.
    used : dict
        Which file columns gave each quantity and how they were converted.
    ignored : list of str
        Columns of the file that are not read.
    """

    path: str
    frame: pd.DataFrame
    used: dict = field(default_factory=dict)
    ignored: list = field(default_factory=list)

    @property
    def thetas(self):
        return sorted(set(float(t) for t in self.frame["theta_deg"]))

    def describe(self) -> str:
        """One line: which columns were used (for the terminal)."""
        parts = [f"{k}: {v}" for k, v in self.used.items()]
        text = f"{self.path}: {len(self.frame)} points; " + "; ".join(parts)
        if self.ignored:
            text += f"; ignored columns: {', '.join(self.ignored)}"
        return text


FRAME_COLUMNS = ["line", "theta_deg", "m_T_star", "mdot_star", "m_T_star_err", "mdot_star_err", "entry", "base",
                 "depth_over_d", "source"]
PROFILE_FRAME_COLUMNS = ["line", "theta_deg", "key", "key_value", "y_over_d", "u_over_sqrt_gd", "u_err", "entry",
                         "source"]


# ---------------------------------------------------------------------------
# The CSV layer: header, rows with their line numbers
# ---------------------------------------------------------------------------

def _rows(path: Path):
    """(header, header line, [(line number, {column: text})]) of a CSV file."""
    from .case import read_small_file

    data = read_small_file(path, MAX_FILE_BYTES, lambda why: DataError(path, 0, None, why), "a CSV file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(path, 0, None, f"cannot be read: not UTF-8 text ({exc.reason} at byte {exc.start})") \
            from None
    lines = text.splitlines()
    numbered = [(k + 1, line) for k, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise DataError(path, 1, None, "empty file: expected a CSV header line")
    if len(numbered) - 1 > MAX_ROWS:
        raise DataError(path, 0, None, f"{len(numbered) - 1} data rows; at most {MAX_ROWS} are read (split the file)")
    parsed = []
    for n, line in numbered:
        try:
            # strict: a field that opens a quote must close it (a bare " inside a field, 6" wide, is text)
            parsed.append((n, next(csv.reader([line], skipinitialspace=True, strict=True))))
        except csv.Error as exc:
            why = "unterminated quote (\")" if "unexpected end of data" in str(exc) else f"not CSV ({exc})"
            raise DataError(path, n, None, why) from None
    head_line, header = parsed[0]
    if len(header) == 1:
        for sep, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "bars")):
            if sep in numbered[0][1]:
                raise DataError(path, head_line, None, f"the header is separated by {name}; columns must be "
                                                       f"separated by commas")
    header = [h.strip() for h in header]
    seen = set()
    for h in header:
        if not h:
            raise DataError(path, head_line, None, "empty column name in the header")
        if h in seen:
            raise DataError(path, head_line, h, "column appears twice in the header")
        seen.add(h)
    rows = []
    for n, fields in parsed[1:]:
        if len(fields) != len(header):
            raise DataError(path, n, None, f"expected {len(header)} fields as in the header, got {len(fields)}")
        rows.append((n, {h: v.strip() for h, v in zip(header, fields)}))
    if not rows:
        raise DataError(path, head_line, None, "no data rows after the header")
    return header, head_line, rows


def _number(path, n, column, text, *, positive=False, non_negative=False, optional=False):
    if text == "":
        if optional:
            return math.nan
        raise DataError(path, n, column, "empty value")
    if text.lower().lstrip("+-") in ("inf", "infinity", "nan"):
        raise DataError(path, n, column, f"{text!r} is not a finite number")
    if not _NUMBER.match(text):
        raise DataError(path, n, column, f"{text!r} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise DataError(path, n, column, f"{text!r} is not a finite number")
    if positive and not value > 0:
        what = "negative" if value < 0 else "zero"
        raise DataError(path, n, column, f"must be > 0, got {text} ({what})")
    if non_negative and value < 0:
        raise DataError(path, n, column, f"must be >= 0, got {text} (negative)")
    return value


def _theta(path, n, text):
    th = _number(path, n, "theta_deg", text)
    if not 0.0 < th < 90.0:
        raise DataError(path, n, "theta_deg", f"inclination must lie in (0, 90) degrees, got {text}")
    return th


def _entry(path, n, text):
    v = text.lower()
    if v and v not in ENTRIES:
        raise DataError(path, n, "entry", f"must be 'dense' or 'loose' (or empty), got {text!r}")
    return v


def _pick(path, header, head_line, star, dimensional, what):
    if star in header:
        return star
    if dimensional in header:
        return dimensional
    raise DataError(path, head_line, star, f"missing: the {what} needs a column {star} (or {dimensional})")


def scales(case):
    """(m_T per unit m_T* [kg/m²], ṁ per unit ṁ* [kg/(m s)]) for the case's material."""
    m = case.material
    d = m.diameter_cm / 100.0  # m
    rho = m.particle_density_g_cm3 * 1000.0  # kg/m³
    g = m.gravity_cm_s2 / 100.0  # m/s²
    return rho * d, rho * d * math.sqrt(g * d)


# ---------------------------------------------------------------------------
# Curve data
# ---------------------------------------------------------------------------

def read_curve_data(path, case) -> DataSet:
    """Read and validate a file of measured (θ, m_T*, ṁ*) points; see the module docstring.

    Raises
    ------
    DataError
        Missing column, non-numeric or non-finite value, hold-up or flow rate
        or uncertainty ≤ 0, θ outside (0, 90), an entry other than
        dense/loose, a malformed line.
    """
    path = Path(path)
    header, head_line, rows = _rows(path)
    if "theta_deg" not in header:
        raise DataError(path, head_line, "theta_deg", "missing: every point needs its inclination")
    m_col = _pick(path, header, head_line, "m_T_star", "holdup_kg_m2", "hold-up")
    q_col = _pick(path, header, head_line, "mdot_star", "flow_rate_kg_m_s", "flow rate")
    m_scale, q_scale = scales(case)
    factor = {"m_T_star": 1.0, "holdup_kg_m2": 1.0 / m_scale, "mdot_star": 1.0, "flow_rate_kg_m_s": 1.0 / q_scale}
    m_err_col = f"{m_col}_err" if f"{m_col}_err" in header else None
    q_err_col = f"{q_col}_err" if f"{q_col}_err" in header else None
    used = {}
    mat = case.material
    conv = (f"d = {mat.diameter_cm / 100:g} m, ρp = {mat.particle_density_g_cm3 * 1000:g} kg/m³, "
            f"g = {mat.gravity_cm_s2 / 100:g} m/s²")
    used["m_T*"] = "m_T_star" if m_col == "m_T_star" else f"holdup_kg_m2 / (ρp d) with {conv}"
    used["ṁ*"] = "mdot_star" if q_col == "mdot_star" else f"flow_rate_kg_m_s / (ρp d √(g d)) with {conv}"
    used["σ(m_T*)"] = m_err_col or f"default ±{DEFAULT_REL_ERROR:.0%} of the value"
    used["σ(ṁ*)"] = q_err_col or f"default ±{DEFAULT_REL_ERROR:.0%} of the value"
    read = {"theta_deg", m_col, q_col, m_err_col, q_err_col, "entry", "base", "depth_over_d", "source"}
    ignored = [h for h in header if h not in read]

    out = []
    for n, r in rows:
        th = _theta(path, n, r["theta_deg"])
        m = _number(path, n, m_col, r[m_col], positive=True) * factor[m_col]
        q = _number(path, n, q_col, r[q_col], positive=True) * factor[q_col]
        me = _number(path, n, m_err_col, r[m_err_col], positive=True, optional=True) * factor[m_col] \
            if m_err_col else math.nan
        qe = _number(path, n, q_err_col, r[q_err_col], positive=True, optional=True) * factor[q_col] \
            if q_err_col else math.nan
        if math.isnan(me):
            me = DEFAULT_REL_ERROR * m
        if math.isnan(qe):
            qe = DEFAULT_REL_ERROR * q
        depth = _number(path, n, "depth_over_d", r["depth_over_d"], positive=True, optional=True) \
            if "depth_over_d" in header else math.nan
        out.append({
            "line": n, "theta_deg": th, "m_T_star": m, "mdot_star": q, "m_T_star_err": me, "mdot_star_err": qe,
            "entry": _entry(path, n, r["entry"]) if "entry" in header else "",
            "base": r.get("base", ""), "depth_over_d": depth, "source": r.get("source", ""),
        })
    _check_inclinations(path, out)
    return DataSet(str(path), pd.DataFrame(out, columns=FRAME_COLUMNS), used, ignored)


def _check_inclinations(path, rows):
    count = len({r["theta_deg"] for r in rows})
    if count > MAX_INCLINATIONS:
        raise DataError(path, 0, "theta_deg", f"{count} distinct inclinations; at most {MAX_INCLINATIONS} are "
                                              f"compared in one run (each is a whole sweep): split the file")


# ---------------------------------------------------------------------------
# Velocity profiles
# ---------------------------------------------------------------------------

def read_profile_data(path) -> DataSet:
    """Read and validate a file of measured velocity profiles; see the module docstring."""
    path = Path(path)
    header, head_line, rows = _rows(path)
    for col in ("theta_deg", "y_over_d", "u_over_sqrt_gd"):
        if col not in header:
            raise DataError(path, head_line, col, "missing: a velocity profile needs theta_deg, m_T_star or "
                                                  "mdot_star, y_over_d and u_over_sqrt_gd")
    keys = [k for k in ("m_T_star", "mdot_star") if k in header]
    if not keys:
        raise DataError(path, head_line, "m_T_star", "missing: say which flow each profile belongs to with a "
                                                     "column m_T_star (hold-up) or mdot_star (flow rate)")
    if len(keys) == 2:
        raise DataError(path, head_line, "mdot_star", "give either m_T_star or mdot_star to identify a profile, "
                                                      "not both")
    key = keys[0]
    read = {"theta_deg", key, "y_over_d", "u_over_sqrt_gd", "u_err", "entry", "source"}
    out = []
    for n, r in rows:
        u = _number(path, n, "u_over_sqrt_gd", r["u_over_sqrt_gd"], non_negative=True)
        ue = _number(path, n, "u_err", r["u_err"], positive=True, optional=True) if "u_err" in header else math.nan
        out.append({
            "line": n, "theta_deg": _theta(path, n, r["theta_deg"]), "key": key,
            "key_value": _number(path, n, key, r[key], positive=True),
            "y_over_d": _number(path, n, "y_over_d", r["y_over_d"], non_negative=True),
            "u_over_sqrt_gd": u,
            "u_err": ue if not math.isnan(ue) else max(DEFAULT_REL_ERROR_VELOCITY * u, 1e-12),
            "entry": _entry(path, n, r["entry"]) if "entry" in header else "",
            "source": r.get("source", ""),
        })
    used = {"profiles identified by": key,
            "velocity uncertainty": "u_err" if "u_err" in header else f"±{DEFAULT_REL_ERROR_VELOCITY:.0%} (default)"}
    _check_inclinations(path, out)
    return DataSet(str(path), pd.DataFrame(out, columns=PROFILE_FRAME_COLUMNS), used,
                   [h for h in header if h not in read])
