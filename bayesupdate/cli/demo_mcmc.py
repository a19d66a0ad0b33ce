"""Laplace against MCMC on the LADDER: the ``--mcmc`` part of ``bayesupdate demo``.

The posterior sampled is the ``modal`` density (eigen-solution likelihood with
the Appendix noise, Eqs. A1/A2, :class:`bayesupdate.likelihood.LogPosterior`)
of the case's last stage, as ``bayesupdate sample CASE --likelihood modal``
poses it: the six parameters of stage 3 (K_θx, K_θy, K_θz, I1, I2, J) on test
modes 1–12 of the full model, K_uy held at its staged value.  It is the
reference for what the modal data say, and the density whose Laplace
approximation the default (constrained) estimator gives (the same objective,
docs/DESIGN.md §4c).  The walkers start from the mode and Hessian of that density
(:func:`bayesupdate.sample.laplace_at_mode`, from the constrained estimate)
and run with the default scheme of :func:`bayesupdate.sample.sample` (log p,
Laplace-informed Gaussian and differential-evolution moves) until converged:
at least 50 τ, every split R̂ ≤ ``max_rhat``, every bulk ESS ≥ ``min_ess``.

Shown beside the samples: the constrained Laplace N(p̂, Q̂_p) of the same
staged run (``update --method constrained``), and the paper's Eq. 36
Laplace of the demo's own staged Gauss–Newton run — the approximation of a
*different* density (the dynamic residual with Q_i held at the estimate),
drawn over the modal posterior to show how far the paper's intervals are from
what the data say.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MAX_STEPS", "LadderMcmc", "mcmc_section", "run_ladder_mcmc"]

#: Largest chain length of the demo's run (steps per walker).
MAX_STEPS = 100000
#: Length of the first round before the chain is assessed and extended.
FIRST_STEPS = 1000


@dataclass
class LadderMcmc:
    """The modal-posterior MCMC of the LADDER's last stage and its Laplace approximations.

    Attributes
    ----------
    names : list of str
        The sampled parameters (the last stage's).
    truth : list of float or None
        The case's ``[truth]`` per parameter.
    held : dict of str to float
        Parameters held at their staged values.
    laplace_mean, laplace_cov : ndarray, shapes (n_p,), (n_p, n_p)
        The constrained estimate of the last stage and its Laplace covariance.
    paper_mean, paper_cov : ndarray, shapes (n_p,), (n_p, n_p)
        The paper's staged estimate (Gauss–Newton) and its Eq. 36 covariance.
    result : SampleResult
    laplace_converged : bool
        Whether the constrained update converged.
    cpu_time : float
        CPU seconds of this process for the constrained stages and the sampling.
    """

    names: list
    truth: list
    held: dict
    laplace_mean: np.ndarray
    laplace_cov: np.ndarray
    paper_mean: np.ndarray
    paper_cov: np.ndarray
    result: object
    laplace_converged: bool
    cpu_time: float


def run_ladder_mcmc(spec, paper_results, *, seed: int = 1, min_ess: float = 1000.0,
                    max_rhat: float = 1.01, max_steps: int | None = None,
                    progress: bool = False) -> LadderMcmc:
    """Sample the modal posterior of the case's last stage (module docstring).

    Parameters
    ----------
    spec : CaseSpec
        The case as the demo runs it (sensor units).
    paper_results : sequence of (Stage, UpdateResult)
        The demo's staged run with the paper's estimator; its last stage gives
        the Eq. 36 Laplace approximation drawn for comparison.
    seed : int
        Seed of the walkers.
    min_ess, max_rhat : float
        Convergence criteria besides 50 τ.
    max_steps : int, optional
        Largest chain length (default :data:`MAX_STEPS`).
    progress : bool
        emcee's progress bar.

    Returns
    -------
    LadderMcmc
    """
    from ..kernel.residual import ResidualProblem
    from ..sampling.laplace import laplace_approximation
    from ..sampling.likelihood import LogPosterior
    from ..sampling.sample import sample
    from .sample import final_stage

    c0 = time.process_time()
    model, test, _, held, run_update = final_stage(spec.with_solver(method="constrained"))
    problem = ResidualProblem(model, test, weighting=spec.stages[-1].solver.weighting)
    res = run_update(problem)
    mean, cov, _, _ = laplace_approximation(res)
    logpost = LogPosterior(problem, "modal")
    max_steps = MAX_STEPS if max_steps is None else int(max_steps)
    result = sample(logpost, start_mean=mean, start_cov=cov, walkers=max(2 * mean.size, 12),
                    steps=min(FIRST_STEPS, max_steps), max_steps=max_steps, seed=seed,
                    progress=progress,
                    refine_start=True, max_rhat=max_rhat, min_ess=min_ess or None)
    last = paper_results[-1][1]
    order = [list(last.names).index(n) for n in model.names]
    paper_mean = np.asarray(last.estimate, dtype=float)[order]
    paper_cov = np.asarray(last.covariance, dtype=float)[np.ix_(order, order)]
    truth = [spec.truth.get(n) if spec.truth else None for n in model.names]
    return LadderMcmc(list(model.names), truth, dict(held), mean, cov, paper_mean, paper_cov,
                      result, bool(res.converged), time.process_time() - c0)


def comparison_markdown(lm: LadderMcmc) -> str:
    """The Laplace-versus-MCMC table (markdown) and a line on the run."""
    from ..sampling.compare import format_with_error as pm

    r = lm.result
    s = r.samples()
    m, sd = s.mean(axis=0), s.std(axis=0, ddof=1)
    q025, q975 = np.quantile(s, [0.025, 0.975], axis=0)
    se_m, se_s = sd / np.sqrt(r.ess), sd / np.sqrt(2.0 * r.ess)
    lsd, psd = np.sqrt(np.diag(lm.laplace_cov)), np.sqrt(np.diag(lm.paper_cov))
    lines = ["| Parameter | truth | MCMC mean ± MC error | MCMC std ± MC error | MCMC 95 % "
             "interval | constrained Laplace | std ratio MCMC / Laplace | paper's Eq. 36 | "
             "paper's distance (MCMC σ) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for j, name in enumerate(lm.names):
        t = lm.truth[j]
        lines.append(
            f"| {name} | {'' if t is None else f'{t:g}'} | {pm(m[j], se_m[j])} | "
            f"{pm(sd[j], se_s[j])} | [{q025[j]:.5g}, {q975[j]:.5g}] | "
            f"{lm.laplace_mean[j]:.5g} ± {lsd[j]:.2g} | "
            f"{pm(sd[j] / lsd[j], se_s[j] / lsd[j])} | "
            f"{lm.paper_mean[j]:.5g} ± {psd[j]:.2g} | {(lm.paper_mean[j] - m[j]) / sd[j]:+.1f} |")
    held = ", ".join(f"{k} = {v:.4g}" for k, v in lm.held.items())
    held = f"; held: {held}" if held else ""
    status = "converged" if r.converged else "NOT converged"
    lines += ["", (
        f"Modal posterior of the last stage (modes 1-12, full model{held}), "
        f"{r.n_walkers} walkers x {r.n_steps} steps, burn-in {r.burn_in}: {status} "
        f"(max tau {np.max(r.tau):.1f} steps, max split R-hat {np.max(r.rhat):.4f}, "
        f"min bulk ESS {np.min(r.ess):.0f}, acceptance {np.mean(r.acceptance_fraction):.2f}); "
        f"{lm.cpu_time:.0f} CPU-s with the constrained stages. "
        "MC errors are std/sqrt(ESS) for the mean and std/sqrt(2 ESS) for the std. "
        "The constrained Laplace approximates this same density"
        + ("" if lm.laplace_converged else " (its update did NOT converge)")
        + "; the paper's Eq. 36 approximates the residual density, another posterior, "
        "and is shown for comparison.")]
    return "\n".join(lines)


def mcmc_section(lm: LadderMcmc, fig_dir: str | os.PathLike) -> tuple[str, str, list]:
    """The report section: title, markdown and the marginal-density figure.

    Returns
    -------
    (str, str, list of (Path, str))
        For the ``extra_sections`` of :func:`bayesupdate.report.write_update_report`.
    """
    from ..report.plots_mcmc import marginal_plot

    path = Path(fig_dir) / "mcmc_marginals.png"
    marginal_plot(lm.result.samples(), lm.names,
                  [("constrained Laplace", lm.laplace_mean, lm.laplace_cov),
                   ("paper's Eq. 36", lm.paper_mean, lm.paper_cov)],
                  path, truth=lm.truth)
    caption = ("Marginal densities of the modal posterior (MCMC histograms) with the "
               "constrained Laplace Gaussian (solid) and the paper's Eq. 36 (dashed) drawn "
               "over them; the vertical line marks the truth (written with an arrow when it "
               "lies off the panel)")
    return ("Laplace against MCMC (modal posterior of the last stage)",
            comparison_markdown(lm), [(path, caption)])
