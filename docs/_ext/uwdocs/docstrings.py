"""The project's docstrings as autodoc reads them (reST), before napoleon turns their Google sections into fields.

The docstrings are Google style with reST's inline markup (````code````, ``:class:`x```), and two habits that reST
reads otherwise:

* ``|x|`` is an absolute value or a norm, never a reST substitution (the code defines none), so every ``|``
  outside inline code is escaped;
* the env classes' docstrings follow Gymnasium's layout, Markdown ``## Section`` headings and pipe tables: a
  heading becomes a rubric and a table a ``list-table``;
* a ``*`` right after a ``/`` is a file pattern (``agents/hyperparams/*.yml``), not emphasis.

:data:`PREFORMATTED` lists the docstrings whose layout reST cannot read at all (nested Markdown lists, a
section heading of their own); they are shown as preformatted text, word for word, until they are rewritten.
"""

from __future__ import annotations

import re

__all__ = ["PREFORMATTED", "process_docstring", "rewrite"]

# object name -> what reST cannot read in it (each needs an edit of its docstring; then remove it here)
PREFORMATTED: dict[str, str] = {
    "uwmanip_gym.arms.urdf.from_urdf": "the 'Overrides (...):' block is not a Google section (napoleon leaves it as "
                                       "an indented paragraph)",
}

_TABLE_RULE = re.compile(r"^\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_HEADING = re.compile(r"^(\s*)#{2,4}\s+(.+?)\s*$")


def _escape_outside_literals(line: str) -> str:
    """Escape ``|`` (and ``*`` after ``/``) outside double-backtick inline literals and single-backtick roles."""
    parts = re.split(r"(``.+?``|`[^`]+`)", line)
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace("|", r"\|")
        parts[i] = re.sub(r"(?<=/)\*", r"\\*", parts[i])
    return "".join(parts)


def _cells(row: str) -> list[str]:
    row = row.strip()
    if row.startswith("|"):
        row = row[1:]
    if row.endswith("|"):
        row = row[:-1]
    return [c.strip() for c in row.split("|")]


def _list_table(rows: list[str], indent: str) -> list[str]:
    """A Markdown pipe table (its rule row included) as a reST list-table."""
    head, body = _cells(rows[0]), [_cells(r) for r in rows[2:]]
    width = len(head)
    out = [f"{indent}.. list-table::", f"{indent}   :header-rows: 1", ""]
    for row in [head] + body:
        row = (row + [""] * width)[:width]
        for k, cell in enumerate(row):
            text = _escape_outside_literals(cell) or r"\ "
            out.append(f"{indent}   {'* -' if k == 0 else '  -'} {text}")
    out.append("")
    return out


def rewrite(lines: list[str]) -> list[str]:
    """The docstring ``lines`` as reST (see the module docstring)."""
    out: list[str] = []
    i = 0
    in_literal_block = False
    literal_indent = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if in_literal_block:
            if stripped and indent <= literal_indent:
                in_literal_block = False
            else:
                out.append(line)
                i += 1
                continue
        if stripped.startswith("|") and i + 1 < len(lines) and _TABLE_RULE.match(lines[i + 1]):
            j = i + 2
            while j < len(lines) and lines[j].strip().startswith("|"):
                j += 1
            if out and out[-1].strip():
                out.append("")
            out.extend(_list_table(lines[i:j], line[:indent]))
            i = j
            continue
        heading = _HEADING.match(line)
        if heading:
            if out and out[-1].strip():
                out.append("")
            out.extend([f"{heading.group(1)}.. rubric:: {heading.group(2)}", ""])
            i += 1
            continue
        if stripped.startswith(".. ") or stripped.startswith(">>>"):
            out.append(line)                      # a directive or a doctest: as written
        else:
            out.append(_escape_outside_literals(line))
        if stripped.endswith("::") and not stripped.startswith(".. "):
            in_literal_block, literal_indent = True, indent
        i += 1
    return out


def process_docstring(app, what: str, name: str, obj, options, lines: list[str]) -> None:
    """autodoc-process-docstring, connected to run before napoleon's (a lower priority number)."""
    if name in PREFORMATTED:
        text = [ln for ln in lines]
        lines[:] = ["::", ""] + ["   " + ln for ln in text] + [""]
        return
    lines[:] = rewrite(lines)
