"""What a Monte Carlo noise experiment returns: replicate outcomes and coverage summaries.

Per replicate the estimate and the standard deviations of each covariance form
(:data:`FORMS`); per parameter the empirical spread, the mean reported std and
the coverage of the 68 % and 95 % intervals with binomial standard errors
(:func:`summarize`), and the seeding rule of the replicates
(:func:`replicate_seeds`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

__all__ = ["FORMS", "LEVELS", "IntervalSummary", "MonteCarloResult", "ParameterSummary",
           "ReplicateOutcome", "replicate_seeds", "summarize"]

#: The covariance forms compared, in report order.
FORMS = ("laplace", "gauss_newton", "calibrated")
#: Nominal levels of the reported intervals.
LEVELS = (0.68, 0.95)


@dataclass(frozen=True)
class ReplicateOutcome:
    """One replicate: its estimate and the three covariance forms.

    Attributes
    ----------
    index : int
    estimate : ndarray, shape (n_p,)
    covariance : dict of str to ndarray, shape (n_p, n_p)
        One matrix per form of :data:`FORMS` (NaN-filled when unavailable).
    converged : bool
    reason : str
        The estimator's reason, or the error that stopped the replicate.
    iterations : int
    misfit : float
        Σ R̂ᵀR̂ at the estimate.
    """

    index: int
    estimate: np.ndarray
    covariance: dict
    converged: bool
    reason: str
    iterations: int = 0
    misfit: float = math.nan


@dataclass(frozen=True)
class IntervalSummary:
    """Calibration of one covariance form for one parameter.

    Attributes
    ----------
    n : int
        Converged runs where this form is available.
    mean_std : float
        Mean reported standard deviation.
    std_ratio : float
        Empirical std of the estimates divided by ``mean_std`` (1 if calibrated;
        above 1: the reported intervals are too narrow).
    coverage_68, coverage_95 : float
        Fraction of runs with |p̂ − p_true| ≤ z σ̂, z = 0.994, 1.960.
    coverage_68_se, coverage_95_se : float
        Binomial standard error of the coverage at the nominal level,
        sqrt(L (1 − L) / n): the Monte Carlo error bar of a calibrated form.
    ks_statistic, ks_pvalue : float
        Kolmogorov–Smirnov test of the z-scores against N(0, 1).
    z_mean, z_std : float
        Mean and std of the z-scores.
    """

    n: int
    mean_std: float
    std_ratio: float
    coverage_68: float
    coverage_95: float
    coverage_68_se: float
    coverage_95_se: float
    ks_statistic: float
    ks_pvalue: float
    z_mean: float
    z_std: float


@dataclass(frozen=True)
class ParameterSummary:
    """Monte Carlo statistics of one parameter.

    Attributes
    ----------
    name : str
    truth, mean_estimate, bias, empirical_std : float
    bias_se : float
        Standard error of the bias, empirical_std / sqrt(n).
    forms : dict of str to IntervalSummary
    """

    name: str
    truth: float
    mean_estimate: float
    bias: float
    bias_se: float
    empirical_std: float
    forms: dict


@dataclass
class MonteCarloResult:
    """The outcome of :func:`run_montecarlo`.

    Attributes
    ----------
    names : list of str
    truth : ndarray, shape (n_p,)
    replicates : int
    outcomes : list of ReplicateOutcome
        In replicate order.
    parameters : list of ParameterSummary
    nonconverged : int
    nonconverged_reasons : dict of str to int
        Reasons (numbers replaced by ``#``) and their counts.
    settings : dict
        Noise, seed, update and calibration options (JSON-ready).
    elapsed : float
        Wall-clock seconds.
    executor : str
    workers : int
    """

    names: list[str]
    truth: np.ndarray
    replicates: int
    outcomes: list[ReplicateOutcome]
    parameters: list[ParameterSummary]
    nonconverged: int
    nonconverged_reasons: dict
    settings: dict
    elapsed: float = math.nan
    executor: str = ""
    workers: int = 1
    extra: dict = field(default_factory=dict)

    @property
    def converged(self) -> np.ndarray:
        """Converged flag per replicate, shape ``(N,)``."""
        return np.array([o.converged for o in self.outcomes], dtype=bool)

    @property
    def estimates(self) -> np.ndarray:
        """Estimates, shape ``(N, n_p)``."""
        return np.array([o.estimate for o in self.outcomes])

    def std(self, form: str) -> np.ndarray:
        """Reported standard deviations of ``form``, shape ``(N, n_p)``."""
        return np.array([np.sqrt(np.diag(o.covariance[form])) for o in self.outcomes])

    def z_scores(self, form: str) -> np.ndarray:
        """(p̂ − p_true)/σ̂ of ``form`` over the converged runs, shape ``(n, n_p)``."""
        ok = self.converged
        return (self.estimates[ok] - self.truth) / self.std(form)[ok]

    def coverage_curve(self, form: str, levels: Sequence[float]) -> np.ndarray:
        """Coverage at each nominal level, shape ``(n_levels, n_p)`` (NaN runs excluded)."""
        z = np.abs(self.z_scores(form))
        valid = np.isfinite(z)
        n = valid.sum(axis=0)
        out = []
        for level in levels:
            crit = stats.norm.ppf(0.5 + 0.5 * float(level))
            hits = np.sum(valid & (np.where(valid, z, np.inf) <= crit), axis=0)
            out.append(np.where(n > 0, hits / np.maximum(n, 1), np.nan))
        return np.array(out).reshape(len(levels), len(self.names))

    def as_dict(self, curve_levels: Sequence[float] | None = None) -> dict:
        """JSON-ready summary (the ``coverage.json`` document)."""
        levels = list(curve_levels) if curve_levels is not None else [
            round(x, 2) for x in np.arange(0.05, 1.0, 0.05)] + [0.99]
        params = []
        for p in self.parameters:
            lap, cal, gn = p.forms["laplace"], p.forms["calibrated"], p.forms["gauss_newton"]
            params.append({
                "name": p.name, "truth": _fl(p.truth), "mean_estimate": _fl(p.mean_estimate),
                "bias": _fl(p.bias), "bias_se": _fl(p.bias_se),
                "empirical_std": _fl(p.empirical_std),
                "mean_laplace_std": _fl(lap.mean_std), "std_ratio": _fl(lap.std_ratio),
                "coverage_68": _fl(lap.coverage_68), "coverage_95": _fl(lap.coverage_95),
                "coverage_68_se": _fl(lap.coverage_68_se),
                "coverage_95_se": _fl(lap.coverage_95_se),
                "coverage_95_gauss_newton": _fl(gn.coverage_95),
                "coverage_68_calibrated": _fl(cal.coverage_68),
                "coverage_95_calibrated": _fl(cal.coverage_95),
                "forms": {name: {k: _fl(v) if isinstance(v, float) else v
                                 for k, v in vars(s).items()} for name, s in p.forms.items()},
            })
        curve = {form: [[_fl(x) for x in row] for row in self.coverage_curve(form, levels)]
                 for form in FORMS}
        return {
            "replicates": int(self.replicates),
            "converged": int(self.converged.sum()),
            "nonconverged": {"count": int(self.nonconverged),
                             "reasons": dict(self.nonconverged_reasons)},
            "parameters": params,
            "coverage_curve": {"levels": levels, **curve},
            "settings": self.settings,
            "elapsed_s": _fl(self.elapsed),
            "executor": self.executor,
            "workers": int(self.workers),
        }


def _fl(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


# -------------------------------------------------------------- statistics
def _form_summary(est: np.ndarray, std: np.ndarray, truth: float, emp_std: float
                  ) -> IntervalSummary:
    ok = np.isfinite(std) & (std > 0)
    n = int(ok.sum())
    if n == 0:
        nan = math.nan
        return IntervalSummary(0, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    z = (est[ok] - truth) / std[ok]
    cov = {lv: float(np.mean(np.abs(z) <= stats.norm.ppf(0.5 + 0.5 * lv))) for lv in LEVELS}
    se = {lv: math.sqrt(lv * (1 - lv) / n) for lv in LEVELS}
    if n >= 2:
        ks = stats.kstest(z, "norm")
        ks_stat, ks_p = float(ks.statistic), float(ks.pvalue)
    else:
        ks_stat = ks_p = math.nan
    mean_std = float(np.mean(std[ok]))
    return IntervalSummary(
        n=n, mean_std=mean_std, std_ratio=emp_std / mean_std,
        coverage_68=cov[0.68], coverage_95=cov[0.95], coverage_68_se=se[0.68],
        coverage_95_se=se[0.95], ks_statistic=ks_stat, ks_pvalue=ks_p,
        z_mean=float(np.mean(z)), z_std=float(np.std(z, ddof=1)) if n >= 2 else math.nan,
    )


def summarize(names: Sequence[str], truth: np.ndarray,
              outcomes: Sequence[ReplicateOutcome]) -> list[ParameterSummary]:
    """Per-parameter statistics of the converged outcomes.

    Parameters
    ----------
    names : sequence of str
    truth : ndarray, shape (n_p,)
    outcomes : sequence of ReplicateOutcome

    Returns
    -------
    list of ParameterSummary
    """
    ok = [o for o in outcomes if o.converged]
    n_p = len(names)
    est = np.array([o.estimate for o in ok]).reshape(len(ok), n_p)
    stds = {f: np.array([np.sqrt(np.diag(o.covariance[f])) for o in ok]).reshape(len(ok), n_p)
            for f in FORMS}
    out = []
    for j, name in enumerate(names):
        e = est[:, j]
        n = e.size
        emp = float(np.std(e, ddof=1)) if n >= 2 else math.nan
        mean = float(np.mean(e)) if n else math.nan
        out.append(ParameterSummary(
            name=name, truth=float(truth[j]), mean_estimate=mean, bias=mean - float(truth[j]),
            bias_se=emp / math.sqrt(n) if n >= 2 else math.nan, empirical_std=emp,
            forms={f: _form_summary(e, stds[f][:, j], float(truth[j]), emp) for f in FORMS},
        ))
    return out


def reason_key(reason: str) -> str:
    return re.sub(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?", "#", reason)


# ------------------------------------------------------------------ workers
def replicate_seeds(seed: int, replicates: int) -> list[np.random.SeedSequence]:
    """Independent seed sequences of the replicates: ``SeedSequence(seed).spawn(N)``."""
    return np.random.SeedSequence(int(seed)).spawn(int(replicates))
