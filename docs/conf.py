"""Sphinx configuration: the model document, the API reference (autodoc + numpydoc) and the examples."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

project = "chutecli"
author = "chutecli developers"
extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
master_doc = "index"
exclude_patterns = ["_build"]
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
autodoc_member_order = "bysource"
autodoc_typehints = "none"
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]
html_theme = "alabaster"
