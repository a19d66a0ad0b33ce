"""The settings of :func:`~bayesupdate.sampling.sample.sample`: one frozen :class:`SampleOptions`.

Each field is also a keyword of :func:`~bayesupdate.sampling.sample.sample`
(``sample(logpost, opts, start_mean=m, start_cov=c, steps=4000)`` changes one
field of ``opts``).  The ``bayesupdate sample`` command reads its defaults and
help text from here (a field's ``metadata["help"]``, ``{default}`` filled in
with the command's default).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from ..options import Options

__all__ = ["AUTO_FIRST_STEPS", "AUTO_MAX_STEPS", "MIN_WALKERS", "MOVES", "SampleOptions"]

#: The named move schemes of :func:`~bayesupdate.sampling.sample.sample`.
MOVES = ("laplace", "stretch")
#: Fewest walkers by default: ``walkers=None`` is max(2 n_p, MIN_WALKERS).
MIN_WALKERS = 12
#: Without ``steps``: the first run length, then extensions (to 1.1 x the length the
#: criteria ask for, at least 100 steps more) up to ``max_steps``, by default this
#: total.  Short: a posterior with tau ~ 5 meets 50 tau and ESS 1000 (12 walkers)
#: near 400 steps.
AUTO_FIRST_STEPS = 300
AUTO_MAX_STEPS = 100000


@dataclass(frozen=True)
class SampleOptions(Options):
    """How :func:`~bayesupdate.sampling.sample.sample` runs; each field is also its keyword.

    Attributes
    ----------
    walkers : int or None
        Ensemble size (at least 2 n_p); ``None`` (the default): max(2 n_p, 12).
    steps : int or None
        Total steps per walker (counting steps already in a resumed backend; a
        backend that already holds more is returned whole, without sampling).
        ``None`` (the default): run until converged, :data:`AUTO_FIRST_STEPS`
        (300) first and then extended up to ``max_steps``.
    max_steps : int or None
        Keep running past ``steps`` until converged, up to this many steps in
        total (default: none with ``steps``, :data:`AUTO_MAX_STEPS` = 100,000
        without).
    seed : int or None
        Seed of the starting draws and of emcee's generator (a resumed run
        continues the generator stored in the backend); ``None``: fresh entropy.
        Default 1.
    moves : {"laplace", "stretch"} or list of (emcee move, weight)
        The proposal scheme (:mod:`bayesupdate.sampling.sample`); default ``"laplace"``.
    transform : {"auto", "none"}, LogTransform or boolean mask
        The sampled coordinates: ``auto`` (the default) logs the parameters that
        ``logpost.positive`` declares positive (none when it has no such
        attribute); ``none`` samples p itself.
    refine_start : bool
        Start from the mode and Hessian of the density sampled
        (:func:`~bayesupdate.sampling.moves.laplace_at_mode`) instead of
        ``start_mean``, ``start_cov`` (ignored on resume: the recorded scheme is
        used).  Default ``False``.
    tau_factor : float
        Converged when the chain is at least ``tau_factor · max τ`` steps long
        (τ in steps); default 50.
    max_rhat, min_ess : float or None
        Further convergence criteria: every rank-normalized split R̂ at most
        ``max_rhat`` (> 1), every bulk ESS (samples) at least ``min_ess``.
        Default ``None``: not asked.
    backend_path : path or None
        HDF5 file for the chain (``emcee.backends.HDFBackend``), written step by
        step; default ``None``: the chain is kept in memory only.
    resume : bool
        Continue the chain in ``backend_path`` with the scheme recorded in it.
        Without it (the default) an existing non-empty file is refused (never
        overwritten).
    pool : int, object with ``map`` or None
        Processes for parallel walkers, or an existing pool; default ``None``:
        this process.
    vectorize : bool
        Evaluate the walkers with one call of ``logpost.batch`` (shape (n, n_p)
        → (n,)), or of ``logpost`` itself when it has no ``batch``.  Default
        ``False``.
    progress : bool
        Show emcee's progress bar and a line per extension (standard error);
        default ``True``.
    """

    walkers: int | None = field(default=None, metadata={
        "help": f"emcee walkers (>= 2 n_p; default max(2 n_p, {MIN_WALKERS}))"})
    steps: int | None = field(default=None, metadata={
        "help": "total steps per walker (with --resume: including those done); "
                "default: run until converged, up to --max-steps"})
    max_steps: int | None = field(default=None, metadata={
        "help": f"extend an unconverged run up to this many steps in total (default "
                f"{AUTO_MAX_STEPS} without --steps; none with --steps)"})
    seed: int | None = field(default=1, metadata={
        "help": "seed of the walkers (default {default})"})
    moves: Any = field(default="laplace", metadata={
        "help": "proposal: laplace (Gaussian from the Laplace covariance with "
                "differential evolution, in log p; default) or stretch"})
    transform: Any = "auto"
    refine_start: bool = False
    tau_factor: float = 50.0
    max_rhat: float | None = field(default=None, metadata={
        "help": "converged needs every split R-hat <= this (default {default})"})
    min_ess: float | None = field(default=None, metadata={
        "help": "converged needs every bulk ESS >= this (default {default}; 0: no target)"})
    backend_path: str | os.PathLike | None = None
    resume: bool = False
    pool: Any = None
    vectorize: bool = False
    progress: bool = True

    owner = "sample()"

    def n_walkers(self, n_p: int) -> int:
        """The ensemble size for ``n_p`` parameters: ``walkers``, or max(2 n_p, 12)."""
        return int(self.walkers) if self.walkers is not None else max(2 * n_p, MIN_WALKERS)

    def run_lengths(self) -> tuple[int, int | None]:
        """``(steps, max_steps)``: the first run length and the cap of the extensions.

        Without ``steps``: :data:`AUTO_FIRST_STEPS` (at most ``max_steps``), up to
        ``max_steps`` or :data:`AUTO_MAX_STEPS`.
        """
        if self.steps is not None:
            return int(self.steps), self.max_steps
        max_steps = AUTO_MAX_STEPS if self.max_steps is None else self.max_steps
        return min(AUTO_FIRST_STEPS, max_steps), max_steps
