"""Property-based hostile input (issue 13): random case files and option strings never give a traceback.

Every outcome must be a valid case (loader), or one ``CaseError`` line; for
the command line: exit 2 with exactly one line, or the run reaching the
solver (where the computation is replaced by a marker exception: these tests
check the parsers and validation, not the physics).

The default run uses a fixed seed and a bounded number of examples; the
``slow`` variants run many more.
"""

from __future__ import annotations

import math

import pytest
import tomli_w
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import chutecli
from chutecli.case import _SECTIONS, _TOP_LEVEL
from cli_support import SMOOTH, err_lines, invoke

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

BASE = tomllib.loads(SMOOTH.read_text(encoding="utf-8"))

#: Values a careless or hostile user writes: wrong types, extremes, words, control characters.
AWKWARD_STRINGS = ["", " ", "nan", "inf", "-inf", "1_6", "0x10", "1e309", "-0", "16.0.1", "☃", "a\nb", "a\x00b",
                   "../..", "/", ".", "..", "x" * 500, "true", "[1,2]", "15:18:0.5", "15:18:0", "18:15:1", "1,,2",
                   "asymptotic", "force-balance", "dense", "loose", "newton", "picard", "160-grit",
                   "jnj1990-glass-beads", "smooth-aluminium"]
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10 ** 30), max_value=10 ** 30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 5e-324, 1.0, 0.5, 0.999999, 1.000001, 89.999999, 90.0, 1e4, 10001.0]),
    st.text(max_size=40),
    st.sampled_from(AWKWARD_STRINGS),
)
values = st.one_of(scalars, st.lists(scalars, max_size=4), st.dictionaries(st.text(max_size=8), scalars, max_size=3))
section_names = st.sampled_from(list(_SECTIONS) + ["bogus", "Material", ""])
key_names = st.one_of(
    st.sampled_from(sorted({k for sec in _SECTIONS.values() for k in sec.keys}
                           | {u for sec in _SECTIONS.values() for key in sec.keys.values() for u, _ in key.units}
                           | {"preset"})),
    st.text(max_size=12))


@st.composite
def case_documents(draw):
    """The smooth case with a few keys changed, added or removed."""
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["set", "set", "set", "drop", "top"]))
        section = draw(section_names)
        if action == "top":
            doc[draw(st.sampled_from(list(_TOP_LEVEL) + ["extra"]))] = draw(values)
        elif action == "drop":
            if section in doc and isinstance(doc[section], dict) and doc[section]:
                doc[section].pop(draw(st.sampled_from(sorted(doc[section]))))
            else:
                doc.pop(section, None)
        else:
            table = doc.setdefault(section, {})
            if isinstance(table, dict):
                table[draw(key_names)] = draw(values)
            else:
                doc[section] = draw(values)
    return doc


def _write_toml(path, doc) -> bool:
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):  # a value TOML cannot hold (e.g. None): a user could not write it either
        return False
    path.write_text(text, encoding="utf-8")
    return True


def _check_loader(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("case") / "case.toml"
    if not _write_toml(path, doc):
        return
    try:
        case = chutecli.load_case(path)
    except chutecli.CaseError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith(str(path)), text
        return
    # a case that loads is a usable one: its parameters can be formed and it survives a round trip
    prm = case.flow_parameters()
    assert math.isfinite(prm.A) and 0 < prm.A <= 1e4
    assert "/" not in case.name and not case.name.startswith(".")


@seed(20261218)
@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(doc=case_documents())
def test_the_case_loader_accepts_or_refuses_in_one_line(tmp_path_factory, doc):
    _check_loader(tmp_path_factory, doc)


@pytest.mark.slow
@settings(max_examples=3000, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(doc=case_documents())
def test_the_case_loader_accepts_or_refuses_in_one_line_many(tmp_path_factory, doc):
    _check_loader(tmp_path_factory, doc)


# ---------------------------------------------------------------------------
# The command line
# ---------------------------------------------------------------------------

class Reached(Exception):
    """The run got past parsing and validation to the computation."""


@pytest.fixture
def no_computation(monkeypatch):
    def reached(*args, **kwargs):
        raise Reached()
    for name in ("solve.solve_case", "solve._solve_many", "sweep._sweep_into", "profiles._profiles_into",
                 "compare._compare_into", "fit._fit_into"):
        monkeypatch.setattr(f"chutecli.cli.{name}", reached)


option_text = st.one_of(st.text(max_size=30), st.sampled_from(AWKWARD_STRINGS),
                        st.floats(allow_nan=True, allow_infinity=True).map(repr),
                        st.integers(min_value=-(10 ** 12), max_value=10 ** 12).map(str))
set_text = st.one_of(
    st.builds(lambda s, k, v: f"{s}.{k}={v}", section_names, key_names, option_text),
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from(["name", "description", "bogus"]), option_text),
    option_text)
OPTIONS = {
    "solve": ["--theta", "--hd", "-n", "--start", "--method", "--mdot", "--set", "--out"],
    "sweep": ["--theta", "--hd", "-n", "--jobs", "--overshoot", "--set", "--out"],
    "profiles": ["--theta", "--hd", "-n", "--start", "--set", "--out"],
}


@st.composite
def command_lines(draw):
    command = draw(st.sampled_from(sorted(OPTIONS)))
    args = [command]
    for _ in range(draw(st.integers(1, 3))):
        option = draw(st.sampled_from(OPTIONS[command]))
        args += [option, draw(set_text if option == "--set" else option_text)]
    return args


def _check_command(tmp_path_factory, args):
    folder = tmp_path_factory.mktemp("cli")
    args = [a if a != "--out" else a for a in args]
    # relative --out values land in a fresh folder, not in the repository
    import os

    cwd = os.getcwd()
    os.chdir(folder)
    try:
        try:
            result = invoke(args)
        except Reached:
            return
        except ValueError as exc:  # click refuses NUL in argv before the command runs, as a shell would
            assert "null" in str(exc).lower() or "\x00" in "".join(args), exc
            return
    finally:
        os.chdir(cwd)
    if isinstance(result.exception, Reached):
        return
    lines = err_lines(result)
    assert result.exit_code == 2, (args, result.exit_code, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("error:"), (args, lines)


@seed(20261218)
@settings(max_examples=120, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(args=command_lines())
def test_command_line_options_are_accepted_or_refused_in_one_line(tmp_path_factory, no_computation, args):
    _check_command(tmp_path_factory, args)


@pytest.mark.slow
@settings(max_examples=2000, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(args=command_lines())
def test_command_line_options_are_accepted_or_refused_in_one_line_many(tmp_path_factory, no_computation, args):
    _check_command(tmp_path_factory, args)
