"""Laplace approximation (Eq. 36) against MCMC samples of the same posterior.

Per parameter: the Laplace mean and std (p̂_j, √Q̂_p,jj), the MCMC mean, std and
2.5/97.5 % quantiles, the std ratio σ_MCMC/σ_Laplace, the Monte Carlo standard
errors se_mean = σ/√ESS and se_std ≈ σ/√(2 ESS) (ESS: bulk effective sample
size), and the mean shift in Monte Carlo standard errors.

Between the two distributions, with N_M = N(μ_M, Σ_M) the Gaussian that matches
the MCMC sample's mean and covariance and N_L = N(μ_L, Σ_L) the Laplace one
(k parameters):

* Kullback–Leibler divergence of N_L from N_M (the information lost when the
  Laplace Gaussian stands in for the moment-matched MCMC one), in nats,

      KL(N_M ‖ N_L) = ½ [tr(Σ_L⁻¹Σ_M) + (μ_L − μ_M)ᵀΣ_L⁻¹(μ_L − μ_M) − k
                         + ln det Σ_L − ln det Σ_M];

  the reverse direction KL(N_L ‖ N_M) is reported as ``kl_reverse``.  Both are
  invariant to the scale of the parameters.  Being Gaussian, they see only the
  first two moments: skewness or heavy tails show in the quantiles instead.
* 2-Wasserstein distance between the two Gaussians, in the units of p,

      W₂² = ‖μ_M − μ_L‖² + tr(Σ_M + Σ_L − 2 (Σ_L^½ Σ_M Σ_L^½)^½).

The per-parameter ``kl`` and ``w2`` are the same formulas on the 1-D marginals.
Plain array functions; the MCMC result may be any object with ``samples()``,
``names``, ``rhat``, ``ess``, ``tau`` and ``converged`` (a
:class:`~bayesupdate.sampling.sample.SampleResult`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "ParameterComparison",
    "Comparison",
    "gaussian_kl",
    "gaussian_w2",
    "compare_laplace_mcmc",
    "compare",
    "format_comparison_table",
    "format_with_error",
]


@dataclass(frozen=True)
class ParameterComparison:
    """Laplace versus MCMC for one parameter (module docstring for the definitions).

    Attributes
    ----------
    name : str
    laplace_mean, laplace_std : float
    mcmc_mean, mcmc_std, mcmc_q025, mcmc_q975 : float
    rhat, ess : float
        Split R̂ and bulk ESS of the chain (NaN when not given).
    se_mean, se_std : float
        Monte Carlo standard errors of the MCMC mean and std (NaN without ESS).
    std_ratio : float
        mcmc_std / laplace_std.
    mean_shift : float
        (mcmc_mean − laplace_mean) / laplace_std, in Laplace standard deviations.
    kl, w2 : float
        1-D Gaussian KL(N_M ‖ N_L) (nats) and W₂ (units of p) of the marginals.
    """

    name: str
    laplace_mean: float
    laplace_std: float
    mcmc_mean: float
    mcmc_std: float
    mcmc_q025: float
    mcmc_q975: float
    rhat: float
    ess: float
    se_mean: float
    se_std: float
    std_ratio: float
    mean_shift: float
    kl: float
    w2: float


@dataclass(frozen=True)
class Comparison:
    """Laplace versus MCMC for all parameters.

    Attributes
    ----------
    parameters : list of ParameterComparison
    tau : ndarray, shape (n_p,)
        Integrated autocorrelation times (NaN when not given).
    converged : bool or None
    kl, kl_reverse : float
        KL(N_M ‖ N_L) and KL(N_L ‖ N_M) of the joint Gaussians, nats.
    w2 : float
        W₂ between the joint Gaussians, units of p.
    n_samples : int
    """

    parameters: list[ParameterComparison]
    tau: np.ndarray
    converged: bool | None
    kl: float
    kl_reverse: float
    w2: float
    n_samples: int

    def as_dict(self) -> dict:
        """JSON-ready dict (non-finite numbers become None).

        Keys ``parameters`` (one dict per parameter with the fields of
        :class:`ParameterComparison`), ``tau``, ``converged``, ``kl``,
        ``kl_reverse``, ``w2``, ``n_samples``.
        """

        def fl(x):
            x = float(x)
            return x if np.isfinite(x) else None

        params = []
        for pc in self.parameters:
            d = asdict(pc)
            params.append({k: (v if k == "name" else fl(v)) for k, v in d.items()})
        return {
            "parameters": params,
            "tau": [fl(t) for t in self.tau],
            "converged": None if self.converged is None else bool(self.converged),
            "kl": fl(self.kl),
            "kl_reverse": fl(self.kl_reverse),
            "w2": fl(self.w2),
            "n_samples": int(self.n_samples),
        }


def _sqrtm_psd(A: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def gaussian_kl(mean0, cov0, mean1, cov1) -> float:
    """KL(N(mean0, cov0) ‖ N(mean1, cov1)), nats (module docstring).

    Parameters
    ----------
    mean0, mean1 : ndarray, shape (k,)
    cov0, cov1 : ndarray, shape (k, k)
        Positive definite covariances.

    Returns
    -------
    float
    """
    m0, m1 = np.atleast_1d(np.asarray(mean0, float)), np.atleast_1d(np.asarray(mean1, float))
    S0, S1 = np.atleast_2d(np.asarray(cov0, float)), np.atleast_2d(np.asarray(cov1, float))
    k = m0.size
    L1 = np.linalg.cholesky(S1)
    L0 = np.linalg.cholesky(S0)
    A = np.linalg.solve(L1, L0)
    d = np.linalg.solve(L1, m1 - m0)
    logdet = 2.0 * (np.sum(np.log(np.diag(L1))) - np.sum(np.log(np.diag(L0))))
    return float(0.5 * (np.sum(A**2) + d @ d - k + logdet))


def gaussian_w2(mean0, cov0, mean1, cov1) -> float:
    """2-Wasserstein distance between N(mean0, cov0) and N(mean1, cov1), units of the means.

    Parameters
    ----------
    mean0, mean1 : ndarray, shape (k,)
    cov0, cov1 : ndarray, shape (k, k)
        Positive semi-definite covariances.

    Returns
    -------
    float
    """
    m0, m1 = np.atleast_1d(np.asarray(mean0, float)), np.atleast_1d(np.asarray(mean1, float))
    S0, S1 = np.atleast_2d(np.asarray(cov0, float)), np.atleast_2d(np.asarray(cov1, float))
    r1 = _sqrtm_psd(S1)
    cross = _sqrtm_psd(r1 @ S0 @ r1)
    w2 = float(np.sum((m0 - m1) ** 2) + np.trace(S0) + np.trace(S1) - 2.0 * np.trace(cross))
    return float(np.sqrt(max(w2, 0.0)))


def compare_laplace_mcmc(
    samples: np.ndarray,
    laplace_mean: np.ndarray,
    laplace_cov: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    rhat: np.ndarray | None = None,
    ess: np.ndarray | None = None,
    tau: np.ndarray | None = None,
    converged: bool | None = None,
) -> Comparison:
    """Compare MCMC samples with the Laplace approximation N(p̂, Q̂_p) (Eq. 36).

    Parameters
    ----------
    samples : ndarray, shape (n, n_p)
        Posterior samples after the burn-in.
    laplace_mean : ndarray, shape (n_p,)
    laplace_cov : ndarray, shape (n_p, n_p)
    names : sequence of str, optional
    rhat, ess, tau : ndarray, shape (n_p,), optional
        Chain diagnostics (ESS also gives the Monte Carlo standard errors).
    converged : bool, optional

    Returns
    -------
    Comparison
    """
    X = np.asarray(samples, dtype=float)
    if X.ndim != 2 or X.shape[0] < 2:
        raise ValueError(f"samples must have shape (n >= 2, n_p), got {X.shape}")
    n, n_p = X.shape
    mu_L = np.asarray(laplace_mean, dtype=float)
    S_L = np.asarray(laplace_cov, dtype=float)
    if mu_L.shape != (n_p,) or S_L.shape != (n_p, n_p):
        raise ValueError(f"laplace_mean must be ({n_p},) and laplace_cov ({n_p}, {n_p})")
    names = list(names) if names is not None else [f"p{j}" for j in range(n_p)]
    nan = np.full(n_p, np.nan)
    rhat = nan if rhat is None else np.asarray(rhat, dtype=float)
    ess = nan if ess is None else np.asarray(ess, dtype=float)
    tau = nan if tau is None else np.asarray(tau, dtype=float)
    mu_M = X.mean(axis=0)
    S_M = np.atleast_2d(np.cov(X, rowvar=False))
    sd_M = np.sqrt(np.diag(S_M))
    sd_L = np.sqrt(np.diag(S_L))
    q025, q975 = np.quantile(X, [0.025, 0.975], axis=0)
    params = []
    for j in range(n_p):
        params.append(ParameterComparison(
            name=names[j], laplace_mean=float(mu_L[j]), laplace_std=float(sd_L[j]),
            mcmc_mean=float(mu_M[j]), mcmc_std=float(sd_M[j]), mcmc_q025=float(q025[j]),
            mcmc_q975=float(q975[j]), rhat=float(rhat[j]), ess=float(ess[j]),
            se_mean=float(sd_M[j] / np.sqrt(ess[j])), se_std=float(sd_M[j] / np.sqrt(2 * ess[j])),
            std_ratio=float(sd_M[j] / sd_L[j]), mean_shift=float((mu_M[j] - mu_L[j]) / sd_L[j]),
            kl=gaussian_kl(mu_M[j], S_M[j, j], mu_L[j], S_L[j, j]),
            w2=gaussian_w2(mu_M[j], S_M[j, j], mu_L[j], S_L[j, j]),
        ))
    return Comparison(
        parameters=params, tau=tau, converged=converged,
        kl=gaussian_kl(mu_M, S_M, mu_L, S_L), kl_reverse=gaussian_kl(mu_L, S_L, mu_M, S_M),
        w2=gaussian_w2(mu_M, S_M, mu_L, S_L), n_samples=int(n),
    )


def compare(result, laplace_mean: np.ndarray, laplace_cov: np.ndarray) -> Comparison:
    """:func:`compare_laplace_mcmc` on a :class:`~bayesupdate.sampling.sample.SampleResult`."""
    return compare_laplace_mcmc(result.samples(), laplace_mean, laplace_cov,
                                names=result.names, rhat=result.rhat, ess=result.ess,
                                tau=result.tau, converged=result.converged)


def format_with_error(x: float, err: float) -> str:
    """``x ± err`` with ``x`` rounded to the error's second significant digit.

    Parameters
    ----------
    x : float
        A Monte Carlo estimate (a mean, a std, a ratio).
    err : float
        Its Monte Carlo standard error (e.g. ``se_mean``, ``se_std``).

    Returns
    -------
    str
        ``"x ± err"``, or ``x`` to 5 significant digits alone when ``err`` is
        not a positive finite number.
    """
    if not (np.isfinite(err) and err > 0):
        return f"{x:.5g}"
    digits = max(0, 1 - int(np.floor(np.log10(err))))
    return f"{x:.{digits}f} ± {err:.2g}"


def format_comparison_table(comparison: Comparison, title: str = "") -> str:
    """Render a :class:`Comparison` as a fixed-width text table.

    Parameters
    ----------
    comparison : Comparison
    title : str, optional
        A first line.

    Returns
    -------
    str
        One row per parameter: Laplace mean and std, MCMC mean ± se, std ± se,
        the 95 % interval, the std ratio, R̂ and ESS; then the joint KL, W₂, τ
        and the convergence flag; newline-ended.
    """
    header = (f"{'parameter':<14} {'Laplace mean':>13} {'Laplace std':>12} {'MCMC mean':>13} "
              f"{'+-se':>9} {'MCMC std':>11} {'+-se':>9} {'q2.5%':>11} {'q97.5%':>11} "
              f"{'ratio':>6} {'R-hat':>6} {'ESS':>7}")
    lines = [title] if title else []
    lines += [header, "-" * len(header)]
    for pc in comparison.parameters:
        lines.append(
            f"{pc.name:<14.14} {pc.laplace_mean:>13.6g} {pc.laplace_std:>12.4g} "
            f"{pc.mcmc_mean:>13.6g} {pc.se_mean:>9.2g} {pc.mcmc_std:>11.4g} {pc.se_std:>9.2g} "
            f"{pc.mcmc_q025:>11.6g} {pc.mcmc_q975:>11.6g} {pc.std_ratio:>6.3f} "
            f"{pc.rhat:>6.3f} {pc.ess:>7.0f}")
    tau = " ".join(f"{t:.1f}" for t in comparison.tau)
    conv = {None: "unknown", True: "yes", False: "no"}[comparison.converged]
    lines.append(f"KL(MCMC || Laplace) = {comparison.kl:.4g} nats, "
                 f"KL(Laplace || MCMC) = {comparison.kl_reverse:.4g} nats, "
                 f"W2 = {comparison.w2:.4g}")
    lines.append(f"tau = [{tau}] steps, n = {comparison.n_samples}, converged: {conv}")
    return "\n".join(lines) + "\n"
