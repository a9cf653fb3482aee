"""Checking a case: the key table (type, default, unit spellings, check of every key), the checks
across keys, and building a :class:`~chutecli.case.schema.Case` from a parsed TOML table.

Every violation raises :class:`CaseError` with a one-line message
``"<source>: <section.key>: <why>"``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, Mapping

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: same parser, different name
    import tomli as tomllib  # type: ignore[no-redef]

from chutecli.errors import CaseError

from . import schema
from .table2 import BASE_PRESETS, MATERIAL_PRESETS
from .schema import (_CUSTOM_BASE, _FCC_PACKING, _MAX_ANGLES, _MODIFIED, GRID_POINTS_RANGE, H_OVER_D_RANGE,
                     LOCK_SMOOTHING_RANGE, MAX_ITERATIONS_RANGE, NAME_MAX_LENGTH, TOLERANCE_RANGE, Base, Case, Flow,
                     Material, ModelOptions, Numerics, Output, Parallel, Sweep, Transient)


# ---------------------------------------------------------------------------
# Value types and checks.  A check returns None when the value is fine, or a
# phrase ("must be > 0") to which the caller appends the offending value; a
# check that wants to word the whole message raises _Invalid itself.
# ---------------------------------------------------------------------------


class _Invalid(Exception):
    """A value is wrong; the message says why but not where."""


_REQUIRED = object()


def _plain(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value) if isinstance(value, (str, int, float, list, tuple)) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        kind = "boolean"
    elif isinstance(value, numbers.Integral):
        kind = "integer"
    elif isinstance(value, numbers.Real):
        kind = "number"
    elif isinstance(value, str):
        kind = "string"
    elif isinstance(value, (list, tuple)):
        kind = "array"
    elif isinstance(value, dict):
        return "a table"
    else:
        kind = type(value).__name__
    return f"{kind} {_plain(value)}"


def _as_number(value: Any) -> float:
    # bool is an int in Python but `true` for a diameter is always a mistake.
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _Invalid(f"expected a number, got {_describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise _Invalid(f"expected a finite number, got {_describe(value)}") from None
    if not math.isfinite(x):
        raise _Invalid(f"expected a finite number, got {_describe(value)}")
    return x


def _as_integer(value: Any) -> int:
    # 81.0 is refused rather than truncated: a count written as a float is
    # usually a count written in the wrong place.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _Invalid(f"expected an integer, got {_describe(value)}")
    return int(value)


def _as_bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise _Invalid(f"expected true or false, got {_describe(value)}")
    return value


def _as_string(value: Any) -> str:
    if not isinstance(value, str):
        raise _Invalid(f"expected a string, got {_describe(value)}")
    return value


def _as_angles(value: Any) -> tuple[float, ...]:
    if isinstance(value, str):
        try:
            return parse_theta_values(value)
        except ValueError as exc:
            raise _Invalid(str(exc)) from None
    if isinstance(value, (list, tuple)):
        out = []
        for i, item in enumerate(value):
            try:
                out.append(_as_number(item))
            except _Invalid as exc:
                raise _Invalid(f"item {i}: {exc}") from None
        return tuple(out)
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return (_as_number(value),)
    raise _Invalid(
        "expected a list of numbers, a range 'start:stop:step' or one number, "
        f"got {_describe(value)}"
    )


def _as_feed(value: Any) -> str:
    text = _as_string(value)
    try:
        parse_feed_steps(text)
    except ValueError as exc:
        raise _Invalid(str(exc)) from None
    return text


_KINDS: dict[str, Callable[[Any], Any]] = {
    "feed": _as_feed,
    "number": _as_number,
    "integer": _as_integer,
    "bool": _as_bool,
    "string": _as_string,
    "angles": _as_angles,
}


def _interval(lo: float, hi: float, *, lo_open: bool, hi_open: bool) -> Callable[[float], str | None]:
    text = f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def check(x: float) -> str | None:
        above = lo < x if lo_open else lo <= x
        below = x < hi if hi_open else x <= hi
        return None if above and below else text

    return check


def _above(lo: float, *, inclusive: bool = False) -> Callable[[float], str | None]:
    text = f"must be {'>=' if inclusive else '>'} {lo:g}"

    def check(x: float) -> str | None:
        return None if (x >= lo if inclusive else x > lo) else text

    return check


def _one_of(allowed: Callable[[], tuple[str, ...]]) -> Callable[[str], str | None]:
    def check(x: str) -> str | None:
        choices = allowed()
        return None if x in choices else "must be one of " + ", ".join(map(repr, choices))

    return check


def _scheduler_address(x: str) -> str | None:
    if not x or re.match(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s]+$", x):
        return None
    return "must be empty or a dask scheduler address such as 'tcp://127.0.0.1:8786'"


def _not_empty(x: str) -> str | None:
    return None if x.strip() else "must not be empty"


def _each(check: Callable[[float], str | None]) -> Callable[[tuple[float, ...]], None]:
    def check_all(values: tuple[float, ...]) -> None:
        for x in values:
            msg = check(x)
            if msg is not None:
                raise _Invalid(f"every value {msg}, got {_plain(x)}")

    return check_all


_positive = _above(0.0)
_non_negative = _above(0.0, inclusive=True)
_depth = _interval(*H_OVER_D_RANGE, lo_open=True, hi_open=False)


def _name_problem(x: str) -> str | None:
    """Why ``x`` cannot be a case name, or None.

    The name becomes a folder name (``./chute-out/<name>/``), so it must not
    leave that folder or make an unusable one: no path separators, no leading
    dot (``..``, hidden folders), no control characters (NUL, newline), at
    most :data:`NAME_MAX_LENGTH` characters.
    """
    if not x.strip():
        return "must not be empty"
    if len(x) > NAME_MAX_LENGTH:
        return f"must be at most {NAME_MAX_LENGTH} characters (it names the output folder; this has {len(x)})"
    if any(ord(c) < 32 or ord(c) == 127 for c in x):
        return "must not contain control characters (newline, tab, NUL)"
    if "/" in x or "\\" in x:
        return "must not contain '/' or '\\' (it names the output folder ./chute-out/<name>/)"
    if x.startswith(".") or x != x.strip():
        return "must not start with '.' or begin or end with spaces (it names the output folder)"
    return None


def safe_name(text: str) -> str:
    """A valid case name made from ``text`` (a file stem): offending characters become '_'."""
    out = "".join("_" if (ord(c) < 32 or ord(c) == 127 or c in "/\\") else c for c in text).strip()
    out = out.lstrip(".").strip()[:NAME_MAX_LENGTH].strip()
    return out or "case"
_restitution = _interval(0.0, 1.0, lo_open=True, hi_open=False)
_angle = _interval(0.0, 90.0, lo_open=True, hi_open=True)


@dataclass(frozen=True)
class _Key:
    """One key of the schema.

    ``units`` lists other spellings of the same quantity with the factor that
    converts them to the canonical (CGS) key; at most one spelling may be given.
    """

    kind: str
    default: Any = _REQUIRED
    check: Callable[[Any], str | None] | None = None
    units: tuple[tuple[str, Fraction], ...] = ()


@dataclass(frozen=True)
class _Section:
    cls: type
    keys: Mapping[str, _Key]
    required: bool = False
    # Presets fill in keys that are not given; the dataclass field
    # `label_field` records which preset (or `no_preset_label`) was used.
    presets: Callable[[], Mapping[str, Mapping[str, Any]]] | None = None
    label_field: str | None = None
    no_preset_label: str | None = None
    # Checks across keys: values -> (key reported, keys involved, message) or None.
    cross_checks: tuple[Callable[[dict[str, Any]], tuple[str, tuple[str, ...], str] | None], ...] = ()


def _onset_below_packing(v: dict[str, Any]):
    # (2.18) needs ν_min < ν0, otherwise friction would start beyond packing.
    if v["friction_onset"] < v["close_packing"]:
        return None
    return (
        "friction_onset",
        ("friction_onset", "close_packing"),
        f"friction_onset (nu_min = {_plain(v['friction_onset'])}) must be less than "
        f"close_packing (nu0 = {_plain(v['close_packing'])})",
    )


#: The [model] options a free-surface condition needs, and their values.  The exponential tail
#: (5.4)–(5.6) exists only with the kinetic pressure (with p_k = 0 the stress falls as ν², not ν, and
#: there is no tail), and the paper derived it with f4 = 0.
FREE_SURFACE_NEEDS: dict[str, dict[str, bool]] = {"asymptotic": {"kinetic_pressure": True, "f4": False}}


def _asymptote_needs_full_theory(v: dict[str, Any]):
    if all(v[key] == value for key, value in FREE_SURFACE_NEEDS.get(v["free_surface"], {}).items()):
        return None
    return (
        "free_surface",
        ("free_surface", "kinetic_pressure", "f4"),
        "'asymptotic' needs the full theory (kinetic_pressure = true, f4 = false): the exponential "
        "low-density tail (5.4)-(5.6) exists only with the kinetic pressure and was derived with f4 = 0",
    )


def _depth_range_ordered(v: dict[str, Any]):
    if v["H_over_d_max"] > v["H_over_d_min"]:
        return None
    return (
        "H_over_d_max",
        ("H_over_d_max", "H_over_d_min"),
        f"H_over_d_max ({_plain(v['H_over_d_max'])}) must be greater than "
        f"H_over_d_min ({_plain(v['H_over_d_min'])})",
    )


def _one_spelling(key: str):
    # The SI spelling is converted with the case's d and g, so it cannot be a
    # fixed-factor unit of the key; the two are separate keys, one allowed.
    def check(v: dict[str, Any]):
        si = f"{key}_m" if key == "length" else f"{key}_s"
        if v[key] is None or v[si] is None:
            return None
        return (si, (si, key), f"conflicts with {key} (give only one of '{key}', '{si}')")

    return check


_F = Fraction
_SECTIONS: dict[str, _Section] = {
    "material": _Section(
        Material,
        {
            "diameter_cm": _Key("number", check=_positive,
                                units=(("diameter_mm", _F(1, 10)), ("diameter_m", _F(100)))),
            "particle_density_g_cm3": _Key("number", check=_positive,
                                           units=(("particle_density_kg_m3", _F(1, 1000)),)),
            "internal_friction_angle_deg": _Key("number", check=_angle),
            "restitution": _Key("number", check=_restitution),
            "anisotropy": _Key("number", check=_non_negative),
            "close_packing": _Key("number", check=_interval(0.0, _FCC_PACKING, lo_open=True, hi_open=False)),
            "friction_onset": _Key("number", check=_non_negative),
            "friction_coefficient_dyn_cm2": _Key("number", check=_non_negative,
                                                 units=(("friction_coefficient_Pa", _F(10)),)),
            "friction_exponent_n": _Key("number", check=_positive),
            "friction_exponent_p": _Key("number", check=_positive),
            "gravity_cm_s2": _Key("number", check=_positive, units=(("gravity_m_s2", _F(100)),)),
        },
        required=True,
        presets=lambda: MATERIAL_PRESETS,
        label_field="preset",
        no_preset_label=None,
        cross_checks=(_onset_below_packing,),
    ),
    "base": _Section(
        Base,
        {
            "wall_friction_angle_deg": _Key("number", check=_interval(0.0, 90.0, lo_open=False, hi_open=True)),
            "wall_restitution": _Key("number", check=_restitution),
            "specularity": _Key("number", check=_interval(0.0, 1.0, lo_open=False, hi_open=False)),
        },
        required=True,
        presets=lambda: BASE_PRESETS,
        label_field="name",
        no_preset_label=_CUSTOM_BASE,
    ),
    "model": _Section(
        ModelOptions,
        {
            "kinetic_pressure": _Key("bool", True),
            "f4": _Key("bool", False),
            "free_surface": _Key("string", "force-balance", _one_of(lambda: schema.FREE_SURFACE_CONDITIONS)),
            # ν⁰ of the asymptote (5.4)–(5.6): small, and below any onset of friction
            "matching_volume_fraction": _Key("number", 0.001, _interval(0.0, 0.05, lo_open=True, hi_open=False)),
        },
        cross_checks=(_asymptote_needs_full_theory,),
    ),
    "flow": _Section(
        Flow,
        {
            "theta_deg": _Key("number", check=_angle),
            "H_over_d": _Key("number", check=_depth),
        },
        required=True,
    ),
    "numerics": _Section(
        Numerics,
        {
            "grid_points": _Key("integer", 161, _interval(*GRID_POINTS_RANGE, lo_open=False, hi_open=False)),
            "tolerance": _Key("number", 1e-10, _interval(*TOLERANCE_RANGE, lo_open=False, hi_open=False)),
            "max_iterations": _Key("integer", 60, _interval(*MAX_ITERATIONS_RANGE, lo_open=False, hi_open=False)),
            "lock_smoothing": _Key("number", 0.0, _interval(*LOCK_SMOOTHING_RANGE, lo_open=False, hi_open=False)),
            "start": _Key("string", "loose", _one_of(lambda: schema.START_STRATEGIES)),
            "method": _Key("string", "newton", _one_of(lambda: schema.SOLVER_METHODS)),
            "richardson": _Key("bool", True),
        },
    ),
    "output": _Section(
        Output,
        {
            "directory": _Key("string", "chute-out", _not_empty),
            "plot": _Key("bool", True),
        },
    ),
    "sweep": _Section(
        Sweep,
        {
            "theta_deg": _Key("angles", (), _each(_angle)),
            "H_over_d_min": _Key("number", 1.0, _depth),
            "H_over_d_max": _Key("number", 60.0, _depth),
        },
        cross_checks=(_depth_range_ordered,),
    ),
    "parallel": _Section(
        Parallel,
        {
            "scheduler": _Key("string", "", _scheduler_address),
        },
    ),
    "transient": _Section(
        Transient,
        {
            "length": _Key("number", None, _positive),
            "length_m": _Key("number", None, _positive),
            "duration": _Key("number", None, _positive),
            "duration_s": _Key("number", None, _positive),
            "output_interval": _Key("number", None, _positive),
            "output_interval_s": _Key("number", None, _positive),
            "feed": _Key("feed", None),
            "entry": _Key("string", "dense", _one_of(lambda: schema.TRANSIENT_ENTRIES)),
            "initial": _Key("string", "empty", _one_of(lambda: schema.TRANSIENT_INITIAL)),
            "cells": _Key("integer", 1000, _above(2, inclusive=True)),
        },
        cross_checks=(_one_spelling("length"), _one_spelling("duration"), _one_spelling("output_interval")),
    ),
}

# Top-level scalar keys; the name defaults to the file stem.
_TOP_LEVEL: dict[str, _Key] = {
    "name": _Key("string", None, _name_problem),
    "description": _Key("string", ""),
}


def _validated(spec: _Key, value: Any, where: str, factor: Fraction | None = None) -> Any:
    """Type-check, convert to the canonical unit and range-check one value."""
    try:
        out = _KINDS[spec.kind](value)
        if factor is not None and factor != 1:
            out = float(Fraction(out) * factor)  # correctly rounded: 2900/1000 -> 2.9
        if spec.check is not None:
            msg = spec.check(out)
            if msg is not None:
                raise _Invalid(f"{msg}, got {_plain(value)}")
    except _Invalid as exc:
        raise CaseError(f"{where}: {exc}") from None
    return out


# ---------------------------------------------------------------------------
# Building a case from a raw (parsed TOML) dict.
# ---------------------------------------------------------------------------


@dataclass
class _Locator:
    """Says where a value came from: the file, or a command-line override."""

    source: str
    overrides: dict[tuple[str | None, str], str] = field(default_factory=dict)

    def at(self, section: str | None, key: str | None = None) -> str:
        if key is not None and (section, key) in self.overrides:
            return self.overrides[(section, key)]
        if section is None and key is not None:
            # An unknown section introduced by an override: name the override.
            for (sec, _), where in self.overrides.items():
                if sec == key:
                    return where
        if key is None:
            for (sec, _), where in self.overrides.items():
                if sec == section:
                    return where
            return f"{self.source}: {section}"
        return f"{self.source}: {key}" if section is None else f"{self.source}: {section}.{key}"

    def is_override(self, section: str | None, key: str) -> bool:
        return (section, key) in self.overrides


def _suggest(name: str, valid: list[str], prefix: str = "") -> str:
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    if close:
        return f"did you mean '{prefix}{close[0]}'?"
    return "valid: " + ", ".join(f"'{prefix}{v}'" for v in valid)


def _spellings(key: str, spec: _Key) -> list[tuple[str, Fraction]]:
    return [(key, Fraction(1))] + list(spec.units)


def _build_section(
    section: str, spec: _Section, table: dict[str, Any], loc: _Locator
) -> Any:
    valid = (["preset"] if spec.presets is not None else []) + [
        name for key, kspec in spec.keys.items() for name, _ in _spellings(key, kspec)
    ]
    for key in table:
        if key not in valid:
            hint = _suggest(key, valid, prefix=f"{section}.")
            raise CaseError(f"{loc.at(section, key)}: unknown key ({hint})")

    preset_name, preset_values = None, {}
    if spec.presets is not None and "preset" in table:
        where = loc.at(section, "preset")
        preset_name = _validated(_Key("string"), table["preset"], where)
        presets = spec.presets()
        if preset_name not in presets:
            names = ", ".join(f"'{n}'" for n in sorted(presets))
            raise CaseError(f"{where}: unknown preset '{preset_name}' (valid: {names})")
        preset_values = presets[preset_name]

    values: dict[str, Any] = {}
    modified = False
    for key, kspec in spec.keys.items():
        given = [(name, factor) for name, factor in _spellings(key, kspec) if name in table]
        if len(given) > 1:
            names = ", ".join(f"'{n}'" for n, _ in _spellings(key, kspec))
            raise CaseError(
                f"{loc.at(section, given[1][0])}: conflicts with {section}.{given[0][0]} "
                f"(give only one of {names})"
            )
        if given:
            name, factor = given[0]
            values[key] = _validated(kspec, table[name], loc.at(section, name), factor)
            if key in preset_values and values[key] != preset_values[key]:
                modified = True
        elif key in preset_values:
            values[key] = _validated(kspec, preset_values[key], loc.at(section, "preset"))
        elif kspec.default is not _REQUIRED:
            values[key] = kspec.default
        else:
            msg = "missing required key"
            if spec.presets is not None:
                msg += " (no preset given"
                if kspec.units:
                    msg += "; use one of " + ", ".join(f"'{n}'" for n, _ in _spellings(key, kspec))
                msg += ")"
            elif kspec.units:
                msg += " (use one of " + ", ".join(f"'{n}'" for n, _ in _spellings(key, kspec)) + ")"
            raise CaseError(f"{loc.at(section, key)}: {msg}")

    for cross in spec.cross_checks:
        problem = cross(values)
        if problem is not None:
            key, involved, msg = problem
            # Blame the key the user just changed, if any, not the file.
            blamed = next((k for k in involved if loc.is_override(section, k)), key)
            raise CaseError(f"{loc.at(section, blamed)}: {msg}")

    if spec.label_field is not None:
        if preset_name is None:
            values[spec.label_field] = spec.no_preset_label
        else:
            values[spec.label_field] = preset_name + (_MODIFIED if modified else "")
    return spec.cls(**values)


def _build_case(raw: dict[str, Any], loc: _Locator, default_name: str) -> Case:
    valid = list(_TOP_LEVEL) + list(_SECTIONS)
    for key, value in raw.items():
        if key not in valid:
            what = f"section '{key}'" if isinstance(value, dict) else "key"
            raise CaseError(f"{loc.at(None, key)}: unknown {what} ({_suggest(key, valid)})")

    top: dict[str, Any] = {}
    for key, kspec in _TOP_LEVEL.items():
        if key in raw:
            top[key] = _validated(kspec, raw[key], loc.at(None, key))
        else:
            top[key] = kspec.default
    if top["name"] is None:
        top["name"] = safe_name(default_name)

    sections: dict[str, Any] = {}
    for section, spec in _SECTIONS.items():
        table = raw.get(section)
        if table is None:
            if spec.required:
                raise CaseError(f"{loc.at(section)}: missing required section [{section}]")
            table = {}
        if not isinstance(table, dict):
            raise CaseError(f"{loc.at(section)}: expected a table [{section}], got {_describe(table)}")
        sections[section] = _build_section(section, spec, table, loc)
    return Case(source=loc.source, **top, **sections)


#: Hashes of cases already found valid by :func:`validate_case` (a case is frozen, so its hash is its value).
_VALID: set[int] = set()


def validate_case(case: Any, where: str = "case") -> Case:
    """``case`` itself if it is a valid :class:`Case`; raises otherwise.

    A case built with :func:`dataclasses.replace` (``restitution=5.0``) skips
    the checks of a file: this runs them again on its values, with the same
    messages (``"<where>: material.restitution: must be in (0, 1], got 5.0"``).

    Raises
    ------
    ArgumentTypeError
        ``case`` is not a Case (e.g. a path: use :func:`load_case`).
    CaseError
        A value of the case is invalid.
    """
    from chutecli.errors import ArgumentTypeError

    if not isinstance(case, Case):
        hint = " (read a case file with chutecli.load_case(path))" if isinstance(case, (str, Path)) else ""
        raise ArgumentTypeError(f"{where}: expected a chutecli Case, got {type(case).__name__}{hint}")
    try:
        key = hash(case)
    except TypeError:  # a field replaced by an unhashable value (a list)
        key = None
    if key is not None and key in _VALID:
        return case
    for f in dataclasses.fields(Case):
        section = _SECTIONS.get(f.name)
        if section is not None and not isinstance(getattr(case, f.name), section.cls):
            raise ArgumentTypeError(f"{where}: case.{f.name}: expected a {section.cls.__name__}, got "
                                    f"{type(getattr(case, f.name)).__name__} (change a case with case.replace)")
    rebuilt = _build_case(case.to_dict(), _Locator(where), default_name=case.name)
    if rebuilt.to_dict() != case.to_dict():
        raise CaseError(f"{where}: its values do not survive validation unchanged (set them with "
                        f"case.replace or apply_overrides, not dataclasses.replace)")
    if key is not None:
        if len(_VALID) > 10_000:
            _VALID.clear()
        _VALID.add(key)
    return case


def _parse_override_value(text: str, spec: _Key | None) -> Any:
    value = text.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")
    except tomllib.TOMLDecodeError:
        return value  # bare words: base.preset=160-grit
    if set(parsed) != {"v"}:
        return value
    # A string key given "123" means the text 123, not a type error.
    if spec is not None and spec.kind == "string" and not isinstance(parsed["v"], str):
        return value
    return parsed["v"]


def apply_overrides(case: Case, assignments: list[str], source: str = "--set") -> Case:
    """Apply ``section.key=value`` assignments and re-validate the whole case.

    Parameters
    ----------
    case : Case
        The case to start from.
    assignments : list of str
        Each ``"section.key=value"`` (or ``"name=..."``/``"description=..."``).
        The value is read as a TOML value, or as a plain string if it is not
        one (so ``base.preset=160-grit`` works).
    source : str
        Option name used in error messages, e.g. ``"--set model.f4: ..."``.

    Returns
    -------
    Case
        Validated exactly as a file would be; ``source`` is kept.

    Notes
    -----
    Setting ``<section>.preset`` selects that preset afresh: the section's
    other values are dropped (they were the old preset's, resolved), except
    those set by earlier assignments in the same call. Setting one spelling
    of a quantity (``material.diameter_mm``) replaces the others.

    Raises
    ------
    CaseError
        On a malformed assignment or an invalid resulting case.
    """
    raw = case.to_dict()
    loc = _Locator(case.source)
    for text in assignments:
        lhs, eq, rhs = text.partition("=")
        parts = [part.strip() for part in lhs.split(".")]
        if (
            not eq
            or not all(parts)
            or len(parts) > 2
            or (len(parts) == 1 and parts[0] not in _TOP_LEVEL)
        ):
            raise CaseError(f"{source}: expected section.key=value, got {text!r}")
        where = f"{source} {'.'.join(parts)}"
        if len(parts) == 1:
            (key,) = parts
            raw[key] = _parse_override_value(rhs, _TOP_LEVEL[key])
            loc.overrides[(None, key)] = where
            continue
        section, key = parts
        if section in _TOP_LEVEL:
            raise CaseError(f"{where}: '{section}' is a top-level key, not a section")
        spec = _SECTIONS.get(section)
        table = raw.setdefault(section, {})
        kspec = None
        if spec is not None:
            for canonical, candidate in spec.keys.items():
                names = [n for n, _ in _spellings(canonical, candidate)]
                if key in names:
                    kspec = candidate
                    for other in names:
                        if other != key and not loc.is_override(section, other):
                            table.pop(other, None)
            if key == "preset" and spec.presets is not None:
                for other in list(table):
                    if other != "preset" and not loc.is_override(section, other):
                        del table[other]
        table[key] = _parse_override_value(rhs, kspec)
        loc.overrides[(section, key)] = where
    return _build_case(raw, loc, default_name=case.name)


def with_free_surface(case: Case, name: str, source: str = "--set") -> Case:
    """The case with free-surface condition ``name`` and the [model] options that condition needs
    (:data:`FREE_SURFACE_NEEDS`), validated as :func:`apply_overrides` does; errors name ``source``."""
    needs = FREE_SURFACE_NEEDS.get(name, {})
    return apply_overrides(case, [f"model.free_surface={name}"]
                           + [f"model.{key}={str(value).lower()}" for key, value in needs.items()], source=source)


def _decimal(text: str, whole: str) -> Decimal:
    item = text.strip()
    context = "" if item == whole.strip() else f" in {whole!r}"
    try:
        value = Decimal(item)
    except InvalidOperation:
        raise ValueError(f"not a number: {item!r}{context}") from None
    if not value.is_finite():
        raise ValueError(f"not a finite number: {item!r}{context}")
    return value


def parse_theta_values(text: str) -> tuple[float, ...]:
    """Parse a list of inclinations from the command line or a case file.

    Parameters
    ----------
    text : str
        ``"start:stop:step"`` (stop included when it lies on the grid, to
        within 1e-9 of a step), ``"a,b,c"``, a single number, or a comma
        list mixing numbers and ranges. Angles in degrees.

    Returns
    -------
    tuple of float
        In the order given. Ranges are computed in decimal arithmetic, so
        ``"15:18:0.7"`` gives 17.8, not 17.799999999999997.

    Raises
    ------
    ValueError
        On an empty string or item, a non-number, step <= 0, start > stop,
        or more than 10 000 values.
    """
    if not isinstance(text, str):
        raise ValueError(f"expected a string of angles, got {_describe(text)}")
    if not text.strip():
        raise ValueError("empty list of angles: expected 'start:stop:step', 'a,b,c' or one number")
    values: list[float] = []
    for item in text.split(","):
        if not item.strip():
            raise ValueError(f"empty item in angle list {text!r}")
        if ":" not in item:
            values.append(float(_decimal(item, text)))
            continue
        parts = item.split(":")
        if len(parts) != 3:
            raise ValueError(f"angle range {item.strip()!r} must have the form start:stop:step")
        start, stop, step = (_decimal(part, text) for part in parts)
        if step <= 0:
            raise ValueError(f"angle range {item.strip()!r}: step must be > 0, got {step}")
        if start > stop:
            raise ValueError(f"angle range {item.strip()!r}: start {start} is greater than stop {stop}")
        steps = (stop - start) / step
        count = int(steps + Decimal("1e-9")) + 1
        if len(values) + count > _MAX_ANGLES:
            raise ValueError(f"angle list {text!r} has more than {_MAX_ANGLES} values")
        grid = [float(start + k * step) for k in range(count)]
        if abs(steps - (count - 1)) <= Decimal("1e-9"):
            grid[-1] = float(stop)
        values.extend(grid)
    if len(values) > _MAX_ANGLES:
        raise ValueError(f"angle list {text!r} has more than {_MAX_ANGLES} values")
    return tuple(values)


def parse_feed_steps(text: str) -> tuple[tuple[float, float], ...]:
    """Parse a feed schedule ``"0:5, 60:19, 200:12"``: ṁ* = FEED from each TIME on.

    Parameters
    ----------
    text : str
        Comma-separated ``TIME:FEED`` pairs; times [(d/g)^½] increasing from
        0, feeds ṁ* ≥ 0 [-].

    Returns
    -------
    tuple of (float, float)

    Raises
    ------
    ValueError
        With a one-line reason.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError("expected 'TIME:FEED, TIME:FEED, ...', e.g. '0:5, 60:19'")
    out: list[tuple[float, float]] = []
    for item in text.split(","):
        parts = item.split(":")
        if len(parts) != 2:
            raise ValueError(f"item {item.strip()!r}: expected TIME:FEED, e.g. '60:19'")
        try:
            t, q = float(_decimal(parts[0], text)), float(_decimal(parts[1], text))
        except ValueError:
            raise ValueError(f"item {item.strip()!r}: TIME and FEED must be finite numbers") from None
        if q < 0:
            raise ValueError(f"item {item.strip()!r}: the feed must be >= 0")
        if out and t <= out[-1][0]:
            raise ValueError(f"item {item.strip()!r}: times must increase")
        out.append((t, q))
    if out[0][0] != 0.0:
        raise ValueError(f"the first time must be 0 (the feed from the start), got {out[0][0]:g}")
    return tuple(out)
