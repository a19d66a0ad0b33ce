"""MCMC sampling of a log posterior with emcee, resumable, with arviz diagnostics.

:func:`sample` runs ``emcee.EnsembleSampler`` on any callable log density,
usually a :class:`~bayesupdate.sampling.likelihood.LogPosterior`.

Coordinates
    By default (``transform="auto"``) the walkers move in the unconstrained
    coordinates of :class:`~bayesupdate.sampling.likelihood.LogTransform`: z = log p for
    every parameter the density declares positive (``logpost.positive``, a
    LogPosterior's prior support), z = p for the others; the density sampled is
    :class:`~bayesupdate.sampling.likelihood.Unconstrained`, log π(p(z)) + Σ z_j (the
    log-Jacobian), i.e. the same distribution of p.  Positivity is then no
    boundary, and a weakly identified stiffness, a one-sided ridge in p, becomes
    a gentle ridge in log p.  ``transform="none"`` samples p itself.  Chains are
    returned and diagnosed in p (:class:`SampleResult`).
Moves (``moves=``)
    ``"laplace"`` (the default): a Metropolis Gaussian move (:class:`GaussianMove`,
    emcee's corrected: an independent draw for every walker) whose proposal
    covariance is (2.38²/d) Σ_z, Σ_z the start (Laplace) covariance
    carried to z (delta method: D Q̂_p D, D = diag(1/p̂_j) for logged p_j), the
    Roberts–Gelman–Gilks scale that is optimal for a Gaussian target of
    dimension d; mixed with emcee's differential-evolution moves (``DEMove``,
    ``DESnookerMove``), which use the spread of the other walkers and so adapt
    to a shape that the Laplace covariance misses.  Weights
    :data:`LAPLACE_WEIGHTS`.  ``"stretch"``: emcee's affine-invariant stretch
    move (the scheme before this one).  A list of ``(move, weight)`` pairs is
    passed to emcee as is.  Chosen by measurement on the LADDER residual
    posterior (6 parameters, ``benchmarks/bench_sampler.py``): the stretch move
    in p has τ ≈ 40–60 steps and never reached 50 τ in the budget, the Laplace
    Gaussian in log p τ ≈ 15–20 steps, about ten times the ESS per CPU-second;
    the DE admixture costs nothing measurable on that near-Gaussian posterior.
Start
    The walkers start from draws of the Laplace approximation: N(p̂, Q̂_p)
    (Eq. 36) carried to z.  With ``refine_start=True`` the mode of the density
    actually sampled is first found from there (BFGS in the coordinates
    whitened by the start covariance) and its covariance taken from the
    finite-difference Hessian at the mode (:func:`laplace_at_mode`): the
    Laplace approximation of *this* density, which is what the ``modal``
    likelihood needs (its mode lies several residual-Laplace σ from p̂ on the
    LADDER).  A draw where the log density is −inf (a failed kernel evaluation)
    is redrawn, up to 100 rounds.
Checkpoints
    With ``backend_path`` every step is written to an HDF5 file
    (``emcee.backends.HDFBackend``), together with the state of emcee's random
    generator, and, before the first step, the scheme (moves, transformed
    parameters, proposal covariance) as the attribute ``bayesupdate_scheme``
    of the chain's group, so that a run interrupted at any point, even killed,
    resumes with ``resume=True`` from its last written step with the same
    moves and no written sample is lost.  ``steps`` (and ``max_steps``) count
    the TOTAL number of steps in the file, so calling again with the same
    arguments finishes the run; the continuation is the same chain an
    uninterrupted run with the same seed would have produced.  emcee
    increments the file's step counter only after a step's rows are written,
    so a kill during a write loses at most that step; a kill inside HDF5's own
    metadata update could still damage the file (HDF5 offers no crash-safe
    writes without SWMR), which is rare because a step's write takes a small
    part of the step's time.
Convergence (the stop rule)
    The integrated autocorrelation time τ_j of every parameter is estimated
    with emcee's estimator (``tol=0``) on the whole chain, both in the sampled
    coordinates z and in p, and the larger of the two is taken.  The run is
    *converged* when its length is at least ``tau_factor · max_j τ_j`` steps
    (50 τ by default; τ taken as at least one step; a chain too short for any
    estimate is not converged) and, when asked, also every rank-normalized
    split R̂ ≤ ``max_rhat`` and every bulk ESS ≥ ``min_ess``.  With
    ``max_steps`` an unconverged run is extended (in rounds, re-estimating)
    until it converges or reaches ``max_steps``; ``SampleResult.reason`` says
    which, and ``SampleResult.needed_steps`` extrapolates the total length that
    would meet the criteria (R̂ − 1 ∝ τ/n, ESS ∝ n).
Burn-in and diagnostics
    The first ``burn_in = ceil(2 max τ)`` steps (at most half the chain) are
    discarded; rank-normalized split R̂ and bulk/tail ESS (arviz, each walker
    taken as a chain) are computed on the rest, in p.  With the Gaussian move
    the walkers are independent Metropolis chains; with the ensemble moves
    (DE, stretch) they are not, and R̂ over walkers is a consistency check.
    ``SampleResult.cpu_time`` is the CPU time of this process
    (``time.process_time``) in the call, for ESS per CPU-second (pool workers'
    time is not included: compare schemes serially).
Parallel walkers
    ``pool`` is a process count or any object with a ``map`` method (an existing
    pool).  For a count, a ``multiprocessing`` pool (default start method) is
    created with the log density installed once in each worker (inherited
    through fork on Linux, pickled once per worker under spawn/forkserver), and
    each batch of walkers is split into one chunk per worker; an existing pool
    gets the log density pickled with every batch of tasks.  (A kernel on the
    sparse backend with a flexibility weighting holds a SuperLU factorization,
    which does not pickle: use a process count on Linux, or the dense backend.)
    Either way a pool pays off only when one evaluation costs much more than the
    inter-process round trip (≈ 0.1 ms).  ``vectorize=True`` instead calls the
    density's ``batch`` method (or the callable itself) once per batch.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass, field

import emcee
import numpy as np

from .convergence import assess, chain_diagnostics, largest_tau
from .inference_data import to_inference_data
from .likelihood import LogTransform, Unconstrained
from .moves import (
    LAPLACE_WEIGHTS,
    MIXTURE_WEIGHT,
    GaussianMove,
    MixtureMove,
    SnookerMove,
    cholesky_factor,
    laplace_at_mode,
    laplace_moves,
)

__all__ = ["LAPLACE_WEIGHTS", "MOVES", "GaussianMove", "SampleResult", "SnookerMove", "sample",
           "chain_diagnostics", "laplace_at_mode", "laplace_moves", "to_inference_data"]

#: Seconds between progress-bar updates when stderr is not a terminal.
PROGRESS_INTERVAL = 30.0

#: Rounds of redrawing the starting walkers that fall outside the support.
_REDRAW_ROUNDS = 100
#: The named move schemes of :func:`sample`.
MOVES = ("laplace", "stretch")
#: Attribute of the HDF5 chain group holding the scheme (JSON).
_SCHEME_ATTR = "bayesupdate_scheme"


@dataclass
class SampleResult:
    """The outcome of :func:`sample`.

    Attributes
    ----------
    names : list of str
        Parameter names.
    chain : ndarray, shape (n_steps, walkers, n_p)
        Every stored step (burn-in included), in p.
    log_prob : ndarray, shape (n_steps, walkers)
        log π(p) of every stored sample (the density of p, without the
        log-Jacobian of the sampled coordinates).
    acceptance_fraction : ndarray, shape (walkers,)
    tau : ndarray, shape (n_p,)
        Integrated autocorrelation time of each parameter, steps (the larger of
        the estimates in the sampled coordinates and in p).
    burn_in : int
        Steps discarded before the diagnostics (ceil(2 max τ), at most half).
    thin : int
        A suggested thinning, max(1, floor(min τ / 2)).
    converged : bool
        ``n_steps >= tau_factor * max(tau)``, and the R̂ and ESS targets when given.
    reason : str
        Why the run stopped and which criterion failed, if one did.
    n_steps : int
        Steps in the chain (the total, including those of earlier runs resumed).
    rhat, ess, ess_tail : ndarray, shape (n_p,)
        Rank-normalized split R̂, bulk and tail effective sample sizes (arviz)
        after the burn-in.
    tau_factor : float
    resumed_from : int
        Steps already in the backend when this call started (0 for a new run).
    backend_path : str or None
    wall_time, cpu_time : float
        Wall-clock and CPU seconds (this process) spent in this call.
    needed_steps : int
        Extrapolated total steps that would meet the convergence criteria
        (``n_steps`` when they are met).
    max_rhat, min_ess : float or None
        The R̂ and ESS targets of the run.
    scheme : dict
        The moves (``moves``, ``weights``), the sampled coordinates
        (``transform``, ``positive``), the proposal centre and covariance in z
        (``proposal_mean``, ``proposal_cov``) and how the start was obtained
        (``start``).
    """

    names: list[str]
    chain: np.ndarray
    log_prob: np.ndarray
    acceptance_fraction: np.ndarray
    tau: np.ndarray
    burn_in: int
    thin: int
    converged: bool
    reason: str
    n_steps: int
    rhat: np.ndarray
    ess: np.ndarray
    ess_tail: np.ndarray
    tau_factor: float
    resumed_from: int = 0
    backend_path: str | None = None
    wall_time: float = 0.0
    cpu_time: float = 0.0
    needed_steps: int = 0
    max_rhat: float | None = None
    min_ess: float | None = None
    scheme: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def n_walkers(self) -> int:
        """Number of walkers."""
        return int(self.chain.shape[1])

    @property
    def ess_per_cpu_second(self) -> np.ndarray:
        """Bulk ESS per CPU-second of this call, per parameter (a resumed run: this call only)."""
        return np.asarray(self.ess, dtype=float) / max(self.cpu_time, 1e-12)

    def samples(self, *, thin: int = 1, flat: bool = True) -> np.ndarray:
        """The samples after the burn-in.

        Parameters
        ----------
        thin : int
            Keep every ``thin``-th step.
        flat : bool
            Return shape (n, n_p) with walkers stacked, else (steps, walkers, n_p).
        """
        out = self.chain[self.burn_in::max(1, int(thin))]
        return out.reshape(-1, out.shape[-1]) if flat else out


# ------------------------------------------------------------------ helpers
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


def _resolve_transform(logpost, transform, n_p: int) -> LogTransform:
    if isinstance(transform, LogTransform):
        out = transform
    elif transform is None or (isinstance(transform, str) and transform == "auto"):
        positive = getattr(logpost, "positive", None)
        out = LogTransform(np.zeros(n_p, dtype=bool) if positive is None
                           else np.broadcast_to(np.asarray(positive, dtype=bool), (n_p,)))
    elif isinstance(transform, str) and transform == "none":
        out = LogTransform(np.zeros(n_p, dtype=bool))
    elif isinstance(transform, str):
        raise ValueError(f"unknown transform {transform!r}; use 'auto', 'none' or a "
                         "boolean mask of the log-transformed parameters")
    else:
        out = LogTransform(transform)
    if out.n_params != n_p:
        raise ValueError(f"the transform has {out.n_params} parameters, the start {n_p}")
    return out


def _initial_walkers(logpost, mean, cov, walkers, rng, evaluate):
    n_p = mean.size
    L = cholesky_factor(cov, "start_cov")
    coords = mean + rng.standard_normal((walkers, n_p)) @ L.T
    lp = evaluate(coords)
    for _ in range(_REDRAW_ROUNDS):
        bad = ~np.isfinite(lp)
        if not np.any(bad):
            return coords, lp
        coords[bad] = mean + rng.standard_normal((int(bad.sum()), n_p)) @ L.T
        lp[bad] = evaluate(coords[bad])
    msg = getattr(logpost, "last_error", "")
    raise ValueError(f"{int(np.sum(~np.isfinite(lp)))} of {walkers} starting walkers are "
                     f"outside the support after {_REDRAW_ROUNDS} redraws"
                     + (f" (last failure: {msg})" if msg else ""))


def _read_scheme(backend) -> dict | None:
    with backend.open() as f:
        raw = f[backend.name].attrs.get(_SCHEME_ATTR)
    if raw is None:
        return None
    return json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))


def _write_scheme(backend, scheme: dict) -> None:
    with backend.open("a") as f:
        f[backend.name].attrs[_SCHEME_ATTR] = json.dumps(scheme)


def _moves_of(scheme: dict, custom):
    if scheme["moves"] == "laplace":
        moves = laplace_moves(np.array(scheme["proposal_cov"]), scheme["weights"])
    elif scheme["moves"] == "stretch":
        moves = [(emcee.moves.StretchMove(), 1.0)]
    else:
        return custom
    if scheme.get("basins"):
        means, covs, weights = zip(*scheme["basins"])
        rest = 1.0 - MIXTURE_WEIGHT
        total = sum(w for _, w in moves)
        moves = [(m, rest * w / total) for m, w in moves]
        moves.append((MixtureMove([np.array(m) for m in means], [np.array(c) for c in covs],
                                  weights), MIXTURE_WEIGHT))
    return moves if len(moves) > 1 or scheme["moves"] == "laplace" else moves[0][0]


def _mixture_walkers(logpost, basins, walkers, rng, evaluate):
    """Starting walkers from the basins' mixture: each basin's share by weight, at least one."""
    w = np.array([b[2] for b in basins], dtype=float)
    counts = np.maximum(1, np.floor(w / w.sum() * walkers)).astype(int)
    while counts.sum() > walkers:
        counts[np.argmax(counts)] -= 1
    counts[np.argmax(w)] += walkers - counts.sum()
    parts = [_initial_walkers(logpost, np.array(m), np.array(c), walkers, rng, evaluate)
             for (m, c, _), k in zip(basins, counts) if k > 0]
    kept = [k for k in counts if k > 0]
    coords = np.vstack([c[:k] for (c, _), k in zip(parts, kept)])
    lp = np.concatenate([v[:k] for (_, v), k in zip(parts, kept)])
    return coords, lp


def _status_line(status, n: int, names: list[str], c_start: float) -> str:
    """One line on an unconverged chain: its length, the worst τ, ESS and R̂, and why not yet."""
    tau = np.asarray(status.tau, dtype=float)
    worst = int(np.nanargmax(tau)) if np.any(np.isfinite(tau)) else 0
    cpu = time.process_time() - c_start
    ess = np.asarray(status.ess, dtype=float)
    return (f"sample: {n} steps, {cpu:.0f} CPU-s: max tau {largest_tau(tau):.1f} "
            f"({names[worst]}), min ESS {np.nanmin(ess):.0f}, "
            f"max R-hat {np.nanmax(status.rhat):.4f}; not yet: {'; '.join(status.failures)}")


def sample(
    logpost,
    *,
    start_mean: np.ndarray,
    start_cov: np.ndarray,
    walkers: int,
    steps: int,
    seed: int | None,
    backend_path: str | os.PathLike | None = None,
    resume: bool = False,
    pool=None,
    vectorize: bool = False,
    progress: bool = True,
    max_steps: int | None = None,
    tau_factor: float = 50.0,
    names: list[str] | None = None,
    moves="laplace",
    transform="auto",
    refine_start: bool = False,
    max_rhat: float | None = None,
    min_ess: float | None = None,
    basins: list | None = None,
) -> SampleResult:
    """Sample ``logpost`` with emcee (module docstring for the scheme and the rules).

    Parameters
    ----------
    logpost : callable
        p (n_p,) → log π(p) (a :class:`~bayesupdate.sampling.likelihood.LogPosterior`).
    start_mean : ndarray, shape (n_p,)
        Centre of the starting walkers (the estimate p̂).
    start_cov : ndarray, shape (n_p, n_p)
        Their covariance in p (Eq. 36, Q̂_p); carried to the sampled coordinates.
    walkers : int
        Ensemble size (at least 2 n_p).
    steps : int
        Total steps per walker (counting steps already in a resumed backend; a
        backend that already holds more is returned whole, without sampling).
    seed : int or None
        Seed of the starting draws and of emcee's generator (a resumed run
        continues the generator stored in the backend).
    backend_path : path, optional
        HDF5 file for the chain (``emcee.backends.HDFBackend``).
    resume : bool
        Continue the chain in ``backend_path`` with the scheme recorded in it.
        Without it an existing non-empty file is refused (never overwritten).
    pool : int or object with ``map``, optional
        Processes for parallel walkers, or an existing pool.
    vectorize : bool
        Evaluate the walkers with one call of ``logpost.batch`` (shape (n, n_p) →
        (n,)), or of ``logpost`` itself when it has no ``batch``.
    progress : bool
        Show emcee's progress bar.
    max_steps : int, optional
        Keep running past ``steps`` until converged, up to this many steps.
    tau_factor : float
        Converged when the chain is at least ``tau_factor · max τ`` long.
    names : list of str, optional
        Parameter names (default: ``logpost.names``, else ``p0, p1, ...``).
    moves : {"laplace", "stretch"} or list of (emcee move, weight)
        The proposal scheme (module docstring).
    transform : {"auto", "none"}, LogTransform or boolean mask
        The sampled coordinates: ``auto`` logs the parameters that
        ``logpost.positive`` declares positive (none when it has no such
        attribute).
    refine_start : bool
        Start from the mode and Hessian of the density sampled
        (:func:`laplace_at_mode`) instead of ``start_mean``, ``start_cov``
        (ignored on resume: the recorded scheme is used).
    max_rhat, min_ess : float, optional
        Further convergence criteria: every split R̂ at most ``max_rhat``,
        every bulk ESS at least ``min_ess``.
    basins : list of (mean, cov, weight), optional
        Two or more optima of the density (in p: the global search's basins with
        their Laplace covariances and evidence weights).  The walkers start from
        their mixture, and an independence move from it
        (:class:`~bayesupdate.sampling.moves.MixtureMove`, weight
        :data:`~bayesupdate.sampling.moves.MIXTURE_WEIGHT`) carries walkers between
        them; ``start_mean``, ``start_cov`` still set the local moves' scale.

    Returns
    -------
    SampleResult
    """
    t_start, c_start = time.perf_counter(), time.process_time()
    mean = np.asarray(start_mean, dtype=float).ravel()
    cov = np.asarray(start_cov, dtype=float)
    n_p = mean.size
    walkers, steps = int(walkers), int(steps)
    if walkers < 2 * n_p:
        raise ValueError(f"emcee needs at least 2 n_p = {2 * n_p} walkers, got {walkers}")
    if steps < 1:
        raise ValueError("steps must be at least 1")
    if max_steps is not None and max_steps < steps:
        raise ValueError("max_steps must be at least steps")
    if vectorize and pool is not None:
        raise ValueError("vectorize=True evaluates the ensemble in one call; it cannot use a pool")
    if resume and backend_path is None:
        raise ValueError("resume=True needs backend_path")
    if isinstance(moves, str) and moves not in MOVES:
        raise ValueError(f"unknown moves {moves!r}; use one of {', '.join(MOVES)} or a list "
                         "of (emcee move, weight)")
    if max_rhat is not None and not max_rhat > 1.0:
        raise ValueError("max_rhat must be above 1")
    if names is None:
        names = list(getattr(logpost, "names", [f"p{j}" for j in range(n_p)]))
    if len(names) != n_p:
        raise ValueError(f"{len(names)} names for {n_p} parameters")
    if cov.shape != (n_p, n_p) or not np.all(np.isfinite(cov)) or not np.all(np.isfinite(mean)):
        raise ValueError(f"start_mean ({n_p},) and start_cov ({n_p}, {n_p}) must be finite "
                         "(a NaN Eq. 36 covariance: use the Gauss-Newton one)")
    tf = _resolve_transform(logpost, transform, n_p)
    density = logpost if tf.is_identity else Unconstrained(logpost, tf)
    moves_name = moves if isinstance(moves, str) else "custom"

    own_pool = None
    if isinstance(pool, int | np.integer) and not isinstance(pool, bool):
        own_pool = _ChunkedPool(int(pool), density)
        pool, fn = own_pool, _WorkerCall()
    elif vectorize:
        fn = getattr(density, "batch", density)
    else:
        fn = density

    def evaluate(coords):
        if vectorize:
            return np.asarray(fn(coords), dtype=float)
        mapper = pool.map if pool is not None else map
        return np.array(list(mapper(fn, list(coords))), dtype=float)

    try:
        backend = None
        done = 0
        scheme = None
        if backend_path is not None:
            backend_path = os.fspath(backend_path)
            backend = emcee.backends.HDFBackend(backend_path)
            if backend.initialized and backend.iteration > 0:
                if not resume:
                    raise FileExistsError(
                        f"{backend_path} already holds {backend.iteration} steps; pass "
                        "resume=True to continue them or remove the file")
                if backend.shape != (walkers, n_p):
                    raise ValueError(f"{backend_path} holds {backend.shape} (walkers, n_p), "
                                     f"the run asks for {(walkers, n_p)}")
                done = backend.iteration
                scheme = _read_scheme(backend) or {
                    "moves": "stretch", "positive": [False] * n_p, "weights": [1.0],
                    "start": "recorded before schemes were (stretch move in p)"}
                if scheme["moves"] != moves_name:
                    raise ValueError(f"{backend_path} was sampled with moves="
                                     f"{scheme['moves']!r}, the run asks for {moves_name!r}")
                if list(map(bool, scheme["positive"])) != tf.positive.tolist():
                    raise ValueError(f"{backend_path} was sampled in other coordinates "
                                     f"(log-transformed: {scheme['positive']}) than the run "
                                     f"asks for ({tf.positive.tolist()})")
        resumed_from = done
        if done == 0:
            mean_z, cov_z = tf.gaussian_to_z(mean, cov)
            start_note = "the given (Laplace) mean and covariance"
            if refine_start:
                mean_z, cov_z, info = laplace_at_mode(density, mean_z, cov_z)
                start_note = (f"mode and Hessian of the sampled density ({info['evaluations']} "
                              f"evaluations, mode {info['shift']:.2f} start sd away; "
                              f"{info['hessian']})")
            cholesky_factor(cov_z, "start_cov")
            mixture = None
            if basins is not None and len(basins) > 1:
                mixture = []
                for b_mean, b_cov, b_w in basins:
                    m_z, c_z = tf.gaussian_to_z(np.asarray(b_mean, dtype=float),
                                                np.asarray(b_cov, dtype=float))
                    mixture.append([m_z.tolist(), c_z.tolist(), float(b_w)])
                start_note += f"; {len(mixture)} basins: walkers from their mixture"
            scheme = {"moves": moves_name, "positive": tf.positive.tolist(),
                      "basins": mixture,
                      "weights": list(LAPLACE_WEIGHTS) if moves_name == "laplace" else
                      [1.0] if moves_name == "stretch" else None,
                      "proposal_mean": mean_z.tolist(), "proposal_cov": cov_z.tolist(),
                      "start": start_note}
            if backend is not None:
                backend.reset(walkers, n_p)
                _write_scheme(backend, scheme)
        emcee_moves = _moves_of(scheme, moves)
        # redirected to a file or a CI log, the bar writes a line every 30 s, not every step
        tty = getattr(sys.stderr, "isatty", None)
        bar = None if tty is not None and tty() else {"mininterval": PROGRESS_INTERVAL}
        sampler = emcee.EnsembleSampler(walkers, n_p, fn, pool=pool, backend=backend,
                                        vectorize=vectorize, moves=emcee_moves)
        if done == 0:
            rng = np.random.default_rng(seed)
            if scheme.get("basins"):
                coords, lp = _mixture_walkers(density, scheme["basins"], walkers, rng, evaluate)
            else:
                coords, lp = _initial_walkers(density, mean_z, cov_z, walkers, rng, evaluate)
            emcee_seed = int(rng.integers(0, 2**32 - 1))
            rstate = np.random.RandomState(emcee_seed).get_state()  # noqa: NPY002 (emcee's API)
            state = emcee.State(coords, log_prob=lp, random_state=rstate)
            sampler.run_mcmc(state, steps, progress=progress, progress_kwargs=bar)
        elif done < steps:
            sampler.run_mcmc(None, steps - done, progress=progress, progress_kwargs=bar)
        n = sampler.iteration
        status = assess(sampler.get_chain(), tf, tau_factor, max_rhat, min_ess)
        while not status.met and max_steps is not None and n < max_steps:
            target = int(min(max_steps, max(math.ceil(1.1 * status.needed),
                                            n + max(100, n // 10))))
            if progress:
                print(_status_line(status, n, names, c_start) + f"; extending to {target}",
                      file=sys.stderr, flush=True)
            sampler.run_mcmc(None, target - n, progress=progress, progress_kwargs=bar)
            n = sampler.iteration
            status = assess(sampler.get_chain(), tf, tau_factor, max_rhat, min_ess)
        chain_z = sampler.get_chain()
        log_prob = sampler.get_log_prob()
        acc = np.asarray(sampler.acceptance_fraction, dtype=float)
    finally:
        if own_pool is not None:
            own_pool.close()

    chain = tf.to_p(chain_z)
    if not tf.is_identity:
        log_prob = log_prob - tf.log_jacobian(chain_z)
    tau = status.tau
    tau_max = largest_tau(tau)
    if status.met:
        reason = (f"converged: {n} steps >= {tau_factor:g} x max tau = "
                  f"{tau_factor * tau_max:.0f}")
        if max_rhat is not None:
            reason += f", max R-hat {np.max(status.rhat):.4f} <= {max_rhat:g}"
        if min_ess is not None:
            reason += f", min ESS {np.min(status.ess):.0f} >= {min_ess:g}"
    else:
        where = (f"reached max_steps = {max_steps}" if max_steps is not None
                 else f"after the requested {n} steps")
        reason = (f"not converged ({where}): {'; '.join(status.failures)}; about "
                  f"{status.needed} steps in total would do")
    thin = max(1, int(np.min(tau) / 2)) if np.all(np.isfinite(tau)) else 1
    scheme = {**scheme, "transform": tf.describe(names)}
    return SampleResult(
        names=list(names), chain=chain, log_prob=log_prob, acceptance_fraction=acc, tau=tau,
        burn_in=status.burn_in, thin=thin, converged=status.met, reason=reason,
        n_steps=int(n), rhat=status.rhat, ess=status.ess, ess_tail=status.ess_tail,
        tau_factor=float(tau_factor), resumed_from=int(resumed_from),
        backend_path=backend_path, wall_time=time.perf_counter() - t_start,
        cpu_time=time.process_time() - c_start, needed_steps=int(status.needed),
        max_rhat=max_rhat, min_ess=min_ess, scheme=scheme,
    )
