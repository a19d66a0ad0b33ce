"""The base of every bulk data entry: its card name and where it was read."""

from __future__ import annotations

__all__ = ["Entry"]


class Entry:
    """A bulk data entry: its ``type`` (card name) and ``where`` it was read."""

    __slots__ = ("type", "where")

    def __init__(self, type: str, where: str) -> None:
        self.type, self.where = type, where

    def __repr__(self) -> str:
        keys = [k for cls in type(self).__mro__ for k in getattr(cls, "__slots__", ())
                if not k.endswith("_ref") and k != "where"]
        return f"{type(self).__name__}(" + ", ".join(
            f"{k}={getattr(self, k, None)!r}" for k in keys) + ")"
