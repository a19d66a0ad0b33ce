"""Fixed-width text tables: each column declared once, its heading and values formatted alike.

A study's table is a tuple of :class:`Column` and its rows (dicts);
:func:`text_table` writes the heading line, a rule of dashes as long, and one
line per row.  A missing value (absent key or ``None``) is printed ``nan``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

__all__ = ["Column", "text_table"]

#: The fill/alignment and the width of a format spec ([[fill]align][sign][z][#][0][width]...).
_SPEC = re.compile(r"(?:.?(?P<align>[<>=^]))?[-+ ]?z?#?0?(?P<width>\d*)")


@dataclass(frozen=True)
class Column:
    """One column of a :func:`text_table`: its heading, where its values come from, their format.

    ``value`` is the row's key, or a function of the row that gives the value.
    ``spec`` is the values' format spec (``"<13"``, ``">8.4g"``, ``"9.2e"``):
    the heading takes its width, left-aligned where the values are (``<``),
    else right-aligned; with ``""`` the value prints as ``str`` and the heading
    unpadded.  ``gap`` spaces stand before the column.
    """

    heading: str
    value: str | Callable[[Mapping], object]
    spec: str = ""
    gap: int = 0

    def _layout(self) -> tuple[str, str]:
        m = _SPEC.match(self.spec)
        align = "<" if m["align"] == "<" else "^" if m["align"] == "^" else ">"
        return align, m["width"]

    def head(self) -> str:
        """The heading at the column's width."""
        align, width = self._layout()
        return " " * self.gap + format(self.heading, f"{align}{width}")

    def cell(self, row: Mapping) -> str:
        """The row's value formatted by ``spec`` (``nan`` right-aligned when missing)."""
        v = self.value(row) if callable(self.value) else row.get(self.value)
        text = format("nan", f">{self._layout()[1]}") if v is None else format(v, self.spec)
        return " " * self.gap + text


def text_table(columns: Sequence[Column], rows: Iterable[Mapping]) -> list[str]:
    """The lines of a fixed-width table: headings, a rule of dashes, one line per row.

    Parameters
    ----------
    columns : sequence of Column
    rows : iterable of mapping
        One per line, read by each column's ``value``.

    Returns
    -------
    list of str
        Without newlines.
    """
    head = "".join(c.head() for c in columns)
    return [head, "-" * len(head)] + ["".join(c.cell(r) for c in columns) for r in rows]
