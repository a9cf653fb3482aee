"""Reading a case file, the built-in case, writing a case back as TOML."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: same parser, different name
    import tomli as tomllib  # type: ignore[no-redef]

import tomli_w

from chutecli.errors import CaseError

from .schema import _BUILTIN_SOURCE, MAX_CASE_FILE_BYTES, Case
from .validation import _build_case, _Locator


# ---------------------------------------------------------------------------
# Public entry points.
# ---------------------------------------------------------------------------


def read_small_file(p: Path, limit: int, error: Callable[[str], Exception], what: str) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; raises ``error(why)`` otherwise.

    Devices, pipes and folders are refused before reading (``/dev/zero``
    would never end), and so is a file larger than any sane input.
    """
    import os
    import stat

    try:
        info = os.stat(p)
    except FileNotFoundError:
        raise error("no such file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise error(f"cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"is a folder, expected {what}")
    if not stat.S_ISREG(info.st_mode):
        raise error(f"not a regular file (a device, pipe or socket), expected {what}")
    if info.st_size > limit:
        raise error(f"{info.st_size} bytes is too large for {what} (at most {limit} bytes)")
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"too large for {what} (at most {limit} bytes)")
    return data


def load_case(path: str | Path) -> Case:
    """Read and validate a TOML case file.

    Parameters
    ----------
    path : str or path-like
        The case file. It is named in error messages exactly as given.

    Returns
    -------
    Case
        With ``name`` defaulting to the file stem.

    Raises
    ------
    CaseError
        If the file is missing, unreadable, not TOML, or fails validation.
    """
    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        from chutecli.errors import ArgumentTypeError

        raise ArgumentTypeError(f"load_case: path: expected a file path (str or pathlib.Path), "
                                f"got {type(path).__name__}")
    source = str(path)
    p = Path(path)
    data = read_small_file(p, MAX_CASE_FILE_BYTES, lambda why: CaseError(f"{source}: {why}"), "a case file")
    try:
        # A UTF-8 byte-order mark (some Windows editors write one) is not TOML, but harmless.
        raw = tomllib.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise CaseError(f"{source}: not valid TOML: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise CaseError(f"{source}: not valid TOML for a case: nested too deeply") from None
    return _build_case(raw, _Locator(source), default_name=p.stem)


# The built-in case is written out as data (not read from cases/) so that it
# exists wherever the package is installed; a test keeps it equal to
# cases/jnj1990-smooth.toml.
_DEFAULT_CASE_DATA: dict[str, Any] = {
    "name": "jnj1990-smooth",
    "description": (
        "Built-in case: glass beads on a smooth aluminium base, "
        "Johnson, Nott & Jackson (1990) table 2; theta 16 deg, H/d 20"
    ),
    "material": {"preset": "jnj1990-glass-beads"},
    "base": {"preset": "smooth-aluminium"},
    "flow": {"theta_deg": 16.0, "H_over_d": 20.0},
    "sweep": {"theta_deg": "15:18:0.5", "H_over_d_min": 1.0, "H_over_d_max": 60.0},
}


def default_case() -> Case:
    """The built-in case: smooth-aluminium column of table 2, θ = 16°, H/d = 20.

    Returns
    -------
    Case
        Named "jnj1990-smooth", with source "<built-in>".
    """
    return _build_case(_DEFAULT_CASE_DATA, _Locator(_BUILTIN_SOURCE), "jnj1990-smooth")


def dump_case_toml(case: Case, path: str | Path) -> None:
    """Write the resolved case as TOML; :func:`load_case` reads it back equal.

    Parameters
    ----------
    case : Case
        The case to write.
    path : str or path-like
        Destination; missing parent directories are created.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = (
        f"# Resolved chutecli case '{case.name}' (from {case.source}).\n"
        "# Units are in the key names (CGS, as in Johnson, Nott & Jackson 1990).\n\n"
    )
    p.write_text(header + tomli_w.dumps(case.to_dict()), encoding="utf-8")
