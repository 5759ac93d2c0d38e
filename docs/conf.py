"""Sphinx configuration (MyST Markdown pages, numpydoc-style docstrings via napoleon)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

project = "lcegait"
author = "lcegait developers"
copyright = "2026, lcegait developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
myst_enable_extensions = ["dollarmath", "colon_fence"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
autodoc_typehints = "description"
autodoc_member_order = "bysource"
autosummary_generate = False
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
html_theme = "alabaster"


def _generate(app: object) -> None:
    """Regenerate the paper-reproduction figures and tables, so the docs cannot go stale."""
    import contextlib
    import io

    from experiments.paper import anchor_table, run

    out = Path(__file__).resolve().parent / "_generated"
    out.mkdir(exist_ok=True)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        run("all", out)
    presets = ("paper-printed-pulsed", "paper-calibrated-pulsed")
    lines = [
        "| anchor | paper | printed preset | error | calibrated preset | error |",
        "|---|---|---|---|---|---|",
    ]
    for row in anchor_table(presets):
        cells = [row["anchor"], f"{row['paper']:.4g}"]
        for name in presets:
            cells += [f"{row[name]:.4g}", f"{row[name + ' error']:+.2%}"]
        lines.append("| " + " | ".join(cells) + " |")
    (out / "anchors.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def setup(app: object) -> None:
    """Sphinx hook: generate the reproduction outputs before reading the sources."""
    app.connect("builder-inited", _generate)  # type: ignore[attr-defined]
