"""Evaluating the walkers: in this process, in one vectorized call, or in a pool.

A process count gets a pool of our own with the log density installed once in
each worker; an existing pool gets it pickled with every batch (the rules and
their costs: :mod:`bayesupdate.sampling.sample`, "Parallel walkers").
"""

from __future__ import annotations

import math
import multiprocessing

import numpy as np

__all__ = ["Evaluator"]

_WORKER_LOGPOST = None


def _install_worker(logpost) -> None:
    global _WORKER_LOGPOST
    _WORKER_LOGPOST = logpost


class _WorkerCall:
    """Calls the log density installed in the worker (small to pickle)."""

    def __call__(self, p):
        return _WORKER_LOGPOST(p)


class _ChunkedPool:
    """A pool of our own whose ``map`` sends each worker one chunk of walkers."""

    def __init__(self, processes: int, logpost):
        self.processes = processes
        self.pool = multiprocessing.get_context().Pool(
            processes, initializer=_install_worker, initargs=(logpost,))

    def map(self, fn, items):
        items = list(items)
        return self.pool.map(fn, items, chunksize=max(1, math.ceil(len(items) / self.processes)))

    def close(self) -> None:
        self.pool.close()
        self.pool.join()


class Evaluator:
    """The log density of a batch of walkers, and what emcee is given to do the same.

    Parameters
    ----------
    density : callable
        z (n_p,) → log density; its ``batch`` method (n, n_p) → (n,) is used with
        ``vectorize`` when present.
    pool : int, object with ``map`` or None
        A process count (a pool of our own is created, :meth:`close` ends it),
        an existing pool, or ``None`` (this process).
    vectorize : bool
        One call for the whole batch.

    Attributes
    ----------
    fn : callable
        The function emcee calls (per walker, or per batch with ``vectorize``).
    pool : object with ``map`` or None
        The pool emcee maps ``fn`` with.
    """

    def __init__(self, density, pool, vectorize: bool):
        self.vectorize = vectorize
        self._own_pool = None
        if isinstance(pool, int | np.integer) and not isinstance(pool, bool):
            self._own_pool = _ChunkedPool(int(pool), density)
            self.pool, self.fn = self._own_pool, _WorkerCall()
        else:
            self.pool = pool
            self.fn = getattr(density, "batch", density) if vectorize else density

    def __call__(self, coords: np.ndarray) -> np.ndarray:
        """Log densities (n,) of the walkers ``coords`` (n, n_p)."""
        if self.vectorize:
            return np.asarray(self.fn(coords), dtype=float)
        mapper = self.pool.map if self.pool is not None else map
        return np.array(list(mapper(self.fn, list(coords))), dtype=float)

    def close(self) -> None:
        """End the pool of our own, if one was created."""
        if self._own_pool is not None:
            self._own_pool.close()
