"""Output directories that are never left half-written, one rule for every command.

:func:`staged_output` yields a temporary directory beside ``OUT``; only when
the block finishes without an exception are its files moved into ``OUT``
(created if needed), each by an atomic rename.  On an error (or Ctrl-C) the
temporary directory is removed and ``OUT`` is untouched.

The rule for an existing ``OUT`` (``force`` given): a file, or a non-empty
directory without ``force``, is refused with one line before any work; with
``force`` the files of the same name are replaced and the command says so on
stderr.  Callers that pass no ``force`` keep the old behaviour (replace
silently), for the commands that manage their own directories (``sample
--resume``).

:func:`write_json` writes one JSON document, its folder created: the
results file of a study or benchmark.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

__all__ = ["staged_output", "check_output_dir", "write_json"]


def check_output_dir(out: str | os.PathLike, force: bool | None) -> None:
    """Refuse ``out`` before any work: an existing file, or (``force`` False) a non-empty directory.

    Raises
    ------
    InputError
        One line naming ``out`` and what to do.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is a file, not an output directory; choose "
                         "another --out")
    if force is False and out.is_dir() and any(out.iterdir()):
        raise InputError(f"{out}: output directory exists and is not empty (pass --force to "
                         "replace its files, or choose another --out)")


@contextmanager
def staged_output(out: str | os.PathLike, force: bool | None = None) -> Iterator[Path]:
    """Stage files for ``out``; move them in on success only (the module docstring's rule)."""
    out = Path(out)
    check_output_dir(out, force)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    out.mkdir(parents=True, exist_ok=True)
    replaced = []
    for item in tmp.iterdir():
        target = out / item.name
        if target.exists():
            replaced.append(item.name)
        if target.is_dir() and not item.is_dir():
            shutil.rmtree(target)
        if item.is_dir() and target.exists():
            shutil.rmtree(target)
        os.replace(item, target)
        if not item.is_dir():
            os.chmod(target, 0o644)     # the permissions of every other output file
    shutil.rmtree(tmp, ignore_errors=True)
    if replaced and force:
        print(f"bayesupdate: replaced {len(replaced)} existing file(s) in {out} "
              f"({', '.join(sorted(replaced)[:5])}{', ...' if len(replaced) > 5 else ''})",
              file=sys.stderr)


def write_json(path: str | os.PathLike, doc: object, *, indent: int = 1) -> Path:
    """Write ``doc`` to ``path`` as JSON, creating the folder it goes in.

    Parameters
    ----------
    path : path-like
        The file (replaced if it exists).
    doc : object
        Anything :func:`json.dumps` takes.
    indent : int
        Spaces per level.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=indent))
    return path
