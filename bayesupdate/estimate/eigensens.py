"""Inverse eigensensitivity updating: the peer method an analyst would otherwise use.

This is the classical modal-data estimator of FEMtools-like tools and of the
statistical method of Collins, Hart, Hasselman and Kennedy (AIAA J. 12(2),
1974; Friswell and Mottershead, *Finite Element Model Updating in Structural
Dynamics*, 1995, Ch. 7), written as carefully as the paper's estimator in
:mod:`bayesupdate.estimate.update` so that a comparison between the two is fair.  The
paper (Sec. I) names its disadvantages: every iteration needs a model
eigen-solution, and test and model modes must be put in correspondence.

Residuals, for test mode i paired with model mode j(i) (eigenvalue λ_j,
mass-normalized shape φ_j, φ_a = φ_j at the measured DOFs):

* eigenvalue: r_λ,i = (λ_j − λ_E,i) / s_λ,i;
* shape: r_φ,i = (α_i φ_a − φ̂_E,i) / s_φ,i, with φ̂_E,i the test shape scaled
  to unit norm and α_i = φ_aᵀφ̂_E,i / φ_aᵀφ_a the modal scale factor (MSF) that
  fits the model shape to the test shape.  ‖α φ_a − φ̂_E‖² = 1 − MAC.

Weights.  With a noise model (``sigma_omega`` and ``expected_mac`` both given)
s_λ,i² is the variance of ω² of Eq. A1 and s_φ,i² the shape variance of Eq. A2
(on the unit test shape), the same data covariances as the residual method
uses.  With perfect data (neither given) the weights are relative:
s_λ,i = λ_E,i (a relative eigenvalue error) and s_φ,i = 1 (the unit test
shape), the usual choice when no variances are known.  Giving only one of the
two, or a zero variance, is refused: it would put an infinite weight on the
other residual.

Objective (twice a negative log posterior up to a constant, as Eq. 34):

    J(p) = Σ_i (r_λ,i² + ‖r_φ,i‖²) + (p − p₀)ᵀ Q_p⁻¹ (p − p₀),

the minimum-variance (MAP) form with the same prior as :func:`~bayesupdate.estimate.update.update`.
It is minimized by Gauss–Newton with Levenberg–Marquardt damping and an
acceptance test on J, positive parameters kept positive, convergence on the
relative step: the loop of :mod:`bayesupdate.estimate.update`.

Sensitivities (computed only for the paired modes):

* Fox and Kapoor (AIAA J. 6(12), 1968): ∂λ/∂p_j = φᵀ(∂K_j − λ ∂M_j)φ for a
  mass-normalized φ;
* Nelson (AIAA J. 14(9), 1976): (K − λM) v_j = −(∂K_j − λ ∂M_j)φ + (∂λ/∂p_j) M φ
  solved with v_j,k = 0 at the DOF k where |φ_k| √M_kk is largest (row and
  column k replaced by the identity, one sparse LU per mode reused for every
  parameter), then ∂φ/∂p_j = v_j + c_j φ with c_j = −φᵀM v_j − ½ φᵀ∂M_jφ, which
  keeps φᵀMφ = 1.  Nelson's method needs a distinct eigenvalue; a paired mode
  within a relative 1e-6 of a neighbour (:data:`REPEATED_RTOL`) is refused with
  a message naming it (drop one of the test modes or break the symmetry);
* the scaled shape α φ_a: ∂α = (∂φ_aᵀ φ̂_E − 2 α φ_aᵀ∂φ_a) / φ_aᵀφ_a and
  ∂(α φ_a) = ∂α φ_a + α ∂φ_a.

Mode pairing.  At every evaluation n_test + ``n_extra_modes`` model modes (and
one more, to check the gap above the highest) are solved with
:func:`~bayesupdate.modal.solve_modes` (sparse shift-invert Lanczos on large
models) and paired with the test modes by the assignment that maximizes the
total MAC (:func:`~bayesupdate.modal.pair_modes`).  A change of pairing from
one iteration to the next (two modes crossing in frequency) is written in the
iteration's ``note`` and listed in ``UpdateResult.diagnostics.mode_switches``.

The posterior covariance reported is the Gauss–Newton (Laplace) one,
(JᵀWJ + Q_p⁻¹)⁻¹ at the estimate, in both ``covariance`` and ``covariance_gn``;
with perfect data the relative weights are not variances and it is not a
calibrated posterior (``covariance_note`` says so).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import ModalError
from ..modalfit.data import ModalDataError
from ..modalfit.eigenfit import EigenProblem, ModalFit
from .optimizer import Objective, inverse_or_nan, levenberg_marquardt
from .options import UpdateOptions
from .results import ModalDiagnostics, UpdateResult, laplace_precision, modal_data_result
from .setup import FitSetup, prepared

__all__ = ["EigensensitivityError", "fit_eigensensitivity", "update_eigensensitivity"]

#: Data or modes that the eigensensitivity estimator cannot use (one clear message):
#: the modal-data fits' error (:class:`~bayesupdate.modalfit.data.ModalDataError`).
EigensensitivityError = ModalDataError


def _pairing_note(old: np.ndarray, new: np.ndarray, mac: np.ndarray, labels) -> str:
    changes = [f"test {labels[i]} -> model {new[i] + 1} (was {old[i] + 1}, MAC {mac[i]:.3f})"
               for i in range(new.size) if new[i] != old[i]]
    return "pairing changed: " + ", ".join(changes)


# ---------------------------------------------------------------- estimator
def fit_eigensensitivity(setup: FitSetup, opts: UpdateOptions, problem: None = None
                         ) -> UpdateResult:
    """The ``eigensensitivity`` entry's fit (``fit(setup, options, problem)`` of the registry).

    It reads ``n_extra_modes``, ``close_modes``, ``max_iter``, ``tol``, ``keep_evaluation`` of the
    options; ``problem`` (a residual kernel) is not used.  See
    :mod:`bayesupdate.estimate.registry`.
    """
    model, test = setup.model, setup.test
    problem = EigenProblem(model, test, opts.n_extra_modes, opts.close_modes)

    def trial_fit(pp: np.ndarray, base: ModalFit) -> ModalFit | None:
        try:
            return problem.fit(pp)
        except ModalError:  # e.g. K not positive semi-definite far from p0
            return None

    fit = problem.fit(setup.start)
    problem.jacobian(fit)
    labels = test.labels
    pairing_history = [fit.pairing.copy()]
    switches: list[tuple[int, str, int, int]] = []

    def on_accept(it: int, old: ModalFit, new: ModalFit) -> str:
        pairing_history.append(new.pairing.copy())
        if np.array_equal(new.pairing, old.pairing):
            return ""
        switches.extend((it, labels[i], int(old.pairing[i]) + 1, int(new.pairing[i]) + 1)
                        for i in range(new.pairing.size) if new.pairing[i] != old.pairing[i])
        return _pairing_note(old.pairing, new.pairing, new.mac, labels)

    opt = levenberg_marquardt(fit, Objective(trial_fit, problem.jacobian, on_accept=on_accept),
                              setup.settings(opts.max_iter, opts.tol))
    fit = opt.fit
    diagnostics = ModalDiagnostics(
        fit=fit if opts.keep_evaluation else None,
        pairing=fit.pairing.copy(),
        mac=fit.mac.copy(),
        model_frequencies_hz=np.sqrt(fit.eigenvalues[fit.pairing]) / (2.0 * np.pi),
        pairing_history=pairing_history,
        mode_switches=switches,
        weights=problem.weights,
        eigensolutions=problem.n_eigensolutions,
        factorizations=problem.n_factorizations,
        clusters=[[test.labels[i] for i in c.tests] for c in problem.clusters or ()] or None,
    )
    return modal_data_result(
        model, test, opt, fit, method="eigensensitivity",
        covariance=inverse_or_nan(laplace_precision(model.prior, fit)),
        note="Gauss-Newton (Laplace) covariance (J^T W J + Q_p^-1)^-1 in both fields",
        diagnostics=diagnostics)


def update_eigensensitivity(
    model: ParametricModel, test: TestModes, options: UpdateOptions | None = None,
    **keywords: Any,
) -> UpdateResult:
    """Update the parameters of ``model`` to ``test`` by inverse eigensensitivity.

    :func:`~bayesupdate.estimate.update.update` with ``method="eigensensitivity"``
    and no global search (nor the correlation tables): the peer of the default
    estimator, with the same inputs, prior and result type (``weighting="n/a"``),
    whose residuals are the differences between paired model and test eigenvalues
    and MSF-scaled mode shapes (module docstring).

    Parameters
    ----------
    model, test, options
        As in :func:`~bayesupdate.estimate.update.update` (the test with both
        of A1/A2, or neither for perfect data with relative weights).
    **keywords
        Option fields to change (``n_extra_modes``, ``close_modes``, ``max_iter``,
        ``tol``, ``keep_evaluation``), and ``fixed``, ``start``, ``callback``, which
        ``update`` takes too.

    Returns
    -------
    UpdateResult
        ``diagnostics`` holds ``pairing`` (0-based model mode per test mode),
        ``mac``, ``model_frequencies_hz`` (paired), ``pairing_history`` (one
        array per iteration, the start first), ``mode_switches`` (tuples
        ``(iteration, test label, old model mode, new model mode)``, 1-based
        modes), ``weights``, ``eigensolutions`` and ``factorizations`` (counts),
        and ``fit`` (the final :class:`~bayesupdate.modalfit.eigenfit.ModalFit`)
        with ``keep_evaluation``.

    Raises
    ------
    EigensensitivityError
        Incomplete noise model, too few model modes, or a paired mode whose
        eigenvalue is repeated.
    """
    return fit_eigensensitivity(*prepared(model, test, options, "eigensensitivity", dict(keywords)))
