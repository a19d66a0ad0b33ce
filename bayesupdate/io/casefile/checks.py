"""Value checks of a case file's keys: types, ranges, paths and the ``[solver]`` table.

Each check returns the value converted, or raises :class:`BadCase` with the key
(``where``) and the bad value; :func:`~.read.read_case_file` prefixes the case
file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ...estimate.stages import SOLVER_KEYS, BadCase, SolverOptions

__all__ = [
    "as_int", "as_list", "as_number", "as_positive", "as_str", "as_table", "check_keys",
    "resolve_path", "solver_options", "solver_table",
]


def check_keys(table: dict, allowed: Sequence[str], where: str) -> None:
    """Refuse the first key of ``table`` that is not in ``allowed``."""
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise BadCase(f"unknown {where} key {unknown[0]!r} (allowed: {', '.join(allowed)})")


def as_table(value: object, where: str) -> dict:
    """``value``, a TOML table."""
    if not isinstance(value, dict):
        raise BadCase(f"{where} must be a table, got {value!r}")
    return value


def as_str(value: object, where: str) -> str:
    """``value``, a non-empty string, stripped."""
    if not isinstance(value, str) or not value.strip():
        raise BadCase(f"{where} = {value!r} must be a non-empty string")
    return value.strip()


def as_int(value: object, where: str, low: int = 1) -> int:
    """``value``, an integer (not a bool) of at least ``low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise BadCase(f"{where} = {value!r} must be an integer >= {low}")
    return int(value)


def as_number(value: object, where: str) -> float:
    """``value``, a finite int or float (not a bool), as a float."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BadCase(f"{where} = {value!r} must be a finite number")
    return float(value)


def as_positive(value: object, where: str) -> float:
    """``value``, a finite positive number, as a float."""
    x = as_number(value, where)
    if x <= 0:
        raise BadCase(f"{where} = {value!r} must be positive")
    return x


def as_list(value: object, where: str) -> list:
    """``value``, a non-empty list."""
    if not isinstance(value, list) or not value:
        raise BadCase(f"{where} must be a non-empty list, got {value!r}")
    return value


def resolve_path(base: Path, value: object, key: str) -> Path:
    """The path ``value`` (a string, ``~`` expanded), relative to ``base`` unless absolute."""
    text = as_str(value, key)
    p = Path(text).expanduser()
    return p if p.is_absolute() else base / p


def solver_options(table: dict, where: str, base: SolverOptions) -> SolverOptions:
    """``base`` with the solver keys of ``table`` (``[solver]`` or a stage), checked."""
    from ...estimate.registry import names
    from ...kernel.weighting import WEIGHTINGS

    out = {}
    if "method" in table:
        out["method"] = as_str(table["method"], f"{where} method")
        if out["method"] not in names():
            raise BadCase(f"{where} method = {out['method']!r} (use one of {', '.join(names())})")
    if "weighting" in table:
        out["weighting"] = as_str(table["weighting"], f"{where} weighting")
        if out["weighting"] not in WEIGHTINGS:
            raise BadCase(f"{where} weighting = {out['weighting']!r} "
                       f"(use one of {', '.join(WEIGHTINGS)})")
    if "beta" in table:
        out["beta"] = as_number(table["beta"], f"{where} beta")
        if not 0 <= out["beta"] <= 1:
            raise BadCase(f"{where} beta = {table['beta']!r} must lie in [0, 1] (Eq. 35)")
    if "max_iter" in table:
        out["max_iter"] = as_int(table["max_iter"], f"{where} max_iter")
    if "tol" in table:
        out["tol"] = as_positive(table["tol"], f"{where} tol")
    return replace(base, **out)


def solver_table(doc: dict) -> dict:
    """The case's ``[solver]`` table (empty if none), its keys checked."""
    table = as_table(doc.get("solver", {}), "[solver]")
    check_keys(table, SOLVER_KEYS, "[solver]")
    return table

