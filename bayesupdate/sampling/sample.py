"""MCMC sampling of a log posterior with emcee, resumable, with arviz diagnostics.

:func:`sample` runs ``emcee.EnsembleSampler`` on any callable log density,
usually a :class:`~bayesupdate.sampling.likelihood.LogPosterior`, from walkers
drawn around a start (Laplace) approximation.  Its settings are one
:class:`~bayesupdate.sampling.options.SampleOptions`, each field also a keyword
(``sample(logpost, start_mean=m, start_cov=c, walkers=16, steps=2000)``).  The run
is made of steps in their own modules: the scheme and the starting walkers
(:mod:`~bayesupdate.sampling.scheme`), the evaluation of the walkers
(:mod:`~bayesupdate.sampling.pool`) and the stop rule
(:mod:`~bayesupdate.sampling.convergence`).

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

import math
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
    GaussianMove,
    SnookerMove,
    laplace_at_mode,
    laplace_moves,
)
from .options import MOVES, SampleOptions
from .pool import Evaluator
from .scheme import moves_of, new_scheme, open_backend, resolve_transform, start_state, write_scheme

__all__ = ["LAPLACE_WEIGHTS", "MOVES", "GaussianMove", "SampleOptions", "SampleResult",
           "SnookerMove", "sample", "chain_diagnostics", "laplace_at_mode", "laplace_moves",
           "to_inference_data"]

#: Seconds between progress-bar updates when stderr is not a terminal.
PROGRESS_INTERVAL = 30.0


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



# ------------------------------------------------------------------ the run
@dataclass(frozen=True)
class _Plan:
    """A checked run: the start in p, the run's lengths, names and sampled coordinates."""

    names: list[str]
    mean: np.ndarray
    cov: np.ndarray
    walkers: int
    steps: int
    max_steps: int | None
    tf: LogTransform
    density: object
    moves_name: str
    backend_path: str | None

    @property
    def n_p(self) -> int:
        """Parameters."""
        return int(self.mean.size)


def _plan(logpost, opts: SampleOptions, start_mean, start_cov, names) -> _Plan:
    """Check the arguments (ValueError) and resolve the defaults: the run's :class:`_Plan`."""
    mean = np.asarray(start_mean, dtype=float).ravel()
    cov = np.asarray(start_cov, dtype=float)
    n_p = mean.size
    walkers = opts.n_walkers(n_p)
    steps, max_steps = opts.run_lengths()
    if walkers < 2 * n_p:
        raise ValueError(f"emcee needs at least 2 n_p = {2 * n_p} walkers, got {walkers}")
    if steps < 1:
        raise ValueError("steps must be at least 1")
    if max_steps is not None and max_steps < steps:
        raise ValueError("max_steps must be at least steps")
    if opts.vectorize and opts.pool is not None:
        raise ValueError("vectorize=True evaluates the ensemble in one call; it cannot use a pool")
    if opts.resume and opts.backend_path is None:
        raise ValueError("resume=True needs backend_path")
    moves = opts.moves
    if isinstance(moves, str) and moves not in MOVES:
        raise ValueError(f"unknown moves {moves!r}; use one of {', '.join(MOVES)} or a list "
                         "of (emcee move, weight)")
    if opts.max_rhat is not None and not opts.max_rhat > 1.0:
        raise ValueError("max_rhat must be above 1")
    if names is None:
        names = list(getattr(logpost, "names", [f"p{j}" for j in range(n_p)]))
    if len(names) != n_p:
        raise ValueError(f"{len(names)} names for {n_p} parameters")
    if cov.shape != (n_p, n_p) or not np.all(np.isfinite(cov)) or not np.all(np.isfinite(mean)):
        raise ValueError(f"start_mean ({n_p},) and start_cov ({n_p}, {n_p}) must be finite "
                         "(a NaN Eq. 36 covariance: use the Gauss-Newton one)")
    tf = resolve_transform(logpost, opts.transform, n_p)
    return _Plan(names=names, mean=mean, cov=cov, walkers=walkers, steps=steps,
                 max_steps=max_steps, tf=tf,
                 density=logpost if tf.is_identity else Unconstrained(logpost, tf),
                 moves_name=moves if isinstance(moves, str) else "custom",
                 backend_path=None if opts.backend_path is None
                 else os.fspath(opts.backend_path))


def _status_line(status, n: int, names: list[str], c_start: float) -> str:
    """One line on an unconverged chain: its length, the worst τ, ESS and R̂, and why not yet."""
    tau = np.asarray(status.tau, dtype=float)
    worst = int(np.nanargmax(tau)) if np.any(np.isfinite(tau)) else 0
    cpu = time.process_time() - c_start
    ess = np.asarray(status.ess, dtype=float)
    return (f"sample: {n} steps, {cpu:.0f} CPU-s: max tau {largest_tau(tau):.1f} "
            f"({names[worst]}), min ESS {np.nanmin(ess):.0f}, "
            f"max R-hat {np.nanmax(status.rhat):.4f}; not yet: {'; '.join(status.failures)}")


def _run(plan: _Plan, opts: SampleOptions, evaluate: Evaluator, basins, c_start: float):
    """Sample ``plan.steps`` (a new chain, or the rest of a resumed one), then extend.

    Returns
    -------
    sampler : emcee.EnsembleSampler
    scheme : dict
        The run's scheme (:mod:`bayesupdate.sampling.scheme`).
    resumed_from : int
        Steps in the backend before this call.
    status
        The convergence assessment of the final chain (:func:`assess`).
    """
    shape = (plan.walkers, plan.n_p)
    backend, done, scheme = open_backend(plan.backend_path, opts.resume, shape,
                                         plan.moves_name, plan.tf)
    if done == 0:
        scheme = new_scheme(plan.density, plan.tf, plan.mean, plan.cov, plan.moves_name,
                            opts.refine_start, basins)
        if backend is not None:
            backend.reset(*shape)
            write_scheme(backend, scheme)
    # redirected to a file or a CI log, the bar writes a line every 30 s, not every step
    tty = getattr(sys.stderr, "isatty", None)
    bar = None if tty is not None and tty() else {"mininterval": PROGRESS_INTERVAL}
    sampler = emcee.EnsembleSampler(plan.walkers, plan.n_p, evaluate.fn, pool=evaluate.pool,
                                    backend=backend, vectorize=opts.vectorize,
                                    moves=moves_of(scheme, opts.moves))
    if done == 0:
        state = start_state(plan.density, scheme, plan.walkers, opts.seed, evaluate)
        sampler.run_mcmc(state, plan.steps, progress=opts.progress, progress_kwargs=bar)
    elif done < plan.steps:
        sampler.run_mcmc(None, plan.steps - done, progress=opts.progress, progress_kwargs=bar)
    return sampler, scheme, done, _extend(sampler, plan, opts, bar, c_start)


def _extend(sampler, plan: _Plan, opts: SampleOptions, bar, c_start: float):
    """Run an unconverged chain on, in rounds, until it converges or reaches ``max_steps``."""
    n = sampler.iteration
    status = assess(sampler.get_chain(), plan.tf, opts.tau_factor, opts.max_rhat, opts.min_ess)
    while not status.met and plan.max_steps is not None and n < plan.max_steps:
        target = int(min(plan.max_steps, max(math.ceil(1.1 * status.needed),
                                             n + max(100, n // 10))))
        if opts.progress:
            print(_status_line(status, n, plan.names, c_start) + f"; extending to {target}",
                  file=sys.stderr, flush=True)
        sampler.run_mcmc(None, target - n, progress=opts.progress, progress_kwargs=bar)
        n = sampler.iteration
        status = assess(sampler.get_chain(), plan.tf, opts.tau_factor, opts.max_rhat,
                        opts.min_ess)
    return status


def _reason(status, n: int, plan: _Plan, opts: SampleOptions) -> str:
    """Why the run stopped, and which criterion failed if one did (:attr:`SampleResult.reason`)."""
    if status.met:
        reason = (f"converged: {n} steps >= {opts.tau_factor:g} x max tau = "
                  f"{opts.tau_factor * largest_tau(status.tau):.0f}")
        if opts.max_rhat is not None:
            reason += f", max R-hat {np.max(status.rhat):.4f} <= {opts.max_rhat:g}"
        if opts.min_ess is not None:
            reason += f", min ESS {np.min(status.ess):.0f} >= {opts.min_ess:g}"
        return reason
    where = (f"reached max_steps = {plan.max_steps}" if plan.max_steps is not None
             else f"after the requested {n} steps")
    return (f"not converged ({where}): {'; '.join(status.failures)}; about "
            f"{status.needed} steps in total would do")


def sample(
    logpost,
    options: SampleOptions | None = None,
    *,
    start_mean: np.ndarray,
    start_cov: np.ndarray,
    names: list[str] | None = None,
    basins: list | None = None,
    **overrides,
) -> SampleResult:
    """Sample ``logpost`` with emcee (module docstring for the scheme and the rules).

    Parameters
    ----------
    logpost : callable
        p (n_p,) → log π(p) (a :class:`~bayesupdate.sampling.likelihood.LogPosterior`).
    options : SampleOptions, optional
        The sampler's settings (default :class:`SampleOptions`(): walkers
        max(2 n_p, 12), run until converged, seed 1, the Laplace moves in log p).
    start_mean : ndarray, shape (n_p,)
        Centre of the starting walkers (the estimate p̂).
    start_cov : ndarray, shape (n_p, n_p)
        Their covariance in p (Eq. 36, Q̂_p); carried to the sampled coordinates.
    names : list of str, optional
        Parameter names (default: ``logpost.names``, else ``p0, p1, ...``).
    basins : list of (mean, cov, weight), optional
        Two or more optima of the density (in p: the global search's basins with
        their Laplace covariances and evidence weights).  The walkers start from
        their mixture, and an independence move from it
        (:class:`~bayesupdate.sampling.moves.MixtureMove`, weight
        :data:`~bayesupdate.sampling.moves.MIXTURE_WEIGHT`) carries walkers between
        them; ``start_mean``, ``start_cov`` still set the local moves' scale.
    **overrides
        Fields of :class:`SampleOptions` to change (``walkers=16``, ``steps=2000``,
        ``seed=3``, ``backend_path="chain.h5"``, ...); an unknown name is a TypeError.

    Returns
    -------
    SampleResult
    """
    t_start, c_start = time.perf_counter(), time.process_time()
    opts = (options if options is not None else SampleOptions()).with_changes(overrides)
    plan = _plan(logpost, opts, start_mean, start_cov, names)
    evaluate = Evaluator(plan.density, opts.pool, opts.vectorize)
    try:
        sampler, scheme, resumed_from, status = _run(plan, opts, evaluate, basins, c_start)
        n = sampler.iteration
        chain_z = sampler.get_chain()
        log_prob = sampler.get_log_prob()
        acc = np.asarray(sampler.acceptance_fraction, dtype=float)
    finally:
        evaluate.close()

    tf, tau = plan.tf, status.tau
    if not tf.is_identity:
        log_prob = log_prob - tf.log_jacobian(chain_z)
    return SampleResult(
        names=list(plan.names), chain=tf.to_p(chain_z), log_prob=log_prob,
        acceptance_fraction=acc, tau=tau, burn_in=status.burn_in,
        thin=max(1, int(np.min(tau) / 2)) if np.all(np.isfinite(tau)) else 1,
        converged=status.met, reason=_reason(status, n, plan, opts),
        n_steps=int(n), rhat=status.rhat, ess=status.ess, ess_tail=status.ess_tail,
        tau_factor=float(opts.tau_factor), resumed_from=int(resumed_from),
        backend_path=plan.backend_path, wall_time=time.perf_counter() - t_start,
        cpu_time=time.process_time() - c_start, needed_steps=int(status.needed),
        max_rhat=opts.max_rhat, min_ess=opts.min_ess,
        scheme={**scheme, "transform": tf.describe(plan.names)},
    )
