"""Command-line options read from an options dataclass: one source for a default and its help.

A field of an options dataclass (:class:`~bayesupdate.estimate.options.Options`)
that a subcommand exposes carries its command-line help in its metadata,
``field(default=0.01, metadata={"help": "level of the fit test"})``; the help is
a format string (``{default}`` is the field's default, other names are given by
the subcommand).  :func:`add_field_option` adds the option with that default and
that help, so neither is written twice.
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, Field, fields
from typing import Any

__all__ = ["add_field_option", "field_default", "field_help"]


def _field(options: type, name: str) -> Field:
    for f in fields(options):
        if f.name == name:
            return f
    raise KeyError(f"{options.__name__} has no field {name!r}")


def field_default(options: type, name: str) -> Any:
    """The default of field ``name`` of the options dataclass ``options``.

    Parameters
    ----------
    options : type
        An options dataclass (every field has a default or a default factory).
    name : str
        The field.

    Returns
    -------
    object
        The default value (a default factory is called).
    """
    f = _field(options, name)
    return f.default_factory() if f.default is MISSING else f.default


def field_help(options: type, name: str, **values: Any) -> str:
    """The command-line help of field ``name``: its ``metadata["help"]``, formatted.

    Parameters
    ----------
    options : type
        An options dataclass.
    name : str
        The field; its metadata must hold ``"help"``.
    **values
        Names the help's format string uses besides ``default``.

    Returns
    -------
    str
    """
    return _field(options, name).metadata["help"].format(
        default=field_default(options, name), **values)


def add_field_option(p: argparse.ArgumentParser, flag: str, options: type, name: str, *,
                     help_values: dict | None = None, **kwargs: Any) -> None:
    """Add ``flag`` to a parser with the default and help of field ``name`` of ``options``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    flag : str
        The option, e.g. ``"--alpha"``.
    options : type
        The options dataclass the field belongs to.
    name : str
        The field.
    help_values : dict, optional
        Names the help's format string uses besides ``default``.
    **kwargs
        Further arguments of :meth:`argparse.ArgumentParser.add_argument`
        (``type``, ``action``, ``required``, ...); ``required=True`` sets no default.
    """
    if not kwargs.get("required"):
        kwargs.setdefault("default", field_default(options, name))
    p.add_argument(flag, help=field_help(options, name, **(help_values or {})), **kwargs)
