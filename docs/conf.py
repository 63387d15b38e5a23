"""Sphinx configuration of the qpik documentation (API reference from the numpydoc docstrings).

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (offline, warnings are
errors).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout's qpik, whatever is installed

import qpik  # noqa: E402

project = "qpik"
author = "qpik contributors"
copyright = "qpik contributors"
version = release = qpik.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# Markdown guides: `#`-anchors of headings resolve within a page and across pages.
myst_heading_anchors = 3

# API: members in source order, signatures with their annotations (the numpydoc text carries
# the shapes and units); no class member tables (numpydoc's autosummary tables would need
# stub pages for every attribute).
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"members": True, "show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

html_theme = "furo"
html_title = f"qpik {release}"
html_static_path: list[str] = []

# Parameter types in the numpydoc sections link to the documented classes (``robot : Robot``);
# words that are not types (``(n,) array``, ``optional``) stay text.
numpydoc_xref_param_type = True
numpydoc_xref_aliases = {
    "Robot": "qpik.robots.Robot",
    "QPController": "qpik.QPController",
    "ControllerConfig": "qpik.ControllerConfig",
    "JointLimits": "qpik.robots.JointLimits",
    "StepResult": "qpik.StepResult",
    "TaskRows": "qpik.tasks.TaskRows",
    "LimitRows": "qpik.limits.LimitRows",
}
# numpydoc's default targets for words like ``bool`` or ``sequence`` are labels and glossary
# terms of the Python and numpy docs, which an offline build cannot reach: they stay text.
for _word in ("bool", "boolean", "iterable", "sequence", "generator", "array-like", "array_like"):
    numpydoc_xref_aliases[_word] = _word
numpydoc_xref_aliases["scalar"] = "float"
numpydoc_xref_ignore = "all"  # only the aliases above become links
