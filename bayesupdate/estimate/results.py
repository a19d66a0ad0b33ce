"""What an estimator returns: the result, its iteration records and its fit test.

Shared by every estimator (:mod:`.update`, :mod:`.constrained`,
:mod:`.eigensens`) and by the optimizer, with the prior precision and the
freezing of parameters they all use.  The modal-data estimators and the
discovery judge report their pairing and counts in :class:`ModalDiagnostics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

from ..fem.parametric import ParametricModel
from ..fem.prior import Prior
from ..kernel.residual import KernelEvaluation
from ..measured.modes import TestModes

if TYPE_CHECKING:
    from .optimizer import OptimizerResult

__all__ = ["GoodnessOfFit", "IterationRecord", "ModalDiagnostics", "UpdateResult",
           "check_conflict", "goodness_of_fit", "laplace_precision",
           "modal_data_result", "mode_fit"]


@dataclass(frozen=True)
class GoodnessOfFit:
    """χ² test of the whitened modal-data misfit at an estimate.

    Attributes
    ----------
    chi2 : float
        Σ_i (r_λ,i² + ‖r_φ,i‖²) at the estimate.
    dof : float
        Degrees of freedom: data count less the effective number of parameters.
    p_value : float
        P(χ²_dof ≥ chi2): small values say the model cannot fit the data.
    """

    chi2: float
    dof: float
    p_value: float

    def as_dict(self) -> dict:
        """JSON-ready fields."""
        return {"chi2": self.chi2, "dof": self.dof, "p_value": self.p_value}


@dataclass(frozen=True)
class IterationRecord:
    """One iteration of the estimator.

    Attributes
    ----------
    iteration : int
    p : ndarray, shape (n_p,)
        Parameters after the iteration.
    objective : float
        J at ``p`` (Eq. 34).
    step : float
        Relative parameter step max_j |Δp_j| / max(|p_j|, scale_j).
    beta : float or None
        β used (``consistent``).
    damping : float or None
        Levenberg–Marquardt μ used (``gauss-newton``).
    note : str
        Curvature back-offs, positivity cuts, rejected steps.
    """

    iteration: int
    p: np.ndarray
    objective: float
    step: float
    beta: float | None = None
    damping: float | None = None
    note: str = ""


@dataclass(frozen=True, eq=False)
class ModalDiagnostics:
    """What a modal-data estimate reports beside the parameters: pairing, fit and counts.

    Written by :func:`~bayesupdate.estimate.eigensens.update_eigensensitivity`,
    :func:`~bayesupdate.estimate.constrained.update_constrained` and the
    discovery judge (:func:`~bayesupdate.discovery.evidence.modal_state`); a
    field an estimator does not report is ``None``.

    Attributes
    ----------
    fit : object or None
        The final fit (``ModalFit``, ``LatentFit`` or the discovery judge's
        ``RobustFit``), when kept (``keep_evaluation=True``; always for the judge).
    pairing : ndarray of int, shape (n_test,) or None
        0-based model mode paired with each test mode.
    mac : ndarray, shape (n_test,) or None
        MAC of each test mode with its partner at the estimate.
    model_frequencies_hz : ndarray, shape (n_test,) or None
        Frequencies (Hz) of the paired model modes at the estimate.
    pairing_history : list of ndarray or None
        The pairing at the start and after every accepted iteration.
    mode_switches : list of tuple or None
        ``(iteration, test label, old model mode, new model mode)``, 1-based
        modes: every change of pairing.
    weights : str or None
        The description of the modal weights (:func:`.eigensens.modal_weights`).
    start : str or None
        How the latent modes were started (``constrained``).
    outliers : list of int or None
        0-based test modes outside the noise model (the discovery judge).
    guide_objective : float or None
        The discovery judge's guide at the estimate: ``RobustFit.misfit`` (χ²_i
        over the modes with a partner, c_u,i for the others) plus the prior term.
    eigensolutions, factorizations, newton_steps : int or None
        Work counts of the estimator.
    clusters : list of list of str or None
        Labels of the test modes fitted together as one subspace (close or
        repeated modes: :mod:`bayesupdate.modalfit.clusters`).
    """

    fit: object | None = None
    pairing: np.ndarray | None = None
    mac: np.ndarray | None = None
    model_frequencies_hz: np.ndarray | None = None
    pairing_history: list | None = None
    mode_switches: list | None = None
    weights: str | None = None
    start: str | None = None
    outliers: list | None = None
    guide_objective: float | None = None
    eigensolutions: int | None = None
    factorizations: int | None = None
    newton_steps: int | None = None
    clusters: list | None = None


@dataclass
class UpdateResult:
    """The outcome of :func:`update`.

    Attributes
    ----------
    names : list of str
    initial, estimate : ndarray, shape (n_p,)
    prior_std : ndarray, shape (n_p,)
        Prior standard deviations (``inf`` where there is no prior).
    covariance : ndarray, shape (n_p, n_p)
        Eq. 36 posterior covariance (Newton/Laplace form, Ḡ at β = 1 plus
        Q_p⁻¹) at the estimate; NaN-filled if that curvature is not positive
        definite there (``covariance_note`` says so).
    covariance_gn : ndarray, shape (n_p, n_p)
        The Gauss–Newton form (JᵀJ + Q_p⁻¹)⁻¹.
    converged : bool
    reason : str
    iterations : int
    method, weighting : str
    beta : float or None
    history : list of IterationRecord
    objective, misfit : float
        J and Σ R̂ᵀR̂ at the estimate.
    residual_norms : ndarray, shape (n_modes,)
        ‖R̂_i‖ per test mode at the estimate.
    evaluation : KernelEvaluation
        The kernel at the estimate (expanded shapes, residuals, Jacobians).
    correlation_initial, correlation : list of CorrelationRow or None
        Test–model comparison at the initial parameters and at the estimate
        (Tables 4 and 6), when ``update(..., correlate=True)``.
    goodness_of_fit : GoodnessOfFit or None
        The χ² test of the misfit at the estimate.
    diagnostics : ModalDiagnostics or None
        Pairing, fit and counts of a modal-data estimate (None for the residual
        estimators).
    prior : Prior or None
        The prior the estimate was made under (its kinds and spaces).
    covariance_t : ndarray, shape (n_p, n_p), or None
        The Laplace covariance in t (ln p where the prior is lognormal; equal to
        ``covariance`` where it is normal); ``covariance`` is its delta-method map.
    data_information : ndarray, shape (n_p, n_p), or None
        H_d = J_tᵀJ_t, the data part of the Laplace precision in t (the prior-data
        conflict check, :mod:`bayesupdate.estimate.conflict`).
    prior_conflict : PriorConflict or None
        The prior-data conflict check at the estimate.
    basins : list of dict or None
        Every distinct optimum the global search found (:mod:`bayesupdate.estimate.search`).
    mode_fit : list of dict or None
        The posterior predictive check per test mode (:func:`mode_fit`).
    """

    names: list[str]
    initial: np.ndarray
    estimate: np.ndarray
    prior_std: np.ndarray
    covariance: np.ndarray
    covariance_gn: np.ndarray
    converged: bool
    reason: str
    iterations: int
    method: str
    weighting: str
    beta: float | None
    history: list[IterationRecord]
    objective: float
    misfit: float
    residual_norms: np.ndarray
    evaluation: KernelEvaluation | None = None
    covariance_note: str = ""
    correlation_initial: list | None = None
    correlation: list | None = None
    goodness_of_fit: GoodnessOfFit | None = None
    diagnostics: ModalDiagnostics | None = None
    prior: Prior | None = None
    covariance_t: np.ndarray | None = None
    data_information: np.ndarray | None = None
    prior_conflict: object | None = None
    basins: list | None = None
    mode_fit: list | None = None

    @property
    def std(self) -> np.ndarray:
        """Posterior standard deviations from Eq. 36, shape ``(n_p,)``."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def std_gn(self) -> np.ndarray:
        """Posterior standard deviations, Gauss–Newton form."""
        return np.sqrt(np.diag(self.covariance_gn))

    @property
    def cov_pct_initial(self) -> np.ndarray:
        """Prior coefficient of variation, % (Table 5, 'Initial')."""
        return 100.0 * self.prior_std / np.abs(self.initial)

    @property
    def cov_pct_updated(self) -> np.ndarray:
        """Posterior coefficient of variation 100 σ/p, % (Table 5, 'Updated')."""
        return 100.0 * self.std / np.abs(self.estimate)

    def interval(self, z: float = 1.959963984540054) -> tuple[np.ndarray, np.ndarray]:
        """The central Laplace interval of each parameter (95 % by default), in p.

        Gaussian in t (ln p where the prior is lognormal) and mapped back exactly, so
        asymmetric in p there; p̂ ± z σ elsewhere.

        Returns
        -------
        low, high : ndarray, shape (n_p,)
        """
        if self.prior is None or self.covariance_t is None or not self.prior.any_log:
            return self.estimate - z * self.std, self.estimate + z * self.std
        return self.prior.interval(self.estimate, np.sqrt(np.diag(self.covariance_t)), z)

    def as_dict(self) -> dict:
        """JSON-ready summary (the ``result.json`` fields)."""

        def fl(x):
            x = float(x)
            return x if np.isfinite(x) else None

        low, high = self.interval()
        return {
            "converged": bool(self.converged),
            "reason": self.reason,
            "iterations": int(self.iterations),
            "method": self.method,
            "weighting": self.weighting,
            "beta": self.beta,
            "objective": fl(self.objective),
            "parameters": [
                {
                    "name": n,
                    "initial": fl(self.initial[j]),
                    "estimate": fl(self.estimate[j]),
                    "std": fl(self.std[j]),
                    "std_gauss_newton": fl(self.std_gn[j]),
                    "cov_pct_initial": fl(self.cov_pct_initial[j]),
                    "cov_pct_updated": fl(self.cov_pct_updated[j]),
                    "prior": self.prior.kinds[j] if self.prior is not None else "normal",
                    "gaussian_in": self.prior.space(j) if self.prior is not None else "p",
                    "interval_95": [fl(v) for v in (low[j], high[j])],
                }
                for j, n in enumerate(self.names)
            ],
            "posterior_covariance": [[fl(v) for v in row] for row in self.covariance],
            "posterior_covariance_gauss_newton": [[fl(v) for v in row]
                                                  for row in self.covariance_gn],
            "covariance_note": self.covariance_note,
            **({"goodness_of_fit": self.goodness_of_fit.as_dict()}
               if self.goodness_of_fit is not None else {}),
            **({"prior_conflict": self.prior_conflict.rows(),
                "prior_check": self.prior_conflict.as_dict()}
               if self.prior_conflict is not None else {}),
            **({"basins": self.basins} if self.basins is not None else {}),
            **({"close_modes": self.diagnostics.clusters}
               if self.diagnostics is not None and self.diagnostics.clusters else {}),
            **({"fit_by_mode": self.mode_fit} if self.mode_fit is not None else {}),
            "residual_norms": [fl(v) for v in self.residual_norms],
            **({"correlation_initial": _rows(self.correlation_initial)}
               if self.correlation_initial is not None else {}),
            **({"correlation": _rows(self.correlation)} if self.correlation is not None else {}),
            "history": [
                {"iteration": h.iteration, "p": [fl(v) for v in h.p], "objective": fl(h.objective),
                 "step": fl(h.step), "beta": h.beta, "damping": h.damping, "note": h.note}
                for h in self.history
            ],
        }


def _rows(rows) -> list[dict]:
    from ..modal.tables import rows_as_dicts

    return rows_as_dicts(rows)


def goodness_of_fit(misfit: float, n_data: int, jac: np.ndarray, precision: np.ndarray,
                    ) -> GoodnessOfFit:
    """χ² test of the whitened data misfit at an estimate.

    Under the data model (Eqs. A1, A2) the misfit Σ_i (r_λ,i² + ‖r_φ,i‖²) at the
    maximum a posteriori is χ² with n_data − n_eff degrees of freedom, where
    n_data = n_test · n_meas (one eigenvalue and n_meas − 1 shape components
    per mode: the modal scale factor is profiled) and n_eff = tr(JᵀJ (JᵀJ +
    Q_p⁻¹)⁻¹) the effective number of parameters the data determine.

    Parameters
    ----------
    misfit : float
    n_data : int
    jac : ndarray, shape (n_r, n_p)
        Whitened Jacobian at the estimate.
    precision : ndarray, shape (n_p,)
        Diagonal prior precision.

    Returns
    -------
    GoodnessOfFit
    """
    JtJ = jac.T @ jac
    try:
        n_eff = float(np.trace(np.linalg.solve(JtJ + np.diag(precision), JtJ)))
    except np.linalg.LinAlgError:
        n_eff = float(jac.shape[1])
    dof = max(float(n_data) - n_eff, 1.0)
    return GoodnessOfFit(chi2=float(misfit), dof=dof, p_value=float(stats.chi2.sf(misfit, dof)))


def modal_data_result(model: ParametricModel, test: TestModes, opt: OptimizerResult, fit, *,
                      method: str, covariance: np.ndarray, note: str,
                      diagnostics: ModalDiagnostics) -> UpdateResult:
    """The :class:`UpdateResult` of a modal-data estimator (constrained, eigensensitivity).

    Their common form: the one covariance in both fields, no weighting W, no β
    and no kernel evaluation; J recomputed at ``fit`` (Eq. 34 form: misfit
    plus prior term); the χ² test unless the data are perfect.

    Parameters
    ----------
    model : ParametricModel
        The model estimated (its ``fixed`` parameters removed): p₀ and Q_p.
    test : TestModes
    opt : OptimizerResult
        The run that ended at ``fit`` (convergence, reason, iterations, history).
    fit : object
        The fit at the estimate: ``p``, ``misfit``, ``jac``, ``residual_norms``.
    method : str
    covariance : ndarray, shape (n_p, n_p)
        The Laplace covariance (NaN-filled where the curvature is not positive definite).
    note : str
        What ``covariance`` is; what makes it uncalibrated or NaN is added.
    diagnostics : ModalDiagnostics

    Returns
    -------
    UpdateResult
    """
    prior = model.prior
    prior_std = model.prior.std_p
    if test.perfect:
        note += "; perfect data: the weights are relative, not variances, so it is not calibrated"
    if not np.all(np.isfinite(covariance)):
        note += "; the curvature is not positive definite at the estimate"
    p0 = model.initial
    jac_t = fit.jac * prior.dp_dt(fit.p)
    return UpdateResult(
        names=model.names, initial=p0, estimate=fit.p.copy(), prior_std=prior_std,
        covariance=prior.covariance_in_p(fit.p, covariance),
        covariance_gn=prior.covariance_in_p(fit.p, covariance), converged=opt.converged,
        reason=opt.reason, iterations=opt.iterations, method=method, weighting="n/a",
        beta=None, history=opt.history, objective=fit.misfit + prior.penalty(fit.p),
        misfit=fit.misfit, residual_norms=fit.residual_norms, evaluation=None,
        covariance_note=note, diagnostics=diagnostics,
        goodness_of_fit=None if test.perfect else goodness_of_fit(
            fit.misfit, test.n_data - fit.n_profiled, jac_t, prior.precision),
        prior=prior, covariance_t=covariance.copy(),
        data_information=jac_t.T @ jac_t,
        prior_conflict=None if test.perfect else check_conflict(prior, fit.p, jac_t.T @ jac_t),
        mode_fit=None if test.perfect else mode_fit(test, fit.r_lambda, fit.r_phi,
                                                    fit.profiled_by_mode),
    )


#: A mode whose own χ² has a Bonferroni-corrected p-value below this is named as misfit.
MODE_REJECT_P = 0.01


def mode_fit(test: TestModes, r_lambda: np.ndarray, r_phi: np.ndarray,
             profiled: np.ndarray | None = None) -> list[dict]:
    """The posterior predictive check of each test mode: its χ², degrees of freedom, p-value.

    Under the data model (Eqs. A1, A2) mode i's whitened misfit
    χ²_i = r_λ,i² + ‖r_φ,i‖² is χ² on 1 + (n_meas − 1) degrees of freedom (the modal
    scale factor profiled; 1 for frequency-only data), less its share of the
    parameters, which is ignored here (so the test is slightly conservative for a
    mode that pins a parameter alone).  ``worst`` marks the modes whose p-value,
    times the number of modes (Bonferroni), is below :data:`MODE_REJECT_P`.

    Parameters
    ----------
    test : TestModes
    r_lambda : ndarray, shape (n_test,)
    r_phi : ndarray, shape (n_meas, n_test)
    profiled : ndarray of int, shape (n_test,), optional
        Degrees of freedom each mode's shape fit takes beyond its scale factor (a
        member of a cluster of k latent modes: k − 1; :mod:`.clusters`).

    Returns
    -------
    list of dict
        ``mode`` (label), ``chi2``, ``dof``, ``p_value``, ``chi2_frequency``, ``chi2_shape``,
        ``worst`` (bool), in test order.
    """
    n = test.n_modes
    dofs = np.full(n, 1 if test.frequency_only else test.n_meas)
    if profiled is not None and not test.frequency_only:
        dofs = dofs - np.asarray(profiled, dtype=int)
    c_f = np.asarray(r_lambda, dtype=float) ** 2
    c_s = np.zeros(n) if test.frequency_only else np.sum(np.asarray(r_phi) ** 2, axis=0)
    out = []
    for i in range(n):
        chi2 = float(c_f[i] + c_s[i])
        dof = int(dofs[i])
        p = float(stats.chi2.sf(chi2, dof))
        out.append({"mode": test.labels[i], "chi2": chi2, "dof": dof, "p_value": p,
                    "chi2_frequency": float(c_f[i]), "chi2_shape": float(c_s[i]),
                    "worst": bool(min(1.0, n * p) < MODE_REJECT_P)})
    return out


def check_conflict(prior: Prior, p: np.ndarray, data_information: np.ndarray):
    """The prior-data conflict check at ``p`` (:func:`.conflict.prior_conflict`) in t."""
    from .conflict import prior_conflict

    return prior_conflict(prior.names, [prior.space(j) for j in range(len(prior.names))],
                          prior.to_t(p), prior.center, prior.precision, data_information)


def laplace_precision(prior, fit) -> np.ndarray:
    """The Gauss–Newton (Laplace) posterior precision in t, J_tᵀJ_t + Q_t⁻¹, shape (n_p, n_p).

    J_t = ∂r/∂t = ``fit.jac`` · ∂p/∂t (p where lognormal: :mod:`bayesupdate.fem.prior`).
    """
    jt = fit.jac * prior.dp_dt(fit.p)
    return jt.T @ jt + np.diag(prior.precision)
