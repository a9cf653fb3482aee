"""Imports run one way: model → numerics → case → solution → solve/trace → analysis → output → API → cli.

Every ``import`` of the package (at module level or inside a function) is read
from the source; an import from a lower layer of a higher one fails this test.
:data:`KNOWN` lists the back-arrows that remain, each with its reason, so
that no new one can come in; an entry that no longer occurs must be removed
(the list only shrinks).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "chutecli"

#: Low to high; units in one tuple are one layer.  A unit is a top-level module or sub-package.
LAYERS = [
    ("_version", "errors"),
    ("model",),
    ("numerics",),
    ("parallel",),
    ("case",),
    ("data",),
    ("solution",),
    ("api",),
    ("tracing",),
    ("analysis",),
    ("output",),
    ("workflows", "studies"),
    ("cli",),
    ("worker_preload", "__init__", "__main__"),
]
RANK = {unit: k for k, layer in enumerate(LAYERS) for unit in layer}

#: (importer, imported): why it is still there.
KNOWN = {
    ("tracing", "analysis"): "tracing.analyse and the --all/--mdot states use analysis.branches; analyse belongs in "
                             "analysis/ (structure issue)",
    ("solution", "output"): "Solution.to_dataframe()/plot(): notebook conveniences that call the one writer and the "
                            "one figure of output/, imported inside the methods",
}


def _imports():
    """(importer unit, imported unit, file, line) for every import of chutecli inside chutecli."""
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts  # ("chutecli", ..., name)
        me = parts[1]
        package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = list(package[:len(package) - node.level + 1])
                    if node.module:
                        names = [".".join(base + [node.module])]
                    else:
                        names = [".".join(base + [a.name]) for a in node.names]
                elif node.module:
                    names = [node.module]
            for name in names:
                q = name.split(".")
                if q[0] != "chutecli":
                    continue
                is_unit = len(q) > 1 and ((PACKAGE / q[1]).is_dir() or (PACKAGE / f"{q[1]}.py").exists())
                target = q[1] if is_unit else "__init__"  # e.g. `from chutecli import __version__`
                if target != me:
                    yield me, target, path.relative_to(PACKAGE.parent).as_posix(), node.lineno


def test_every_unit_has_a_layer():
    units = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists()))}
    assert units <= set(RANK), sorted(units - set(RANK))


def test_imports_run_one_way():
    upward, seen = [], set()
    for me, target, where, line in _imports():
        if RANK[target] > RANK[me]:
            seen.add((me, target))
            if (me, target) not in KNOWN:
                upward.append(f"{where}:{line}: {me} imports {target}, a higher layer")
    assert not upward, "\n".join(upward)
    assert set(KNOWN) <= seen, f"no longer imported, remove from KNOWN: {sorted(set(KNOWN) - seen)}"
