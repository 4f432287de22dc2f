"""Sphinx configuration: the API reference from the numpydoc docstrings, and the theory notes (MyST Markdown).

Build (warnings are errors, as in CI)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The API pages are listed in ``docs/api/*.md``: one line per module in the package's
``autosummary`` list; :mod:`sphinx.ext.autosummary` writes the module pages into
``docs/api/generated/`` (not committed) from ``docs/api/_templates/module.rst``.
"""

from __future__ import annotations

import os
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, ROOT)

project = "vservo"
author = "vservo contributors"
copyright = "the vservo contributors"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "figures", "api/_templates"]
templates_path = ["api/_templates"]

# MyST: $...$ and $$...$$ math in the Markdown pages, equation labels, heading anchors for links
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# numpydoc-style docstrings through napoleon
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True

autosummary_generate = True
autosummary_imported_members = False
# Every object is documented once, in the module that defines it: a module's ``__all__`` may re-export names
# from other modules (``vservo.certificate``, ``vservo.envs``), and documenting them again
# there would give every cross-reference to them two targets.
autodoc_default_options = {
    "members": True,
    "ignore-module-all": True,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "signature"
autodoc_preserve_defaults = True

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = "vservo"


# ----------------------------------------------------------------------------- docstring adaptation
# The docstrings are numpydoc with reStructuredText markup, written for reading in the source.  Four habits of
# that style are not valid reStructuredText; they are adapted here rather than in the code:
#   * |x| for an absolute value or a norm (reStructuredText reads it as a substitution), outside literals and
#     math: escaped;
#   * a section underline shorter than its title: lengthened;
#   * a paragraph after the last entry of a Parameters/Attributes section (napoleon would read it as a field):
#     moved under a "Notes" heading;
#   * several names on one line of an Attributes section (``a, b : float``): one field per name.
import re  # noqa: E402

_SPANS = re.compile(r"(``.+?``|:[\w:.-]+:`[^`]*`|`[^`]*`_{0,2})")
_UNDERLINE = re.compile(r"^\s*([-=~^\"'`#*+])\1{2,}\s*$")
_FIELD_SECTIONS = {"parameters", "other parameters", "attributes", "keyword arguments"}
_FIELD = re.compile(r"^\*{0,2}[\w.()\[\], *]+(\s+:\s.*|\s*:)?$")


def _escape_bars(text: str) -> str:
    parts = _SPANS.split(text)
    return "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _adapt(lines: list[str]) -> list[str]:
    out: list[str] = []
    block_indent = None      # inside a literal block or directive body (e.g. ``.. math::``)
    section = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if block_indent is not None:
            if stripped and _indent(line) <= block_indent:
                block_indent = None
            else:
                out.append(line)
                continue
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if stripped and _UNDERLINE.match(nxt) and not _UNDERLINE.match(line):
            section = stripped.lower()
        elif _UNDERLINE.match(line) and out and out[-1].strip():
            title = out[-1]
            if len(line.rstrip()) < len(title.rstrip()):
                line = line.rstrip()[:1] * len(title.rstrip())
            out.append(line)
            continue
        elif (section in _FIELD_SECTIONS and stripped and _indent(line) == 0 and out and not out[-1].strip()
              and not _FIELD.match(stripped)):
            out.extend(["Notes", "-----", ""])
            section = "notes"
        if stripped.endswith("::"):
            block_indent = _indent(line)
            out.append(_escape_bars(line[:-2]) + "::" if not stripped.startswith("..") else line)
            continue
        out.append(_escape_bars(line))
    return out


_NAMES = re.compile(r"^(\w+(?:\s*,\s*\w+)+)(\s*:\s.*)?$")


def _split_attribute_names(lines: list[str]) -> list[str]:
    """``a, b, c : type`` in an Attributes section: one field per name, each with the description.

    napoleon splits such a line in a Parameters section but not in an Attributes section, where Sphinx would
    read the first name as a type and link the others to every attribute of that name in the project.
    """
    out: list[str] = []
    section = None
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip() and _UNDERLINE.match(nxt) and not _UNDERLINE.match(line):
            section = line.strip().lower()
        m = _NAMES.match(line) if section == "attributes" else None
        if m is None:
            out.append(line)
            i += 1
            continue
        j = i + 1
        while j < len(lines) and (not lines[j].strip() or _indent(lines[j]) > 0):
            j += 1
        while j > i + 1 and not lines[j - 1].strip():   # the blank lines after the description stay once
            j -= 1
        for name in re.split(r"\s*,\s*", m.group(1)):
            out.append(name + (m.group(2) or ""))
            out.extend(lines[i + 1:j])
        i = j
    return out


def _process_docstring(app, what, name, obj, options, lines):
    lines[:] = _adapt(_split_attribute_names(lines))


def setup(app):
    # before napoleon (priority 500), which turns the numpydoc sections into field lists
    app.connect("autodoc-process-docstring", _process_docstring, priority=400)
