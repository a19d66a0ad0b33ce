"""The judge of the discovery workflow: the modal-data χ², its evidence, candidate scores.

:mod:`bayesupdate.discovery.discover` decides with the modal-data objective of
:mod:`bayesupdate.estimate.eigensens` (A1 on λ, A2 isotropic on the unit shapes, the
modal scale factor profiled; the objective whose maximum the default
``constrained`` estimator shares), made robust to test modes the model
cannot produce:

    J(p) = Σ_i min(χ²_i(p), c_u,i) + (p − p₀)ᵀQ_p⁻¹(p − p₀),
    χ²_i = (λ_i(p) − λ_E,i)²/q_λ,i + ‖α_i φ_a,i(p) − φ̂_E,i‖²/σ_φ,i².

**Unmatched modes.**  The min is a two-component mixture, taken literally:
test mode i is either a noisy image of its MAC partner (the Gaussian of the
Appendix) or a mode the model has no counterpart for, with probability
ε = :data:`OUTLIER_PROBABILITY` and an uninformative density — its eigenvalue
uniform on [0, 2 max λ_E], its unit shape direction uniform on the sphere.
Equating the two densities gives the cost of an unmatched mode,

    c_u,i = 2 log(2 max λ_E) + 2 log(A_N/2) − 2 log ε − log(2π q_λ,i)
            − (N_m − 1) log(2π σ_φ,i²),

A_N = 2π^{N/2}/Γ(N/2) the area of the unit sphere in N_m dimensions (a shape
and its negative are one direction; the profiled scale removes one of the
N_m shape directions).  On the LADDER (96 sensors, E[MAC] = 0.999) c_u ≈ 800
against a noise-only χ²_i ≈ 97 ± 14: only a mode far outside the noise model
is unmatched.  Every model is judged on the same data — a mode no model
explains costs each of them c_u — so a candidate gains from such a mode only
by pairing it inside the noise, and candidates that leave it unmatched are
compared on the rest without the ties a huge mispaired residual produces.
The fit is the trimmed least squares of that mixture: residual rows of the
unmatched modes are zero, and the set is re-decided at every evaluation.

**Fit test.**  The data part T of J over the paired modes at its maximum is χ²
with ν = n_paired N_m − tr((DᵀD + Q_p⁻¹)⁻¹DᵀD) degrees of freedom to first
order (:func:`modal_state`, :class:`FitTest`); the test fails when p < α or
any test mode is unmatched.

**Evidence.**  Laplace (:func:`log_evidence`),

    log Z ≈ −½ J_min − ½ log det(DᵀD + Q_p⁻¹) + ½ log det Q_p⁻¹ + Σ_j log c_j
            + Σ_k [log π_k(θ̂_k) + ½ log 2π],

D = ∂r/∂p the Jacobian of the paired residuals, c_j the normalizer of a
Gaussian prior truncated to the parameter's physical range (log 2 for the
half-normal of an added quantity, ≈ log 2 for a loss on (0, 1] with its mean
at 1), and the last sum over parameters with a non-Gaussian prior density π_k
(a joint release's fixity, uniform on (0, 1]).

**Speed.**  Models up to :data:`DENSE_LIMIT` DOFs are solved densely: the
objective from the lowest modes (LAPACK, subset by index), the Jacobian from
one full eigen-solution and the exact modal expansion of the eigenvector
derivatives (Fox and Kapoor 1968; with every mode kept, it equals Nelson's
result), for the parameters and for thousands of candidates at once — the
candidates' ∂K φ are sparse, so their columns cost a sparse product each.
Larger models use :func:`bayesupdate.modal.solve_modes` and Nelson's method
(:func:`bayesupdate.modalfit.derivatives.nelson_derivatives`).

**Scores** (:func:`score_candidates`): a score test (the Schur-complement
Gauss–Newton gain of each candidate over the paired modes), a rigid-body
*lift* screen for unmatched test modes (the mode a candidate's stiffness
lifts out of the model's rigid-body subspace, its MAC with the unmatched test
mode and the value that puts it at the test frequency), then a fit of the
best ones (a 1-D search of the candidate's value, then Levenberg–Marquardt on
every parameter) and their log-evidence gain over the current model.  A
candidate whose estimate leaves its physical range — a stiffness loss above
nominal, a release that wants to be rigid — is disqualified: the data ask for
a different effect.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from ..estimate.optimizer import LoopSettings, Objective, inverse_or_nan, levenberg_marquardt
from ..estimate.results import ModalDiagnostics
from ..estimate.update import UpdateResult
from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import ModalError
from .modal_fit import (
    DENSE_LIMIT,
    OUTLIER_PROBABILITY,
    PAIRING_WINDOW,
    ModalData,
    ModalProblem,
    RobustFit,
    as_data,
)

__all__ = [
    "DENSE_LIMIT",
    "OUTLIER_PROBABILITY",
    "PAIRING_WINDOW",
    "FitTest",
    "ModalData",
    "ModalProblem",
    "ModalState",
    "RobustFit",
    "log_evidence",
    "modal_objective",
    "modal_state",
]


# ---------------------------------------------------------- the modal judge
@dataclass(frozen=True)
class FitTest:
    """The "is anything missing?" test: the modal χ² at its maximum, and its frequencies alone.

    Two statistics at the estimate, over the paired (inlier) test modes: the
    whole χ² T (eigenvalue and shape terms, n_in N_m of them) and the
    eigenvalue terms alone T_f (n_in).  One mode's frequency off by several
    σ_λ adds a few tens to T, within the spread (√(2ν) ≈ 40 for ν = 800) of
    hundreds of shape terms, but not to T_f; the frequencies are the most
    precise data of a test.  Something is missing when either rejects at
    level α/2 (Bonferroni: the level of the pair stays α), or when a test
    mode is an outlier.

    Attributes
    ----------
    statistic : float
        T, the data part of the objective over the paired test modes.
    dof : float
        ν = n_paired N_m − tr((DᵀD + Q_p⁻¹)⁻¹DᵀD).
    pvalue : float
        min(1, 2 min(p_T, p_f)): the pair's p-value (Bonferroni).
    alpha : float
        Level: something is missing when p < alpha or a test mode is an outlier.
    outliers : tuple of int
        0-based test modes outside the noise model (χ²_i ≥ c_u,i: no partner,
        or a partner too far for the noise model).
    chi2_pvalue : float
        p_T = P(χ²_ν ≥ T).
    frequency_statistic, frequency_dof, frequency_pvalue : float
        T_f = Σ r_λ,i² over the paired modes, ν_f = n_paired − (the eigenvalue
        rows' share of the hat matrix's trace), p_f = P(χ²_ν_f ≥ T_f).
    """

    statistic: float
    dof: float
    pvalue: float
    alpha: float
    outliers: tuple[int, ...] = ()
    chi2_pvalue: float = math.nan
    frequency_statistic: float = math.nan
    frequency_dof: float = math.nan
    frequency_pvalue: float = math.nan

    @property
    def passed(self) -> bool:
        """True when nothing is missing at level ``alpha``."""
        return self.pvalue >= self.alpha and not self.outliers


def fit_test(fit: RobustFit, H: np.ndarray, hat: float, n_meas: int, alpha: float) -> FitTest:
    """The :class:`FitTest` of a robust fit at its estimate.

    Parameters
    ----------
    fit : RobustFit
        At the estimate, with ``jac_in`` (rows of the inliers; others zero).
    H : ndarray, shape (n_p, n_p)
        DᵀD + Q_p⁻¹ over the inliers (the Laplace precision).
    hat : float
        tr(H⁻¹DᵀD), the parameters' share of the fit.
    n_meas : int
        N_m, the terms of one mode in T.
    alpha : float
    """
    n_in = int(np.count_nonzero(fit.inlier))
    dof = max(n_in * n_meas - hat, 1.0)
    p_t = float(stats.chi2.sf(fit.statistic, dof))
    rows = np.flatnonzero(fit.inlier) * (1 + fit.r_phi.shape[0])  # r_λ,i rows of jac_in
    t_f = float(np.sum(fit.r_lambda[fit.inlier] ** 2))
    try:
        d = fit.jac_in[rows]
        hat_f = float(np.trace(d @ np.linalg.solve(H, d.T))) if d.size else 0.0
    except np.linalg.LinAlgError:
        hat_f = 0.0
    dof_f = max(n_in - hat_f, 1.0)
    p_f = float(stats.chi2.sf(t_f, dof_f))
    return FitTest(fit.statistic, float(dof), min(1.0, 2.0 * min(p_t, p_f)), alpha,
                   tuple(fit.unmatched), p_t, t_f, float(dof_f), p_f)


@dataclass
class ModalState:
    """A model fitted to the modal data: estimate, fit, test and evidence.

    Attributes
    ----------
    model : ParametricModel
    result : UpdateResult
        ``method="eigensensitivity"`` (the modal objective, robust to unmatched
        modes), with ``diagnostics.fit`` the :class:`RobustFit` at the estimate.
    test : FitTest
    log_evidence : float
    extras : dict
        ``{parameter name: candidate}``: the added effects, whose priors enter
        the evidence (:func:`log_evidence`).
    data : ModalData
    """

    model: ParametricModel
    result: UpdateResult
    test: FitTest
    log_evidence: float
    extras: dict = field(default_factory=dict)
    data: ModalData | None = None

    @property
    def estimate(self) -> np.ndarray:
        """The parameters, shape (n_p,)."""
        return self.result.estimate

    @property
    def fit(self) -> RobustFit:
        """The :class:`RobustFit` at the estimate."""
        return self.result.diagnostics.fit


def _curvature(model: ParametricModel, fit: RobustFit) -> tuple[np.ndarray, np.ndarray]:
    """The Laplace curvature DᵀD over the modes with a partner, and the prior precision.

    Over the modes with a partner rather than the inliers only: a model whose
    modes are all outside the noise model (a large missing effect) keeps a
    finite evidence for parameters without a prior.
    """
    prec = model.prior.precision_p
    return fit.jac.T @ fit.jac, prec


def log_evidence(model: ParametricModel, result: UpdateResult,
                 extras: Mapping[str, object] | None = None) -> float:
    """Laplace log evidence of a modal fit (module docstring), up to a data constant.

    Parameters
    ----------
    model : ParametricModel
    result : UpdateResult
        With ``diagnostics.fit`` (a :class:`RobustFit` with its Jacobian).
    extras : dict, optional
        ``{name: candidate}`` (:class:`~bayesupdate.discovery.effects.Candidate`): for
        these parameters ``candidate.evidence_term(value)`` replaces the
        default truncation normalizer (a half-normal's log 2 for a positive
        parameter) — for a share prior it is the log prior density plus
        ½ log 2π — and ``candidate.evidence_precision(value)`` adds the
        prior's width to the curvature.  Other parameters without a prior get
        a flat, improper prior (equal in models that share them).

    Returns
    -------
    float
        −inf when the curvature is not positive definite.
    """
    extras = dict(extras or {})
    H, prec = _curvature(model, result.diagnostics.fit)
    std = model.prior.std_p
    width = np.array([float(extras[q.name].evidence_precision(float(v))) if q.name in extras
                      else 0.0 for q, v in zip(model.parameters, result.estimate)])
    try:
        L = np.linalg.cholesky(H + np.diag(prec + width))
    except np.linalg.LinAlgError:
        return -math.inf
    const = 0.0
    for q, s, pr, v in zip(model.parameters, std, prec, result.estimate):
        if pr > 0:
            const += 0.5 * math.log(pr)
        if q.name in extras:
            const += float(extras[q.name].evidence_term(float(v)))
        elif pr > 0 and q.positive:
            const += float(-stats.norm.logcdf(q.initial / s))
    return float(-0.5 * result.objective - np.sum(np.log(np.diag(L))) + const)


def modal_state(model: ParametricModel, test: TestModes | ModalData,
                start: np.ndarray | None = None, *, alpha: float = 0.01, max_iter: int = 20,
                n_extra_modes: int = 4, tol: float = 1e-6,
                extras: Mapping[str, object] | None = None) -> ModalState:
    """Fit the modal data from ``start`` and test the fit (module docstring).

    Parameters
    ----------
    model : ParametricModel
    test : TestModes or ModalData
        With ``sigma_omega`` > 0 and ``expected_mac`` < 1.
    start : ndarray, shape (n_p,), optional
        Starting point (default the prior mean), e.g. the residual estimate.
    alpha : float
    max_iter : int
    n_extra_modes : int
        Model modes beyond the test's, for the MAC pairing.
    tol : float
        Convergence threshold on the relative parameter step.
    extras : dict, optional
        The added effects by parameter name, for their priors (:func:`log_evidence`).

    Returns
    -------
    ModalState
    """
    data = as_data(test)
    problem = ModalProblem(model, data, n_extra_modes)
    prec, prior_std = model.prior.precision_p, model.prior.std_p
    p0 = model.initial
    positive = np.array([q.positive for q in model.parameters], dtype=bool)
    p = p0.copy() if start is None else model.check_p(start).copy()
    fit = problem.fit(p)
    problem.jacobian(fit)

    def trial_fit(pp, base):
        try:
            return problem.fit(pp)
        except (ModalError, np.linalg.LinAlgError):
            return None

    if model.n_params and max_iter > 0:
        opt = levenberg_marquardt(fit, Objective(trial_fit, problem.jacobian), LoopSettings(
            precision=prec, p0=p0, positive=positive, max_iter=max_iter, tol=tol))
        fit, p = opt.fit, opt.p
        converged, reason, it, history = opt.converged, opt.reason, opt.iterations, opt.history
    else:
        converged, reason, it, history = True, "no iteration", 0, []
    dp = p - p0
    guide = fit.misfit + float(dp @ (prec * dp))
    J = fit.evidence_misfit + float(dp @ (prec * dp))
    Hd = fit.jac_in.T @ fit.jac_in
    H = Hd + np.diag(prec)
    cov = inverse_or_nan(H) if model.n_params else np.zeros((0, 0))
    result = UpdateResult(
        names=model.names, initial=p0, estimate=p, prior_std=prior_std, covariance=cov,
        covariance_gn=cov.copy(), converged=converged, reason=reason, iterations=it,
        method="eigensensitivity", weighting="n/a", beta=None, history=history,
        objective=float(J), misfit=fit.evidence_misfit, residual_norms=fit.residual_norms,
        evaluation=None, covariance_note="Gauss-Newton (Laplace) covariance of the paired modes",
        diagnostics=ModalDiagnostics(fit=fit, pairing=fit.pairing.copy(), mac=fit.mac.copy(),
                                     outliers=fit.unmatched, guide_objective=float(guide),
                                     eigensolutions=problem.n_evaluations))
    try:
        hat = float(np.trace(np.linalg.solve(H, Hd))) if model.n_params else 0.0
    except np.linalg.LinAlgError:
        hat = float(model.n_params)
    t = fit_test(fit, H, hat, data.test.n_meas, alpha)
    extras = dict(extras or {})
    return ModalState(model, result, t, log_evidence(model, result, extras), extras, data)


def modal_objective(model: ParametricModel, test: TestModes | ModalData, p: np.ndarray,
                    n_extra_modes: int = 4) -> float:
    """The robust modal objective J at ``p`` (χ² with unmatched modes at c_u, + prior).

    Equal to the objective of :func:`bayesupdate.estimate.eigensens.update_eigensensitivity`
    when every test mode is paired inside the noise model; ``inf`` when the
    eigen-solution fails.
    """
    data = as_data(test)
    try:
        fit = ModalProblem(model, data, n_extra_modes).fit(p)
    except (ModalError, np.linalg.LinAlgError):
        return math.inf
    prec = model.prior.precision_p
    dp = np.asarray(p, dtype=float) - model.initial
    return fit.evidence_misfit + float(dp @ (prec * dp))
