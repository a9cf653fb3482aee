"""Helpers shared by the CLI tests (not a test module)."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

from chutecli.cli import app

REPO = Path(__file__).resolve().parents[1]
SMOOTH = REPO / "cases" / "jnj1990-smooth.toml"
ROUGH = REPO / "cases" / "jnj1990-rough.toml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

_ANSI = re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]")


def plain(text: str) -> str:
    """Text without ANSI escapes (in case the environment forces colour)."""
    return _ANSI.sub("", text)


def invoke(args: list):
    result = CliRunner().invoke(app, [str(a) for a in args])
    # A crash inside the command shows up as exit code 1 with an exception:
    # never let that pass for "did not converge" or a clean exit.
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def listing(folder: Path) -> list[str]:
    """The names in an output folder, less the manifest every run leaves there
    (``.chute-manifest.json``, which must list exactly the run's files)."""
    from chutecli.output.files import MANIFEST

    folder = Path(folder)
    names = sorted(p.name for p in folder.iterdir() if p.name != MANIFEST)
    manifest = folder / MANIFEST
    if manifest.exists():
        import json

        files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
        on_disk = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                         if p.is_file() and p.name != MANIFEST)
        assert sorted(files) == on_disk, (files, on_disk)
    return names


def err_lines(result) -> list[str]:
    return [line for line in plain(result.stderr).strip().splitlines() if line.strip()]


def assert_nothing_written(tmp_path: Path, out: Path, allowed: set[str] = frozenset()):
    assert not out.exists()
    assert {p.name for p in tmp_path.iterdir()} <= set(allowed), list(tmp_path.iterdir())


def edited_case(tmp_path: Path, replacements: dict[str, str], name: str = "case.toml") -> Path:
    """cases/jnj1990-smooth.toml with each line starting with a key prefix replaced.

    A key the file leaves to its section's preset (``restitution = ``: table 2
    is written only in the presets) is added under that section's header."""
    from chutecli.case import _SECTIONS

    lines = SMOOTH.read_text(encoding="utf-8").splitlines()
    for prefix, new_line in replacements.items():
        hits = [i for i, line in enumerate(lines) if line.startswith(prefix)]
        key = prefix.partition("=")[0].strip()
        if not hits and prefix.rstrip().endswith("="):
            owners = [name for name, section in _SECTIONS.items() if section.presets is not None and key in section.keys]
            assert len(owners) == 1, f"{prefix!r} is in no line of {SMOOTH.name} and no preset section"
            lines.insert(lines.index(f"[{owners[0]}]") + 1, new_line)
            continue
        assert len(hits) == 1, f"{prefix!r} matches {len(hits)} lines of {SMOOTH.name}"
        lines[hits[0]] = new_line
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
