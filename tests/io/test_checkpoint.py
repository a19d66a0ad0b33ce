"""bayesupdate.io.checkpoint: files written in place, put back as they were when a run fails."""

from __future__ import annotations

import errno
import os

import pytest

from bayesupdate.errors import InputError
from bayesupdate.io import checkpoint
from bayesupdate.io.checkpoint import backup_path, guarded_checkpoint, recover_checkpoint

NAMES = ("chain.h5", "run.json")


def _old_run(folder):
    folder.mkdir(exist_ok=True)
    (folder / "chain.h5").write_bytes(b"old chain")
    (folder / "run.json").write_text("old run")
    (folder / "posterior.nc").write_bytes(b"old product")


def _state(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _full_disk(path):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


@pytest.mark.parametrize("in_place", [True, False])
def test_a_failed_run_puts_the_files_back_and_says_so_in_one_line(tmp_path, in_place):
    out = tmp_path / "out"
    _old_run(out)
    before = _state(out)
    with pytest.raises(InputError) as info:
        with guarded_checkpoint(out, NAMES, in_place=in_place, kept=lambda: True,
                                outcome="chain.h5 is back at its 7 steps"):
            if in_place:  # a resume appends to the chain, then the disk fills up
                with open(out / "chain.h5", "ab") as fh:
                    fh.write(b" + half a step")
            else:         # a fresh run: the old chain is set aside, a new one started
                assert not (out / "chain.h5").exists()
                (out / "chain.h5").write_bytes(b"new")
                (out / "run.json").write_text("new run")
            _full_disk(out / "chain.h5")
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{out}: cannot write the results: ")
    assert "No space left on device" in message and "back at its 7 steps" in message
    assert _state(out) == before                 # bytes and names: no .before file left


@pytest.mark.parametrize("in_place", [True, False])
def test_a_finished_run_keeps_its_files_and_drops_the_old_state(tmp_path, in_place):
    out = tmp_path / "out"
    _old_run(out)
    with guarded_checkpoint(out, NAMES, in_place=in_place, kept=lambda: True, outcome=""):
        (out / "chain.h5").write_bytes(b"finished chain")
        if not in_place:
            (out / "run.json").write_text("new run")
    assert _state(out) == {"chain.h5": b"finished chain", "posterior.nc": b"old product",
                           "run.json": b"old run" if in_place else b"new run"}


@pytest.mark.parametrize("kept", [True, False])
def test_an_interruption_keeps_progress_worth_resuming_else_puts_back(tmp_path, kept):
    out = tmp_path / "out"
    _old_run(out)
    before = _state(out)
    with pytest.raises(KeyboardInterrupt):
        with guarded_checkpoint(out, NAMES, in_place=False, kept=lambda: kept, outcome=""):
            (out / "chain.h5").write_bytes(b"12 steps")
            (out / "run.json").write_text("new run")
            raise KeyboardInterrupt
    if kept:
        assert _state(out) == {**before, "chain.h5": b"12 steps", "run.json": b"new run"}
    else:
        assert _state(out) == before


def test_other_errors_pass_on_unchanged_and_a_created_folder_goes(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(InputError, match="sampling cannot start"):
        with guarded_checkpoint(out, NAMES, in_place=False, kept=lambda: False, outcome=""):
            out.mkdir()
            (out / "run.json").write_text("manifest")
            raise InputError("sampling cannot start: bad walkers")
    assert not out.exists()


def test_a_copy_that_does_not_fit_is_refused_before_any_change(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _old_run(out)
    before = _state(out)

    def copy_on_a_full_disk(src, dst):
        with open(dst, "wb") as fh:
            fh.write(b"half")
        _full_disk(dst)

    monkeypatch.setattr(checkpoint.shutil, "copy2", copy_on_a_full_disk)
    ran = []
    with pytest.raises(InputError, match=r"cannot keep a copy of chain\.h5 while this run "
                                         r"continues it: No space left on device; nothing"):
        with guarded_checkpoint(out, NAMES, in_place=True, kept=lambda: True, outcome=""):
            ran.append(True)
    assert not ran and _state(out) == before


@pytest.mark.parametrize("kept", [True, False])
def test_recover_settles_what_a_killed_run_left(tmp_path, kept):
    out = tmp_path / "out"
    _old_run(out)
    os.replace(out / "chain.h5", backup_path(out / "chain.h5"))   # set aside, then killed
    os.replace(out / "run.json", backup_path(out / "run.json"))
    (out / "chain.h5").write_bytes(b"new, 0 steps" if not kept else b"new, 40 steps")
    assert recover_checkpoint(out, NAMES, lambda: kept)
    names = sorted(p.name for p in out.iterdir())
    if kept:
        assert names == ["chain.h5", "posterior.nc"]
        assert (out / "chain.h5").read_bytes() == b"new, 40 steps"
    else:
        assert _state(out) == {"chain.h5": b"old chain", "posterior.nc": b"old product",
                               "run.json": b"old run"}
    assert not recover_checkpoint(out, NAMES, lambda: kept)          # nothing left to settle
