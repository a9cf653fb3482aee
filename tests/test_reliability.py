"""The README's promises under hostile input (issue 13): one item of the issue per test group.

Bad input → one line naming the file or option, exit 2, nothing written; no
solution → exit 1, nothing written; an output folder holds one run's files;
no traceback.  Each test reproduces a case the hostile run found.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

import chutecli
from chutecli.errors import ArgumentError, ArgumentTypeError, CaseError, ChuteError
from chutecli.output.files import LOCK, MANIFEST, STAGE_PREFIX, OutputFolder
from cli_support import REPO, SMOOTH, err_lines, invoke, listing, plain

FAST = ["-n", "41", "--no-plot"]


def one_error_line(result, code=2):
    """Exit ``code`` with exactly one line on stderr, starting 'error:'."""
    lines = err_lines(result)
    assert result.exit_code == code, (result.exit_code, result.stdout, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("error:"), lines
    return lines[0]


def everything(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in Path(folder).rglob("*"))


# 1. The case name is a label; the default output path stays under ./chute-out/ ---------------------------

@pytest.mark.parametrize("name", ["x/../../y", "/tmp/abs", "..", ".", ".hidden", "a\nb", "a\x00b", "x" * 300,
                                  " padded"])
def test_a_name_that_would_leave_the_output_folder_is_refused(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    case = tmp_path / "case.toml"
    case.write_text(SMOOTH.read_text(encoding="utf-8").replace('name = "jnj1990-smooth"', f"name = {json.dumps(name)}")
                    if 'name = "jnj1990-smooth"' in SMOOTH.read_text(encoding="utf-8")
                    else f"name = {json.dumps(name)}\n" + SMOOTH.read_text(encoding="utf-8"), encoding="utf-8")
    for command in (["solve", case, *FAST], ["sweep", case, "--theta", "16", "--hd", "9:10", *FAST]):
        result = invoke(command)
        line = one_error_line(result)
        assert "name" in line
        assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]


def test_a_file_stem_that_is_no_label_is_made_one(tmp_path):
    odd = tmp_path / ".odd\tname.toml"
    odd.write_text(SMOOTH.read_text(encoding="utf-8").replace('name = "jnj1990-smooth"\n', ""), encoding="utf-8")
    case = chutecli.load_case(odd)
    assert case.name == "odd_name"  # the leading dot dropped, the tab made '_'



# 2. An unusable --out fails before the work, in one line ----------------------------------------------------

@pytest.mark.parametrize("how", ["file-parent", "virtual-fs", "set-directory"])
def test_an_unusable_output_folder_is_refused_before_computing(tmp_path, monkeypatch, how):
    calls = []
    monkeypatch.setattr("chutecli.cli.solve.solve_case", lambda *a, **k: calls.append(1))
    (tmp_path / "f").write_text("a file")
    opts = {"file-parent": ["--out", tmp_path / "f" / "sub"], "virtual-fs": ["--out", "/proc/chutecli-test/x"],
            "set-directory": ["--set", "output.directory=/proc/chutecli-test"]}[how]
    for command in (["solve", *FAST, *opts], ["sweep", "--theta", "16", *FAST, *opts]):
        line = one_error_line(invoke(command))
        assert "--out" in line or "output.directory" in line
    assert calls == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_compare_refuses_an_unusable_output_folder(tmp_path):
    (tmp_path / "f").write_text("a file")
    data = REPO / "tests" / "data" / "synthetic_smooth.csv"
    line = one_error_line(invoke(["compare", "--data", data, "--out", tmp_path / "f" / "x", "-n", "21"]))
    assert "--out" in line and "not a folder" in line


# 3. Numerical options are bounded where an answer stops being one -------------------------------------------

@pytest.mark.parametrize("setting, key", [("numerics.tolerance=0.5", "numerics.tolerance"),
                                          ("numerics.tolerance=1", "numerics.tolerance"),
                                          ("numerics.grid_points=10000000000", "numerics.grid_points"),
                                          ("numerics.max_iterations=100000000", "numerics.max_iterations"),
                                          ("numerics.lock_smoothing=5", "numerics.lock_smoothing"),
                                          ("flow.H_over_d=1e300", "flow.H_over_d"),
                                          ("sweep.H_over_d_max=1e300", "sweep.H_over_d_max")])
def test_numerical_options_out_of_range_are_refused(tmp_path, setting, key):
    line = one_error_line(invoke(["solve", *FAST, "--set", setting, "--out", tmp_path / "o"]))
    assert key in line and "must be in" in line
    assert not (tmp_path / "o").exists()


# 4. One run's files, and one run at a time -----------------------------------------------------------------

def test_a_second_run_replaces_the_first_runs_files(tmp_path):
    out = tmp_path / "X"
    assert invoke(["solve", "-n", "41", "--out", out]).exit_code == 0
    assert listing(out) == ["profile.csv", "profile.png", "summary.json"]
    assert invoke(["solve", "-n", "41", "--theta", "17", "--no-plot", "--out", out]).exit_code == 0
    assert listing(out) == ["profile.csv", "summary.json"]  # the 16° profile.png is gone
    assert invoke(["solve", "-n", "41", "--hd", "10.3", "--all", "--no-plot", "--out", out]).exit_code == 0
    many = listing(out)
    assert "solutions.csv" in many and "profile.csv" not in many
    assert invoke(["solve", "-n", "41", "--no-plot", "--out", out]).exit_code == 0
    assert listing(out) == ["profile.csv", "summary.json"]  # no solutions.csv, profile-k.csv
    assert [p.name for p in tmp_path.iterdir()] == ["X"]
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [MANIFEST]


def test_files_no_run_wrote_are_left_alone(tmp_path):
    out = tmp_path / "X"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert invoke(["solve", *FAST, "--out", out]).exit_code == 0
    assert invoke(["solve", *FAST, "--theta", "17", "--out", out]).exit_code == 0
    assert (out / "notes.txt").read_text() == "mine"


def test_a_second_writer_of_the_same_folder_is_refused(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr("chutecli.cli.solve.solve_case", lambda *a, **k: calls.append(1))
    out = tmp_path / "X"
    with OutputFolder(out, "--out X"):
        assert (out / LOCK).exists()
        line = one_error_line(invoke(["solve", *FAST, "--out", out]))
        assert "another chute run" in line and str(os.getpid()) in line
        line = one_error_line(invoke(["sweep", "--theta", "16", *FAST, "--out", out]))
        assert "another chute run" in line
    assert calls == []
    assert not (out / LOCK).exists()


def test_the_lock_is_the_kernels_so_a_dead_holder_does_not_block(tmp_path):
    out = tmp_path / "X"
    out.mkdir()
    (out / LOCK).write_text("99999999")  # a lock file left by a killed run: nobody holds the flock
    with OutputFolder(out, "--out X") as folder:
        fd = os.open(out / LOCK, os.O_RDWR)
        try:
            with pytest.raises(OSError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
        assert folder.root == out


def test_a_failed_run_removes_what_it_wrote_and_the_folder_it_made(tmp_path):
    out = tmp_path / "deep" / "X"
    with pytest.raises(RuntimeError):
        with OutputFolder(out, "--out X"):
            from chutecli.output.files import staged_directory

            with staged_directory(out) as stage:
                (stage / "a.csv").write_text("1")
            assert (out / "a.csv").exists()
            raise RuntimeError("the run failed")
    assert list(tmp_path.iterdir()) == []


# 5. A sweep that finds nothing anywhere exits 1 and writes nothing ------------------------------------------

@pytest.mark.parametrize("theta, why", [("10", "wall friction angle"), ("45", "steep")])
def test_a_sweep_with_no_solution_anywhere_exits_1_and_writes_nothing(tmp_path, theta, why):
    out = tmp_path / "o"
    result = invoke(["sweep", "--theta", theta, "--hd", "1:4", "-n", "21", "--no-plot", "--out", out])
    assert result.exit_code == 1, result.stderr
    text = plain(result.stderr)
    assert "no steady solution found" in text and why in text and "nothing written" in text
    assert not out.exists() and list(tmp_path.iterdir()) == []


# 6. No traceback: huge values, odd names, files that are not files ------------------------------------------

def test_huge_depth_is_refused_from_every_entry(tmp_path):
    assert "--hd" in one_error_line(invoke(["solve", *FAST, "--hd", "1e300", "--out", tmp_path / "o"]))
    assert "--hd" in one_error_line(invoke(["sweep", *FAST, "--theta", "16", "--hd", "1:1e300",
                                            "--out", tmp_path / "o"]))
    with pytest.raises(CaseError, match="H_over_d"):
        chutecli.solve(chutecli.default_case(), H_over_d=1e300)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null", "/tmp"])
def test_a_case_file_that_is_not_a_regular_file_is_refused(path):
    line = one_error_line(invoke(["solve", path, *FAST]))
    assert path in line and ("not a regular file" in line or "folder" in line)


def test_a_huge_case_file_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(2 << 20)
    assert "too large" in one_error_line(invoke(["solve", big, *FAST]))


# 7. A killed sweep leaves no process and, after the next run, no temporary folder -----------------------

def _marked_processes(mark: str) -> list[int]:
    """The live processes started with ``CHUTECLI_TEST_MARK=mark``, except the first run's detached
    kernel compiler (``chutecli.warm_kernels --background``): on a cold numba cache (a fresh install, as
    in `.ci/run`) the sweep starts it on purpose to outlive the run and fill the cache for the next."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if f"CHUTECLI_TEST_MARK={mark}".encode() in (entry / "environ").read_bytes().split(b"\0"):
                if b"chutecli.warm_kernels" in (entry / "cmdline").read_bytes().split(b"\0"):
                    continue
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; the workers die by PR_SET_PDEATHSIG")
def test_sigkill_during_a_parallel_sweep_leaves_no_process_and_the_next_run_no_debris(tmp_path):
    mark = uuid.uuid4().hex
    out = tmp_path / "out"
    env = {**os.environ, "CHUTECLI_TEST_MARK": mark}
    cmd = [sys.executable, "-m", "chutecli.cli", "sweep", "--theta", "15,15.5,16,16.5", "--hd", "5:30", "-n", "41",
           "--no-plot", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(_marked_processes(mark)) < 4 and time.monotonic() < deadline:  # chute, server, 2 workers
            time.sleep(0.2)
        assert len(_marked_processes(mark)) >= 4, "the workers never started"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        time.sleep(5.0)
        left = _marked_processes(mark)
        assert left == [], [Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ")[:300] for p in left]
    finally:
        for pid in _marked_processes(mark):
            os.kill(pid, signal.SIGKILL)
    # debris of dead runs: temporary folders in the folder and in its inclinations/
    (out / f"{STAGE_PREFIX}deadbeef").mkdir(parents=True, exist_ok=True)
    (out / "inclinations" / f"{STAGE_PREFIX}abcd1234").mkdir(parents=True, exist_ok=True)
    result = invoke(["sweep", "--theta", "16", "--hd", "9:10", *FAST, "--out", out])
    assert result.exit_code == 0, result.stderr
    hidden = [p for p in tmp_path.rglob(".*") if p.name != MANIFEST]
    assert hidden == []


# 8. The Python API checks its arguments before any work, naming them --------------------------------------

@pytest.mark.parametrize("kwargs, error, text", [
    ({"grid_points": 0}, ArgumentError, "solve: grid_points: must be in [3, 20001], got 0"),
    ({"grid_points": 41.7}, ArgumentTypeError, "solve: grid_points: expected an integer"),
    ({"grid_points": "41"}, ArgumentTypeError, "solve: grid_points: expected an integer"),
    ({"grid_points": True}, ArgumentTypeError, "got bool True"),
    ({"start": ""}, ArgumentError, "solve: start: must be one of"),
    ({"start": "middle"}, ArgumentError, "solve: start: must be one of"),
    ({"scan": {"n_scna": 10}}, ArgumentError, "solve: scan: unknown key(s) 'n_scna'"),
    ({"theta_deg": 95}, CaseError, "solve: theta_deg: must be in (0, 90)"),
    ({"initial": "warm"}, ArgumentTypeError, "solve: initial: expected a Solution"),
])
def test_solve_rejects_bad_arguments_before_any_work(monkeypatch, kwargs, error, text):
    monkeypatch.setattr("chutecli.api._converge_seeds", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(error) as info:
        chutecli.solve(chutecli.default_case(), **kwargs)
    assert text in str(info.value) and "\n" not in str(info.value)
    assert isinstance(info.value, ChuteError)
    assert isinstance(info.value, ValueError if error is not ArgumentTypeError else TypeError)


def test_solve_of_a_path_says_to_load_the_case():
    with pytest.raises(ArgumentTypeError, match=r"load_case"):
        chutecli.solve("cases/jnj1990-smooth.toml")
    with pytest.raises(ArgumentTypeError, match=r"find_solutions: case"):
        chutecli.find_solutions("cases/jnj1990-smooth.toml")


def test_a_case_changed_behind_validation_is_validated_again():
    case = chutecli.default_case()
    bad = dataclasses.replace(case, material=dataclasses.replace(case.material, restitution=5.0))
    with pytest.raises(CaseError, match=r"material.restitution: must be in \(0, 1\], got 5.0"):
        chutecli.solve(bad)
    bad = dataclasses.replace(case, numerics=dataclasses.replace(case.numerics, method="bogus"))
    with pytest.raises(CaseError, match=r"numerics.method"):
        chutecli.find_solutions(bad)


# 9. Messages: one line for every usage error; what was wrong, said plainly ---------------------------------

@pytest.mark.parametrize("args, option", [
    (["solve", "--theta", "a"], "--theta"), (["solve", "--start", "foo"], "--start"),
    (["solve", "--mdot", "0"], "--mdot"), (["solve", "-n", "1"], "--grid-points"),
    (["solve", "-n", "100000"], "--grid-points"), (["solve", "--method", "foo"], "--method"),
    (["sweep", "--theta", "1:x"], "--theta"), (["sweep", "--hd", "5"], "--hd"),
    (["sweep", "--jobs", "0"], "--jobs"), (["solve", "--bogus"], "--bogus"),
    (["profiles", "--hd", "a,b"], "--hd"), (["fit", "--data", "x.csv", "--grid", "99"], "--grid"),
])
def test_usage_errors_are_one_line_naming_the_option(tmp_path, args, option):
    line = one_error_line(invoke([*args, "--out", tmp_path / "o"] if args[0] != "fit" else args))
    assert option in line
    assert not (tmp_path / "o").exists()


def test_method_errors_name_the_method_option():
    line = one_error_line(invoke(["solve", "--method", "foo", *FAST]))
    assert line.startswith("error: --method:") and "numerics.method" not in line


def test_a_byte_order_mark_in_a_case_file_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + SMOOTH.read_bytes())
    assert chutecli.load_case(path) == dataclasses.replace(chutecli.load_case(SMOOTH), source=str(path),
                                                           name=chutecli.load_case(SMOOTH).name)


@pytest.mark.parametrize("text, why", [
    ("theta_deg;m_T_star;mdot_star\n16;5;10\n", "semicolons"),
    ("theta_deg\tm_T_star\tmdot_star\n16\t5\t10\n", "tabs"),
    ("theta_deg,m_T_star,mdot_star\n1_6,5,10\n", "'1_6' is not a number"),
    ('theta_deg,m_T_star,mdot_star,source\n16,5,10,"open\n', "unterminated quote"),
    ("theta_deg,m_T_star,mdot_star\n16,nan,10\n", "not a finite number"),
])
def test_bad_measurement_files_say_what_is_wrong(tmp_path, text, why):
    from chutecli.data import read_curve_data

    path = tmp_path / "d.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(chutecli.DataError) as info:
        read_curve_data(path, chutecli.default_case())
    assert why in str(info.value) and str(path) in str(info.value)


def test_a_stalled_newton_says_the_tolerance_is_below_round_off():
    from chutecli.api import _stall_hint
    from chutecli.case import apply_overrides

    case = apply_overrides(chutecli.default_case(), ["numerics.tolerance=1e-13"])
    assert "round-off floor" in _stall_hint(4.3e-11, case, 20001)
    assert _stall_hint(1e-3, case, 161) == ""  # far from the tolerance: something else is wrong


def test_the_first_run_hint_is_only_shown_when_the_kernels_are_not_cached(monkeypatch):
    from chutecli import cli
    from chutecli.numerics import compiled

    monkeypatch.setattr(compiled, "wanted", lambda: True)
    monkeypatch.setattr(compiled, "cached", lambda: True)
    assert cli._first_run_hint() == "" and cli._first_run_hint(progress=True) == ""
    monkeypatch.setattr(compiled, "cached", lambda: False)
    assert "compil" in cli._first_run_hint(progress=True)


def test_an_unexpected_exception_is_one_line_with_exit_70(monkeypatch, tmp_path):
    monkeypatch.delenv("CHUTECLI_DEBUG", raising=False)

    def broken(*a, **k):
        raise ZeroDivisionError("a defect")
    monkeypatch.setattr("chutecli.cli.solve.solve_case", broken)
    result = invoke(["solve", *FAST, "--out", tmp_path / "o"])
    line = one_error_line(result, code=70)
    assert "internal error" in line and "ZeroDivisionError" in line and "Traceback" not in result.stderr
    assert not (tmp_path / "o").exists()


# 10. Big inputs are refused at a documented limit, and progress shows off a terminal ------------------------

def test_too_many_inclinations_in_a_data_file_are_refused(tmp_path):
    from chutecli.data import MAX_INCLINATIONS

    path = tmp_path / "many.csv"
    rows = "\n".join(f"{10 + 0.01 * k:.2f},5,10" for k in range(MAX_INCLINATIONS + 1))
    path.write_text("theta_deg,m_T_star,mdot_star\n" + rows + "\n", encoding="utf-8")
    line = one_error_line(invoke(["compare", "--data", path, "--out", tmp_path / "o"]))
    assert "distinct inclinations" in line and str(MAX_INCLINATIONS) in line


def test_too_many_rows_are_refused(tmp_path):
    from chutecli.data import MAX_ROWS

    path = tmp_path / "rows.csv"
    path.write_text("theta_deg,m_T_star,mdot_star\n" + "16,5,10\n" * (MAX_ROWS + 1), encoding="utf-8")
    assert f"at most {MAX_ROWS}" in one_error_line(invoke(["compare", "--data", path, "--out", tmp_path / "o"]))


def test_a_sweep_off_a_terminal_prints_one_line_per_stage(tmp_path):
    result = invoke(["sweep", "--theta", "16", "--hd", "9:10", *FAST, "--out", tmp_path / "o"])
    assert result.exit_code == 0, result.stderr
    assert "tracing θ = 16° (1 of 1)" in plain(result.stderr)


# Found by the hostile run after the first fixes --------------------------------------------------------------

def test_a_manifest_entry_through_a_symlink_out_of_the_folder_is_not_followed(tmp_path):
    out, victim = tmp_path / "D", tmp_path / "victimdir"
    victim.mkdir()
    (victim / "victim.txt").write_text("keep me")
    assert invoke(["solve", *FAST, "--out", out]).exit_code == 0
    (out / "evil").symlink_to(victim)
    (out / MANIFEST).write_text(json.dumps({"files": ["evil/victim.txt", "profile.csv", "summary.json"]}))
    assert invoke(["solve", *FAST, "--theta", "17", "--out", out]).exit_code == 0
    assert (victim / "victim.txt").read_text() == "keep me"


@pytest.mark.parametrize("name", [MANIFEST, LOCK])
def test_a_folder_in_place_of_the_manifest_or_the_lock_is_one_line(tmp_path, name):
    out = tmp_path / "o"
    (out / name).mkdir(parents=True)
    assert name in one_error_line(invoke(["solve", *FAST, "--out", out]))
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_a_folder_in_place_of_a_result_file_is_one_line_and_nothing_stays(tmp_path):
    out = tmp_path / "o"
    (out / "profile.csv").mkdir(parents=True)
    result = invoke(["solve", *FAST, "--out", out])
    assert one_error_line(result, code=74).startswith("error: cannot write the results")
    assert sorted(p.name for p in out.iterdir()) == ["profile.csv"]


def test_an_output_path_through_a_link_and_dotdot_is_the_one_the_system_means(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "link").symlink_to(tmp_path / "a" / "b")
    result = invoke(["solve", *FAST, "--out", f"{tmp_path}/link/../out"])
    assert result.exit_code == 0, result.stderr
    assert listing(tmp_path / "a" / "out") == ["profile.csv", "summary.json"]


@pytest.mark.parametrize("args, option", [(["solve", "--all", "--mdot", "20"], "--all"),
                                          (["fit", "--data", "x.csv", "--vary", "e_w,,Fr"], "--vary")])
def test_contradictory_or_empty_options_are_refused(args, option):
    assert option in one_error_line(invoke([*args, *FAST[:2]] if args[0] == "solve" else args))


def test_api_wrong_types_are_type_errors_and_replaced_sections_are_caught():
    case = chutecli.default_case()
    for kwargs in ({"theta_deg": "x"}, {"H_over_d": [10]}, {"theta_deg": True}):
        with pytest.raises(ArgumentTypeError):
            chutecli.solve(case, **kwargs)
    with pytest.raises(ArgumentTypeError, match=r"case\.material: expected a Material"):
        chutecli.solve(dataclasses.replace(case, material=None))
    with pytest.raises(ArgumentError, match="lnT_range"):
        chutecli.solve(case, scan={"lnT_range": (-1e308, 1e308)})


# Found by the second hostile run -------------------------------------------------------------------------

@pytest.mark.parametrize("link", ["inclinations", "inclinations/theta-16"])
def test_a_sweep_never_writes_through_a_link_out_of_its_folder(tmp_path, link):
    out, ext = tmp_path / "o", tmp_path / "ext"
    ext.mkdir()
    (out / link).parent.mkdir(parents=True, exist_ok=True)
    (out / link).symlink_to(ext)
    result = invoke(["sweep", "--theta", "16", "--hd", "9:10", *FAST, "--out", out])
    assert "link" in one_error_line(result)
    assert list(ext.iterdir()) == []


def test_a_dangling_link_as_output_folder_is_refused(tmp_path):
    (tmp_path / "dl").symlink_to(tmp_path / "nowhere" / "x")
    assert "broken symbolic link" in one_error_line(invoke(["solve", *FAST, "--out", tmp_path / "dl"]))
    assert not (tmp_path / "nowhere").exists()


def test_a_deeply_nested_case_file_is_one_line(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("name = 'x'\n[sweep]\ntheta_deg = " + "[" * 5000 + "]" * 5000 + "\n", encoding="utf-8")
    assert "nested too deeply" in one_error_line(invoke(["solve", path, *FAST]))


@pytest.mark.parametrize("kwargs, error", [({"length": -1}, ArgumentError), ({"length": 1e-300}, ArgumentError),
                                           ({"duration": float("nan")}, ArgumentError), ({"cells": 0}, ArgumentError),
                                           ({"cells": 2.5}, ArgumentTypeError), ({"length": "100"}, ArgumentTypeError),
                                           ({"entry": "x"}, ArgumentError), ({"feed": 3}, ArgumentTypeError)])
def test_transient_arguments_are_checked_before_any_work(monkeypatch, kwargs, error):
    monkeypatch.setattr("chutecli.analysis.curves.curves_for", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(error):
        chutecli.transient(chutecli.default_case(), **{"feed": "0:10", **kwargs})


def test_sweep_checkpoint_type_is_checked_first(monkeypatch):
    monkeypatch.setattr("chutecli.analysis.inclination.sweep_inclination", lambda *a, **k: pytest.fail("work started"))
    with pytest.raises(ArgumentTypeError, match="checkpoint"):
        chutecli.sweep(chutecli.default_case(), theta_deg=16, checkpoint=42)
