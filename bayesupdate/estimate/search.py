"""Global search: start again where a converged estimate fails its χ² test (docs/DESIGN.md §4e).

A converged step whose goodness of fit is rejected (χ² p < :data:`REJECT_P`) is a
local optimum or a wrong model, and only starting again tells them apart.  The
search draws a scrambled Sobol design of starts over the prior's central 95 % (in
ln p where the prior is lognormal: :meth:`bayesupdate.fem.prior.Prior.starts`),
runs each for a few iterations (the screen), runs the best few to convergence, and
ranks every optimum by posterior (J, Eq. 34); the runs finished are the best screened
ones that lie apart from each other (:func:`_distinct`).  Distinct optima (more than
:data:`SAME_BASIN_SIGMA` posterior σ apart in t) are kept as *basins*, with their
J, χ², p-value, Laplace evidence weight and parameters, so that a posterior with
several modes is reported as such.  If the best basin still fails χ², no start fits
and the model itself is wrong: that is discovery's cue, and the result says so.

The Laplace evidence of a basin b is log Z_b ≈ −J_b/2 − ½ log det H_b (H_b the
Laplace precision in t; the constant is common to all basins), and its weight is
Z_b / Σ Z.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..fem.parametric import ParametricModel
from .results import UpdateResult

__all__ = ["REJECT_P", "SAME_BASIN_SIGMA", "basin_rows", "global_search", "needs_search"]

#: A converged estimate with χ² p below this is searched again.
REJECT_P = 1e-3
#: Two optima closer than this many posterior σ (in t, the larger of the two σ) are one basin.
SAME_BASIN_SIGMA = 3.0
#: Starts screened, iterations per screen and screened starts run to convergence.
N_STARTS = 16
SCREEN_ITER = 4
N_FINISH = 3


def needs_search(result: UpdateResult, test=None) -> bool:
    """Whether to search again from other starts (``search="auto"``).

    When the iteration stopped without converging ("stopped: ...": no damped step
    decreases J although the gradient is not small, where the objective is not smooth,
    or a singular curvature), when the estimate's χ² test is rejected, and when the
    data are frequencies only
    (:attr:`~bayesupdate.measured.modes.TestModes.frequency_only`) and more than one
    parameter is estimated: n frequencies fix n parameters up to several exact
    solutions as a rule (a 2-storey shear building has two), so that one optimum says
    nothing of the others.
    """
    if not result.converged and result.reason.startswith("stopped"):
        return True
    gof = result.goodness_of_fit
    if gof is not None and gof.p_value < REJECT_P:
        return True
    return bool(test is not None and test.frequency_only and len(result.names) > 1)


def _t_sigma(res: UpdateResult) -> np.ndarray:
    cov = res.covariance_t if res.covariance_t is not None else res.covariance
    sd = np.sqrt(np.abs(np.diag(cov)))
    return np.where(np.isfinite(sd) & (sd > 0), sd, np.inf)


def _same_basin(a: UpdateResult, b: UpdateResult, prior) -> bool:
    """Whether two optima lie within :data:`SAME_BASIN_SIGMA` posterior σ of each other in t."""
    sd = np.maximum(_t_sigma(a), _t_sigma(b))
    gap = np.abs(prior.to_t(a.estimate) - prior.to_t(b.estimate)) / sd
    return float(np.max(np.where(np.isfinite(gap), gap, 0.0))) < SAME_BASIN_SIGMA


def _log_evidence(res: UpdateResult) -> float:
    cov = res.covariance_t if res.covariance_t is not None else res.covariance
    sign, logdet = np.linalg.slogdet(cov) if np.all(np.isfinite(cov)) else (0.0, 0.0)
    if sign <= 0:
        return -0.5 * res.objective
    return -0.5 * res.objective + 0.5 * logdet


def basin_rows(results: list[tuple[str, UpdateResult]], prior) -> list[dict]:
    """The distinct optima among ``results`` (``(origin, result)``), best J first, JSON-ready.

    Parameters
    ----------
    results : list of (str, UpdateResult)
        Where each run started and its result.
    prior : Prior
        For the distance in t.

    Returns
    -------
    list of dict
        ``objective``, ``chi2``, ``dof``, ``p_value``, ``log_evidence``, ``weight``,
        ``converged``, ``reason``, ``found_from`` (origins), ``parameters``,
        ``covariance`` (the Laplace covariance in p, delta method where lognormal).
    """
    ordered = sorted(results, key=lambda item: item[1].objective)
    basins: list[tuple[list[str], UpdateResult]] = []
    for origin, res in ordered:
        if not np.isfinite(res.objective):
            continue
        for origins, best in basins:
            if _same_basin(best, res, prior):
                origins.append(origin)
                break
        else:
            basins.append(([origin], res))
    log_z = np.array([_log_evidence(res) for _, res in basins])
    w = np.exp(log_z - log_z.max()) if log_z.size else log_z
    w = w / w.sum() if w.size else w
    rows = []
    for (origins, res), lz, wb in zip(basins, log_z, w):
        gof = res.goodness_of_fit
        rows.append({
            "objective": float(res.objective),
            "chi2": None if gof is None else float(gof.chi2),
            "dof": None if gof is None else float(gof.dof),
            "p_value": None if gof is None else float(gof.p_value),
            "log_evidence": float(lz), "weight": float(wb),
            "converged": bool(res.converged), "reason": res.reason,
            "found_from": origins,
            "parameters": {n: float(v) for n, v in zip(res.names, res.estimate)},
            "covariance": [[float(v) for v in row] for row in res.covariance],
        })
    return rows


def _distinct(screened: list[tuple[int, UpdateResult]], prior, n: int
              ) -> list[tuple[int, UpdateResult]]:
    """Up to ``n`` screened runs, best J first, each apart from those already picked.

    Apart: more than :data:`SAME_BASIN_SIGMA` posterior σ (in t) from every pick, so that
    the runs finished to convergence explore different basins rather than the best one
    three times; the best remaining fill the places that are left.
    """
    picked: list[tuple[int, UpdateResult]] = []
    for k, res in screened:
        if len(picked) == n:
            break
        if not any(_same_basin(other, res, prior) for _, other in picked):
            picked.append((k, res))
    rest = [item for item in screened if all(item[0] != k for k, _ in picked)]
    return picked + rest[:n - len(picked)]


def global_search(model: ParametricModel, first: UpdateResult,
                  run: Callable[[np.ndarray, int], UpdateResult], *,
                  n_starts: int = N_STARTS, screen_iter: int = SCREEN_ITER,
                  n_finish: int = N_FINISH, seed: int = 0,
                  catch: tuple[type[BaseException], ...] = (Exception,)) -> UpdateResult:
    """The best optimum from ``first`` and a Sobol design of starts (module docstring).

    Parameters
    ----------
    model : ParametricModel
        The model estimated (its prior gives the starts).
    first : UpdateResult
        The estimate from the ordinary start.
    run : callable ``(start, max_iter) -> UpdateResult``
        One estimator run from ``start`` (in p) with at most ``max_iter`` iterations.
    n_starts, screen_iter, n_finish : int
        Starts screened, screen iterations, best screened starts run to convergence.
    seed : int
        Of the scrambled Sobol design (the search is reproducible).
    catch : tuple of exception types
        A start whose run raises one of these is skipped (e.g. latent modes that
        cannot be started far from p₀).

    Returns
    -------
    UpdateResult
        The best optimum by posterior, with ``basins`` (:func:`basin_rows`) and a
        reason that says what the search found.
    """
    prior = model.prior
    positive = np.array([q.positive for q in model.parameters], dtype=bool)
    starts = prior.starts(n_starts, seed=seed, positive=positive)
    screened: list[tuple[int, UpdateResult]] = []
    for k, s in enumerate(starts):
        try:
            screened.append((k, run(s, screen_iter)))
        except catch:
            continue
    screened.sort(key=lambda item: item[1].objective)
    finished: list[tuple[str, UpdateResult]] = [("the initial values", first)]
    for k, res in _distinct(screened, prior, n_finish):
        try:
            finished.append((f"Sobol start {k + 1}", run(res.estimate, 0)))
        except catch:
            continue
    rows = basin_rows(finished, prior)
    best_origin, best = min(finished, key=lambda item: item[1].objective)
    gof = best.goodness_of_fit
    fits = gof is None or gof.p_value >= REJECT_P
    tried = f"{len(screened)} of {n_starts} Sobol starts screened, {len(finished) - 1} finished"
    if best is first:
        found = (f"global search ({tried}): no start found a better optimum "
                 f"({len(rows)} basin(s))")
    else:
        found = (f"global search ({tried}): the best of {len(rows)} basin(s) came from "
                 f"{best_origin}, J {best.objective:.6g} against {first.objective:.6g} from "
                 "the initial values")
    if not fits:
        found += ("; no start fits the data (chi-square p < 0.001): the model itself may be "
                  "wrong there (see bayesupdate discover)")
    return replace(best, reason=f"{best.reason}; {found}", basins=rows)
