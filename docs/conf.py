"""Sphinx configuration of the sph4-env documentation (``python -m sphinx -W -b html docs docs/_build/html``)."""

from __future__ import annotations

import importlib.util
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The installed package where there is one (an editable install is this checkout; a wheel has agents.configs and
# agents.models, which a checkout's agents/ maps from configs/ and models/ only through its editable install);
# the checkout itself only where nothing is installed.
if importlib.util.find_spec("sph4_env") is None:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")  # autodoc imports the MuJoCo backend

import sph4_env

project = "sph4-env"
author = "The sph4-env developers"
copyright = "2026, the sph4-env developers"
release = version = sph4_env.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "README.md"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
html_theme = "furo"
html_title = f"sph4-env {release}"

autodoc_member_order = "bysource"
autodoc_inherit_docstrings = False  # Gymnasium's and SB3's own docstrings are theirs to render
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields: a NamedTuple's attributes are documented once
suppress_warnings = ["ref.python"]  # short names like ``type`` resolve to several attributes: not a defect here


_HEADING = re.compile(r"^(\s*)##\s+(.+)$")


def _markdown_sections(app, what, name, obj, options, lines: list[str]) -> None:
    """The env classes' docstrings follow Gymnasium's (``## Action Space`` headings, a Markdown table), which
    ``help()`` shows as written: turn those into a rubric and a list table for Sphinx."""
    if not any(_HEADING.match(line) for line in lines):
        return
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _HEADING.match(lines[i])
        if match:
            out += ["", f"{match.group(1)}.. rubric:: {match.group(2)}", ""]
            i += 1
            continue
        if lines[i].lstrip().startswith("|") and i + 1 < len(lines) and set(lines[i + 1].strip()) <= set("|-: "):
            indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                if not set(lines[i].strip()) <= set("|-: "):
                    rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            out += ["", f"{indent}.. list-table::", f"{indent}   :header-rows: 1", ""]
            for row in rows:
                out += [f"{indent}   * - {row[0]}"] + [f"{indent}     - {c}" for c in row[1:]]
            out.append("")
            continue
        out.append(lines[i])
        i += 1
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _markdown_sections)
