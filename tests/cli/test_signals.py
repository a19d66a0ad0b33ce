"""Ctrl-C and SIGTERM on long commands (issue 13, item 3).

``montecarlo --workers 2`` is started in its own session, like a shell job;
once its worker processes run, Ctrl-C is imitated by SIGINT to the whole
process group (what a terminal sends), or SIGTERM to the command alone (what
``kill`` sends).  Expected: exit status 130 (128 + SIGINT) or 143 (128 +
SIGTERM) within a few seconds, one line on stderr and no traceback, the
output directory untouched (it did not exist before, so it must not exist
after), and no process of the command's tree left alive (read from /proc, so
that psutil is not needed).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.truss_case import export_truss_case

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc/*/stat)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] != "Z":                       # zombies are dead
            parent[int(entry.name)] = int(fields[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.update(kids)
        todo.extend(kids)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


@pytest.fixture(scope="module")
def truss_case(tmp_path_factory):
    case = tmp_path_factory.mktemp("sig") / "case"
    return export_truss_case(case, ("E1=0.9", "E2=1.1"), sigma_omega="0.34", expected_mac="0.999")


@pytest.mark.parametrize("how, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_montecarlo_two_workers_stops_cleanly(truss_case, tmp_path, how, code):
    out = tmp_path / "mc"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "bayesupdate.cli", "montecarlo", str(truss_case),
         "--replicates", "5000", "--workers", "2", "--seed", "1", "--out", str(out)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True)
    try:
        # mid-run: both workers started (spawned children besides the resource tracker)
        deadline = time.monotonic() + 120
        seen: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            seen |= _children(proc.pid)
            if len(seen) >= 3:
                break
            time.sleep(0.2)
        time.sleep(2.0)
        seen |= _children(proc.pid)
        assert proc.poll() is None, "the run ended before the signal"
        assert len(seen) >= 2, seen
        t0 = time.monotonic()
        if how == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)       # Ctrl-C: the whole foreground group
        else:
            os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err = err.decode()
    assert proc.returncode == code, err
    assert elapsed < 10.0
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert ("interrupted" if how == "SIGINT" else "terminated") in err
    assert not out.exists()
    assert not list(tmp_path.glob(".mc.*"))          # no staged directory left either
    time.sleep(0.5)
    left = [p for p in seen if _alive(p)]
    assert not left, f"processes left behind: {left}"
