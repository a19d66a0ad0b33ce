"""NASTRAN input files as raw cards: sections, INCLUDE, free/small/large field, continuations.

The lexical layer of the own bulk data reader (MSC/NX Quick Reference Guide,
"Format of Bulk Data Entries"):

* free field (commas; ten fields a line: name, eight data fields and the
  continuation field; a name ending in ``*`` holds four 16-character data fields a
  line), small field (ten 8-column fields) and large field (``NAME*``: an
  8-column name, four 16-column data fields, an 8-column continuation field);
  the formats mix line by line.
* A line whose first field is blank or starts with ``+`` or ``*`` continues the
  card above it; the continuation markers themselves are not matched.
* ``$`` starts a comment; tabs are expanded to 8 columns (not in free field).
* ``INCLUDE 'file'`` (quoted, possibly over several lines, or unquoted) is read
  in place, relative to the including file.
* Executive control up to ``CEND``, case control up to ``BEGIN BULK``, bulk data
  up to ``ENDDATA``; a file without ``CEND`` is bulk data only (comments and a
  ``BEGIN BULK`` line may precede it).

Files are streamed line by line: only the current card is held as text.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from ...errors import InputError

__all__ = ["CaseControl", "Line", "RawCard", "RawDeck", "Subcase", "iter_lines", "parse_int",
           "parse_real", "read_raw_deck"]

_INT = re.compile(r"[+-]?\d+\Z")
# a NASTRAN real: a mantissa with a point (1., .5, -2.5) or an exponent (E, D or a bare
# sign: 1.-3 = 1e-3, 2.5+4 = 2.5e4); Python's 1e5 is accepted as well
_REAL = re.compile(r"([+-]?(?:\d+\.\d*|\.\d+|\d+))(?:[ED]([+-]?\d+)|([+-]\d+))?\Z")
_INCLUDE = re.compile(r"\s*INCLUDE\b\s*(.*)\Z", re.I)
_BEGIN_BULK = re.compile(r"\s*BEGIN\s+(?:BULK\b|SUPER\b|BULK\s*=)", re.I)
_CEND = re.compile(r"\s*CEND\b", re.I)
_ENDDATA = re.compile(r"ENDDATA\b", re.I)


def parse_int(text: str) -> int | None:
    """An integer field, or None if ``text`` is not one."""
    return int(text) if _INT.match(text) else None


def parse_real(text: str) -> float | None:
    """A NASTRAN real field (``1.``, ``.5``, ``1.-3``, ``2.5+4``, ``.5D0``), or None.

    A field without a decimal point or an exponent is an integer, not a real.
    """
    try:
        value = float(text)
    except ValueError:
        pass
    else:  # Python's own forms; not "1" (an integer), "inf", "nan" or "1_0"
        if ("." in text or "e" in text or "E" in text) and "_" not in text and any(
                c.isdigit() for c in text):
            return value
        return None
    m = _REAL.match(text.upper())
    if m is None:
        return None
    mantissa, exp1, exp2 = m.groups()
    if "." not in mantissa and exp1 is None and exp2 is None:
        return None
    if exp2 is not None and "." not in mantissa:
        return None  # "1+5" is not a NASTRAN number
    exponent = exp1 if exp1 is not None else exp2
    return float(mantissa + ("e" + exponent if exponent is not None else ""))


class Line(NamedTuple):
    """A physical input line: its file, line number (1-based) and text (without newline)."""

    file: str
    number: int
    text: str


def _include_target(first: Line, lines: Iterator[Line]) -> str:
    """The file name of an INCLUDE statement, reading further lines of a quoted name."""
    rest = _INCLUDE.match(first.text.split("$", 1)[0] if "'" not in first.text
                          else first.text).group(1).strip()
    if not rest.startswith(("'", '"')):
        name = rest.split("$", 1)[0].strip()
        if not name:
            raise InputError(f"{first.file} line {first.number}: INCLUDE without a file name")
        return name
    quote, body = rest[0], rest[1:]
    parts = []
    while quote not in body:
        parts.append(body.strip())
        nxt = next(lines, None)
        if nxt is None:
            raise InputError(f"{first.file} line {first.number}: INCLUDE {quote}{rest[1:]}: "
                             "the quoted file name is not closed")
        body = nxt.text
    parts.append(body.split(quote, 1)[0].strip())
    return "".join(parts)


def _file_lines(path: Path) -> Iterator[Line]:
    name = str(path)
    try:
        with open(path, encoding="utf-8", errors="replace", newline=None) as fh:
            for number, text in enumerate(fh, start=1):
                yield Line(name, number, text.rstrip("\r\n"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None


def iter_lines(path: Path, _stack: tuple[Path, ...] = ()) -> Iterator[Line]:
    """The lines of ``path`` with every INCLUDE replaced by the lines of its file.

    INCLUDE lines themselves are yielded too, as ``Line`` objects whose text starts
    with ``$ INCLUDE``, so that a copy of the deck can keep them as comments.
    """
    resolved = path.resolve()
    if resolved in _stack:
        raise InputError(f"{path}: INCLUDE loop ({' -> '.join(p.name for p in _stack)} -> "
                         f"{path.name})")
    lines = _file_lines(path)
    for line in lines:
        if _INCLUDE.match(line.text):
            target = _include_target(line, lines)
            sub = Path(os.path.expandvars(target))
            if not sub.is_absolute():
                sub = path.parent / sub
            if not sub.is_file():
                raise InputError(f"{line.file} line {line.number}: INCLUDE '{target}': no such "
                                 f"file ({sub})")
            yield Line(line.file, line.number, f"$ INCLUDE '{target}' (inlined below)")
            yield from iter_lines(sub, (*_stack, resolved))
        else:
            yield line


@dataclass(slots=True)
class RawCard:
    """One bulk data entry as text fields.

    Attributes
    ----------
    fields : list of str
        ``fields[0]`` is the card name (upper case, without ``*``), ``fields[i]``
        the stripped text of field ``i`` counted as pyNastran does (the QRG field
        number minus one, continuation fields skipped); trailing blanks removed.
    file, line : str, int
        Where the card starts.
    spans : list or None
        When asked for: per field ``i >= 1``, ``(line index, format, position)``
        with format ``"free"``, ``"free*"``, ``"small"`` or ``"large"`` and position
        the comma-separated token index (free) or the first column (fixed).
    lines : list of int or None
        When asked for: indices of the physical lines of the card.
    """

    fields: list[str]
    file: str
    line: int
    spans: list | None = None
    lines: list | None = None

    @property
    def name(self) -> str:
        """The card name."""
        return self.fields[0]

    def where(self) -> str:
        """``file line N``."""
        return f"{self.file} line {self.line}"


class Subcase:
    """The ``KEY = value`` commands of one subcase: ``params[KEY] = [value]``.

    ``value`` is an int for an integer, else the text (as pyNastran's case
    control deck holds them).
    """

    __slots__ = ("params",)

    def __init__(self, params: dict[str, list] | None = None) -> None:
        self.params: dict[str, list] = dict(params or {})


class CaseControl:
    """The case control commands bayesupdate reads (``SPC = n``), per subcase.

    Attributes
    ----------
    subcases : dict of int to Subcase
        Subcase 0 holds the commands above the first SUBCASE; each subcase
        inherits the global commands it does not set.
    """

    def __init__(self) -> None:
        self.subcases: dict[int, Subcase] = {0: Subcase()}
        self._current = 0

    def add_line(self, text: str) -> None:
        """Read one case control line (comments and other commands are ignored)."""
        body = text.split("$", 1)[0].strip().upper()
        if not body:
            return
        m = re.match(r"SUBCASE\s*=?\s*(\d+)", body)
        if m:
            self._current = int(m.group(1))
            self.subcases[self._current] = Subcase(self.subcases[0].params)
            return
        if "=" in body:
            key, value = (s.strip() for s in body.split("=", 1))
            key = re.sub(r"\(.*\)", "", key).strip()  # DISP(PRINT) = ALL
            if key:
                number = parse_int(value)
                self.subcases[self._current].params[key] = [value if number is None
                                                            else number]


@dataclass
class RawDeck:
    """What :func:`read_raw_deck` found besides the cards.

    Attributes
    ----------
    case_control : CaseControl or None
        None for a file of bulk data only (no CEND).
    enddata : bool
        Whether ENDDATA ended the bulk data.
    lines : list of str or None
        Every physical line (INCLUDEs inlined), when asked for.
    enddata_line : int or None
        Index in ``lines`` of the ENDDATA line.
    """

    case_control: CaseControl | None = None
    enddata: bool = False
    lines: list[str] | None = None
    enddata_line: int | None = None


def _has_cend(path: Path) -> bool:
    """Whether the main file has a CEND line before any BEGIN BULK (a complete deck)."""
    for line in _file_lines(path):
        if _CEND.match(line.text):
            return True
        if _BEGIN_BULK.match(line.text):
            return False
    return False


def _split_line(text: str, first: bool, where: Line) -> tuple[list[str], str, list[int]]:
    """The data fields of a physical line, its format and the fields' positions."""
    body = text.split("$", 1)[0]
    if "," in body:
        if "\t" in body:
            body = body.replace("\t", " ")
        tokens = body.split(",")
        large = tokens[0].strip().endswith("*")
        n = 4 if large else 8
        data = tokens[1:1 + n]
        extra = tokens[1 + n:]
        if len(extra) > 1 or (extra and extra[0].strip() and extra[0].strip()[:1] not in "+*"):
            name = tokens[0].strip() if first else "a continuation"
            raise InputError(f"{where.file}: line {where.number}: {name or 'a continuation'} "
                             f"has {len(tokens)} free-field fields on one line, and NASTRAN "
                             f"reads {n + 2} (name, {n} data, continuation): put the fields past "
                             f"the {'fifth' if large else 'ninth'} on a continuation line")
        data += [""] * (n - len(data))
        return ([t.strip() for t in data], "free*" if large else "free",
                list(range(1, 1 + n)))
    body = body.expandtabs(8)
    large = body[:8].rstrip().endswith("*") if first else body[:1] == "*"
    width, n = (16, 4) if large else (8, 8)
    cols = [8 + width * k for k in range(n)]
    return [body[c:c + width].strip() for c in cols], "large" if large else "small", cols


def _first_field(text: str) -> str:
    body = text.split("$", 1)[0]
    if "," in body:
        return body.split(",", 1)[0]
    return body.expandtabs(8)[:8]


def read_raw_deck(path: Path, keep_lines: bool = False, spans_for=None
                  ) -> tuple[RawDeck, Iterator[RawCard]]:
    """Read a NASTRAN input file: its case control, then its bulk data cards one by one.

    Parameters
    ----------
    path : Path
    keep_lines : bool
        Keep every physical line (INCLUDEs inlined) in ``RawDeck.lines`` and the
        lines and field positions of the cards that ``spans_for`` selects.
    spans_for : callable, optional
        ``spans_for(name, first_field_text) -> bool``: the cards whose field
        positions are recorded (only with ``keep_lines``).

    Returns
    -------
    deck : RawDeck
        Filled while the cards are read: complete once the iterator is exhausted.
    cards : iterator of RawCard
    """
    deck = RawDeck(lines=[] if keep_lines else None)
    complete = _has_cend(path)
    return deck, _cards(path, deck, complete, keep_lines, spans_for)


def _cards(path: Path, deck: RawDeck, complete: bool, keep_lines: bool, spans_for
           ) -> Iterator[RawCard]:
    lines = iter_lines(path)
    store = deck.lines
    index = -1

    def advance() -> Line | None:
        nonlocal index
        line = next(lines, None)
        if line is not None:
            index += 1
            if store is not None:
                store.append(line.text)
        return line

    if complete:
        cc = CaseControl()
        deck.case_control = cc
        section = "executive"
    else:
        section = "bulk"
    while True:  # executive and case control, or comments before BEGIN BULK
        line = advance()
        if line is None:
            if section != "bulk":
                raise InputError(f"{path}: no BEGIN BULK after CEND: the deck has no bulk data")
            return
        if section == "executive":
            if _CEND.match(line.text):
                section = "case"
            continue
        if section == "case":
            if _BEGIN_BULK.match(line.text):
                break
            if not line.text.lstrip().startswith("$"):
                cc.add_line(line.text)
            continue
        # bulk data only: a leading BEGIN BULK may follow comments, nothing else
        stripped = line.text.split("$", 1)[0].strip()
        if not stripped:
            continue
        if _BEGIN_BULK.match(line.text):
            break  # only comments before it
        # the first bulk data line itself
        yield from _bulk(path, deck, line, advance, keep_lines, spans_for, lambda: index)
        return
    yield from _bulk(path, deck, None, advance, keep_lines, spans_for, lambda: index)


def _bulk(path: Path, deck: RawDeck, first: Line | None, advance, keep_lines: bool, spans_for,
          position) -> Iterator[RawCard]:
    current: RawCard | None = None
    pending_name = ""
    line = first if first is not None else advance()
    seen_before = False
    if first is not None:
        # a BEGIN BULK line later in a bulk-data-only file is refused as before
        seen_before = True
    while line is not None:
        text = line.text
        stripped = text.split("$", 1)[0]
        if not stripped.strip():
            line = advance()
            continue
        head = _first_field(text)
        if seen_before and _BEGIN_BULK.match(text):
            raise InputError(f"{path}: BEGIN BULK without CEND: give a complete deck "
                             "(executive control, CEND, case control, BEGIN BULK) or bulk "
                             "data only")
        continuation = head[:1] in ("+", "*") or not head.strip()
        if continuation:
            if current is None:
                raise InputError(f"{line.file} line {line.number}: a continuation line "
                                 "with no card before it")
            data, fmt, pos = _split_line(text, False, line)
        else:
            if _ENDDATA.match(head.strip().upper()):
                if current is not None:
                    yield _finish(current)
                deck.enddata = True
                deck.enddata_line = position()
                while advance() is not None:  # keep the rest of the file for a copy
                    pass
                return
            if current is not None:
                yield _finish(current)
            pending_name = head.strip().rstrip("*").strip().upper()
            data, fmt, pos = _split_line(text, True, line)
            record = keep_lines and (spans_for is None or spans_for(pending_name, data[0]))
            current = RawCard([pending_name], line.file, line.number,
                              [] if record else None, [] if record else None)
        if current.spans is not None:
            current.lines.append(position())
            current.spans.extend((position(), fmt, p) for p in pos)
        current.fields.extend(data)
        line = advance()
    if current is not None:
        yield _finish(current)


def _finish(card: RawCard) -> RawCard:
    fields = card.fields
    while len(fields) > 1 and not fields[-1]:
        fields.pop()
    return card
