"""Sphinx configuration of the gs-marl docs: Markdown pages (MyST), the Furo theme, and an API
reference from the docstrings. Build: ``make docs`` (warnings are errors)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # autodoc imports gs_marl from the checkout, installed or not

import gs_marl  # noqa: E402

project = "gs-marl"
author = "gs-marl developers"
copyright = "2026, gs-marl developers"
release = gs_marl.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_scripts", "Thumbs.db", ".DS_Store"]

# MyST: `[text](page.md#a-heading)` links to headings down to level 3.
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# Docstrings write code in single backticks as often as in double ones; both are code.
default_role = "code"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_class_signature = "separated"
# A method without its own docstring shows none, not Gymnasium's or PettingZoo's.
autodoc_inherit_docstrings = False
napoleon_google_docstring = True
napoleon_numpy_docstring = True

html_theme = "furo"
html_title = f"gs-marl {release}"


# ------------------------------------------------------------ Markdown inside docstrings
# The env classes document themselves in the Farama style, in Markdown: "## Section" headings,
# pipe tables and fenced examples. Those three constructs are rewritten into their
# reStructuredText forms before autodoc parses a docstring; nothing else is touched.
HEADING = re.compile(r"^(\s*)#{2,4}\s+(.+?)\s*$")
FENCE = re.compile(r"^(\s*)```\s*([\w+-]*)\s*$")
TABLE_ROW = re.compile(r"^(\s*)\|.*\|\s*$")
TABLE_RULE = re.compile(r"^\s*\|[\s:|-]+\|\s*$")


def table_cells(line: str) -> list[str]:
    cells = [cell.strip() for cell in line.strip()[1:-1].split("|")]
    # A cell that reads as a bullet or enumerator in reStructuredText is escaped.
    return [("\\" + cell) if re.match(r"^([-*+]|\d+\.)(\s|$)", cell) else cell for cell in cells]


def list_table(rows: list[str], indent: str) -> list[str]:
    header, body = table_cells(rows[0]), [table_cells(row) for row in rows[2:]]
    out = [f"{indent}.. list-table::", f"{indent}   :header-rows: 1", ""]
    for cells in [header, *body]:
        for k, cell in enumerate(cells):
            out.append(f"{indent}   {'* -' if k == 0 else '  -'} {cell}".rstrip())
    return [*out, ""]


def markdown_to_rst(lines: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        fence = FENCE.match(line)
        if fence:
            indent, language = fence.groups()
            end = next((j for j in range(i + 1, len(lines)) if FENCE.match(lines[j])), None)
            if end is not None:
                body = lines[i + 1 : end]
                while body and not body[-1].strip():
                    body.pop()
                out += ["", f"{indent}.. code-block:: {language or 'text'}", ""]
                out += [f"{indent}   {text[len(indent) :]}" if text.strip() else "" for text in body]
                out.append("")
                i = end + 1
                continue
        if TABLE_ROW.match(line) and i + 1 < len(lines) and TABLE_RULE.match(lines[i + 1]):
            end = i
            while end < len(lines) and TABLE_ROW.match(lines[end]):
                end += 1
            out += ["", *list_table(lines[i:end], TABLE_ROW.match(line).group(1))]
            i = end
            continue
        heading = HEADING.match(line)
        if heading:
            out += ["", f"{heading.group(1)}.. rubric:: {heading.group(2)}", ""]
        else:
            out.append(line)
        i += 1
    return out


def rewrite_markdown(app, what, name, obj, options, lines) -> None:
    lines[:] = markdown_to_rst(list(lines))


# napoleon reads the first line of an attribute's or a property's docstring as
# "type: description"; here those one-liners are prose with colons in them ("fair:N:SEED",
# "...: the observations' bound"), so they are kept as written: saved before napoleon runs
# (it listens at the default priority, 500) and put back after it.
PROSE_KINDS = {"attribute", "data", "property"}
_attribute_docs: dict[tuple[str, str], list[str]] = {}


def keep_attribute_doc(app, what, name, obj, options, lines) -> None:
    if what in PROSE_KINDS:
        _attribute_docs[(what, name)] = list(lines)


def restore_attribute_doc(app, what, name, obj, options, lines) -> None:
    if what in PROSE_KINDS and (what, name) in _attribute_docs:
        lines[:] = _attribute_docs.pop((what, name))


# ------------------------------------------------------------ the board page (board.md)
#: a link of the board's README to a folder of the repository (a submission, ../baselines/NAME)
REPOSITORY_LINK = re.compile(r"\[([^\]]+)\]\((\.\./[^)]+)\)")


def board_links(app, relative_path, parent_docname, content):
    """The README's links to submission folders lead nowhere on the site: keep their text."""
    if Path(relative_path).as_posix() == "../leaderboard/README.md":
        content[0] = REPOSITORY_LINK.sub(r"\1", content[0])


def setup(app):
    app.connect("include-read", board_links)
    app.connect("autodoc-process-docstring", rewrite_markdown, priority=400)
    app.connect("autodoc-process-docstring", keep_attribute_doc, priority=450)
    app.connect("autodoc-process-docstring", restore_attribute_doc, priority=550)
