"""PARAM: a parameter name and its values."""

from __future__ import annotations

from ..fields import CardFields
from .base import Entry

__all__ = ["Param"]


class Param(Entry):
    """PARAM N V1 V2: ``key`` and ``values`` (int, float, upper-case text or None)."""

    __slots__ = ("key", "values")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PARAM", f.raw.where())
        self.key = f.string(1, "N")
        self.values = [f.value(i) for i in range(2, max(len(f), 3))]
