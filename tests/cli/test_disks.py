"""Output on real disks (issue 30): a mount point, a full disk, a read-only disk, a bad chain.

Each disk is a tmpfs mounted for the test (``mount -t tmpfs``; skipped when not
root or when the mount fails) and always unmounted.  A read-only disk is a
tmpfs mounted (or remounted) ``ro``, which refuses root too; a full one is
filled up to a few kB by a file of zeros.  Expected of ``export-case`` and
``sample``: the results, or exit status 2 and one line naming the path, with the
previous results byte for byte and no staging (``.OUT.*``) or ``.before`` file left.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
from contextlib import contextmanager
from pathlib import Path

import emcee
import pytest

from bayesupdate.cli import main
from bayesupdate.cli.sample import CHAIN, MANIFEST, PRODUCTS
from tests.truss_case import export_truss_case

CASE_FILES = ["K.mtx", "M.mtx", "dK_E1.mtx", "dK_E2.mtx", "parameters.csv", "test.json"]
FILLER = "filler"


@contextmanager
def tmpfs(path: Path, size: str = "4m", *, readonly: bool = False):
    """A tmpfs of ``size`` mounted at ``path`` (created) for the block; skip if impossible."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    path.mkdir(parents=True, exist_ok=True)
    options = f"size={size}" + (",ro" if readonly else "")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.strip()}")
    try:
        yield path
    finally:
        if subprocess.run(["umount", str(path)], capture_output=True).returncode:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


def remount_read_only(path: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True, capture_output=True)


def fill(mount: Path, leave: int) -> None:
    """Fill ``mount`` with one file of zeros until about ``leave`` bytes are free."""
    st = os.statvfs(mount)
    free = st.f_bavail * st.f_frsize
    with open(mount / FILLER, "wb") as fh:
        fh.write(bytes(max(0, free - leave)))


def digest(folder: Path) -> dict[str, str]:
    """Every entry of ``folder`` (hidden ones too) with the SHA-256 of its bytes."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.iterdir())}


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert ": error: " in err, err
    return err


# ------------------------------------------------------------------ export-case
def test_export_case_onto_a_mount_point_writes_the_case(tmp_path, capsys):
    # issue 30: [Errno 16] Device or resource busy (it renamed its own folder onto it)
    with tmpfs(tmp_path / "mnt") as mnt:
        assert main(["export-case", "planar-truss", str(mnt), "--quiet"]) == 0
        assert sorted(p.name for p in mnt.iterdir()) == CASE_FILES   # no .mnt.* left
        assert all(stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_umask() for p in mnt.iterdir())
        assert main(["modes", str(mnt), "--n", "2"]) == 0           # a readable case
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("disk", ["full", "read-only"])
def test_export_case_on_a_full_or_read_only_disk_is_one_line(tmp_path, capsys, disk):
    with tmpfs(tmp_path / "mnt", readonly=disk == "read-only") as mnt:
        if disk == "full":
            fill(mnt, 4096)
        before = digest(mnt)
        # a new folder on the disk, and (read-only: the disk is empty) the mount point itself
        for out in (mnt / "case",) + ((mnt,) if disk == "read-only" else ()):
            assert main(["export-case", "planar-truss", str(out), "--quiet"]) == 2
            err = one_line_error(capsys)
            words = "No space left on device" if disk == "full" else "Read-only file system"
            assert f"{out}: cannot write the results: {words}" in err
            assert "nothing was changed there" in err
            assert digest(mnt) == before


# ------------------------------------------------------------------ sample
def _sample(case, out, steps, *extra):
    return main(["sample", str(case), "--out", str(out), "--walkers", "8", "--steps",
                 str(steps), "--seed", "3", "--likelihood", "residual", "--quiet", *extra])


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    return export_truss_case(tmp_path_factory.mktemp("disks") / "truss",
                             sigma_omega="0.3376", expected_mac="0.999")


@pytest.fixture(scope="module")
def previous(case, tmp_path_factory):
    """A finished run of 40 steps (its OUT, copied into each test's disk)."""
    out = tmp_path_factory.mktemp("previous") / "out"
    assert _sample(case, out, 40) in (0, 1)
    assert sorted(p.name for p in out.iterdir()) == sorted([CHAIN, MANIFEST, *PRODUCTS])
    return out


def _steps(out: Path) -> int:
    return emcee.backends.HDFBackend(str(out / CHAIN), read_only=True).iteration


def test_sample_on_a_full_disk_leaves_the_previous_results(case, previous, tmp_path, capsys):
    with tmpfs(tmp_path / "mnt") as mnt:
        out = mnt / "out"
        shutil.copytree(previous, out)
        fill(mnt, 16 * 1024)   # room for run.json, not for a chain of 2000 steps
        before = digest(out)
        assert _sample(case, out, 2000, "--force") == 2
        err = one_line_error(capsys)
        assert f"{out}: cannot write the results: No space left on device" in err
        assert "nothing was changed there" in err
        assert digest(out) == before                 # the old chain too; no .before, no .out.*
        assert sorted(p.name for p in mnt.iterdir()) == [FILLER, "out"]

        # a resume that fills the disk in the middle: the chain back at its 40 steps
        (mnt / FILLER).unlink()
        fill(mnt, (out / CHAIN).stat().st_size + 16 * 1024)   # the copy fits, 2000 steps not
        assert _sample(case, out, 2000, "--resume") == 2
        err = one_line_error(capsys)
        assert "No space left on device" in err
        assert f"{CHAIN} is back at its 40 steps from before this run: continue with --resume" \
            in err
        assert digest(out) == before and _steps(out) == 40

        # room again: the same command continues the chain
        (mnt / FILLER).unlink()
        assert _sample(case, out, 60, "--resume") in (0, 1)
        assert _steps(out) == 60 and not list(out.glob(".*"))


def test_sample_on_a_read_only_disk_is_one_line(case, previous, tmp_path, capsys):
    with tmpfs(tmp_path / "mnt") as mnt:
        out = mnt / "out"
        shutil.copytree(previous, out)
        remount_read_only(mnt)
        before = digest(out)
        for extra, target in (((), mnt / "new"), (("--force",), out), (("--resume",), out)):
            assert _sample(case, target, 60, *extra) == 2
            err = one_line_error(capsys)
            assert str(target) in err and "Read-only file system" in err, err
        assert digest(out) == before
        assert sorted(p.name for p in mnt.iterdir()) == ["out"]


# ------------------------------------------------------------------ a bad chain
@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_a_corrupt_chain_is_not_a_readable_chain_file(case, previous, tmp_path, capsys, damage):
    # issue 30: a corrupt chain.h5 was reported as "holds no steps"
    out = tmp_path / "out"
    shutil.copytree(previous, out)
    chain = out / CHAIN
    data = chain.read_bytes()
    chain.write_bytes({"garbage": os.urandom(4096), "truncated": data[:len(data) // 3],
                       "empty": b""}[damage])
    before = digest(out)
    for extra in (("--resume",), ()):
        assert _sample(case, out, 60, *extra) == 2
        err = one_line_error(capsys)
        assert f"{chain} is not a readable chain file (" in err and "holds no steps" not in err
    assert digest(out) == before
    assert _sample(case, out, 40, "--force") in (0, 1)    # --force starts again
    assert _steps(out) == 40


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------ update, simulate
@pytest.mark.parametrize("command", ["update", "simulate"])
def test_update_and_simulate_onto_a_mount_point_and_a_full_one(case, tmp_path, capsys, command):
    # issue 30: [Errno 18] Invalid cross-device link, results left in a hidden .OUT.*
    args = {"update": ["update", str(case), "--no-report", "--no-compare", "--quiet"],
            "simulate": ["simulate", str(case), "--replicates", "2", "--seed", "1",
                         "--quiet"]}[command]
    with tmpfs(tmp_path / "mnt", size="16m") as mnt:
        assert main([*args, "--out", str(mnt)]) in (0, 1)
        names = sorted(p.name for p in mnt.iterdir())
        assert names and not any(n.startswith(".") for n in names), names
        assert all(stat.S_IMODE(p.stat().st_mode) == (0o777 if p.is_dir() else 0o666)
                   & ~_umask() for p in mnt.rglob("*"))
    capsys.readouterr()
    with tmpfs(tmp_path / "full", size="1m") as full:
        fill(full, 2048)
        before = digest(full)
        assert main([*args, "--out", str(full / "out")]) == 2
        err = one_line_error(capsys)
        assert f"{full / 'out'}: cannot write the results: No space left on device" in err
        assert digest(full) == before
