"""Sphinx configuration of the qpik documentation (API reference from the numpydoc docstrings).

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (offline, warnings are
errors).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout's qpik, whatever is installed

from numpydoc.xref import DEFAULT_LINKS  # noqa: E402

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
# numpydoc's default targets for words like ``float`` or ``sequence`` are in the Python and numpy
# docs, which an offline build cannot reach: those words stay as written.
numpydoc_xref_aliases.update({word: word for word in DEFAULT_LINKS})
numpydoc_xref_ignore = "all"  # only the aliases above become links


def _init_signature(app, what, name, obj, options, signature, return_annotation):
    """Class signatures as a user calls them: a qpik class whose ``__new__`` only picks the
    subclass (``ColdStart``: a (4, 4) start makes a ``PoseColdStart``) with the keywords of its
    ``__init__``, not ``(**options)``; an enum or a protocol with none (not called)."""
    import enum
    import inspect
    from typing import Protocol

    from sphinx.util.inspect import stringify_signature

    if what != "class":
        return None
    if issubclass(obj, enum.Enum) or Protocol in getattr(obj, "__mro__", ()):
        return "", return_annotation
    if hasattr(obj, "model_fields"):  # a pydantic config table: its fields, without validators
        return _fields_signature(obj), return_annotation
    own_new = any("__new__" in vars(c) for c in obj.__mro__ if c.__module__.startswith("qpik"))
    if not own_new:
        return None
    sig = inspect.signature(obj.__init__)
    sig = sig.replace(parameters=list(sig.parameters.values())[1:])  # without self
    return stringify_signature(sig, show_return_annotation=False), return_annotation


class _Factory:
    """The default of a field made by a factory (shown as ``...``)."""

    def __repr__(self) -> str:
        return "..."


def _without_metadata(annotation):
    """``annotation`` without ``Annotated[...]`` validators (also inside ``X | None``)."""
    import functools
    import operator
    import types
    import typing

    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _without_metadata(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return functools.reduce(operator.or_, map(_without_metadata, typing.get_args(annotation)))
    return annotation


def _fields_signature(model):
    """``(*, field: type = default, ...)`` of a pydantic model, in field order."""
    import inspect

    from pydantic_core import PydanticUndefined
    from sphinx.util.inspect import stringify_signature

    params = [
        inspect.Parameter(
            name,
            inspect.Parameter.KEYWORD_ONLY,
            annotation=_without_metadata(field.annotation),
            default=_Factory() if field.default is PydanticUndefined else field.default,
        )
        for name, field in model.model_fields.items()
    ]
    return stringify_signature(inspect.Signature(params), show_return_annotation=False)


def setup(app):
    app.connect("autodoc-process-signature", _init_signature)
