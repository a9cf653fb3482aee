"""output/files.py: JSON conventions, atomic writes, staged folders."""

from __future__ import annotations

import json
import os

import numpy as np

from chutecli.output.files import MANIFEST, STAGE_PREFIX, OutputFolder, staged_directory, to_json, write_atomic


def test_json_has_no_nan_and_plain_numbers():
    text = to_json({"a": np.float64(1.5), "b": np.nan, "c": [np.int64(2), np.inf], "d": np.bool_(True),
                    "e": np.arange(2), 3: "key"})
    assert json.loads(text) == {"a": 1.5, "b": None, "c": [2, None], "d": True, "e": [0, 1], "3": "key"}
    assert text.endswith("\n")


def test_write_atomic_leaves_no_temporary_file_and_the_usual_mode(tmp_path):
    path = tmp_path / "sub" / "x.json"
    write_atomic(path, "hello")
    assert path.read_text() == "hello"
    assert [p.name for p in path.parent.iterdir()] == ["x.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_staged_folder_appears_whole_or_not_at_all(tmp_path):
    out = tmp_path / "out"
    try:
        with staged_directory(out) as stage:
            (stage / "a.csv").write_text("1")
            raise RuntimeError("the writer failed half way")
    except RuntimeError:
        pass
    assert [p.name for p in out.iterdir()] == []  # nothing moved, no staging folder left
    with staged_directory(out) as stage:
        (stage / "a.csv").write_text("1")
        (stage / "d").mkdir()
        (stage / "d" / "b.csv").write_text("2")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == ["a.csv", "d", "d/b.csv"]


def test_the_manifest_lists_the_runs_files_and_replaces_the_previous_runs(tmp_path):
    out = tmp_path / "out"
    with OutputFolder(out, "--out out"):
        with staged_directory(out) as stage:
            (stage / "one.csv").write_text("1")
            (stage / "two.csv").write_text("2")
    assert json.loads((out / MANIFEST).read_text())["files"] == ["one.csv", "two.csv"]
    with OutputFolder(out, "--out out"):
        with staged_directory(out) as stage:
            (stage / "two.csv").write_text("2 again")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "two.csv"]
    assert (out / "two.csv").read_text() == "2 again"


def test_a_manifest_edited_to_point_outside_is_not_followed(tmp_path):
    out = tmp_path / "out"
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out.mkdir()
    (out / MANIFEST).write_text(json.dumps({"files": ["../victim.txt", "/etc/hostname"]}))
    with OutputFolder(out, "--out out"):
        with staged_directory(out) as stage:
            (stage / "a.csv").write_text("1")
    assert victim.read_text() == "keep me"


def test_stale_temporary_folders_are_removed_when_the_folder_is_opened(tmp_path):
    out = tmp_path / "out"
    (out / f"{STAGE_PREFIX}abc").mkdir(parents=True)
    (out / "inclinations" / f"{STAGE_PREFIX}x").mkdir(parents=True)
    (tmp_path / ".out.ab12cd34").mkdir()       # an earlier version's staging folder beside the target
    (tmp_path / ".other.ab12cd34").mkdir()     # not this folder's: left alone
    with OutputFolder(out, "--out out"):
        pass
    assert not (out / f"{STAGE_PREFIX}abc").exists() and not (out / "inclinations" / f"{STAGE_PREFIX}x").exists()
    assert not (tmp_path / ".out.ab12cd34").exists() and (tmp_path / ".other.ab12cd34").exists()
