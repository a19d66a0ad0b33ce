"""Monte Carlo noise experiments: are the intervals of Eq. 36 honest.

:func:`run_montecarlo` draws N independent synthetic tests around a known truth
with the Appendix noise (ω ~ N(ω_true, σ_ω²) behind Eq. A1, isotropic shape
noise of Eq. A2; :func:`bayesupdate.measured.simulate`, one replicate each),
updates the model on each (:func:`bayesupdate.estimate.update.update`) and compares the
spread of the estimates with three covariance forms reported at every estimate:

``laplace``
    the paper's Eq. 36, (Ḡ(β = 1) + Q_p⁻¹)⁻¹;
``gauss_newton``
    (JᵀJ + Q_p⁻¹)⁻¹;
``calibrated``
    the sandwich of :mod:`bayesupdate.estimate.calibrated`, which propagates the data
    covariance of A1/A2 through the estimator (the paper's residual methods
    only: for the default ``constrained`` estimator, maximum likelihood of the
    modal data, ``laplace`` and ``gauss_newton`` are its Laplace covariance
    and the calibrated form is not computed).

Per parameter: bias, empirical std, mean reported std and the ratio
empirical/reported, coverage of the 68 % and 95 % intervals p̂ ± z σ̂ with its
binomial standard error, and the KS test of the z-scores (p̂ − p_true)/σ̂
against N(0, 1).  Statistics are over the converged runs; the others are
counted with their reasons.

Reproducibility.  Replicate r draws its data from
``numpy.random.default_rng(SeedSequence(seed).spawn(N)[r])`` and its
computation depends on nothing else, so the numbers are identical whatever the
executor (in-process, a process pool of any size, a Dask cluster) and the
chunking.  Worker processes are started with their BLAS limited to
``cpu_count // workers`` threads (one per process on a machine filled with
workers), the usual way to avoid oversubscription.

The command line (``simulate``, ``montecarlo``) is :mod:`bayesupdate.cli.montecarlo`;
the per-replicate outcomes and their coverage summaries are in :mod:`.coverage`.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from ..errors import InputError
from ..estimate.calibrated import sandwich_covariance
from ..estimate.update import RESIDUAL_METHODS, UpdateOptions, update
from ..fem.parametric import ParametricModel
from ..kernel.residual import ResidualProblem
from ..measured.noise_rule import APPENDIX_EXPECTED_MAC, APPENDIX_SIGMA_OMEGA
from ..measured.synthetic import simulate
from ..options import Options
from .coverage import (
    FORMS,
    IntervalSummary,
    MonteCarloResult,
    ParameterSummary,
    ReplicateOutcome,
    reason_key,
    replicate_seeds,
    summarize,
)

__all__ = [
    "FORMS",
    "IntervalSummary",
    "MonteCarloOptions",
    "ParameterSummary",
    "ReplicateOutcome",
    "MonteCarloResult",
    "run_montecarlo",
    "replicate_seeds",
    "summarize",
]

#: Seconds to wait for a Dask scheduler given by its address.
DASK_CONNECT_TIMEOUT = 30
#: Environment variables that set the thread count of the usual BLAS libraries.
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class _Chunk:
    """A contiguous block of replicates, the unit of work sent to an executor."""

    model: ParametricModel
    truth: np.ndarray
    dofs: np.ndarray
    n_modes: int
    sigma_omega: float | None
    expected_mac: float | None
    update_options: UpdateOptions
    calibrated_options: dict | None
    indices: tuple
    seeds: tuple


def _nan_outcome(index: int, n_p: int, reason: str) -> ReplicateOutcome:
    nan = np.full((n_p, n_p), np.nan)
    return ReplicateOutcome(index, np.full(n_p, np.nan), {f: nan for f in FORMS}, False, reason)


def _update_options(given: UpdateOptions | dict | None) -> UpdateOptions:
    """The estimator's options of a Monte Carlo run, a dict of fields checked by name."""
    if isinstance(given, UpdateOptions):
        return given
    try:
        return UpdateOptions().with_changes(dict(given or {}))
    except TypeError:
        bad = sorted(set(given) - {f.name for f in fields(UpdateOptions)})
        raise InputError(f"update_options may not set {bad}: they are not options of update() "
                         "(fix parameters on the model with model.fixed(...))") from None
    except ValueError as exc:  # an unknown method
        raise InputError(f"update_options: {exc}") from None


def _run_chunk(chunk: _Chunk) -> list[ReplicateOutcome]:
    """Run the replicates of ``chunk`` (a picklable top-level function for executors).

    The weighting operator W does not depend on the data, so it is built once
    per chunk and shared by every replicate's kernel.
    """
    model, n_p = chunk.model, chunk.model.n_params
    base: ResidualProblem | None = None
    opts = chunk.update_options
    # the paper's residual methods share one weighting operator and have a sandwich form;
    # the modal-data methods (the default constrained one) are maximum likelihood, whose
    # Laplace covariance is already the calibrated one under the data model
    residual = opts.method in RESIDUAL_METHODS
    out = []
    for index, seed in zip(chunk.indices, chunk.seeds):
        problem = None
        try:
            test = simulate(model, chunk.dofs, chunk.n_modes, truth=chunk.truth,
                            sigma_omega=chunk.sigma_omega, expected_mac=chunk.expected_mac,
                            rng=np.random.default_rng(seed))[0]
            if residual:
                if base is None:
                    base = ResidualProblem(model, test, weighting=opts.weighting,
                                           backend=opts.backend)
                    base.weight(model.initial)
                problem = base.with_test(test)
                res = update(model, test, opts, problem=problem, keep_evaluation=False,
                             fit_test=False)
            else:
                res = update(model, test, opts, keep_evaluation=False)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out.append(_nan_outcome(index, n_p, f"error: {exc}"))
            continue
        cov = {"laplace": res.covariance, "gauss_newton": res.covariance_gn,
               "calibrated": np.full((n_p, n_p), np.nan)}
        reason = res.reason
        if (residual and chunk.calibrated_options is not None
                and np.all(np.isfinite(res.estimate))):
            try:
                cov["calibrated"] = sandwich_covariance(
                    model, test, res.estimate, weighting=opts.weighting, problem=problem,
                    **chunk.calibrated_options)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                reason += f"; calibrated covariance failed: {exc}"
        out.append(ReplicateOutcome(index, res.estimate, cov, bool(res.converged), reason,
                                    int(res.iterations), float(res.misfit)))
    return out


def _chunks(n: int, n_chunks: int) -> list[range]:
    n_chunks = max(1, min(n, n_chunks))
    edges = np.linspace(0, n, n_chunks + 1).round().astype(int)
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


@contextmanager
def _worker_blas_threads(threads: int) -> Iterator[None]:
    """Set the BLAS thread variables (where the user has not) while workers start."""
    saved = {}
    for var in _BLAS_THREAD_VARS:
        if var not in os.environ:
            saved[var] = None
            os.environ[var] = str(threads)
    try:
        yield
    finally:
        for var in saved:
            os.environ.pop(var, None)


def _worker_signals() -> None:
    """Make a worker ignore SIGINT.

    Ctrl-C reaches the whole process group; the parent stops the workers
    (:func:`_stop_pool`) instead of each printing a traceback.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored in this process for the block: the disposition spawned children inherit.

    The block is a loop of submits (milliseconds); the workers it starts keep
    ignoring SIGINT while they import, before :func:`_worker_signals` runs.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _stop_pool(pool) -> None:
    """Terminate the worker processes of a ProcessPoolExecutor now (Ctrl-C, SIGTERM).

    ``shutdown(wait=True)`` would wait for the running chunks (minutes); the
    workers are sent SIGTERM, then SIGKILL after 2 s, and reaped, so that no
    process outlives the command.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + 2.0
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)
    pool.shutdown(wait=True)


def _open_executor(executor, workers: int | None):
    """(executor or None, owned resources to close, description, worker count)."""
    if workers is not None and int(workers) < 1:
        raise InputError(f"workers must be at least 1, not {workers}")
    if executor == "serial":
        return None, [], "serial", 1
    if executor is None or executor == "process":
        n = int(workers or os.cpu_count() or 1)
        pool = cf.ProcessPoolExecutor(max_workers=n,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_worker_signals)
        return pool, [pool], f"process({n})", n
    if isinstance(executor, str):
        try:
            from distributed import Client
        except ImportError as exc:
            raise ImportError("a Dask scheduler address needs the 'distributed' package: "
                              "pip install 'bayesupdate[dask]'") from exc
        try:
            client = Client(executor, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot connect to the Dask scheduler at {executor!r} ({exc})"
                             ) from None
        n = int(workers or max(1, len(client.scheduler_info().get("workers", {}))))
        return client.get_executor(pure=False), [client], f"dask({executor})", n
    if hasattr(executor, "get_executor"):  # a distributed.Client
        n = int(workers or max(1, len(executor.scheduler_info().get("workers", {}))))
        return executor.get_executor(pure=False), [], "dask", n
    if isinstance(executor, cf.Executor):
        return executor, [], type(executor).__name__, int(workers or os.cpu_count() or 1)
    raise InputError(f"executor must be None, 'process', 'serial', a Dask scheduler address "
                     f"or an Executor, not {executor!r}")


@dataclass(frozen=True)
class MonteCarloOptions(Options):
    """How :func:`run_montecarlo` runs; each field is also a keyword of :func:`run_montecarlo`.

    Attributes
    ----------
    replicates : int
        N ≥ 2.
    sigma_omega : float or None
        Frequency noise σ_ω, rad/s (Eq. A1; default the Appendix's); None for
        exact frequencies.
    expected_mac : float or None
        Shape noise as E[MAC] (Eq. A2; default the Appendix's); None for exact shapes.
    update_options : UpdateOptions or dict, optional
        The estimator's options (:class:`~bayesupdate.estimate.update.UpdateOptions`,
        or a dict of its fields: ``method``, ``weighting``, ``tol``, ...); the
        Monte Carlo keeps no evaluation.  Fix parameters on the model instead.
    calibrated_options : dict, optional
        Keyword arguments of :func:`bayesupdate.estimate.calibrated.sandwich_covariance`
        (``h``, ``hold_q``, ``curvature``, ``prior_term``); ``{}`` by default.
    calibrated : bool
        Compute the calibrated covariance (2 (N_m + 1) kernel evaluations per
        replicate); without it that form is NaN.
    executor : None, "process", "serial", str, Executor or distributed.Client
        ``None``/``"process"``: a :class:`concurrent.futures.ProcessPoolExecutor`
        (spawned workers); ``"serial"``: in this process; any other string: the
        address of a Dask scheduler (``distributed.Client(address)``); or an
        executor to use as is.
    workers : int, optional
        Number of processes (default: CPU count) or of Dask workers to plan for.
    chunks_per_worker : int
        Replicates are sent in ``workers × chunks_per_worker`` contiguous chunks.
    progress : bool
        Show a tqdm progress bar.
    """

    replicates: int = field(default=100,
                            metadata={"help": "number of synthetic tests (at least 2)"})
    sigma_omega: float | None = APPENDIX_SIGMA_OMEGA
    expected_mac: float | None = APPENDIX_EXPECTED_MAC
    update_options: UpdateOptions | dict | None = None
    calibrated_options: dict | None = None
    calibrated: bool = True
    executor: Any = None
    workers: int | None = field(default=None, metadata={
        "help": "worker processes (default: CPU count; 1 runs in this process)"})
    chunks_per_worker: int = 4
    progress: bool = True

    owner = "run_montecarlo()"


def run_montecarlo(
    model: ParametricModel,
    truth: np.ndarray,
    measured_dofs: Sequence[int] | np.ndarray,
    n_modes: int,
    options: MonteCarloOptions | None = None,
    *,
    seed: int,
    **changes: Any,
) -> MonteCarloResult:
    """Update the model on N synthetic noisy tests and check its intervals.

    Parameters
    ----------
    model : ParametricModel
        The model; its ``initial`` values are the prior mean and starting point.
        Fix parameters beforehand with :meth:`ParametricModel.fixed`.
    truth : ndarray, shape (n_p,)
        Parameters the data are simulated at.
    measured_dofs : array of int, shape (n_meas,)
        Global DOF indices of the sensors.
    n_modes : int
        Lowest flexible modes used.
    options : MonteCarloOptions, optional
        The experiment's settings (default :class:`MonteCarloOptions`()).
    seed : int
        Root seed; replicate r uses ``SeedSequence(seed).spawn(N)[r]``.
    **changes
        Fields of :class:`MonteCarloOptions` to change (``replicates=200``,
        ``sigma_omega=0.34``, ``executor="serial"``, ...).

    Returns
    -------
    MonteCarloResult
    """
    opts = (options or MonteCarloOptions()).with_changes(changes)
    truth = model.check_p(truth)
    dofs = np.asarray(measured_dofs, dtype=int)
    n = int(opts.replicates)
    if n < 2:
        raise InputError("replicates must be at least 2 (a spread needs two estimates)")
    upd = _update_options(opts.update_options)
    cal_opts = {} if opts.calibrated_options is None else dict(opts.calibrated_options)
    seeds = replicate_seeds(seed, n)

    def chunk(r: range) -> _Chunk:
        return _Chunk(model, truth, dofs, int(n_modes), opts.sigma_omega, opts.expected_mac,
                      upd, cal_opts if opts.calibrated else None, tuple(r),
                      tuple(seeds[i] for i in r))

    t0 = time.perf_counter()
    results, description, n_workers = _run_all(chunk, n, opts)
    outcomes = [results[i] for i in range(n)]
    bad_runs = [o for o in outcomes if not o.converged]
    reasons = Counter(reason_key(o.reason) for o in bad_runs)
    settings = {
        "model": model.name, "truth": {k: float(v) for k, v in zip(model.names, truth)},
        "measured_dofs": [int(d) for d in dofs], "n_modes": int(n_modes),
        "sigma_omega": opts.sigma_omega, "expected_mac": opts.expected_mac, "seed": int(seed),
        "update_options": asdict(upd),
        "calibrated_options": cal_opts if opts.calibrated else None,
    }
    return MonteCarloResult(
        names=list(model.names), truth=truth, replicates=n, outcomes=outcomes,
        parameters=summarize(model.names, truth, outcomes), nonconverged=len(bad_runs),
        nonconverged_reasons=dict(reasons.most_common()), settings=settings,
        elapsed=time.perf_counter() - t0, executor=description, workers=n_workers,
    )


def _run_all(chunk: Callable[[range], _Chunk], n: int,
             opts: MonteCarloOptions) -> tuple[dict[int, ReplicateOutcome], str, int]:
    """Run the ``n`` replicates on the options' executor.

    Parameters
    ----------
    chunk : callable
        ``range`` of replicate indices ↦ the :class:`_Chunk` that runs them.
    n : int
        Number of replicates.
    opts : MonteCarloOptions
        ``executor``, ``workers``, ``chunks_per_worker`` and ``progress`` are used.

    Returns
    -------
    results : dict of int to ReplicateOutcome
        Every replicate's outcome, by index.
    description : str
        The executor, for the result (``"serial"``, ``"process(4)"``, ``"dask"``, ...).
    n_workers : int
    """
    from tqdm import tqdm

    pool, owned, description, n_workers = _open_executor(opts.executor, opts.workers)
    results: dict[int, ReplicateOutcome] = {}
    bar = tqdm(total=n, disable=not opts.progress, desc="Monte Carlo", unit="replicate")
    try:
        if pool is None:
            for r in _chunks(n, n):
                for o in _run_chunk(chunk(r)):
                    results[o.index] = o
                bar.update(len(r))
        else:
            blocks = _chunks(n, n_workers * max(1, int(opts.chunks_per_worker)))
            threads = max(1, (os.cpu_count() or 1) // n_workers)
            # only processes started here can be given a thread limit
            limit = isinstance(pool, cf.ProcessPoolExecutor) and pool in owned
            # the workers start here (one per submit, up to n); SIGINT is ignored while
            # they are spawned, so that a Ctrl-C reaching them during their imports
            # (before _worker_signals runs) does not print a traceback from each
            with _worker_blas_threads(threads) if limit else nullcontext(), \
                    _sigint_ignored() if limit else nullcontext():
                futures = [pool.submit(_run_chunk, chunk(r)) for r in blocks]
            try:
                for fut in cf.as_completed(futures):
                    block = fut.result()
                    for o in block:
                        results[o.index] = o
                    bar.update(len(block))
            except BaseException:
                if isinstance(pool, cf.ProcessPoolExecutor) and pool in owned:
                    _stop_pool(pool)            # no cancel(): the broken pool fails them
                    owned.remove(pool)
                else:
                    for fut in futures:
                        fut.cancel()
                raise
    finally:
        bar.close()
        for res in owned:
            if isinstance(res, cf.Executor):
                res.shutdown(wait=True, cancel_futures=True)
            else:
                res.close()
    return results, description, n_workers


def format_summary(result: MonteCarloResult) -> str:
    """A plain-text coverage table (95 % intervals, with binomial error bars)."""
    lines = [f"{result.replicates} replicates, {result.nonconverged} not converged, "
             f"{result.elapsed:.1f} s on {result.executor}",
             f"{'parameter':<10} {'truth':>10} {'mean':>10} {'emp. std':>10} "
             f"{'Eq.36 std':>10} {'ratio':>6} {'cov95 Eq.36':>12} {'GN':>6} {'calibr.':>8}"]
    for p in result.parameters:
        lap, gn, cal = (p.forms[f] for f in FORMS)
        lines.append(f"{p.name:<10} {p.truth:10.4g} {p.mean_estimate:10.4g} "
                     f"{p.empirical_std:10.3g} {lap.mean_std:10.3g} {lap.std_ratio:6.2f} "
                     f"{lap.coverage_95:12.3f} {gn.coverage_95:6.3f} {cal.coverage_95:8.3f}")
    se = next(iter(result.parameters)).forms["calibrated"].coverage_95_se
    lines.append(f"(binomial standard error of a calibrated 95 % coverage: {se:.3f})")
    return "\n".join(lines)
