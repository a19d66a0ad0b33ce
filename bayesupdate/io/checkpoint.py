"""Checkpoint files written in place, and the state they had before a run.

``sample`` writes its chain (an HDF5 file, step by step, so that a killed run
resumes) in the output folder itself, not in a staging folder.  A run that
fails there (a disk that fills up or turns read-only in the middle of a step)
can leave the file damaged.  :func:`guarded_checkpoint` keeps the state of the
files from before the run:

* a run that **continues** the files (``in_place=True``: ``sample --resume``)
  works on them while a hidden copy ``.NAME.before`` of each is kept beside them;
* a run that **replaces** them (``in_place=False``: ``sample --force``) first
  renames each to ``.NAME.before``.

On success the ``.before`` files are removed.  On an error every file is put
back as it was (a file that did not exist is removed) and the error passes on,
an :class:`OSError` as one line (:func:`bayesupdate.io.outputs.disk_error`)
that says what the folder holds.  On an interruption (Ctrl-C, SIGTERM) the
files written are kept when they hold progress worth resuming (the caller's
``kept``), else put back.  Renames need no free space, so putting back works
on a full disk.  A run killed outright (SIGKILL) can leave ``.before`` files:
:func:`recover_checkpoint`, called by the next run first, settles them by the
same rule.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

__all__ = ["backup_path", "guarded_checkpoint", "recover_checkpoint"]


def backup_path(path: Path) -> Path:
    """The hidden name beside ``path`` under which its state before the run is kept."""
    return path.with_name(f".{path.name}.before")


def _put_back(files: list[Path]) -> str | None:
    """Every file of ``files`` as it was: its ``.before`` renamed back, or removed.

    Returns None, or (when the folder no longer lets it, e.g. turned read-only) what
    is left where, for the user.
    """
    from .outputs import os_reason

    for path in files:
        before = backup_path(path)
        try:
            if before.exists():
                os.replace(before, path)
            elif path.exists() or path.is_symlink():
                path.unlink()
        except OSError as exc:
            return (f"it could not be put back as it was ({os_reason(exc)}): the state from "
                    f"before this run is in the .before files of {path.parent}")
    return None


def _drop_backups(files: list[Path]) -> None:
    for path in files:
        if backup_path(path).exists():  # (unlink on a read-only disk fails even when absent)
            backup_path(path).unlink()


def recover_checkpoint(folder: str | os.PathLike, names: Sequence[str],
                       kept: Callable[[], bool]) -> bool:
    """Settle the ``.before`` files a killed run left in ``folder``.

    Parameters
    ----------
    folder : path-like
        The folder of the files.
    names : sequence of str
        The file names guarded together.
    kept : callable
        True when the files as they are hold progress worth keeping (then the
        ``.before`` files are removed); otherwise the files are put back.

    Returns
    -------
    bool
        Whether anything was left to settle.
    """
    files = [Path(folder) / n for n in names]
    if not any(backup_path(f).exists() for f in files):
        return False
    if kept():
        _drop_backups(files)
    else:
        _put_back(files)
    return True


@contextmanager
def guarded_checkpoint(folder: str | os.PathLike, names: Sequence[str], *, in_place: bool,
                       kept: Callable[[], bool], outcome: str) -> Iterator[None]:
    """Run a block that writes the files ``names`` of ``folder``; on failure, put them back.

    Parameters
    ----------
    folder : path-like
        The output folder (created by the block if need be; removed again on
        failure when the block created it and it is left empty).
    names : sequence of str
        The files guarded together (for ``sample``: the chain and its manifest).
    in_place : bool
        True: the block continues the existing files (a copy of each is kept);
        False: the block writes new ones (the existing ones are set aside).
    kept : callable
        On an interruption: True when the files hold progress worth resuming.
    outcome : str
        What ``folder`` holds after a failure, for the one-line message.

    Raises
    ------
    InputError
        The copy cannot be made (a full disk, before any change), or the block
        raised an :class:`OSError` (one line naming ``folder``).
    """
    from .outputs import disk_error, os_reason

    folder = Path(folder)
    created = not folder.exists()
    files = [folder / n for n in names]
    path, done = files[0], []
    try:
        for path in files:
            if path.exists():
                if in_place:
                    shutil.copy2(path, backup_path(path))
                else:
                    os.replace(path, backup_path(path))
                done.append(path)
    except OSError as exc:
        if not in_place:
            _put_back(done)
            raise disk_error(folder, exc) from None
        _drop_backups(files)
        raise InputError(f"{folder}: cannot keep a copy of {path.name} while this run continues "
                         f"it: {os_reason(exc)}; nothing was changed there") from None
    try:
        yield
    except Exception as exc:
        failed = _put_back(files)
        _remove_if_created(folder, created)
        if isinstance(exc, OSError):
            raise disk_error(folder, exc, outcome=failed or outcome) from None
        raise
    except BaseException:
        if kept():
            _drop_backups(files)
        else:
            _put_back(files)
            _remove_if_created(folder, created)
        raise
    _drop_backups(files)


def _remove_if_created(folder: Path, created: bool) -> None:
    if created and folder.is_dir() and not any(folder.iterdir()):
        try:
            folder.rmdir()
        except OSError:  # the parent turned read-only: an empty folder stays
            pass
