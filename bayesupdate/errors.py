"""Exceptions for bad input: each carries one line that names the problem.

The command line turns an :class:`InputError` into that line on standard
error and exit status 2.
"""

from __future__ import annotations

__all__ = ["InputError", "one_line"]


class InputError(ValueError):
    """Input that cannot be used: a file, a model, test data or an option."""


def one_line(text: object) -> str:
    """``text`` (an exception or a string) folded onto one line, blank lines dropped."""
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())
