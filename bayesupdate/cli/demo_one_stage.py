"""The demo's second run: the LADDER in one stage, all seven parameters, lognormal springs.

The paper's staged procedure (Sec. V.B) never frees K_uy and hides what a user meets
when all seven Table 3 parameters are estimated at once from the nominal model:
under the paper's prior N(1, 1²) on the joint springs the default estimator stops
at a local optimum (χ² 98,834 on 1,146 degrees of freedom), and the truth
K_θy = 104 lies about 100 prior σ out.  This run is the default estimator on that
problem with ``prior = "lognormal"`` on the four springs (median 1, COV 100 %,
docs/DESIGN.md §4e), the global search on, and the prior-data conflict check; the report
shows it beside the staged estimate and the truth.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..estimate.stages import CaseSpec, SolverOptions, Stage

__all__ = ["ONE_STAGE_MODES", "SPRINGS", "one_stage_document", "one_stage_section",
           "one_stage_spec", "run_one_stage"]

#: The joint springs of Table 3 (lognormal in this run).
SPRINGS = ("K_uy", "K_thx", "K_thy", "K_thz")
#: The updated test modes (13 and 14 stay withheld, as in the staged run).
ONE_STAGE_MODES = tuple(range(1, 13))


def one_stage_spec(spec: CaseSpec) -> CaseSpec:
    """The staged LADDER case as one stage of all its parameters, springs lognormal.

    Parameters
    ----------
    spec : CaseSpec
        The demo's case (``bayesupdate/data/ladder.toml``).

    Returns
    -------
    CaseSpec
        The same model and test; K_uy freed (the case holds it), the four springs
        lognormal, one stage on modes 1-12 of the full model, the default estimator.
    """
    params = [replace(q, prior="lognormal") if q.name in SPRINGS else q
              for q in spec.model.parameters]
    model = spec.model.with_parameters(params)
    modes = tuple(m for m in ONE_STAGE_MODES if m in spec.mode_numbers)
    stage = Stage("all seven, lognormal springs", tuple(model.names), modes, "none",
                  solver=SolverOptions())
    return replace(spec, model=model, stages=(stage,), solver=SolverOptions())


def run_one_stage(spec: CaseSpec):
    """Run :func:`one_stage_spec` of ``spec``: ``(Stage, UpdateResult)``."""
    from ..workflows.staged import run_stages

    one = one_stage_spec(spec)
    (stage, result), = run_stages(one)
    return stage, result


def _z_truth(result, truth: dict) -> np.ndarray:
    """(t̂ − t_true)/σ_t per parameter, in the space its Gaussian is in (NaN without truth)."""
    prior = result.prior
    t_hat = prior.to_t(result.estimate)
    true = np.array([truth.get(n, np.nan) for n in result.names], dtype=float)
    return (t_hat - prior.to_t(true)) / np.sqrt(np.diag(result.covariance_t))


def one_stage_document(result, truth: dict | None) -> dict:
    """The ``one_stage`` entry of the demo's result.json."""
    doc = result.as_dict()
    keep = ("converged", "reason", "iterations", "method", "objective", "parameters",
            "goodness_of_fit", "prior_conflict", "prior_check", "basins", "fit_by_mode")
    out = {k: doc[k] for k in keep if k in doc}
    if truth:
        out["z_truth"] = {n: float(z) for n, z in zip(result.names, _z_truth(result, truth))}
    return out


def one_stage_section(result, staged: dict, truth: dict | None) -> tuple[str, str, list]:
    """The report section: the one-stage lognormal estimate beside the staged one and the truth.

    Parameters
    ----------
    result : UpdateResult
        Of :func:`run_one_stage`.
    staged : dict
        ``{name: value}``: the staged procedure's final estimate.
    truth : dict or None

    Returns
    -------
    (title, markdown, figures)
    """
    truth = truth or {}
    low, high = result.interval()
    z = _z_truth(result, truth) if truth else np.full(len(result.names), np.nan)
    rows = ["| parameter | prior | truth | staged (paper's procedure) | one stage | 95 % interval "
            "| z vs truth |", "|---|---|---|---|---|---|---|"]
    for j, name in enumerate(result.names):
        t = truth.get(name)
        rows.append(f"| {name} | {result.prior.kinds[j]} | "
                    f"{'' if t is None else f'{t:.4g}'} | {staged.get(name, float('nan')):.4g} | "
                    f"{result.estimate[j]:.4g} | [{low[j]:.4g}, {high[j]:.4g}] | "
                    f"{'' if not np.isfinite(z[j]) else f'{z[j]:+.2f}'} |")
    gof = result.goodness_of_fit
    lines = ["\n".join(rows), ""]
    if gof is not None:
        lines.append(f"χ² of the modal data {gof.chi2:.1f} on {gof.dof:.1f} degrees of "
                     f"freedom, p = {gof.p_value:.3g}; {result.reason}.")
    conflict = result.prior_conflict
    if conflict is not None and conflict.conflicts:
        lines.append("")
        lines.append(f"Named by the check: {conflict.warning()}.")
    lines += ["", "The intervals are Gaussian in ln p for the lognormal springs and mapped "
              "back (asymmetric in p); z is taken in that space.  K_uy is free here (the staged "
              "run holds it at 1), and the prior of K_θy is a median of 1 at COV 100 %, so the "
              "conflict check still names it: the data alone put it two orders of magnitude "
              "higher."]
    return ("One stage, all seven parameters, lognormal springs (the default estimator)",
            "\n".join(lines), [])
