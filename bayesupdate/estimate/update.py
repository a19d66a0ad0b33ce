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
    Levenberg–Marquardt damping and the sufficient-decrease test on J of
    :func:`bayesupdate.estimate.optimizer.levenberg_marquardt`, the loop every
    estimator shares (``basic`` and ``consistent`` take its undamped steps).
    Where the exact Newton curvature Ḡ(β = 1) is positive definite it is used
    instead (``hybrid=True``): on noisy data the residual does not vanish at
    the solution and plain Gauss–Newton converges only linearly.

Positive parameters are kept positive by shortening a step that would cross
zero.  Convergence is declared when the relative parameter step is below
``tol``; a run that stops otherwise says why in ``UpdateResult.reason``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..kernel.residual import KernelEvaluation, ResidualProblem
from ..measured.modes import TestModes
from .optimizer import Curvature, LoopSettings, Objective, OptimizerResult, levenberg_marquardt
from .optimizer import inverse_or_nan as _inverse_or_nan
from .optimizer import is_pd as _is_pd
from .options import SEARCH_MODES, UpdateOptions
from .registry import ESTIMATORS, Estimator, estimator, names
from .results import (
    GoodnessOfFit,
    IterationRecord,
    UpdateResult,
    check_conflict,
    goodness_of_fit,
)
from .setup import FitSetup, fix_parameters, prepare

__all__ = ["METHODS", "RESIDUAL_METHODS", "SEARCH_MODES", "GoodnessOfFit", "IterationRecord",
           "UpdateOptions", "UpdateResult", "fit_residual", "fix_parameters", "goodness_of_fit",
           "update"]

#: The paper's estimators on the dynamic residual (Table 1 and its Gauss–Newton variant).
RESIDUAL_METHODS = tuple(n for n, e in ESTIMATORS.items() if not e.modal)
#: Every estimator :func:`update` runs (:data:`~bayesupdate.estimate.registry.ESTIMATORS`);
#: ``constrained`` (docs/DESIGN.md §4c) is the default.
METHODS = names()


def update(
    model: ParametricModel,
    test: TestModes,
    options: UpdateOptions | None = None,
    *,
    fixed: Sequence[str] | dict | None = None,
    start: np.ndarray | None = None,
    problem: ResidualProblem | None = None,
    callback: Callable[[IterationRecord], None] | None = None,
    **changes: Any,
) -> UpdateResult:
    """Update the parameters of ``model`` to the test modes ``test``.

    Parameters
    ----------
    model : ParametricModel
        Parameters' ``initial`` values are the prior mean p₀ and the starting
        point; their ``prior_cov`` gives Q_p (diagonal, Appendix).
    test : TestModes
        Frequencies, shapes at the measured DOFs and the noise model (A1/A2).
    options : UpdateOptions, optional
        The estimator and its settings (default :class:`UpdateOptions`()).
    fixed : sequence of str or dict, optional
        Parameters held at their initial values (or at the given values).
    start : ndarray, optional
        Starting point (default p₀).
    problem : ResidualProblem, optional
        A prepared kernel (reused across calls, e.g. in Monte Carlo runs), on
        the model's free parameters (residual methods; not with ``fixed``:
        build it on ``fix_parameters(model, fixed)``).
    callback : callable, optional
        Called with every :class:`IterationRecord`.
    **changes
        Fields of :class:`UpdateOptions` to change (``method="gauss-newton"``,
        ``weighting="identity"``, ...).

    Returns
    -------
    UpdateResult
    """
    opts = (options or UpdateOptions()).with_changes(changes)
    if fixed and problem is not None:
        raise ValueError("problem= is built on all the model's parameters and fixed= "
                         "removes some: pass a problem built on fix_parameters(model, "
                         "fixed), or no problem")
    setup = prepare(model, test, fixed, start, callback)
    entry = estimator(opts.method)
    result = entry.fit(setup, opts, problem if not entry.modal else None)
    if entry.modal:
        result = _searched(entry, setup, opts, result)
    if opts.correlate:
        from ..modal.tables import correlate as correlate_modes

        result.correlation_initial = correlate_modes(setup.model, setup.model.initial, test)
        result.correlation = correlate_modes(setup.model, result.estimate, test)
    return result


def _searched(entry: Estimator, setup: FitSetup, opts: UpdateOptions,
              result: UpdateResult) -> UpdateResult:
    """``result``, or the best of a global search when it is asked for or needed."""
    from .search import global_search, needs_search

    if not (opts.search == "always" or (opts.search == "auto"
                                        and needs_search(result, setup.test))):
        return result
    from ..modal.eigen import ModalError
    from ..modalfit.data import ModalDataError

    def again(s, n_iter):
        return entry.fit(replace(setup, start=s, callback=None),
                         replace(opts, max_iter=n_iter or opts.max_iter))

    return global_search(setup.model, result, again,
                         catch=(ModalDataError, ModalError, ModelError, RuntimeError,
                                np.linalg.LinAlgError))


def fit_residual(setup: FitSetup, opts: UpdateOptions, problem: ResidualProblem | None = None
                 ) -> UpdateResult:
    """The paper's estimators on the dynamic residual (module docstring; the registry's fit).

    Parameters
    ----------
    setup : FitSetup
    opts : UpdateOptions
        ``method`` one of :data:`RESIDUAL_METHODS`, and its fields.
    problem : ResidualProblem, optional
        A prepared kernel on ``setup.model``.

    Returns
    -------
    UpdateResult
    """
    model, test = setup.model, setup.test
    if problem is None:
        problem = ResidualProblem(model, test, weighting=opts.weighting, backend=opts.backend)
    objective, settings = _residual_loop(setup, opts, problem)
    opt = levenberg_marquardt(problem.evaluate(setup.start, q_fixed=None), objective,
                              settings)
    return _residual_result(setup, opts, problem, opt)


def _residual_loop(setup: FitSetup, opts: UpdateOptions, problem: ResidualProblem
                   ) -> tuple[Objective, LoopSettings]:
    """The loop of a residual estimator: its curvature, trial fits and the Q_i freeze."""
    prior, method = setup.prior, opts.method
    prec_t, t0 = prior.precision, prior.center
    perfect = problem.test.perfect
    # Q_i (Eq. 34) depends on p; recomputing it at every pass (Sec. IV) can make the
    # iteration cycle.  Once the relative step falls below q_freeze it is held fixed.
    q_frozen: list[np.ndarray] | None = None

    def evaluate(pp, jacobian=True, q=None):
        return problem.evaluate(pp, jacobian=jacobian, q_fixed=q if q is not None else q_frozen)

    def curvature(ev: KernelEvaluation) -> Curvature:
        # in p with the prior's terms seen in p (prec_t / D² and its gradient), then to t:
        # g_t = D g, H_t = D H D (the Gauss-Newton form; D = 1 for a normal prior)
        D = prior.dp_dt(ev.p)
        g = ev.gradient + prec_t * (prior.to_t(ev.p) - t0) / D
        return _to_t(_curvature_in_p(ev, g, prec_t / D**2, opts), D)

    damped = method == "gauss-newton"
    if damped:
        # Levenberg-Marquardt on J with Q_i held at the current point (the paper
        # recomputes Q_i once per pass, Sec. IV) for the trial steps
        def trial_fit(pp, base):
            return evaluate(pp, jacobian=False, q=None if perfect else [m.q for m in base.modes])

        def complete(ev):  # the Jacobian and Q_i at the accepted point
            return evaluate(ev.p)
    else:
        def trial_fit(pp, base):
            return evaluate(pp)

        def complete(ev):
            return None

    def freeze(step: float, ev: KernelEvaluation):
        nonlocal q_frozen
        if q_frozen is not None or perfect or step >= opts.q_freeze:
            return None
        q_frozen = [m.q for m in ev.modes]
        return evaluate(ev.p), "Q_i frozen from here on"

    return (Objective(trial_fit, complete, curvature=curvature, after_step=freeze),
            setup.settings(opts.max_iter, opts.tol, damped=damped))


def _curvature_in_p(ev: KernelEvaluation, g: np.ndarray, prec: np.ndarray,
                    opts: UpdateOptions) -> Curvature:
    """The residual method's curvature in p: Table 1, Eq. 35's Ḡ(β), or Gauss–Newton/Newton."""
    if opts.method == "basic":
        return Curvature(g, ev.hessian("basic") + np.diag(prec))
    if opts.method == "consistent":
        return _consistent_curvature(ev, g, prec, float(opts.beta))
    H = ev.hessian("gauss-newton") + np.diag(prec)
    if opts.hybrid:
        # the exact (Newton) curvature, when positive definite, converges
        # quadratically on noisy data where Gauss-Newton is only linear
        H_newton = ev.hessian("consistent", 1.0) + np.diag(prec)
        if _is_pd(H_newton):
            return Curvature(g, H_newton, "Newton curvature")
    return Curvature(g, H)


def _residual_result(setup: FitSetup, opts: UpdateOptions, problem: ResidualProblem,
                     opt: OptimizerResult) -> UpdateResult:
    """The estimate of a residual method, its Eq. 36 covariance and the χ² test."""
    model, test, prior = setup.model, setup.test, setup.prior
    ev, p = opt.fit, opt.p
    # the Laplace curvature in t: D H D + Q_t⁻¹, and for the Newton form the term of
    # d²p/dt² = p (lognormal): diag(g_misfit p)
    D = prior.dp_dt(p)
    info = D[:, None] * ev.hessian("gauss-newton") * D[None, :]
    H_newton = (D[:, None] * ev.hessian("consistent", 1.0) * D[None, :] + np.diag(prior.precision)
                + np.diag(np.where(prior.log, ev.gradient * p, 0.0)))
    H_gn = info + np.diag(prior.precision)
    cov_t = _inverse_or_nan(H_newton)
    cov = prior.covariance_in_p(p, cov_t) if np.all(np.isfinite(cov_t)) else cov_t
    note = "" if np.all(np.isfinite(cov)) else (
        "the Newton curvature (beta = 1) is not positive definite at the estimate; "
        "use the Gauss-Newton covariance")
    gof = None
    if opts.fit_test and not test.perfect:
        from .constrained import modal_fit_test

        gof = modal_fit_test(model, test, p)
    return UpdateResult(goodness_of_fit=gof,
        names=model.names, initial=model.initial, estimate=p, prior_std=prior.std_p,
        covariance=cov, covariance_gn=prior.covariance_in_p(p, _inverse_or_nan(H_gn)),
        converged=opt.converged, reason=opt.reason, iterations=opt.iterations,
        method=opts.method, weighting=problem.weighting,
        beta=float(opts.beta) if opts.method == "consistent" else None, history=opt.history,
        objective=opt.objective, misfit=ev.misfit,
        residual_norms=np.array([np.linalg.norm(m.r) for m in ev.modes]),
        evaluation=ev if opts.keep_evaluation else None, covariance_note=note,
        prior=prior, covariance_t=cov_t, data_information=info,
        prior_conflict=None if test.perfect else check_conflict(prior, p, info),
    )


def _to_t(c: Curvature, D: np.ndarray) -> Curvature:
    """A curvature in p carried to t by D = dp/dt: (D g, D H D)."""
    if np.all(D == 1.0):
        return c
    return Curvature(D * c.gradient, D[:, None] * c.hessian * D[None, :], c.note, c.beta)


def _consistent_curvature(ev: KernelEvaluation, g: np.ndarray, prec: np.ndarray,
                          beta: float) -> Curvature:
    """Ḡ = Σ (B̂ᵀB̂ − β cᵀd) + Q_p⁻¹ (Eqs. 28, 35), β halved until Ḡ is positive definite."""
    beta_used = beta
    H = ev.hessian("consistent", beta_used) + np.diag(prec)
    note = ""
    while not _is_pd(H) and beta_used > 1e-3:
        beta_used *= 0.5
        H = ev.hessian("consistent", beta_used) + np.diag(prec)
        note = f"curvature not positive definite: beta backed off to {beta_used:.4g}"
    if not _is_pd(H):
        return Curvature(g, ev.hessian("basic") + np.diag(prec),
                         "curvature not positive definite: fell back to beta = 0", 0.0)
    return Curvature(g, H, note, beta_used)
