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
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..kernel.residual import KernelEvaluation, ResidualProblem
from ..measured.modes import TestModes
from .optimizer import Curvature, levenberg_marquardt
from .optimizer import inverse_or_nan as _inverse_or_nan
from .optimizer import is_pd as _is_pd
from .options import Options
from .results import (
    GoodnessOfFit,
    IterationRecord,
    UpdateResult,
    check_conflict,
    fix_parameters,
    goodness_of_fit,
    prior_in_t,
    prior_precision,
)

__all__ = ["METHODS", "RESIDUAL_METHODS", "GoodnessOfFit", "IterationRecord", "UpdateOptions",
           "UpdateResult", "update", "prior_precision", "fix_parameters", "goodness_of_fit"]

#: The paper's estimators on the dynamic residual (Table 1 and its Gauss–Newton variant).
RESIDUAL_METHODS = ("basic", "consistent", "gauss-newton")
#: Every estimator :func:`update` runs; ``constrained`` (DESIGN §4c) is the default.
METHODS = ("constrained", *RESIDUAL_METHODS, "eigensensitivity")
#: When the modal-data methods search globally (:mod:`bayesupdate.estimate.search`).
SEARCH_MODES = ("auto", "always", "off")


@dataclass(frozen=True)
class UpdateOptions(Options):
    """How :func:`update` runs; each field is also a keyword of :func:`update`.

    Attributes
    ----------
    method : {"constrained", "basic", "consistent", "gauss-newton", "eigensensitivity"}
        ``constrained`` (the default): latent test modes with the dynamic
        residual held as a constraint (:mod:`bayesupdate.estimate.constrained`, DESIGN
        §4c), consistent when few DOFs are measured.  ``basic``,
        ``consistent`` and ``gauss-newton`` minimize the paper's dynamic
        residual (module docstring); ``eigensensitivity`` is the classical
        peer (:mod:`bayesupdate.estimate.eigensens`).  ``beta``, ``weighting``,
        ``backend``, ``q_freeze`` and ``hybrid`` apply to the residual methods
        only.
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    beta : float
        β of Eq. 35 for ``consistent``.
    weighting : str
        W of Eq. 32 (:data:`bayesupdate.kernel.weighting.WEIGHTINGS`).
    backend : {"auto", "dense", "sparse"}
        The residual kernel's projector (:class:`~bayesupdate.kernel.residual.ResidualProblem`).
    q_freeze : float
        Once a relative step is below this, the residual variances Q_i are
        held at their current values (recomputing them at every pass can make
        the iteration cycle between two points); the estimate is then the
        minimum of J for those Q_i, and Eq. 36 is evaluated with them.
    hybrid : bool
        ``gauss-newton``: the exact Newton curvature where it is positive definite.
    keep_evaluation : bool
        Keep the final kernel evaluation in the result.
    correlate : bool
        Also solve the model's modes at the initial parameters and at the
        estimate and pair them with the test modes (Tables 4 and 6).
    fit_test : bool
        Also test the goodness of fit of the modal data at the estimate
        (:func:`bayesupdate.estimate.constrained.modal_fit_test`; residual methods:
        the latent modes are solved once there).  Skipped for perfect data.
    search : {"auto", "always", "off"}
        Global search from a Sobol design of starts over the prior
        (:mod:`bayesupdate.estimate.search`; modal-data methods): ``auto`` when the
        estimate's χ² test is rejected (p < 0.001), ``always``, or never.
    close_modes : bool
        Modal-data methods: fit each cluster of close or repeated test modes
        (and a measured mode's unmeasured twin) to one subspace of the model,
        invariant to rotations inside it (:mod:`bayesupdate.modalfit.clusters`);
        ``False`` fits every test mode to a mode of its own.
    """

    method: str = "constrained"
    max_iter: int = 200
    tol: float = 1e-8
    beta: float = 0.95
    weighting: str = "flexibility"
    backend: str = "auto"
    q_freeze: float = 1e-3
    hybrid: bool = True
    keep_evaluation: bool = True
    correlate: bool = False
    fit_test: bool = True
    search: str = "auto"
    close_modes: bool = True

    owner = "update()"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; use one of {', '.join(METHODS)}")
        if self.search not in SEARCH_MODES:
            raise ValueError(f"unknown search {self.search!r}; use one of "
                             f"{', '.join(SEARCH_MODES)}")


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
    _check_inputs(model, test)
    opts = (options or UpdateOptions()).with_changes(changes)
    method, beta, max_iter, tol = opts.method, opts.beta, opts.max_iter, opts.tol
    _check_identifiable(fix_parameters(model, fixed, start) if fixed else model, test)
    keep_evaluation, correlate = opts.keep_evaluation, opts.correlate
    if method in ("constrained", "eigensensitivity"):
        return _modal_update(model, test, method, max_iter=max_iter, tol=tol, fixed=fixed,
                             start=start, keep_evaluation=keep_evaluation,
                             correlate=correlate, callback=callback, search=opts.search,
                             close_modes=opts.close_modes)
    if fixed:
        if problem is not None:
            raise ValueError("problem= is built on all the model's parameters and fixed= "
                             "removes some: pass a problem built on fix_parameters(model, "
                             "fixed), or no problem")
        model = fix_parameters(model, fixed, start)
    if problem is None:
        problem = ResidualProblem(model, test, weighting=opts.weighting, backend=opts.backend)
    _, prior_std = prior_precision(model)
    # the prior where it is Gaussian: t = ln p for the lognormal parameters (p otherwise);
    # the kernel's gradient and curvature in p are carried to t by D = dp/dt
    prior = model.prior
    prec_t, t0, log = prior_in_t(model)
    p0 = model.initial
    positive = np.array([q.positive for q in model.parameters])
    p = p0.copy() if start is None else model.check_p(start).copy()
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
        prec = prec_t / D**2
        g = ev.gradient + prec_t * (prior.to_t(ev.p) - t0) / D
        return _to_t(_curvature_in_p(ev, g, prec), D)

    def _curvature_in_p(ev: KernelEvaluation, g: np.ndarray, prec: np.ndarray) -> Curvature:
        if method == "basic":
            return Curvature(g, ev.hessian("basic") + np.diag(prec))
        if method == "consistent":
            return _consistent_curvature(ev, g, prec, float(beta))
        H = ev.hessian("gauss-newton") + np.diag(prec)
        if opts.hybrid:
            # the exact (Newton) curvature, when positive definite, converges
            # quadratically on noisy data where Gauss-Newton is only linear
            H_newton = ev.hessian("consistent", 1.0) + np.diag(prec)
            if _is_pd(H_newton):
                return Curvature(g, H_newton, "Newton curvature")
        return Curvature(g, H)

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

    opt = levenberg_marquardt(evaluate(p), trial_fit, complete, precision=prec_t, p0=t0,
                              positive=positive, max_iter=max_iter, tol=tol,
                              callback=callback, curvature=curvature, damped=damped,
                              after_step=freeze, log=log)
    ev, p, J, it = opt.fit, opt.p, opt.objective, opt.iterations
    converged, reason, history = opt.converged, opt.reason, opt.history

    # the Laplace curvature in t: D H D + Q_t⁻¹, and for the Newton form the term of
    # d²p/dt² = p (lognormal): diag(g_misfit p)
    D = prior.dp_dt(p)
    info = D[:, None] * ev.hessian("gauss-newton") * D[None, :]
    H_newton = (D[:, None] * ev.hessian("consistent", 1.0) * D[None, :] + np.diag(prec_t)
                + np.diag(np.where(prior.log, ev.gradient * p, 0.0)))
    H_gn = info + np.diag(prec_t)
    cov_t = _inverse_or_nan(H_newton)
    cov = prior.covariance_in_p(p, cov_t) if np.all(np.isfinite(cov_t)) else cov_t
    note = "" if np.all(np.isfinite(cov)) else (
        "the Newton curvature (beta = 1) is not positive definite at the estimate; "
        "use the Gauss-Newton covariance")
    before = after = None
    if correlate:
        from ..modal.tables import correlate as correlate_modes

        before = correlate_modes(model, p0, test)
        after = correlate_modes(model, p, test)
    gof = None
    if opts.fit_test and not test.perfect:
        from .constrained import modal_fit_test

        gof = modal_fit_test(model, test, p)
    return UpdateResult(goodness_of_fit=gof,
        correlation_initial=before, correlation=after,
        names=model.names, initial=p0, estimate=p, prior_std=prior_std, covariance=cov,
        covariance_gn=prior.covariance_in_p(p, _inverse_or_nan(H_gn)), converged=converged,
        reason=reason,
        iterations=it, method=method, weighting=problem.weighting,
        beta=float(beta) if method == "consistent" else None, history=history,
        objective=J, misfit=ev.misfit,
        residual_norms=np.array([np.linalg.norm(m.r) for m in ev.modes]),
        evaluation=ev if keep_evaluation else None, covariance_note=note,
        prior=model.prior, covariance_t=cov_t, data_information=info,
        prior_conflict=None if test.perfect else check_conflict(model.prior, p, info),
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


def _check_inputs(model, test) -> None:
    """Refuse, in one line, a model or test of the wrong kind (an un-assembled Model)."""
    if not isinstance(model, ParametricModel):
        hint = (" (a bayesupdate.Model: pass model.assemble())"
                if callable(getattr(model, "assemble", None)) else "")
        raise TypeError(f"update(model, test): model must be a ParametricModel, got "
                        f"{type(model).__name__}{hint}")
    if not isinstance(test, TestModes):
        raise TypeError(f"update(model, test): test must be a TestModes (read_uff_modes, "
                        f"read_test_json), got {type(test).__name__}")


def _check_identifiable(model: ParametricModel, test: TestModes) -> None:
    """Refuse, in one line, more parameters without a prior than the test has data.

    Their posterior is improper (flat in a direction the data cannot see), and the
    Laplace covariance does not exist.
    """
    flat = [n for n, s in zip(model.names, model.prior.std) if not np.isfinite(s)]
    if len(flat) > test.n_data:
        raise ModelError(
            f"{len(flat)} parameters without a prior ({', '.join(flat)}) but only "
            f"{test.n_data} data ({test.n_modes} modes x {test.n_meas} measured DOFs"
            f"{', frequencies only' if test.frequency_only else ''}): the posterior is "
            f"improper; give prior_cov to at least {len(flat) - test.n_data} of them")


def _modal_update(model, test, method, *, max_iter, tol, fixed, start, keep_evaluation,
                  correlate, callback, search="auto", close_modes=True) -> UpdateResult:
    """The modal-data estimators behind :func:`update` (imported lazily: they are heavier)."""
    if method == "constrained":
        from .constrained import ConstrainedError as failure
        from .constrained import update_constrained as run
    else:
        from .eigensens import EigensensitivityError as failure
        from .eigensens import update_eigensensitivity as run
    result = run(model, test, max_iter=max_iter, tol=tol, fixed=fixed, start=start,
                 keep_evaluation=keep_evaluation, callback=callback, close_modes=close_modes)
    from .search import global_search, needs_search

    if search == "always" or (search == "auto" and needs_search(result, test)):
        from ..modal.eigen import ModalError

        fitted = fix_parameters(model, fixed, start) if fixed else model

        def again(s, n_iter):
            return run(fitted, test, max_iter=n_iter or max_iter, tol=tol, start=s,
                       keep_evaluation=keep_evaluation, close_modes=close_modes)

        result = global_search(fitted, result, again,
                               catch=(failure, ModalError, ModelError, RuntimeError,
                                      np.linalg.LinAlgError))
    if correlate:
        from ..modal.tables import correlate as correlate_modes

        fitted = fix_parameters(model, fixed, start) if fixed else model
        result.correlation_initial = correlate_modes(fitted, fitted.initial, test)
        result.correlation = correlate_modes(fitted, result.estimate, test)
    return result
