"""Outputs as an ordinary user sees them (issue 30, item 1): ``update`` run as ``nobody``.

``bayesupdate update`` runs in a process of its own as user ``nobody``
(``setpriv --reuid nobody``), on a case and an output folder in a folder of that
user's.  The interpreter and the package often sit under root's home (mode 0700):
for the run, the folders on their paths get the search bit for others (x only,
nothing listed or written), restored after.  Expected: every folder under OUT
searchable and readable (0755 under umask 022), the files 0644, all owned by the
user; ``update --force`` as that user replaces the results; the user can delete the
folder.  Skipped where the tests do not run as root or ``setpriv`` is missing.
"""

from __future__ import annotations

import os
import pwd
import shutil
import stat
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

import bayesupdate
from tests.truss_case import export_truss_case

pytestmark = pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("setpriv") is None,
    reason="needs root and setpriv(1) to run as another user")


@contextmanager
def searchable_by_others(*paths: Path):
    """Give every folder from / to each of ``paths`` the search bit for others, for a while."""
    changed = {}
    for path in paths:
        for folder in [path, *path.parents]:
            mode = stat.S_IMODE(folder.stat().st_mode)
            if folder.is_dir() and not mode & stat.S_IXOTH and folder not in changed:
                changed[folder] = mode
                os.chmod(folder, mode | stat.S_IXOTH)
    try:
        yield
    finally:
        for folder, mode in changed.items():
            os.chmod(folder, mode)


def _as_nobody(home: Path, *argv: str) -> subprocess.CompletedProcess:
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home),
           "MPLCONFIGDIR": str(home / ".mpl"), "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups", "--",
         sys.executable, *argv], env=env, cwd=home, capture_output=True, text=True,
        timeout=300)


ROOT = Path(bayesupdate.__file__).resolve().parents[1]


def test_update_as_an_ordinary_user():
    home = Path(tempfile.mkdtemp(prefix="bu-user-", dir="/tmp"))
    try:
        os.chmod(home, 0o777)
        case = export_truss_case(home / "case", sigma_omega="0.3376", expected_mac="0.999",
                                 seed="3")
        for p in [case, *case.rglob("*")]:
            os.chmod(p, 0o755 if p.is_dir() else 0o644)
        out = home / "out"
        cli = ["-m", "bayesupdate.cli", "update", str(case), "--no-compare", "--quiet",
               "--out", str(out)]
        prefix = Path(sys.prefix).resolve()
        with searchable_by_others(prefix, Path(sys.base_prefix).resolve(),
                                  Path(sys.executable).resolve().parent, ROOT):
            done = _as_nobody(home, *cli)
            assert done.returncode == 0, done.stderr
            nobody = pwd.getpwnam("nobody").pw_uid
            assert (out / "figures").is_dir() and any((out / "figures").iterdir())
            for p in [out, *out.rglob("*")]:
                mode = stat.S_IMODE(p.stat().st_mode)
                assert p.stat().st_uid == nobody, p
                assert mode == (0o755 if p.is_dir() else 0o644), (p, oct(mode))
            again = _as_nobody(home, *cli, "--force")
            assert again.returncode == 0, again.stderr
            assert not [p.name for p in home.iterdir() if p.name.startswith(".out")]
            gone = _as_nobody(home, "-c", f"import shutil; shutil.rmtree({str(out)!r})")
            assert gone.returncode == 0, gone.stderr
            assert not out.exists()
    finally:
        shutil.rmtree(home, ignore_errors=True)
