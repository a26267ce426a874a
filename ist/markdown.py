"""Markdown tables: the one writer of every table a report or the README shows.

A table is a header and rows of cells; each cell is written with ``str`` (format numbers before), a
``|`` inside a cell is escaped so that it never splits a column, an empty cell is ``| |``, and every row
has the header's width.
"""

from __future__ import annotations

from typing import Any, Sequence


def _cell(value: Any) -> str:
    text = str(value).replace("|", "\\|").replace("\n", " ")
    return f" {text} " if text else " "  # an empty cell is one space: "| |"


def _row(cells: Sequence[Any]) -> str:
    return "|" + "|".join(_cell(c) for c in cells) + "|"


def markdown_table(header: Sequence[Any], rows: Sequence[Sequence[Any]], *, align: Sequence[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table, ending in a newline.

    ``align``: one of ``"l"``, ``"r"``, ``"c"`` or ``""`` (none) a column; default none. A row of another
    width than the header is an error: a table whose columns slide is worse than none.
    """
    width = len(header)
    if width == 0:
        raise ValueError("a Markdown table needs at least one column")
    marks = {"": "---", "l": ":---", "r": "---:", "c": ":---:"}
    align = list(align) if align is not None else [""] * width
    if len(align) != width or any(a not in marks for a in align):
        raise ValueError(f"align must give one of {sorted(marks)} for each of the {width} columns, got {align!r}")
    lines = [_row(header), "|" + "|".join(marks[a] for a in align) + "|"]
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(f"row {i} has {len(row)} cells, the header {width}: {list(row)!r}")
        lines.append(_row(row))
    return "\n".join(lines) + "\n"
