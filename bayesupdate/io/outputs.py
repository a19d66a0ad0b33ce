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

import errno
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError, one_line

__all__ = ["check_output_dir", "disk_error", "ordinary_modes", "os_reason", "staged_output",
           "umask", "write_by_copy", "write_json"]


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


def umask() -> int:
    """The process's file-creation mask (read without changing it for long)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def ordinary_modes(path: Path) -> None:
    """Give ``path`` and everything under it ordinary modes: files 0666, folders 0777, less umask.

    Temporary files and folders (``tempfile``) are created 0600 and 0700; results moved
    out of them must read like any other file the user writes.
    """
    mask = umask()
    if path.is_dir() and not path.is_symlink():
        os.chmod(path, 0o777 & ~mask)
        for root, dirs, files in os.walk(path):
            for d in dirs:
                os.chmod(os.path.join(root, d), 0o777 & ~mask)
            for f in files:
                os.chmod(os.path.join(root, f), 0o666 & ~mask)
    elif path.exists():
        os.chmod(path, 0o666 & ~mask)


def os_reason(exc: OSError) -> str:
    """The system's words for ``exc`` on one line: "No space left on device", ...

    HDF5 (h5py) puts a long, multi-line report in ``strerror``; its ``errno`` is the
    system's, so ``os.strerror`` of it is preferred where it is set.
    """
    if exc.errno:
        return os.strerror(exc.errno)
    return one_line(exc.strerror or exc) or type(exc).__name__


def disk_error(out: Path, exc: OSError, *, outcome: str = "nothing was changed there"
               ) -> InputError:
    """One line for an output that cannot be written (read-only or full disk, no permission).

    Parameters
    ----------
    out : Path
        The output folder named first.
    exc : OSError
        The failure; its reason (:func:`os_reason`) and file are given.
    outcome : str
        What the user finds in ``out`` afterwards.
    """
    where = f" ({exc.filename})" if exc.filename else ""
    return InputError(f"{out}: cannot write the results: {os_reason(exc)}{where}; {outcome}")


def _move(item: Path, target: Path) -> None:
    """Move ``item`` to ``target`` (replacing it): a rename, or a copy where none can cross."""
    if target.is_dir() and not target.is_symlink():
        shutil.rmtree(target)
    elif target.exists() or target.is_symlink():
        target.unlink()
    try:
        os.replace(item, target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        if item.is_dir():
            shutil.copytree(item, target)
            shutil.rmtree(item)
        else:
            shutil.copy2(item, target)
            item.unlink()


#: OS errors of the disk itself (full, read-only, quota, permission), which a writer may
#: have wrapped in its own one line naming a file inside the staging folder.
_DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EACCES, errno.EPERM,
                          errno.EFBIG})


@contextmanager
def staged_output(out: str | os.PathLike, force: bool | None = None) -> Iterator[Path]:
    """Stage files for ``out``; move them in on success only (the module docstring's rule).

    The staging folder is made on the file system of ``out`` itself: inside it where
    it is an existing folder (a mount point, a mounted volume), beside it otherwise,
    so that every move is a rename; a move that still cannot be a rename is a copy.
    Moved files get ordinary modes (:func:`ordinary_modes`).  A disk that is
    read-only or full, or a folder without permission, is one line
    (:class:`~bayesupdate.errors.InputError`), with the staging folder removed.
    """
    out = Path(out)
    check_output_dir(out, force)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        if out.is_dir():
            base = out
        else:
            parent.mkdir(parents=True, exist_ok=True)
            base = parent
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=base))
    except OSError as exc:
        raise disk_error(out, exc) from None
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        items = sorted(tmp.iterdir())
        replaced = [item.name for item in items if (out / item.name).exists()]
        for item in items:
            ordinary_modes(item)
        for item in items:
            _move(item, out / item.name)
    except OSError as exc:
        raise disk_error(out, exc) from None
    except InputError as exc:  # a writer's own one line on a disk error names the staging
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, OSError) and cause.errno in _DISK_ERRNOS:
            raise disk_error(out, cause) from None
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if replaced and force:
        print(f"bayesupdate: replaced {len(replaced)} existing file(s) in {out} "
              f"({', '.join(sorted(replaced)[:5])}{', ...' if len(replaced) > 5 else ''})",
              file=sys.stderr)


def write_by_copy(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """Write ``path`` by ``write(scratch_file)`` in the system's temporary folder, then a copy.

    For writers that do not fail cleanly on a full disk: HDF5 (h5py, under
    h5netcdf's netCDF-4 files) can end the process with a segmentation fault when a
    write fails while a file is closed.  The copy is a plain write, which fails with
    an :class:`OSError` that :func:`staged_output` turns into one line.

    Parameters
    ----------
    path : path-like
        The file to write (typically inside a :func:`staged_output` folder).
    write : callable
        Writes the file at the path it is given.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="bayesupdate-") as scratch:
        tmp = Path(scratch) / path.name
        write(tmp)
        try:
            shutil.copyfile(tmp, path)
        except OSError as exc:  # named by the file being written, not the scratch copy
            raise OSError(exc.errno, exc.strerror, str(path)) from None
    return path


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
