"""The ``sample`` command's products: ``posterior.nc``, ``comparison.json``, the pair plot.

Written together at the end through :func:`bayesupdate.io.outputs.staged_output`, so
that they are either all from the same finished run or untouched; then the
Laplace-versus-MCMC table is printed.  The fields of ``comparison.json``:
:mod:`bayesupdate.cli.sample`.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np

__all__ = ["PRODUCTS", "SampledRun", "basin_masses", "write_products"]

#: The products written together at the end.
PRODUCTS = ("posterior.nc", "comparison.json", "figures")


@dataclass(frozen=True)
class SampledRun:
    """What the products of a ``sample`` run are made of, beside its chain.

    Attributes
    ----------
    spec : CaseSpec
        The case (its test data and, when it records one, its ``truth``).
    update : UpdateResult
        The update whose Laplace approximation started the walkers.
    logpost : LogPosterior
        The density sampled.
    mean : ndarray, shape (n_p,)
    cov : ndarray, shape (n_p, n_p)
        The Laplace approximation compared with the chain (in p).
    form : str
        Its covariance: ``"eq36"``, ``"gauss-newton"`` or ``"sampled-density"``.
    why : str
        A note on the covariance's form (empty when none).
    settings : dict
        The run's settings (as in ``run.json``, with ``estimator_laplace``).
    held : dict
        Parameter → the staged value it is held at.
    basins : list of (mean, cov, weight) or None
        The update's basins, when it found two or more.
    """

    spec: object
    update: object
    logpost: object
    mean: np.ndarray
    cov: np.ndarray
    form: str
    why: str
    settings: dict
    held: dict
    basins: list | None = None


def _densities(kind: str, res, estimator_laplace: dict | None) -> dict:
    """What each side of the comparison is a posterior of (docs/DESIGN.md §4e, like with like).

    The Laplace approximation compared is the estimator's where it is exactly that
    of the density sampled (the residual density with Q_i held at the estimate),
    and otherwise the sampled density's own mode and Hessian, with the estimator's
    beside it (``estimator_laplace``).
    """
    own = estimator_laplace is not None
    return {"mcmc": kind, "laplace": kind if own else "residual (Q_i held at the estimate)",
            "laplace_from": "mode and Hessian of the sampled density" if own else
            f"the {res.method} estimate (Eq. 36)", "like_with_like": True,
            "estimator_laplace": estimator_laplace}


def basin_masses(samples: np.ndarray, basins: list) -> dict:
    """The MCMC mass of each basin (samples by nearest basin) beside its Laplace weight.

    Returns
    -------
    dict
        ``rows`` (``parameters``, ``laplace_weight``, ``mcmc_mass`` per basin) and
        ``note``: says when the chain saw fewer basins than the search found.
    """
    from ..sampling.moves import basin_of

    means, covs, weights = zip(*basins)
    which = basin_of(samples, means, covs)
    mass = np.bincount(which, minlength=len(basins)) / max(len(which), 1)
    seen = int(np.sum(mass >= 0.01))
    note = "" if seen == len(basins) else (
        f"the chain spent 99 % of its samples in {seen} of the {len(basins)} basins the "
        "search found; the others hold less than 1 % of its mass")
    return {"rows": [{"mean": [float(v) for v in m], "laplace_weight": float(w),
                      "mcmc_mass": float(q)} for m, w, q in zip(means, weights, mass)],
            "note": note}


def _comparison_doc(args, run: SampledRun, result, comparison) -> tuple[dict, list[str]]:
    """``comparison.json`` and the parameters whose MCMC 95 % interval misses a known truth."""
    res, settings = run.update, run.settings
    doc = comparison.as_dict()
    doc.update({
        "case": str(args.case),
        **settings,
        "laplace_covariance": run.form,
        "notes": [run.why] if run.why else [],
        "n_steps": int(result.n_steps),
        "requested_steps": None if args.steps is None else int(args.steps),
        "burn_in": int(result.burn_in),
        "resumed_from": int(result.resumed_from),
        "reason": result.reason,
        "acceptance_fraction_mean": float(np.mean(result.acceptance_fraction)),
        "wall_time_s": float(result.wall_time),
        "cpu_time_s": float(result.cpu_time),
        "ess_per_cpu_second": [float(v) for v in result.ess_per_cpu_second],
        "needed_steps": int(result.needed_steps),
        "criteria": {"tau_factor": float(result.tau_factor), "max_rhat": result.max_rhat,
                     "min_ess": result.min_ess},
        "sampler": {k: v for k, v in result.scheme.items() if k != "proposal_cov"},
        "held": {k: float(v) for k, v in run.held.items()},
        "failed_evaluations_in_process": int(run.logpost.n_failed),
        "update": {"converged": bool(res.converged), "reason": res.reason,
                   "iterations": int(res.iterations), "method": res.method,
                   "estimate": dict(zip(res.names, [float(v) for v in res.estimate]))},
        "logpost": run.logpost.describe(),
        "densities": _densities(args.likelihood, res, settings.get("estimator_laplace")),
    })
    if run.basins is not None:
        doc["basins"] = basin_masses(result.samples(), run.basins)
        if doc["basins"]["note"]:
            print(f"warning: {doc['basins']['note']}", file=sys.stderr)
    misses = []
    truth = run.spec.truth
    if truth:
        doc["truth"] = {k: float(v) for k, v in truth.items()}
        # the MCMC 95 % interval (2.5-97.5 % quantiles) against a known truth, flagged
        misses = [pc.name for pc in comparison.parameters if pc.name in truth
                  and not pc.mcmc_q025 <= float(truth[pc.name]) <= pc.mcmc_q975]
        doc["truth_outside_mcmc_95"] = misses
    return doc, misses


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text)


def write_products(args, run: SampledRun, result) -> int:
    """Write the products into ``--out``, print the table; 0 when converged, else 1.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``case``, ``out``, ``force``, ``steps``, ``seed``,
        ``likelihood``, ``quiet``).
    run : SampledRun
    result : SampleResult
        The chain (:func:`bayesupdate.sampling.sample.sample`).
    """
    from ..io.outputs import staged_output, write_by_copy
    from ..report.plots_mcmc import pair_plot
    from ..sampling.arviz_compat import write_netcdf
    from ..sampling.compare import compare, format_comparison_table
    from ..sampling.sample import to_inference_data

    settings, spec = run.settings, run.spec
    comparison = compare(result, run.mean, run.cov)
    doc, misses = _comparison_doc(args, run, result, comparison)
    idata = to_inference_data(result, run.logpost, run.mean, run.cov, spec.test)
    title = (f"{args.likelihood} likelihood"
             + (f", q = {settings['q']}" if settings["q"] else "")
             + (", log det Q" if settings["logdet_q"] else ""))
    laplace = {"eq36": "Eq. 36", "sampled-density": f"{args.likelihood} density's mode"}.get(
        run.form, "Gauss-Newton")
    with staged_output(args.out, force=True if args.force else None) as tmp:
        # HDF5 can crash on a full disk: the netCDF is written elsewhere and copied
        write_by_copy(tmp / "posterior.nc", lambda path: write_netcdf(idata, path))
        (tmp / "comparison.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
        known = spec.truth or {}
        (tmp / "figures").mkdir()
        pair_plot(result.samples(), result.names, run.mean, run.cov,
                  tmp / "figures" / "pairs.png", seed=args.seed,
                  title=f"MCMC ({title}) and Laplace ({laplace})",
                  truth=[known.get(n) for n in result.names] if known else None)
    _say(args, format_comparison_table(
        comparison, f"Laplace ({laplace}) vs MCMC ({title}; {result.n_steps} steps x "
                    f"{result.n_walkers} walkers, burn-in {result.burn_in})"))
    _say(args, "tau [" + " ".join(f"{t:.1f}" for t in result.tau) + "] steps; ESS per "
               "CPU-second [" + " ".join(f"{e:.2f}" for e in result.ess_per_cpu_second)
               + f"]; max R-hat {np.max(result.rhat):.4f}; acceptance "
               f"{np.mean(result.acceptance_fraction):.3f}; {result.cpu_time:.0f} CPU-s")
    if misses:
        hint = (" (the residual density is the paper's, biased with few sensors; "
                "--likelihood modal samples the modal-data posterior)"
                if args.likelihood.startswith("residual") else "")
        print(f"warning: the MCMC 95 % intervals miss the truth for {', '.join(misses)}"
              f"{hint}", file=sys.stderr)
    advice = "" if result.converged else (
        f" (continue with the same command, --resume and --steps {result.needed_steps})")
    _say(args, f"{result.reason}{advice}; wrote {args.out}/posterior.nc, comparison.json, "
               "figures/pairs.png")
    return 0 if result.converged else 1
