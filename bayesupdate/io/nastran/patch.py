"""A copy of a deck with some fields changed, everything else as the engineer wrote it.

A changed field keeps its card's format (free, small or large field) when its
new value fits the field exactly (8 columns small, 16 large); otherwise the
whole card is rewritten in large field (16 columns, the most precise NASTRAN
reads).  Lines, comments and the other cards are copied unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping

from .bulk import RawCard, parse_real
from .cardwriter import card_lines, format_real

__all__ = ["parameter_fields", "patch_card"]

_PBAR = {"A": 3, "I1": 4, "I2": 5, "J": 6, "NSM": 7}
_PBEAM = {"A": 3, "I1": 4, "I2": 5, "J": 7, "NSM": 8}
_PBEAM_STATION = {"A": 2, "I1": 3, "I2": 4, "J": 6, "NSM": 7}  # after the station's SO
_STATION_ATTR = {"A": "A", "I1": "i1", "I2": "i2", "J": "j", "NSM": "nsm"}
_CONM2 = {"M": (4, None), "I11": (9, 0), "I22": (11, 2), "I33": (14, 5)}


def parameter_fields(card: str, field: str, entry, raw: RawCard, offset: int = 0
                     ) -> list[tuple[int, float]]:
    """The fields a parameter multiplies and their values at p = 1.

    Parameters
    ----------
    card, field : str
        As in :class:`~.read.BulkParameter` (``"PBEAM"``, ``"I1"``).
    entry : Entry
        The entry read from ``raw``.
    raw : RawCard
    offset : int
        Field offset of the entry on its card (the second PELAS of a card: 4).

    Returns
    -------
    list of (int, float)
        Field index (0 = card name) and nominal value.  A blank field that
        follows another (PBEAM end B, MAT1 G from E and NU) is left to follow.
    """
    text = raw.fields
    blank = (lambda i: i >= len(text) or not text[i])  # noqa: E731
    if card == "PBAR":
        return [(_PBAR[field], getattr(entry, _STATION_ATTR[field]))]
    if card == "PBEAM":
        values = getattr(entry, _STATION_ATTR[field])
        out = [(_PBEAM[field], values[0])]
        for k, at in enumerate(entry.stations_at, start=1):
            i = at + _PBEAM_STATION[field]
            if not blank(i):
                out.append((i, values[k]))
        return out
    if card == "PROD":
        return [({"A": 3, "NSM": 6}[field], getattr(entry, _STATION_ATTR[field]))]
    if card == "CONROD":
        return [({"A": 5, "NSM": 8}[field], getattr(entry, _STATION_ATTR[field]))]
    if card == "MAT1":
        if field == "RHO":
            return [(5, entry.rho)]
        if field == "G":
            return [(3, entry.g)]
        return [(i, v) for i, v in ((2, entry.e), (3, entry.g)) if not blank(i)]
    if card == "PBUSH":
        k = int(field[1:])
        return [(entry.k_at + k, entry.Ki[k - 1])]
    if card in ("PELAS", "CELAS2"):
        return [(2 + offset, entry.k)]
    index, slot = _CONM2[field]  # CONM2
    return [(index, float(entry.mass if slot is None else entry.I[slot]))]


def patch_card(lines: list[str | None], raw: RawCard, changes: Mapping[int, float]) -> bool:
    """Write new values into the lines of one card; True if done in place.

    Parameters
    ----------
    lines : list of str or None
        The deck's physical lines, changed in place; a card rewritten in
        large field takes its first line (several lines joined by newlines) and
        leaves None on the others.
    raw : RawCard
        The card, read with its field positions.
    changes : mapping of int to float
        Field index (0 = name) to new value.

    Returns
    -------
    bool
        False when the card was rewritten in large field.
    """
    edits = []
    for index, value in sorted(changes.items()):
        if index - 1 >= len(raw.spans):
            break
        line, fmt, pos = raw.spans[index - 1]
        width = 16 if fmt in ("large", "free*") else 8
        text = format_real(value, width)
        if width == 8 and parse_real(text) != float(value):
            break
        edits.append((line, fmt, pos, width, text))
    else:
        for line, fmt, pos, width, text in edits:
            lines[line] = _patch_line(lines[line], fmt, pos, width, text)
        return True
    fields: list = list(raw.fields) + [""] * (max(changes) + 1 - len(raw.fields))
    for index, value in changes.items():
        fields[index] = float(value)
    for i, value in enumerate(fields[1:], start=1):
        if isinstance(value, str) and len(value) > 16:
            number = parse_real(value)
            fields[i] = number if number is not None else value
    fields = [None if f == "" else f for f in fields]
    lines[raw.lines[0]] = "\n".join(card_lines(fields, large=True))
    for line in raw.lines[1:]:
        lines[line] = None
    return False


def _patch_line(line: str, fmt: str, pos: int, width: int, text: str) -> str:
    body, dollar, comment = line.partition("$")
    if fmt.startswith("free"):
        tokens = body.split(",")
        tokens += [""] * (pos + 1 - len(tokens))
        tokens[pos] = text
        return ",".join(tokens) + dollar + comment
    body = body.expandtabs(8).ljust(pos + width)
    body = body[:pos] + text.rjust(width) + body[pos + width:]
    return body.rstrip() + (" " + dollar + comment if dollar else "")
