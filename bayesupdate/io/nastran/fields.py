"""Typed access to the fields of a raw card, with one-line errors naming file, line and card.

Field ``i`` is counted as pyNastran counts it: 0 is the card name, 1 the first
data field (QRG field number minus one, continuation fields skipped).
"""

from __future__ import annotations

from typing import Any

from ...errors import InputError
from .bulk import RawCard, parse_int, parse_real

__all__ = ["REQUIRED", "CardFields"]

#: Marker of a field without a default (blank is an error).
REQUIRED: Any = object()


class CardFields:
    """The fields of one raw card, read as integers, reals, strings or components.

    Parameters
    ----------
    raw : RawCard
    """

    __slots__ = ("raw", "fields", "label")

    def __init__(self, raw: RawCard) -> None:
        self.raw = raw
        self.fields = raw.fields
        self.label = raw.name
        if len(raw.fields) > 1 and raw.fields[1]:
            self.label = f"{raw.name} {raw.fields[1]}"

    def __len__(self) -> int:
        return len(self.fields)

    def error(self, text: str) -> InputError:
        """An InputError ``file line N: CARD id: text``."""
        return InputError(f"{self.raw.where()}: {self.label}: {text}")

    def text(self, i: int) -> str:
        """The stripped text of field ``i`` ('' when blank or past the end)."""
        return self.fields[i] if i < len(self.fields) else ""

    def _bad(self, i: int, name: str, want: str) -> InputError:
        return self.error(f"field {i + 1} ({name}) = {self.text(i)!r} is not {want}")

    def _blank(self, i: int, name: str, want: str, default: Any) -> Any:
        if default is REQUIRED:
            raise self.error(f"field {i + 1} ({name}) is blank; {want} is required")
        return default

    def int(self, i: int, name: str, default: Any = REQUIRED) -> Any:
        """An integer field."""
        text = self.text(i)
        if not text:
            return self._blank(i, name, "an integer", default)
        value = parse_int(text)
        if value is None:
            raise self._bad(i, name, "an integer")
        return value

    def real(self, i: int, name: str, default: Any = REQUIRED) -> Any:
        """A real field (an integer there is an error, as in NASTRAN)."""
        text = self.text(i)
        if not text:
            return self._blank(i, name, "a real number", default)
        value = parse_real(text)
        if value is None:
            want = ("a real number (an integer needs a decimal point: "
                    f"{text}.)") if parse_int(text) is not None else "a real number"
            raise self._bad(i, name, want)
        return value

    def number(self, i: int, name: str, default: Any = REQUIRED) -> Any:
        """An integer or a real field (int or float)."""
        text = self.text(i)
        if not text:
            return self._blank(i, name, "a number", default)
        value = parse_int(text)
        if value is None:
            value = parse_real(text)
        if value is None:
            raise self._bad(i, name, "a number")
        return value

    def string(self, i: int, name: str, default: Any = REQUIRED) -> Any:
        """A character field (upper case)."""
        text = self.text(i)
        if not text:
            return self._blank(i, name, "a name", default)
        if parse_int(text) is not None or parse_real(text) is not None:
            raise self._bad(i, name, "a name")
        return text.upper()

    def value(self, i: int) -> Any:
        """An integer, a real, a string or None (blank)."""
        text = self.text(i)
        if not text:
            return None
        for parse in (parse_int, parse_real):
            value = parse(text)
            if value is not None:
                return value
        return text.upper()

    def components(self, i: int, name: str, default: Any = REQUIRED) -> Any:
        """Component digits (``"123456"``, each of 0..6 at most once) as a string."""
        text = self.text(i)
        if not text:
            return self._blank(i, name, "components", default)
        if not text.isdigit() or len(set(text)) != len(text) or not set(text) <= set("0123456"):
            raise self._bad(i, name, "components (digits 1..6, each at most once)")
        return text

    def grids(self, start: int, name: str) -> list[int]:
        """Integers from field ``start`` on, with ``THRU`` ranges expanded; blanks skipped."""
        out: list[int] = []
        i = start
        while i < len(self.fields):
            text = self.text(i)
            if text.upper() == "THRU":
                if not out or i + 1 >= len(self.fields):
                    raise self.error(f"field {i + 1}: THRU needs an id before and after it")
                last = self.int(i + 1, name)
                if last < out[-1]:
                    raise self.error(f"field {i + 2}: THRU {last} is below {out[-1]}")
                out.extend(range(out[-1] + 1, last + 1))
                i += 2
                continue
            if text:
                out.append(self.int(i, name))
            i += 1
        return out

    def no_more(self, n: int) -> None:
        """Refuse fields past the first ``n`` (field numbers as pyNastran counts them)."""
        if len(self.fields) > n:
            extra = next(i for i in range(n, len(self.fields)) if self.fields[i])
            raise self.error(f"field {extra + 1} = {self.fields[extra]!r}: the card has "
                             f"{n - 1} data fields at most")
