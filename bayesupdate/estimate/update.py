"""The Bayesian SB-EBE estimator (Table 1) and its Gauss–Newton variant.

Objective (Eq. 34, as twice a negative log posterior up to a constant):

    J(p) = Σ_i R̂_iᵀ R̂_i + (p − p₀)ᵀ Q_p⁻¹ (p − p₀).

The prior penalizes the total change from the prior mean p₀.  Table 1 starts
each pass with Ḡ = Q_p⁻¹ and g = 0, which reads as a penalty on the step alone;
here the MAP form is used (g includes Q_p⁻¹(p − p₀)), so that the fixed point
is the maximum of the posterior whose Laplace covariance Eq. 36 reports.

Methods (see :meth:`bayesupdate.kernel.residual.KernelEvaluation.hessian`):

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

import numpy as np

from ..fem.parametric import ParametricModel
from ..kernel.residual import KernelEvaluation, ResidualProblem
from ..testdata.modes import TestModes
from .optimizer import inverse_or_nan as _inverse_or_nan
from .optimizer import is_pd as _is_pd
from .optimizer import keep_positive as _keep_positive
from .optimizer import tiny_gradient as _tiny_gradient
from .results import (
    GoodnessOfFit,
    IterationRecord,
    UpdateResult,
    fix_parameters,
    goodness_of_fit,
    prior_precision,
)

__all__ = ["METHODS", "RESIDUAL_METHODS", "GoodnessOfFit", "IterationRecord", "UpdateResult",
           "update", "prior_precision", "fix_parameters", "goodness_of_fit"]

#: The paper's estimators on the dynamic residual (Table 1 and its Gauss–Newton variant).
RESIDUAL_METHODS = ("basic", "consistent", "gauss-newton")
#: Every estimator :func:`update` runs; ``constrained`` (DESIGN §4c) is the default.
METHODS = ("constrained", *RESIDUAL_METHODS, "eigensensitivity")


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
        residual held as a constraint (:mod:`bayesupdate.estimate.constrained`, DESIGN
        §4c), consistent when few DOFs are measured.  ``basic``,
        ``consistent`` and ``gauss-newton`` minimize the paper's dynamic
        residual (module docstring); ``eigensensitivity`` is the classical
        peer (:mod:`bayesupdate.estimate.eigensens`).  ``beta``, ``weighting``,
        ``problem``, ``backend``, ``q_freeze`` and ``hybrid`` apply to the
        residual methods only.
    beta : float
        β of Eq. 35 for ``consistent``.
    weighting : str
        W of Eq. 32 (:data:`bayesupdate.kernel.weighting.WEIGHTINGS`).
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    fixed : sequence of str or dict, optional
        Parameters held at their initial values (or at the given values).
    start : ndarray, optional
        Starting point (default p₀).
    problem : ResidualProblem, optional
        A prepared kernel (reused across calls, e.g. in Monte Carlo runs), on
        the model's free parameters: with ``fixed``, built on
        ``fix_parameters(model, fixed)`` and passed with ``fixed=None``.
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
        (:func:`bayesupdate.estimate.constrained.modal_fit_test`; residual methods:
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
        if problem is not None:
            raise ValueError("problem= is built on all the model's parameters and fixed= "
                             "removes some: pass a problem built on fix_parameters(model, "
                             "fixed), or no problem")
        model = fix_parameters(model, fixed, start)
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
        from ..modal.tables import correlate as correlate_modes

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


def _modal_update(model, test, method, *, max_iter, tol, fixed, start, keep_evaluation,
                  correlate, callback) -> UpdateResult:
    """The modal-data estimators behind :func:`update` (imported lazily: they are heavier)."""
    if method == "constrained":
        from .constrained import update_constrained as run
    else:
        from .eigensens import update_eigensensitivity as run
    result = run(model, test, max_iter=max_iter, tol=tol, fixed=fixed, start=start,
                 keep_evaluation=keep_evaluation, callback=callback)
    if correlate:
        from ..modal.tables import correlate as correlate_modes

        fitted = fix_parameters(model, fixed, start) if fixed else model
        result.correlation_initial = correlate_modes(fitted, fitted.initial, test)
        result.correlation = correlate_modes(fitted, result.estimate, test)
    return result
