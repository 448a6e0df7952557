"""Sphinx configuration: the API reference from the numpydoc docstrings, and the markdown pages beside it.

Build (warnings are errors, as in ``.ci/run``)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

autodoc imports the real modules of the tree this file sits in (nothing is mocked), so the build needs the
package's own dependencies, Sphinx, numpydoc and myst-parser (the ``dev`` extra).
"""

from __future__ import annotations

import inspect
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # document this tree, not another installed copy
os.environ.setdefault("MPLBACKEND", "Agg")  # importing the plotting modules must not need a display

from workbench._version import __version__  # noqa: E402

project = "biped-workbench"
author = "the biped workbench's authors"
copyright = "the biped workbench's authors, MIT licence"
version = release = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# autodoc: a module's members are its ``__all__``; a class or function it re-exports from another module is described
# where it is defined (``_skip_reexport`` below), so each object is described once, under its own module's name.
autodoc_default_options = {"show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc sections give the types; signatures stay short

# numpydoc: the Attributes and Parameters sections are the class's documentation; autodoc's :members: lists the
# methods, so numpydoc's own member tables (autosummary stubs) would only repeat them.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True

# markdown pages: ``#`` headings get anchors for links within and between pages
myst_heading_anchors = 3

html_theme = "alabaster"
html_title = f"biped workbench {release}"


# --------------------------------------------------------------------------------------------------- docstrings

# The docstrings write formulas as plain text, where |x| is an absolute value (|q0|, |det M|, |P(x*) - x*|), never a
# reST substitution: a bar outside inline literals, roles, literal and doctest blocks is escaped before parsing.
_LITERALS = re.compile(r"(``.*?``|:[\w:.+-]+:`[^`]*`|`[^`]*`_{0,2})")


def _escape_bars_inline(line: str) -> str:
    parts = _LITERALS.split(line)
    return "".join(p if i % 2 else re.sub(r"(?<!\\)\|", r"\\|", p) for i, p in enumerate(parts))


def escape_absolute_value_bars(lines: list[str]) -> list[str]:
    """``lines`` of reST with every bar of running text escaped (``|x|`` -> ``\\|x\\|``); code left as it is."""
    out: list[str] = []
    block_indent = None  # inside an indented block after ``::`` (a literal block or a directive's content)
    opener_indent = None  # the last line ended with ``::``: an indented block may follow
    doctest = False
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if block_indent is not None and (not stripped or indent > block_indent):
            out.append(line)
            continue
        block_indent = None
        if opener_indent is not None:
            if not stripped:
                out.append(line)
                continue
            if indent > opener_indent:
                block_indent, opener_indent = opener_indent, None
                out.append(line)
                continue
            opener_indent = None
        if doctest or stripped.startswith(">>>"):
            doctest = bool(stripped)
            out.append(line)
            continue
        if stripped.endswith("::"):
            opener_indent = indent
        out.append(_escape_bars_inline(line))
    return out


_CURRENT_MODULE = {"name": None}


def _process_docstring(app, what, name, obj, options, lines):
    if what == "module":
        _CURRENT_MODULE["name"] = name
    lines[:] = escape_absolute_value_bars(lines)


def _skip_reexport(app, what, name, obj, skip, options):
    """A class or function in a module's ``__all__`` that another module defines is described there, not here.

    autodoc handles a module's docstring before its members, so the module whose members are gathered is the last
    one whose docstring was processed."""
    module, current = getattr(obj, "__module__", None), _CURRENT_MODULE["name"]
    if (what == "module" and (inspect.isclass(obj) or inspect.isfunction(obj)) and isinstance(module, str)
            and module.startswith("workbench") and module != current
            and getattr(sys.modules.get(current), name, None) is obj):  # a stale ``current`` skips nothing
        return True
    return None


def setup(app):
    from pygments.lexers.special import TextLexer

    # docs/architecture.md's ```layers and ```tree blocks, which tests/test_architecture.py reads: plain text
    app.add_lexer("layers", TextLexer)
    app.add_lexer("tree", TextLexer)
    # after numpydoc's own handler (priority 500): the escaping sees the reST numpydoc made
    app.connect("autodoc-process-docstring", _process_docstring, priority=900)
    app.connect("autodoc-skip-member", _skip_reexport)
