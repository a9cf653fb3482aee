"""docs/model.md: its index from equation number to implementation stays true.

The index (between the ``<!-- index:start -->`` and ``<!-- index:end -->``
markers) is a Markdown table: equation label | meaning | implementing objects,
each object a fully qualified dotted path in backticks.  Checked here:

- every named object imports and exists;
- its docstring cites the row's equation numbers (a range such as
  "(3.6)–(3.8)" in a docstring cites 3.6, 3.7 and 3.8), or, for a
  "table 1: fk" row, names fk;
- the (equation, object) pairs whose docstrings do not cite the number today
  are listed in UNCITED, and that list names only pairs the index has;
- every equation number cited in the docstrings of chutecli/model/ appears
  in the index.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "model.md"

#: (equation, object) pairs of the index whose docstring does not cite the
#: equation yet.  Remove a pair when its docstring gains the number.
UNCITED = {
    ("2.10", "chutecli.model.equations.surface_normal_stress"),
    ("2.11", "chutecli.model.equations.surface_normal_stress"),
    ("2.10", "chutecli.model.free_surface.ForceBalance"),
    ("2.11", "chutecli.model.free_surface.ForceBalance"),
    ("2.17", "chutecli.model.equations.lock_margin"),
    ("2.17", "chutecli.model.equations.collisional_shear"),
    ("3.9", "chutecli.model.parameters.FlowParameters"),
    ("3.10", "chutecli.model.parameters.FlowParameters"),
    ("3.12", "chutecli.model.equations.lock_margin"),
    ("5.4", "chutecli.model.free_surface.Asymptotic.tail_profile"),
    ("5.5", "chutecli.model.free_surface.Asymptotic.tail_profile"),
    ("5.6", "chutecli.model.free_surface.Asymptotic.tail_profile"),
    ("5.6", "chutecli.model.free_surface.Asymptotic.matching_gradient"),
    ("5.4", "chutecli.model.free_surface.Asymptotic.tail_holdup"),
    ("5.5", "chutecli.model.free_surface.Asymptotic.tail_holdup"),
    ("5.4", "chutecli.model.free_surface.Asymptotic.tail_flow_rate"),
    ("5.5", "chutecli.model.free_surface.Asymptotic.tail_flow_rate"),
    ("5.4", "chutecli.solution.Solution.holdup"),
    ("5.5", "chutecli.solution.Solution.holdup"),
    ("3.3", "chutecli.numerics.discretisation.residual"),
    ("3.11", "chutecli.numerics.discretisation.residual"),
    ("3.12", "chutecli.numerics.discretisation.residual"),
}

_EQ = r"\((\d+)\.(\d+)\)"
# "(a.b)" alone, or a range "(a.b)–(a.c)" (en dash or hyphen)
_EQ_OR_RANGE = re.compile(_EQ + r"(?:\s*[–-]\s*" + _EQ + r")?")
_NAME = re.compile(r"`(chutecli(?:\.\w+)+)`")


def cited_equations(text: str) -> set[str]:
    """Equation numbers cited in ``text``, with ranges expanded."""
    out = set()
    for m in _EQ_OR_RANGE.finditer(text):
        chapter, first = m.group(1), int(m.group(2))
        last = first
        if m.group(3) is not None and m.group(3) == chapter:
            last = int(m.group(4))
        out.update(f"{chapter}.{k}" for k in range(first, last + 1))
    return out


def index_rows():
    """[(label, [dotted names])] from the index table of docs/model.md."""
    text = DOC.read_text(encoding="utf-8")
    start, end = text.index("<!-- index:start -->"), text.index("<!-- index:end -->")
    rows = []
    for line in text[start:end].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or cells[0] in ("equation", "") or set(cells[0]) <= set("-: "):
            continue
        rows.append((cells[0], _NAME.findall(cells[2])))
    return rows


def resolve(dotted: str):
    """The object a fully qualified dotted path names (module, then attributes)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


ROWS = index_rows()
PAIRS = [(label, name) for label, names in ROWS for name in names]


def test_index_is_found_and_complete_in_shape():
    assert len(ROWS) >= 25
    for label, names in ROWS:
        assert names, f"row {label!r} names no chutecli object"
        assert cited_equations(label) or re.fullmatch(r"table 1: f[1-8]|§\d", label), label
    labels = {label for label, _ in ROWS}
    assert {f"table 1: f{k}" for k in range(1, 9)} <= labels


@pytest.mark.parametrize("label, name", PAIRS, ids=[f"{lab}-{n.rsplit('.', 1)[-1]}" for lab, n in PAIRS])
def test_indexed_object_exists_and_cites_its_equation(label, name):
    doc = inspect.getdoc(resolve(name)) or ""  # resolve() raises if the name does not exist
    table = re.fullmatch(r"table 1: (f[1-8])", label)
    if table:
        assert re.search(rf"\b{table.group(1)}\b", doc), f"{name}: docstring does not name {table.group(1)}"
        return
    missing = {eq for eq in cited_equations(label) - cited_equations(doc) if (eq, name) not in UNCITED}
    assert not missing, f"{name}: docstring does not cite ({', '.join(sorted(missing))}); cite it or list it in UNCITED"


def test_uncited_list_names_only_indexed_pairs():
    indexed = {(eq, name) for label, name in PAIRS for eq in cited_equations(label)}
    assert UNCITED <= indexed, sorted(UNCITED - indexed)


def test_every_equation_cited_in_the_model_package_is_indexed():
    model = Path(resolve("chutecli.model").__file__).parent
    in_code = set()
    for path in sorted(model.glob("*.py")):
        for node in _docstrings(path.read_text(encoding="utf-8")):
            in_code |= cited_equations(node)
    in_index = set().union(*(cited_equations(label) for label, _ in ROWS))
    # (2.12)–(2.18) in the constitutive module's docstring is a span of the
    # paper, not a claim that (2.13)–(2.15) are implemented one by one.
    assert in_code - in_index <= {"2.13", "2.14", "2.15"}, sorted(in_code - in_index)


def _docstrings(source: str):
    """Every module, class and function docstring in ``source``."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node)
            if doc:
                yield doc
