"""A first run does not wait for the compiler (issue 15): cold cache → numpy path now, kernels compiled for next time.

``chute`` sets CHUTECLI_FIRST_RUN=background (compiled.compile_in_background_when_cold): a
process that finds numba's cache without today's kernels (compiled.ready) answers on the numpy
path and starts chutecli/warm_kernels.py, detached, to fill the cache.  The answer is
the same either way to the precision the writers print.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from cli_support import REPO, SMOOTH, invoke
from kernel_support import kernels, needs_numba

from chutecli.numerics import compiled

pytestmark = needs_numba


@pytest.fixture
def mark(monkeypatch, tmp_path):
    """The ready mark moved to a temporary folder (the real cache is not touched)."""
    path = tmp_path / "kernels.ready"
    monkeypatch.setattr(compiled, "ready_mark", lambda: str(path))
    monkeypatch.setattr(compiled, "_in_tree_mark", lambda: str(path))
    return path


def _first_run_words(code):
    """What ``code`` prints, as words, run in a fresh interpreter as a first run would (no kernel or
    first-run setting inherited from the test process)."""
    env = {k: v for k, v in os.environ.items() if k not in ("CHUTECLI_KERNELS", "CHUTECLI_FIRST_RUN")}
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=300, check=True).stdout.split()


def test_a_cold_cache_answers_on_numpy_and_compiles_in_the_background(monkeypatch, mark):
    started = []
    monkeypatch.setattr(compiled, "_start_warm_process", lambda: started.append(True))
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "background")
    monkeypatch.setenv("CHUTECLI_KERNELS", "numba")  # restored after the test
    with kernels(True):
        assert not compiled.enabled()              # numpy path for this process ...
        assert started == [True]                   # ... and one compile started for the next
        assert os.environ["CHUTECLI_KERNELS"] == "numpy"  # ... and for the workers it starts
        assert compiled.cached()                   # so the CLI shows no "compiling" hint
    mark.write_text("ready\n")
    with kernels(True):
        assert compiled.enabled()                  # a warm cache: the kernels
    assert started == [True]
    mark.unlink()
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "compile")
    with kernels(True):
        assert compiled.enabled()                  # library use: compiles on first use, as before
    assert started == [True]


def test_a_cold_in_tree_cache_is_seen_without_numba(tmp_path):
    """An ordinary install (numba caches beside the sources): a first run's cold cache is found without
    importing numba or the kernel modules (~0.6 s CPU of a first run, issue 15), and the compile it
    starts runs at a lower priority (``--background``)."""
    code = ("import os, sys; os.environ['CHUTECLI_FIRST_RUN'] = 'background'\n"
            "from chutecli.numerics import compiled\n"
            f"compiled._in_tree_mark = lambda: {str(tmp_path / 'absent.ready')!r}\n"
            "started = []\n"
            "compiled._start_warm_process = lambda: started.append(True)\n"
            "print(compiled.enabled(), started, 'numba' in sys.modules, os.environ['CHUTECLI_KERNELS'])\n")
    out = _first_run_words(code)
    assert out == ["False", "[True]", "False", "numpy"]


def test_in_tree_mark_is_ready_mark_where_numba_caches_beside_the_sources(monkeypatch, tmp_path):
    """The guess without numba names numba's own answer (the real ready_mark) or declines."""
    guess = compiled._in_tree_mark()
    if guess is not None:
        assert guess == compiled.ready_mark()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert compiled._in_tree_mark() is None


def test_the_background_compile_lowers_its_priority(monkeypatch, mark):
    from chutecli import warm_kernels as warm

    niced = []
    monkeypatch.setattr(warm.os, "nice", lambda k: niced.append(k))
    monkeypatch.setattr(warm, "warm", lambda: None)
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "compile")
    with kernels(True):
        assert warm.main() == 0 and niced == []              # run by hand: as it is
        mark.unlink()
        assert warm.main(background=True) == 0 and niced == [warm.BACKGROUND_NICENESS]


def test_workers_get_the_same_decision_as_this_process(monkeypatch, mark):
    """process_pool's setting for the workers: enabled()'s answer, taken without numba when it can be."""
    started = []
    monkeypatch.setattr(compiled, "_start_warm_process", lambda: started.append(True))
    monkeypatch.setenv("CHUTECLI_KERNELS", "numba")  # restored after the test
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "background")
    for ready_beside in (False, True):
        monkeypatch.setattr(compiled, "_ready_beside_sources", lambda: ready_beside)
        for warm in (False, True):
            if warm:
                mark.write_text("ready\n")
            elif mark.exists():
                mark.unlink()
            with kernels(True):
                # the mark beside the sources is the real one wherever numba caches there, so a
                # True from it comes only with a warm cache
                if ready_beside and not warm:
                    continue
                assert compiled.enabled_for_workers() is warm
                assert compiled.enabled() is warm
    assert started  # the cold case went through enabled(), which starts the compile
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "compile")
    with kernels(True):
        assert compiled.enabled_for_workers()  # a compile in the workers, as before the first-run change
    with kernels(False):
        assert not compiled.enabled_for_workers()


def test_the_workers_decision_needs_no_numba_in_this_process_when_the_cache_is_warm():
    """A --jobs parent runs no kernel: importing numba there only delayed the first worker (issue 16)."""
    code = ("import os, sys; os.environ['CHUTECLI_FIRST_RUN'] = 'background'\n"
            "from chutecli.numerics import compiled\n"
            "beside, cold = compiled._ready_beside_sources(), compiled._cold_in_tree()\n"
            "print(beside, cold, compiled.enabled_for_workers(), 'numba' in sys.modules)\n"
            "mark = compiled.ready_mark()\n"
            "inside = mark is not None and os.path.dirname(mark) == os.path.join(os.path.dirname(compiled.__file__), '__pycache__')\n"
            "print(inside, compiled.ready())\n")
    out = _first_run_words(code)
    beside, cold, for_workers, numba_loaded, inside, ready = (w == "True" for w in out)
    if inside:  # numba caches beside the sources here: the fast look agrees with numba's
        assert beside == ready
        assert cold == (not ready)
    if beside:
        assert for_workers and not numba_loaded
    elif cold:
        assert not for_workers and not numba_loaded  # certainly cold, seen without numba (issue 15)
    else:
        assert numba_loaded  # it had to ask numba


def test_the_cli_asks_for_background_compiles_and_keeps_an_explicit_choice(monkeypatch):
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "")  # so that monkeypatch restores the variable after the test
    monkeypatch.delenv("CHUTECLI_FIRST_RUN")
    compiled.compile_in_background_when_cold()
    assert os.environ["CHUTECLI_FIRST_RUN"] == "background"
    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "compile")
    compiled.compile_in_background_when_cold()
    assert os.environ["CHUTECLI_FIRST_RUN"] == "compile"


def test_one_compile_at_a_time_and_the_mark_only_after_all_compiled(monkeypatch, mark):
    from chutecli import warm_kernels as warm

    monkeypatch.setenv("CHUTECLI_FIRST_RUN", "compile")  # warm.main sets it; restored after the test

    def must_not_run():
        raise AssertionError("a second compile while one holds the lock")

    monkeypatch.setattr(warm, "warm", must_not_run)
    with kernels(True), open(str(mark) + ".lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)                 # another process compiling
        assert warm.main() == 0
        assert not mark.exists()
    ran = []

    def fails_half_way():
        ran.append(True)
        raise KeyboardInterrupt  # as if killed: no mark

    monkeypatch.setattr(warm, "warm", fails_half_way)
    with kernels(True), pytest.raises(KeyboardInterrupt):
        warm.main()
    assert ran and not mark.exists()
    monkeypatch.setattr(warm, "warm", lambda: None)
    with kernels(True):
        assert warm.main() == 0                          # the lock of the "killed" one is free again
        assert mark.read_text().strip() == compiled.sources_digest()
        assert compiled.ready()


def _solve_outputs(out):
    result = invoke(["solve", SMOOTH, "--out", out])
    assert result.exit_code == 0, result.output
    files = {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.suffix == ".csv"}
    summary = json.loads((out / "summary.json").read_text())
    return result.stdout, files, summary


def _numbers(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _numbers(v, f"{prefix}.{k}")
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _numbers(v, f"{prefix}[{i}]")
    else:
        yield prefix, tree


def test_the_answer_is_the_same_with_kernels_and_on_the_numpy_path(tmp_path):
    """What ``chute solve`` prints is identical on both paths, and the CSVs it writes (%.10g) to their
    last digit but for rare rounding-boundary flips; summary.json carries full doubles, where the two
    agree to round-off (Newton's last iterate)."""
    with kernels(True):
        assert compiled.enabled()
        out_k, csv_k, sum_k = _solve_outputs(tmp_path / "kernels")
    with kernels(False):
        out_n, csv_n, sum_n = _solve_outputs(tmp_path / "numpy")
    # rich wraps a long output path at the terminal width, and "numpy" is shorter than "kernels":
    # compare every character but the whitespace rich puts where it breaks the lines
    assert "".join(out_n.replace("numpy", "kernels").split()) == "".join(out_k.split())
    assert csv_k.keys() == csv_n.keys() and csv_k
    for name in csv_k:
        # The two paths agree to round-off (~1e-13), so a number printed with 10 digits can differ in
        # its last digit where that round-off straddles a rounding boundary (1 number in ~9600 of
        # profile.csv on the 641-point grid); anything more than one unit in that digit is a real difference.
        rows_k, rows_n = csv_k[name].decode().splitlines(), csv_n[name].decode().splitlines()
        assert rows_k[0] == rows_n[0] and len(rows_k) == len(rows_n), name
        flips = 0
        for row_k, row_n in zip(rows_k[1:], rows_n[1:]):
            for a, b in zip(row_k.split(","), row_n.split(",")):
                if a != b:
                    flips += 1
                    assert abs(float(a) - float(b)) <= 1.01e-9 * abs(float(a)), (name, a, b)
        assert flips <= 1e-3 * len(rows_k) * rows_k[0].count(","), (name, flips)
    flat_k, flat_n = dict(_numbers(sum_k)), dict(_numbers(sum_n))
    assert flat_k.keys() == flat_n.keys()
    for key, v in flat_k.items():
        w = flat_n[key]
        if isinstance(v, float) and key not in (".residual_norm",):
            # error estimates are relative differences of nearly equal numbers: their round-off is
            # absolute, ~1e-13 of the quantity, not relative to the (tiny) estimate
            tiny = 1e-12 if "error" in key else 1e-300
            assert w == pytest.approx(v, rel=1e-9, abs=tiny), key
        elif key != ".residual_norm":
            assert w == v, key


@pytest.mark.slow
def test_a_fresh_cache_end_to_end(tmp_path):
    """Empty NUMBA_CACHE_DIR: the first `chute solve` answers (numpy) and starts the compile; a
    compile killed half-way leaves no mark, the next one completes, and then the kernels load."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(REPO)}
    env.pop("CHUTECLI_FIRST_RUN", None)
    env.pop("CHUTECLI_KERNELS", None)
    probe = ("from chutecli.numerics import compiled; compiled.compile_in_background_when_cold(); "
             "print(compiled.enabled(), compiled.ready())")

    def state():
        out = subprocess.run([sys.executable, "-c", probe], env=env,
                             capture_output=True, text=True, timeout=600, check=True, cwd=REPO)
        return out.stdout.split()

    # a compile killed half-way
    warm = subprocess.Popen([sys.executable, "-m", "chutecli.warm_kernels"], env=env, cwd=REPO)
    time.sleep(5.0)
    warm.kill()
    warm.wait()
    run = subprocess.run([sys.executable, "-m", "chutecli.cli", "solve", str(SMOOTH), "--out",
                          str(tmp_path / "first")], env=env, cwd=REPO, capture_output=True, text=True, timeout=600,
                         check=False)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "first" / "profile.csv").exists()
    deadline = time.time() + 1200
    while state() != ["True", "True"]:
        assert time.time() < deadline, "the background compile did not finish"
        time.sleep(10.0)
    assert not list((tmp_path / "cache").rglob("*.tmp.*"))
    np.testing.assert_equal(len(list((tmp_path / "cache").rglob("*.ready"))), 1)
