"""The dynamic residual as an exact constraint: latent test modes (docs/DESIGN.md §4c).

The paper's estimators minimize the generalized dynamic residual
W(K − λ_E M)[φ_m; φ_o] with the noisy test data inside the operator.  That is
an *equation error*: its minimum is biased in the errors-in-variables sense,
and more so as the share of measured DOFs falls.  The consistent estimator
carries, for every test mode i, a latent eigenpair (λ̃_i, χ_i) of the model
and holds the paper's residual at zero instead of minimizing it:

    min over p, (λ̃_i, χ_i):
        Σ_i [ (λ̃_i − λ_E,i)² / s²_λ,i + ‖α_i χ_i,m − t_i‖² / s²_φ,i ]
        + (p − p₀)ᵀ Q_p⁻¹ (p − p₀)
    subject to  (K(p) − λ̃_i M(p)) χ_i = 0,   χ_iᵀ M(p) χ_i = 1,

with t_i the unit test shape, α_i the profiled modal scale factor and the
whitening s_λ (Eq. A1), s_φ (Eq. A2) of :func:`bayesupdate.modalfit.data.modal_weights`.
Its minimum is the maximum of the modal-data posterior (the density that
``bayesupdate sample --likelihood modal`` samples with eigen-solutions), so
the estimate equals the eigensensitivity peer's; what differs is the cost.

Per mode and evaluation, one sparse LU of the bordered matrix

    A_i = [[K − λ̃_i M,  −Mχ_i],
           [−χ_iᵀM,       0   ]]

(non-singular for a simple eigenvalue, also where K − λ̃M is singular) gives

* the Newton step on the constraint, A_i [δχ; δλ] = −[(K − λ̃M)χ; ½(1 − χᵀMχ)];
* the implicit-function derivatives (the algebraic method of Lee and Jung,
  Comput. Struct. 62(3), 1997),
  A_i [∂χ/∂p_j; ∂λ̃/∂p_j] = [−(∂K_j − λ̃ ∂M_j)χ; ½ χᵀ∂M_jχ],

from 1 + n_p solves.  The parameters move by the damped Gauss–Newton loop of
:mod:`bayesupdate.estimate.optimizer` on the reduced objective (the latent state
eliminated through these derivatives), with geodesic acceleration (few
sensors leave curved valleys of the objective).  A trial point starts its latent
state from the first-order prediction χ + (∂χ/∂p)Δp, λ̃ + (∂λ̃/∂p)Δp and
corrects it by Newton steps; near convergence one step (one LU) suffices.
There is no eigen-solver and no MAC pairing: the latent modes are tracked by
continuation.  A Newton correction that does not converge, or that lands on
another mode (mass-weighted MAC below 0.9 with its prediction, or two latent
modes on one eigenpair), rejects the trial and the step is damped.

Factors.  A mode's LU is kept and serves later states as a preconditioner:
block iterative refinement for the derivative solves, GMRES (a few
iterations: a neighbouring eigenvalue that moved is an outlier of F⁻¹A, the
rest lies near 1) for the Newton steps; a new LU is made only where these do
not converge, and never for the final polishing of the latent modes.  The
factor's own floor (where its refinement stalls) is remembered, so that
rounding-level stalls do not trigger new factors, and all modes share one
fill-reducing ordering.  On the 10^5-DOF frame tower (benchmarks/bench_peer.py)
this took the factorizations from 120 to 50 and the estimator from 386 to 147
CPU-s, against 331 CPU-s for eigensensitivity in the same run.

Start.  The test shapes, zero at the unmeasured DOFs, are expanded by a few
sweeps of block inverse iteration about one shift below the lowest test
eigenvalue (one sparse LU for all modes), X_k = (K − σM)⁻¹ M X_{k−1}; the
Rayleigh–Ritz pairs of K and M on that small subspace, matched to the test
modes by MAC at the sensors, start the latent modes, and Newton steps on the
constraint polish them.  (One inverse-iteration step per mode at its own
λ_E, as first tried, needed 6–30 Newton steps per mode on the frame tower.)
If two latent modes reach the same eigenpair, or a latent mode correlates
poorly with its test mode (MAC < 0.5), the start falls back to the model's
eigen-solution at p₀ paired by MAC (reported in ``UpdateResult.diagnostics.start``).

Posterior covariance: the inverse Gauss–Newton curvature of the reduced
objective, Q̂_p = (Q_p⁻¹ + Σ_i C_iᵀC_i)⁻¹ with C_i the whitened Jacobian of
mode i (the analogue of Eq. 36), at the estimate.

Repeated eigenvalues are not supported: a test mode whose model eigenvalue is
repeated makes its A_i singular, and the trial is rejected (at the start, a
clear error names the mode).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modalfit.latent import (
    DERIVATIVE_RTOL,
    FINAL_RTOL,
    LatentError,
    LatentFit,
    LatentProblem,
)
from .optimizer import Objective, OptimizerResult, inverse_or_nan, levenberg_marquardt
from .options import UpdateOptions
from .results import (
    GoodnessOfFit,
    ModalDiagnostics,
    UpdateResult,
    goodness_of_fit,
    laplace_precision,
    modal_data_result,
)
from .setup import FitSetup, prepared

__all__ = ["ConstrainedError", "LatentFit", "fit_constrained", "latent_modes",
           "modal_fit_test", "update_constrained"]

#: Steps shorter than this many posterior standard deviations end the iteration.
SIGMA_TOL = 1e-4
#: Largest final polishing step (posterior σ) taken from the tight derivative solves.
POLISH_SIGMA = 1e-2

#: Data or modes that the constrained estimator cannot use (one clear message).
ConstrainedError = LatentError


def latent_modes(model: ParametricModel, test: TestModes, p: np.ndarray | None = None
                 ) -> LatentFit:
    """The latent model modes of ``test`` at ``p`` (default p₀), started from the test shapes.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
    p : ndarray, shape (n_p,), optional

    Returns
    -------
    LatentFit
    """
    problem = LatentProblem(model, test)
    return problem.start_fit(model.check_p(p))


def modal_fit_test(model: ParametricModel, test: TestModes, p: np.ndarray
                   ) -> GoodnessOfFit | None:
    """The χ² test of :func:`goodness_of_fit` for the modal data at any estimate ``p``.

    The latent modes are solved at ``p`` (as at the start of the constrained
    estimator), so that the paper's residual estimators are judged by the
    same data misfit.  ``None`` where they cannot be (an incomplete noise
    model, a repeated eigenvalue).

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
    p : ndarray, shape (n_p,)

    Returns
    -------
    GoodnessOfFit or None
    """
    try:
        fit = latent_modes(model, test, p)
    except (ConstrainedError, RuntimeError):
        return None
    prior = model.prior
    return goodness_of_fit(fit.misfit, test.n_data - fit.n_profiled,
                           fit.jac * prior.dp_dt(fit.p), prior.precision)


def fit_constrained(setup: FitSetup, opts: UpdateOptions, problem: None = None
                    ) -> UpdateResult:
    """The ``constrained`` entry's fit (``fit(setup, options, problem)`` of the registry).

    It reads ``sigma_tol``, ``close_modes``, ``max_iter``, ``tol``, ``keep_evaluation`` of the
    options; ``problem`` (a residual kernel) is not used.  See
    :mod:`bayesupdate.estimate.registry`.
    """
    model, test, prior = setup.model, setup.test, setup.prior
    problem = LatentProblem(model, test, opts.close_modes)
    fit = problem.start_fit(setup.start)

    def jacobian(f: LatentFit, rtol: float = DERIVATIVE_RTOL) -> None:
        try:
            problem.jacobian(f, rtol)
        except RuntimeError:
            raise ConstrainedError(
                "a latent mode's eigenvalue became repeated during the update (its bordered "
                "matrix is singular); drop one of the repeated test modes") from None

    settings = setup.settings(opts.max_iter, opts.tol, sigma_tol=opts.sigma_tol,
                              acceleration=True)
    opt = levenberg_marquardt(fit, Objective(problem.fit, jacobian), settings)
    fit, H = _polished_estimate(problem, opt, jacobian, setup)
    diagnostics = ModalDiagnostics(
        fit=fit if opts.keep_evaluation else None, mac=fit.mac.copy(),
        model_frequencies_hz=fit.frequencies_hz[:test.n_modes], start=problem.start,
        factorizations=problem.n_factorizations, newton_steps=problem.n_newton,
        weights=problem.weights,
        clusters=[[test.labels[i] for i in c.tests] for c in problem.clusters] or None)
    return modal_data_result(
        model, test, opt, fit, method="constrained", covariance=inverse_or_nan(H),
        note="Laplace covariance of the latent-mode (modal-data) posterior, (C^T C + Q_p^-1)^-1"
             + (" in ln p for the lognormal parameters, mapped to p by the delta method"
                if prior.any_log else ""),
        diagnostics=diagnostics)


def _polished_estimate(problem: LatentProblem, opt: OptimizerResult, jacobian: Callable,
                       setup: FitSetup) -> tuple[LatentFit, np.ndarray]:
    """The final fit, its latent modes polished and its derivatives tight, and its curvature.

    The iteration's loose derivative solves (``DERIVATIVE_RTOL``) leave the gradient,
    and so the estimate, about 1e-6 σ off; one Gauss–Newton step from the tight ones
    polishes it (J itself cannot tell such steps apart: they change it by rounding).
    """
    prior = setup.prior
    fit = problem.polished(opt.fit)
    fit.jac = None
    jacobian(fit, FINAL_RTOL)  # the covariance from tight derivative solves
    H = laplace_precision(prior, fit)
    if opt.converged:
        jt = fit.jac * prior.dp_dt(fit.p)
        dt = -np.linalg.solve(H, jt.T @ fit.residual
                              + prior.precision * (prior.to_t(fit.p) - prior.center))
        if float(dt @ (H @ dt)) < POLISH_SIGMA**2:
            better = problem.fit(prior.to_p(prior.to_t(fit.p) + dt), fit)
            if better is not None:
                better = problem.polished(better)
                jacobian(better, FINAL_RTOL)
                fit = better
                H = laplace_precision(prior, fit)
    return fit, H


def update_constrained(
    model: ParametricModel, test: TestModes, options: UpdateOptions | None = None,
    **keywords: Any,
) -> UpdateResult:
    """Update ``model`` to ``test`` with the residual held as a constraint (module docstring).

    :func:`~bayesupdate.estimate.update.update` with ``method="constrained"`` and
    no global search.

    Parameters
    ----------
    model, test, options
        As in :func:`~bayesupdate.estimate.update.update` (the test with both
        of A1/A2, σ_ω alone, or neither for perfect data with relative weights).
    **keywords
        ``fixed``, ``start``, ``callback`` (as in
        :func:`~bayesupdate.estimate.update.update`) and fields of
        :class:`~bayesupdate.estimate.options.UpdateOptions` (``sigma_tol``,
        ``close_modes``, ``max_iter``, ``tol``, ``keep_evaluation``).

    Returns
    -------
    UpdateResult
        ``method="constrained"``, ``weighting="n/a"``; ``covariance`` and
        ``covariance_gn`` both hold the Laplace covariance of the reduced
        objective; ``goodness_of_fit`` the χ² test; ``diagnostics`` (a
        :class:`~bayesupdate.estimate.results.ModalDiagnostics`) holds
        ``model_frequencies_hz`` (latent), ``mac``, ``start`` (how the latent
        modes were started), ``factorizations`` and ``newton_steps``
        (counts), ``weights``, and ``fit`` (the final
        :class:`~bayesupdate.modalfit.latent.LatentFit`) with ``keep_evaluation``.

    Raises
    ------
    ConstrainedError
        Incomplete noise model, or latent modes that cannot be started.
    """
    return fit_constrained(*prepared(model, test, options, "constrained", dict(keywords)))
