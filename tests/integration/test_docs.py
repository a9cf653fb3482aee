"""The documentation (model, API reference, examples) builds with Sphinx, warnings as errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_documentation_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx", reason="pip install '.[docs]'")
    pytest.importorskip("numpydoc", reason="pip install '.[docs]'")
    pytest.importorskip("myst_parser", reason="pip install '.[docs]'")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-q",
                          str(ROOT / "docs"), str(tmp_path / "html")], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    api = (tmp_path / "html" / "api.html").read_text(encoding="utf-8")
    for name in ("chutecli.sweep", "chutecli.SweepResult.to_files", "chutecli.fit", "chutecli.compare",
                 "chutecli.solve", "chutecli.ChuteError"):
        assert f'id="{name}"' in api, name
    assert "Re-derived" in (tmp_path / "html" / "model.html").read_text(encoding="utf-8")
