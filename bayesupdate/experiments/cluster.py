"""A Dask cluster on this machine, its scheduler and workers separate processes.

:func:`process_cluster` starts ``dask scheduler`` and ``dask worker`` as
their own operating-system processes, the way a cluster is started on real
machines (not :class:`distributed.LocalCluster`, whose scheduler lives in the
calling process), and yields the scheduler's address, to hand to
:func:`bayesupdate.experiments.montecarlo.run_montecarlo` as ``executor`` (or
to ``bayesupdate montecarlo --scheduler``).  It is how the Monte Carlo of a
cluster is tried on one machine before it is run on several.

Each worker process runs one thread with its BLAS limited to one thread; all
processes are stopped, with their children, when the block ends.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

__all__ = ["process_cluster"]

#: Seconds to wait for the scheduler's address and then for every worker.
START_TIMEOUT = 120.0

#: Environment of the cluster's processes: one BLAS thread per worker process.
_ONE_THREAD = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                      "MKL_NUM_THREADS")}


def _start(args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    """Start ``python -m dask <args>`` in a session of its own, its output to ``log``."""
    with open(log, "wb") as out:
        return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM each process group, then SIGKILL what is left after 10 s."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 10.0
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(5.0)


def _last_lines(log: Path, n: int = 3) -> str:
    """The last ``n`` lines of a log, joined by " | " (for an error message)."""
    try:
        lines = log.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(line.strip() for line in lines[-n:])


@contextmanager
def process_cluster(workers: int = 2, *, timeout: float = START_TIMEOUT) -> Iterator[str]:
    """Start a scheduler and ``workers`` worker processes; yield the scheduler's address.

    Parameters
    ----------
    workers : int
        Worker processes, one thread each (≥ 1).
    timeout : float
        Seconds to wait for the scheduler and then for all workers to join.

    Yields
    ------
    str
        The scheduler's address, ``tcp://127.0.0.1:PORT``.

    Raises
    ------
    ImportError
        Without the ``distributed`` package.
    InputError
        When the scheduler or a worker does not come up in time (the message
        ends with the last lines of its log).
    """
    from distributed import Client

    if int(workers) < 1:
        raise InputError(f"a cluster needs at least one worker, not {workers}")
    env = {**os.environ, **_ONE_THREAD}
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory(prefix="bayesupdate-cluster-") as tmp:
        here = Path(tmp)
        info = here / "scheduler.json"
        try:
            procs.append(_start(["scheduler", "--host", "127.0.0.1", "--port", "0",
                                 "--no-dashboard", "--scheduler-file", str(info)],
                                here / "scheduler.log", env))
            deadline = time.monotonic() + timeout
            address = None
            while address is None:
                if procs[0].poll() is not None or time.monotonic() > deadline:
                    raise InputError("the Dask scheduler did not start: "
                                     + _last_lines(here / "scheduler.log"))
                try:
                    address = json.loads(info.read_text())["address"]
                except (OSError, ValueError, KeyError):
                    time.sleep(0.2)
            procs.append(_start(["worker", address, "--nworkers", str(int(workers)),
                                 "--nthreads", "1", "--no-dashboard",
                                 "--local-directory", str(here)],
                                here / "workers.log", env))
            with Client(address, timeout=timeout) as client:
                try:
                    client.wait_for_workers(int(workers), timeout=timeout)
                except TimeoutError:
                    raise InputError(f"{workers} Dask workers did not join in {timeout:.0f} s: "
                                     + _last_lines(here / "workers.log")) from None
            yield address
        finally:
            _stop(procs[::-1])
