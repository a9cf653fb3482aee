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
    (out / "inclinations" / "theta-16" / f"{STAGE_PREFIX}y").mkdir(parents=True)
    (out / "mine" / f"{STAGE_PREFIX}z").mkdir(parents=True)  # a folder chute does not make: not looked into
    (tmp_path / ".out.ab12cd34").mkdir()                     # beside the folder: not chute's to judge
    with OutputFolder(out, "--out out"):
        pass
    assert not (out / f"{STAGE_PREFIX}abc").exists() and not (out / "inclinations" / f"{STAGE_PREFIX}x").exists()
    assert not (out / "inclinations" / "theta-16" / f"{STAGE_PREFIX}y").exists()
    assert (out / "mine" / f"{STAGE_PREFIX}z").exists() and (tmp_path / ".out.ab12cd34").exists()


def test_a_nested_output_folder_of_a_live_run_is_left_alone(tmp_path):
    outer, inner = tmp_path / "o", tmp_path / "o" / "inclinations"
    with OutputFolder(inner, "--out o/inclinations"):
        with staged_directory(inner) as stage:
            with OutputFolder(outer, "--out o"):
                pass
            assert stage.exists()  # the inner run's staging folder survived the outer run's opening
            (stage / "a.csv").write_text("1")
    assert (inner / "a.csv").exists()


def test_two_runs_starting_on_a_fresh_folder_never_remove_each_others(tmp_path):
    import pytest

    from chutecli.errors import OutputError

    out = tmp_path / "new" / "o"
    with OutputFolder(out, "--out o"):
        second = OutputFolder(out, "--out o")
        second._created = []
        with pytest.raises(OutputError, match="another chute run"):
            second.__enter__()
        assert out.exists() and (out / ".chute.lock").exists()  # the winner's folder and lock remain


def test_a_failed_resumed_run_keeps_the_results_it_reused(tmp_path):
    out = tmp_path / "o"
    with OutputFolder(out, "--out o"):
        with staged_directory(out / "inclinations" / "theta-16") as stage:
            for name in ("curves.csv", "jumps.csv", "result.json"):
                (stage / name).write_text("x")
    (out / "inclinations" / "theta-16" / "notes.txt").write_text("mine")
    try:
        with OutputFolder(out, "--out o") as folder:
            folder.keep(out / "inclinations" / "theta-16")
            with staged_directory(out / "inclinations" / "theta-17") as stage:
                (stage / "curves.csv").write_text("y")
            raise OSError(28, "No space left on device")
    except OSError:
        pass
    assert sorted(p.name for p in (out / "inclinations" / "theta-16").iterdir()) == [
        "curves.csv", "jumps.csv", "notes.txt", "result.json"]
    assert not (out / "inclinations" / "theta-17").exists()  # what the failed run wrote is gone
    with OutputFolder(out, "--out o") as folder:  # a resumed run keeps only chute's files of theta-16
        folder.keep(out / "inclinations" / "theta-16")
    assert "inclinations/theta-16/notes.txt" not in json.loads((out / MANIFEST).read_text())["files"]


def test_an_interrupted_run_lists_what_it_finished(tmp_path):
    out = tmp_path / "o"
    with OutputFolder(out, "--out o"):
        with staged_directory(out) as stage:
            (stage / "old.csv").write_text("1")
    try:
        with OutputFolder(out, "--out o"):
            with staged_directory(out / "inclinations" / "theta-18") as stage:
                (stage / "curves.csv").write_text("2")
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    listed = json.loads((out / MANIFEST).read_text())["files"]
    assert listed == ["inclinations/theta-18/curves.csv", "old.csv"]
    with OutputFolder(out, "--out o"):  # the next complete run replaces both
        with staged_directory(out) as stage:
            (stage / "new.csv").write_text("3")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [MANIFEST, "new.csv"]
