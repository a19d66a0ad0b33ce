"""bayesupdate.io.outputs: one JSON document (write_json); staged, atomic output folders."""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile

import pytest

from bayesupdate.errors import InputError
from bayesupdate.io import outputs
from bayesupdate.io.outputs import staged_output, write_json


def test_write_json_creates_the_folder_and_round_trips(tmp_path):
    target = tmp_path / "results" / "deeper" / "doc.json"
    doc = {"rows": [{"a": 1, "b": [1.5, None]}], "name": "x"}
    assert write_json(target, doc) == target
    assert json.loads(target.read_text()) == doc
    assert target.read_text() == json.dumps(doc, indent=1)
    write_json(str(target), [1, 2], indent=2)  # replaced; a str path is taken too
    assert target.read_text() == json.dumps([1, 2], indent=2)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _write_like_the_commands(tmp):
    # a figures folder and files made the way tempfile makes them (0700, 0600)
    figures = tmp / "figures"
    figures.mkdir()
    os.chmod(figures, 0o700)
    fd, name = tempfile.mkstemp(dir=figures, suffix=".png")
    os.write(fd, b"png")
    os.close(fd)
    (tmp / "result.json").write_text("{}")
    os.chmod(tmp / "result.json", 0o600)
    return os.path.basename(name)


def test_outputs_get_ordinary_modes_folders_keep_their_execute_bit(tmp_path):
    # issue 30: OUT/figures came out 0644 (no execute bit: an ordinary user could not
    # open it); folders are 0777 and files 0666 less the umask, as any file a user writes
    out = tmp_path / "out"
    old = os.umask(0o022)
    try:
        with staged_output(out, force=False) as tmp:
            png = _write_like_the_commands(tmp)
    finally:
        os.umask(old)
    assert _mode(out / "figures") == 0o755
    assert _mode(out / "figures" / png) == 0o644 and _mode(out / "result.json") == 0o644
    assert sorted(p.name for p in out.iterdir()) == ["figures", "result.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]      # no stray folder


def test_an_existing_output_folder_is_staged_inside_itself(tmp_path):
    # a mount point is an existing folder on another file system than its parent: the
    # staging folder is made inside it, so that every move is a rename
    out = tmp_path / "mnt"
    out.mkdir()
    with staged_output(out, force=True) as tmp:
        assert tmp.parent == out
        (tmp / "result.json").write_text("{}")
    assert [p.name for p in out.iterdir()] == ["result.json"]


def test_a_move_that_cannot_be_a_rename_is_a_copy(tmp_path, monkeypatch):
    real = os.replace

    def cross_device(src, dst):
        if str(dst).endswith(("figures", "result.json")):
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        return real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", cross_device)
    out = tmp_path / "out"
    with staged_output(out, force=False) as tmp:
        png = _write_like_the_commands(tmp)
    assert (out / "figures" / png).read_bytes() == b"png"
    assert _mode(out / "figures") & 0o111 and (out / "result.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("code, words", [(errno.ENOSPC, "No space left on device"),
                                         (errno.EROFS, "Read-only file system")])
def test_a_full_or_read_only_disk_is_one_line_and_leaves_the_old_results(tmp_path, code, words):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("old")
    with pytest.raises(InputError, match=words) as info:
        with staged_output(out, force=True) as tmp:
            raise OSError(code, os.strerror(code), str(tmp / "result.json"))
    assert "\n" not in str(info.value) and str(out) in str(info.value)
    assert [p.name for p in out.iterdir()] == ["result.json"]
    assert (out / "result.json").read_text() == "old"
