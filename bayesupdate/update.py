"""The Bayesian SB-EBE estimator (Table 1) and its Gauss–Newton variant.

Objective (Eq. 34, as twice a negative log posterior up to a constant):

    J(p) = Σ_i R̂_iᵀ R̂_i + (p − p₀)ᵀ Q_p⁻¹ (p − p₀).

The prior penalizes the total change from the prior mean p₀.  Table 1 starts
each pass with Ḡ = Q_p⁻¹ and g = 0, which reads as a penalty on the step alone;
here the MAP form is used (g includes Q_p⁻¹(p − p₀)), so that the fixed point
is the maximum of the posterior whose Laplace covariance Eq. 36 reports.

Methods (see :meth:`bayesupdate.residual.KernelEvaluation.hessian`):

``basic``
    G = Σ B̂ᵀB̂ (Eqs. 17–19, β = 0): the staggered SB-EBE update.
``consistent``
    Ḡ = Σ (B̂ᵀB̂ − β cᵀd) (Eqs. 28, 35), β = 0.95 by default as in the paper.
    A Ḡ that is not positive definite is detected; β is halved until it is,
    and each back-off is recorded in the history.
``gauss-newton``
    The exact variable-projection Jacobian, JᵀJ (positive semidefinite), with
    Levenberg–Marquardt damping and an acceptance test on J (the default).
    Where the exact Newton curvature Ḡ(β = 1) is positive definite it is used
    instead (``hybrid=True``): on noisy data the residual does not vanish at
    the solution and plain Gauss–Newton converges only linearly.

Positive parameters are kept positive by shortening a step that would cross
zero.  Convergence is declared when the relative parameter step is below
``tol``; a run that stops otherwise says why in ``UpdateResult.reason``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from .fem.parametric import ParametricModel
from .optimizer import inverse_or_nan as _inverse_or_nan
from .optimizer import is_pd as _is_pd
from .optimizer import keep_positive as _keep_positive
from .optimizer import tiny_gradient as _tiny_gradient
from .residual import KernelEvaluation, ResidualProblem
from .testdata.modes import TestModes

__all__ = ["METHODS", "RESIDUAL_METHODS", "GoodnessOfFit", "IterationRecord", "UpdateResult",
           "update", "prior_precision", "fix_parameters", "goodness_of_fit"]

#: The paper's estimators on the dynamic residual (Table 1 and its Gauss–Newton variant).
RESIDUAL_METHODS = ("basic", "consistent", "gauss-newton")
#: Every estimator :func:`update` runs; ``constrained`` (DESIGN §4c) is the default.
METHODS = ("constrained", *RESIDUAL_METHODS, "eigensensitivity")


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
    extra: dict = field(default_factory=dict)
    goodness_of_fit: GoodnessOfFit | None = None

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

    def as_dict(self) -> dict:
        """JSON-ready summary (the ``result.json`` fields)."""

        def fl(x):
            x = float(x)
            return x if np.isfinite(x) else None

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
                }
                for j, n in enumerate(self.names)
            ],
            "posterior_covariance": [[fl(v) for v in row] for row in self.covariance],
            "posterior_covariance_gauss_newton": [[fl(v) for v in row]
                                                  for row in self.covariance_gn],
            "covariance_note": self.covariance_note,
            **({"goodness_of_fit": self.goodness_of_fit.as_dict()}
               if self.goodness_of_fit is not None else {}),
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
    from .tables import rows_as_dicts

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


def prior_precision(model: ParametricModel) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal prior precision Q_p⁻¹ and prior std from the parameters' prior COVs.

    Returns
    -------
    precision : ndarray, shape (n_p,)
        1/σ_j² (0 where a parameter has no prior).
    std : ndarray, shape (n_p,)
        σ_j = COV_j |p₀_j| (``inf`` where there is no prior).
    """
    std = np.array([q.prior_std if q.prior_std is not None else np.inf
                    for q in model.parameters], dtype=float)
    if np.any(std <= 0):
        bad = [q.name for q, s in zip(model.parameters, std) if s <= 0]
        raise ValueError(f"prior COV must be positive (parameters {bad}); omit it for no prior")
    with np.errstate(divide="ignore"):
        precision = np.where(np.isfinite(std), 1.0 / std**2, 0.0)
    return precision, std


def update(
    model: ParametricModel,
    test: TestModes,
    *,
    method: str = "constrained",
    beta: float = 0.95,
    weighting: str = "flexibility",
    max_iter: int = 200,
    tol: float = 1e-8,
    fixed: Sequence[str] | dict | None = None,
    start: np.ndarray | None = None,
    problem: ResidualProblem | None = None,
    backend: str = "auto",
    keep_evaluation: bool = True,
    q_freeze: float = 1e-3,
    hybrid: bool = True,
    correlate: bool = False,
    callback=None,
    fit_test: bool = True,
) -> UpdateResult:
    """Update the parameters of ``model`` to the test modes ``test``.

    Parameters
    ----------
    model : ParametricModel
        Parameters' ``initial`` values are the prior mean p₀ and the starting
        point; their ``prior_cov`` gives Q_p (diagonal, Appendix).
    test : TestModes
        Frequencies, shapes at the measured DOFs and the noise model (A1/A2).
    method : {"constrained", "basic", "consistent", "gauss-newton", "eigensensitivity"}
        ``constrained`` (the default): latent test modes with the dynamic
        residual held as a constraint (:mod:`bayesupdate.constrained`, DESIGN
        §4c), consistent when few DOFs are measured.  ``basic``,
        ``consistent`` and ``gauss-newton`` minimize the paper's dynamic
        residual (module docstring); ``eigensensitivity`` is the classical
        peer (:mod:`bayesupdate.eigensens`).  ``beta``, ``weighting``,
        ``problem``, ``backend``, ``q_freeze`` and ``hybrid`` apply to the
        residual methods only.
    beta : float
        β of Eq. 35 for ``consistent``.
    weighting : str
        W of Eq. 32 (:data:`bayesupdate.weighting.WEIGHTINGS`).
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    fixed : sequence of str or dict, optional
        Parameters held at their initial values (or at the given values).
    start : ndarray, optional
        Starting point (default p₀).
    problem : ResidualProblem, optional
        A prepared kernel (reused across calls, e.g. in Monte Carlo runs).
    backend : {"auto", "dense", "sparse"}
    keep_evaluation : bool
        Keep the final kernel evaluation in the result.
    q_freeze : float
        Once a relative step is below this, the residual variances Q_i are
        held at their current values (recomputing them at every pass can make
        the iteration cycle between two points); the estimate is then the
        minimum of J for those Q_i, and Eq. 36 is evaluated with them.
    correlate : bool
        Also solve the model's modes at the initial parameters and at the
        estimate and pair them with the test modes (Tables 4 and 6).
    callback : callable, optional
        Called with every :class:`IterationRecord`.
    fit_test : bool
        Also test the goodness of fit of the modal data at the estimate
        (:func:`bayesupdate.constrained.modal_fit_test`; residual methods:
        the latent modes are solved once there).  Skipped for perfect data.

    Returns
    -------
    UpdateResult
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if method in ("constrained", "eigensensitivity"):
        return _modal_update(model, test, method, max_iter=max_iter, tol=tol, fixed=fixed,
                             start=start, keep_evaluation=keep_evaluation,
                             correlate=correlate, callback=callback)
    if fixed:
        model = fix_parameters(model, fixed, start)
        problem = None
    if problem is None:
        problem = ResidualProblem(model, test, weighting=weighting, backend=backend)
    prec, prior_std = prior_precision(model)
    p0 = model.initial
    positive = np.array([q.positive for q in model.parameters])
    scale = np.maximum(np.abs(p0), 1e-12)

    def objective(ev: KernelEvaluation) -> float:
        dp = ev.p - p0
        return ev.misfit + float(dp @ (prec * dp))

    p = p0.copy() if start is None else model.check_p(start).copy()
    # Q_i (Eq. 34) depends on p; recomputing it at every pass (Sec. IV) can make the
    # iteration cycle.  Once the relative step falls below q_freeze it is held fixed.
    q_frozen: list[np.ndarray] | None = None

    def evaluate(pp, jacobian=True, q=None):
        return problem.evaluate(pp, jacobian=jacobian, q_fixed=q if q is not None else q_frozen)

    ev = evaluate(p)
    J = objective(ev)
    history: list[IterationRecord] = []
    mu = 1e-4 if method == "gauss-newton" else None
    mu_used = mu
    converged = False
    reason = f"reached the iteration limit ({max_iter}) before the step fell below tol"
    it = 0
    for it in range(1, max_iter + 1):
        g = ev.gradient + prec * (p - p0)
        note = ""
        beta_used = None
        if method == "basic":
            H = ev.hessian("basic") + np.diag(prec)
        elif method == "consistent":
            beta_used = float(beta)
            H = ev.hessian("consistent", beta_used) + np.diag(prec)
            while not _is_pd(H) and beta_used > 1e-3:
                beta_used *= 0.5
                H = ev.hessian("consistent", beta_used) + np.diag(prec)
                note = f"curvature not positive definite: beta backed off to {beta_used:.4g}"
            if not _is_pd(H):
                beta_used = 0.0
                H = ev.hessian("basic") + np.diag(prec)
                note = "curvature not positive definite: fell back to beta = 0"
        else:
            H = ev.hessian("gauss-newton") + np.diag(prec)
            if hybrid:
                # the exact (Newton) curvature, when positive definite, converges
                # quadratically on noisy data where Gauss-Newton is only linear
                H_newton = ev.hessian("consistent", 1.0) + np.diag(prec)
                if _is_pd(H_newton):
                    H = H_newton
                    note = "Newton curvature"

        if method == "gauss-newton":
            # Levenberg-Marquardt on J with Q_i held at the current point (the paper
            # recomputes Q_i once per pass, Sec. IV): accept a step when the actual
            # decrease is a fair fraction of the one the quadratic model predicts.
            q_now = None if problem.test.perfect else [m.q for m in ev.modes]
            accepted = False
            dH = np.maximum(np.diag(H), 1e-300)
            mu_used = mu
            for _ in range(30):
                try:
                    dp = -np.linalg.solve(H + mu * np.diag(dH), g)
                except np.linalg.LinAlgError:
                    mu = max(mu * 10, 1e-8)
                    continue
                dp, cut = _keep_positive(p, dp, positive)
                trial = evaluate(p + dp, jacobian=False, q=q_now)
                J_trial = objective(trial)
                predicted = -2.0 * float(g @ dp + 0.5 * dp @ (H @ dp))
                actual = J - J_trial
                if np.isfinite(J_trial) and predicted > 0 and actual >= 1e-4 * predicted:
                    accepted, mu_used = True, mu
                    if cut:
                        note = (note + "; " if note else "") + "step shortened to stay positive"
                    mu = max(mu / 10.0, 1e-12)
                    break
                mu = max(mu * 10.0, 1e-8)
            if not accepted:
                history.append(IterationRecord(it, p.copy(), J, 0.0, None, mu,
                                               "no damped step decreases J"))
                if _tiny_gradient(g, H):
                    converged = True
                    reason = "converged: the gradient vanishes (no step decreases J)"
                else:
                    reason = ("stopped: no damped step decreases J although the gradient is not "
                              "small (the objective may be non-smooth here)")
                break
            trial = evaluate(p + dp)  # the Jacobian and Q_i at the accepted point
            J_trial = objective(trial)
        else:
            try:
                dp = -np.linalg.solve(H, g)
            except np.linalg.LinAlgError:
                reason = "stopped: the curvature matrix is singular"
                break
            dp, cut = _keep_positive(p, dp, positive)
            if cut:
                note = (note + "; " if note else "") + "step shortened to stay positive"
            trial = evaluate(p + dp)
            J_trial = objective(trial)
            if not np.isfinite(J_trial):
                reason = "stopped: the objective is not finite after the step"
                break
        step = float(np.max(np.abs(dp) / np.maximum(np.abs(p), scale)))
        p, ev, J = p + dp, trial, J_trial
        rec = IterationRecord(it, p.copy(), J, step, beta_used,
                              mu if method == "gauss-newton" else None, note)
        history.append(rec)
        if callback is not None:
            callback(rec)
        if not np.all(np.isfinite(p)):
            reason = "stopped: parameters became non-finite"
            break
        if q_frozen is None and not problem.test.perfect and step < q_freeze:
            q_frozen = [m.q for m in ev.modes]
            ev = evaluate(p)
            J = objective(ev)
            rec = IterationRecord(it, p.copy(), J, step, beta_used, rec.damping,
                                  (note + "; " if note else "") + "Q_i frozen from here on")
            history[-1] = rec
        if step < tol and (method != "gauss-newton" or mu_used < 1.0 or _tiny_gradient(g, H)):
            # a tiny step taken under heavy damping is a stall, not convergence
            converged, reason = True, f"converged: relative step {step:.2e} < tol {tol:.1e}"
            break

    H_newton = ev.hessian("consistent", 1.0) + np.diag(prec)
    H_gn = ev.hessian("gauss-newton") + np.diag(prec)
    cov = _inverse_or_nan(H_newton)
    note = "" if np.all(np.isfinite(cov)) else (
        "the Newton curvature (beta = 1) is not positive definite at the estimate; "
        "use the Gauss-Newton covariance")
    before = after = None
    if correlate:
        from .tables import correlate as correlate_modes

        before = correlate_modes(model, p0, test)
        after = correlate_modes(model, p, test)
    gof = None
    if fit_test and not test.perfect:
        from .constrained import modal_fit_test

        gof = modal_fit_test(model, test, p)
    return UpdateResult(goodness_of_fit=gof,
        correlation_initial=before, correlation=after,
        names=model.names, initial=p0, estimate=p, prior_std=prior_std, covariance=cov,
        covariance_gn=_inverse_or_nan(H_gn), converged=converged, reason=reason,
        iterations=it, method=method, weighting=problem.weighting,
        beta=float(beta) if method == "consistent" else None, history=history,
        objective=J, misfit=ev.misfit,
        residual_norms=np.array([np.linalg.norm(m.r) for m in ev.modes]),
        evaluation=ev if keep_evaluation else None, covariance_note=note,
    )


def fix_parameters(model: ParametricModel, fixed, start=None) -> ParametricModel:
    """The model with the ``fixed`` parameters frozen (at their initial or given values).

    Parameters
    ----------
    model : ParametricModel
    fixed : sequence of str or dict
        Names (held at their initial values) or ``{name: value}``.
    start : ndarray, optional
        Must be None: a start vector would be ambiguous with parameters removed.
    """
    values = fixed if isinstance(fixed, dict) else {
        n: model.initial[model.names.index(n)] for n in fixed if n in model.names}
    unknown = [n for n in (fixed if not isinstance(fixed, dict) else fixed.keys())
               if n not in model.names]
    if unknown:
        raise ValueError(f"cannot fix unknown parameters {unknown}")
    if start is not None:
        raise ValueError("give start for the free parameters only, without fixed")
    return model.fixed(values)


def _modal_update(model, test, method, *, max_iter, tol, fixed, start, keep_evaluation,
                  correlate, callback) -> UpdateResult:
    """The modal-data estimators behind :func:`update` (imported here: they import this module)."""
    if method == "constrained":
        from .constrained import update_constrained as run
    else:
        from .eigensens import update_eigensensitivity as run
    result = run(model, test, max_iter=max_iter, tol=tol, fixed=fixed, start=start,
                 keep_evaluation=keep_evaluation, callback=callback)
    if correlate:
        from .tables import correlate as correlate_modes

        fitted = fix_parameters(model, fixed, start) if fixed else model
        result.correlation_initial = correlate_modes(fitted, fitted.initial, test)
        result.correlation = correlate_modes(fitted, result.estimate, test)
    return result
