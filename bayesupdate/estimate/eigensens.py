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

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..fem.parametric import ParametricModel
from ..measured.covariance import frequency_covariance, shape_variance
from ..measured.modes import TestModes
from ..modal.correlation import pair_modes
from ..modal.eigen import ModalError, solve_modes
from .bordered import ModeSolver
from .clusters import (
    CLUSTER_FREQUENCY_WEIGHT,
    chosen_ritz,
    cluster_derivatives,
    cluster_jacobian,
    cluster_residuals,
    model_clusters,
    model_slots,
    profiled_by_mode,
)
from .optimizer import inverse_or_nan, levenberg_marquardt
from .results import (
    IterationRecord,
    ModalDiagnostics,
    UpdateResult,
    fix_parameters,
    laplace_precision,
    modal_data_result,
    prior_in_t,
)

__all__ = [
    "REPEATED_RTOL",
    "EigensensitivityError",
    "ModalFit",
    "ModalResiduals",
    "eigenvalue_derivatives",
    "modal_jacobian",
    "modal_residuals",
    "modal_weights",
    "nelson_derivatives",
    "update_eigensensitivity",
]

#: Relative eigenvalue gap |λ_j − λ_k| / λ_j below which a paired mode counts as repeated.
REPEATED_RTOL = 1e-6


class EigensensitivityError(ValueError):
    """Data or modes that the eigensensitivity estimator cannot use (one clear message)."""


# --------------------------------------------------------------- sensitivities
def eigenvalue_derivatives(phi: np.ndarray, lam: float, dK: Sequence, dM: Sequence) -> np.ndarray:
    """Fox–Kapoor eigenvalue derivatives ∂λ/∂p_j = φᵀ(∂K_j − λ ∂M_j)φ.

    Parameters
    ----------
    phi : ndarray, shape (n_dof,)
        Mass-normalized mode shape (φᵀMφ = 1) of a distinct eigenvalue.
    lam : float
        Its eigenvalue λ = ω², (rad/s)².
    dK, dM : sequence of n_p sparse or dense matrices, shape (n_dof, n_dof)
        ∂K/∂p_j and ∂M/∂p_j.

    Returns
    -------
    ndarray, shape (n_p,)
        ∂λ/∂p_j, (rad/s)² per unit of p_j.
    """
    phi = np.asarray(phi, dtype=float)
    return np.array([float(phi @ np.asarray(dk @ phi).ravel())
                     - lam * float(phi @ np.asarray(dm @ phi).ravel())
                     for dk, dm in zip(dK, dM)])


def nelson_derivatives(
    K, M, lam: float, phi: np.ndarray, dK: Sequence, dM: Sequence
) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalue and mass-normalized eigenvector derivatives of one mode (Nelson 1976).

    (K − λM) v_j = F_j, F_j = −(∂K_j − λ∂M_j)φ + (∂λ/∂p_j) Mφ, is solved with
    v_j,k = 0 at the DOF k maximizing |φ_k| √M_kk (|φ_k| if M has no diagonal
    there): row and column k of K − λM are replaced by the identity, which is
    nonsingular for a distinct eigenvalue, and one sparse LU serves every
    parameter.  Then ∂φ/∂p_j = v_j + c_j φ, c_j = −φᵀM v_j − ½ φᵀ∂M_j φ.
    Rigid-body modes of a free structure do not matter (λ > 0 here).

    Parameters
    ----------
    K, M : sparse or ndarray, shape (n_dof, n_dof)
        Stiffness and mass at the current parameters.
    lam : float
        Distinct eigenvalue, (rad/s)².
    phi : ndarray, shape (n_dof,)
        Its mass-normalized shape.
    dK, dM : sequence of n_p matrices, shape (n_dof, n_dof)
        ∂K/∂p_j and ∂M/∂p_j.

    Returns
    -------
    dlam : ndarray, shape (n_p,)
        ∂λ/∂p_j (Fox–Kapoor).
    dphi : ndarray, shape (n_dof, n_p)
        ∂φ/∂p_j of the mass-normalized shape.

    Raises
    ------
    EigensensitivityError
        If the reduced matrix is singular (a repeated eigenvalue).
    """
    phi = np.asarray(phi, dtype=float)
    K = sp.csc_matrix(K)
    M = sp.csc_matrix(M)
    n = K.shape[0]
    n_p = len(dK)
    dKphi = np.column_stack([np.asarray(d @ phi).ravel() for d in dK]) if n_p else np.zeros((n, 0))
    dMphi = np.column_stack([np.asarray(d @ phi).ravel() for d in dM]) if n_p else np.zeros((n, 0))
    dlam = phi @ dKphi - lam * (phi @ dMphi)
    Mphi = np.asarray(M @ phi).ravel()
    F = -(dKphi - lam * dMphi) + np.outer(Mphi, dlam)
    mdiag = M.diagonal()
    measure = np.abs(phi) * np.sqrt(np.maximum(mdiag, 0.0))
    k = int(np.argmax(measure)) if np.any(measure > 0) else int(np.argmax(np.abs(phi)))
    keep = np.ones(n)
    keep[k] = 0.0
    D = sp.diags(keep)
    A = (D @ (K - lam * M) @ D).tocsc() + sp.csc_matrix(([1.0], ([k], [k])), shape=(n, n))
    try:
        lu = spla.splu(A.tocsc())  # COLAMD: MMD on A+Aᵀ filled a 3-D frame 20x
    except RuntimeError:
        raise EigensensitivityError(
            f"Nelson's method: K - lambda M with DOF {k} removed is singular at lambda = "
            f"{lam:.6g}; the eigenvalue is repeated") from None
    F[k, :] = 0.0
    v = lu.solve(F) if n_p else np.zeros((n, 0))
    v[k, :] = 0.0
    if not np.all(np.isfinite(v)):
        raise EigensensitivityError(
            f"Nelson's method gave non-finite derivatives at lambda = {lam:.6g} "
            "(a repeated eigenvalue?)")
    c = -(Mphi @ v) - 0.5 * (phi @ dMphi)
    return dlam, v + np.outer(phi, c)


# ------------------------------------------------------- the modal objective
def modal_weights(test: TestModes) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Unit test shapes and the standard deviations that whiten the modal residuals.

    With a noise model (``sigma_omega`` and ``expected_mac`` both given) s_λ,i²
    is the variance of ω² of Eq. A1 and s_φ,i² the shape variance of Eq. A2 on
    the unit test shape; with ``sigma_omega`` alone (frequency-only data,
    :attr:`~bayesupdate.measured.modes.TestModes.frequency_only`) s_φ,i = ∞,
    so that the shapes carry no weight; with perfect data (neither given) the
    weights are relative: s_λ,i = λ_E,i and s_φ,i = 1.

    Parameters
    ----------
    test : TestModes

    Returns
    -------
    t : ndarray, shape (n_meas, n_test)
        Test shapes scaled to unit norm.
    s_lambda : ndarray, shape (n_test,)
        (rad/s)².
    s_phi : ndarray, shape (n_test,)
    description : str

    Raises
    ------
    EigensensitivityError
        A noise model with only one of the two variances, or fewer than two
        measured DOFs with Eq. A2.
    """
    t = test.shapes / np.linalg.norm(test.shapes, axis=0)
    if test.perfect:
        return (t, test.eigenvalues.copy(), np.ones(test.n_modes),
                "relative (perfect data): lambda error / lambda_test, unit shapes")
    if test.frequency_only:
        # the frequencies alone (DESIGN §4e): an infinite shape sd whitens every shape
        # residual, and its Jacobian, to zero; the shapes still pair the modes
        return (t, np.sqrt(frequency_covariance(test.omega, test.sigma_omega)),
                np.full(test.n_modes, np.inf),
                "data covariances: Eq. A1 (lambda); frequency-only (no Eq. A2: shapes unweighted)")
    if not (test.sigma_omega and test.expected_mac is not None and test.expected_mac < 1.0):
        raise EigensensitivityError(
            "modal-data weights need sigma_omega > 0 (Eq. A1), with or without "
            "expected_mac < 1 (Eq. A2), or neither (perfect data, relative weights); "
            f"got sigma_omega={test.sigma_omega!r}, expected_mac={test.expected_mac!r}")
    if test.n_meas < 2:
        raise EigensensitivityError("Eq. A2 needs at least two measured DOFs")
    s_lambda = np.sqrt(frequency_covariance(test.omega, test.sigma_omega))
    s_phi = np.sqrt(shape_variance(t, test.expected_mac))
    return t, s_lambda, s_phi, "data covariances: Eq. A1 (lambda), Eq. A2 (unit shapes)"


def modal_residuals(
    lam: np.ndarray, a: np.ndarray, lam_t: np.ndarray, t: np.ndarray,
    s_lambda: np.ndarray, s_phi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Whitened eigenvalue and MSF-scaled shape residuals of model modes against test modes.

    r_λ,i = (λ_i − λ_E,i) / s_λ,i and r_φ,i = (α_i a_i − t_i) / s_φ,i with the
    modal scale factor α_i = a_iᵀt_i / a_iᵀa_i; ‖α a − t‖² = 1 − MAC.

    Parameters
    ----------
    lam : ndarray, shape (n_test,)
        Model eigenvalues, (rad/s)².
    a : ndarray, shape (n_meas, n_test)
        Model shapes at the measured DOFs.
    lam_t : ndarray, shape (n_test,)
        Test eigenvalues.
    t : ndarray, shape (n_meas, n_test)
        Unit test shapes.
    s_lambda, s_phi : ndarray, shape (n_test,)
        From :func:`modal_weights`.

    Returns
    -------
    r_lambda : ndarray, shape (n_test,)
    r_phi : ndarray, shape (n_meas, n_test)
    msf : ndarray, shape (n_test,)
    mac : ndarray, shape (n_test,)
    """
    aa = np.sum(a**2, axis=0)
    at = np.sum(a * t, axis=0)
    msf = at / aa
    mac = at**2 / aa  # the test shapes have unit norm
    return (lam - lam_t) / s_lambda, (a * msf - t) / s_phi, msf, mac


def clustered_residuals(
    lam: np.ndarray, a: np.ndarray, lam_t: np.ndarray, t: np.ndarray,
    s_lambda: np.ndarray, s_phi: np.ndarray, clusters: Sequence = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`modal_residuals`, with each cluster of close modes fitted as one subspace.

    The members of a cluster (:class:`~bayesupdate.estimate.clusters.Cluster`)
    get :func:`~bayesupdate.estimate.clusters.cluster_residuals`: the sorted
    eigenvalues of its latent modes against its sorted test eigenvalues, and
    each test shape against its projection on their span.

    Parameters
    ----------
    lam : ndarray, shape (n_slots,)
        Model eigenvalues: the partner of each test mode first (n_test), then
        the clusters' extra modes.
    a : ndarray, shape (n_meas, n_slots)
        The same modes at the measured DOFs.
    lam_t, t, s_lambda, s_phi
        As in :func:`modal_residuals`.
    clusters : sequence of Cluster
        ``slots`` index ``lam`` and ``a``.

    Returns
    -------
    r_lambda, r_phi, msf, mac
        As in :func:`modal_residuals`; ``mac`` of a cluster member is its subspace MAC.
    """
    n_t = lam_t.size
    r_lambda, r_phi, msf, mac = modal_residuals(lam[:n_t], a[:, :n_t], lam_t, t, s_lambda,
                                                s_phi)
    for c in clusters:
        order = c.slots[np.argsort(lam[c.slots], kind="stable")]
        tt = c.tests
        r_lambda[tt], r_phi[:, tt], msf[tt], mac[tt], _ = cluster_residuals(
            lam[order], a[:, order], lam_t[tt], t[:, tt], s_lambda[tt], s_phi[tt])
    return r_lambda, r_phi, msf, mac


def modal_jacobian(
    a: np.ndarray, da: np.ndarray, dlam: np.ndarray, alpha: float, t: np.ndarray,
    s_lambda: float, s_phi: float,
) -> np.ndarray:
    """∂[r_λ; r_φ]/∂p of one test mode from the model mode's derivatives.

    ∂α = (∂aᵀt − 2 α aᵀ∂a) / aᵀa and ∂(α a) = ∂α a + α ∂a.

    Parameters
    ----------
    a : ndarray, shape (n_meas,)
        Model shape at the measured DOFs.
    da : ndarray, shape (n_meas, n_p)
        Its derivatives.
    dlam : ndarray, shape (n_p,)
        Eigenvalue derivatives, (rad/s)².
    alpha : float
        Modal scale factor.
    t : ndarray, shape (n_meas,)
        Unit test shape.
    s_lambda, s_phi : float
        Whitening standard deviations.

    Returns
    -------
    ndarray, shape (1 + n_meas, n_p)
    """
    dalpha = (da.T @ t - 2.0 * alpha * (da.T @ a)) / float(a @ a)
    return np.vstack([dlam[None, :] / s_lambda, (np.outer(a, dalpha) + alpha * da) / s_phi])


# ------------------------------------------------------------------ the fit
@dataclass
class ModalResiduals:
    """Modes fitted to the test modes at one parameter vector, and their whitened residuals.

    The fields shared by :class:`ModalFit` (eigen-solutions) and
    :class:`~bayesupdate.estimate.constrained.LatentFit` (latent modes).

    Attributes
    ----------
    p : ndarray, shape (n_p,)
    eigenvalues : ndarray
        Eigenvalues, (rad/s)² (:class:`ModalFit`: every flexible one computed,
        ascending, shape (n_model,); a latent fit: one per test mode).
    shapes : ndarray, shape (n_dof, len(eigenvalues))
        Their mass-normalized shapes.
    mac, msf : ndarray, shape (n_test,)
        MAC of each test mode with its partner at the measured DOFs, and the
        modal scale factor α_i (partner to unit test shape).
    r_lambda : ndarray, shape (n_test,)
        Whitened eigenvalue residuals.
    r_phi : ndarray, shape (n_meas, n_test)
        Whitened shape residuals.
    """

    p: np.ndarray
    eigenvalues: np.ndarray
    shapes: np.ndarray
    mac: np.ndarray
    msf: np.ndarray
    r_lambda: np.ndarray
    r_phi: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        """Stacked residual [r_λ,1, r_φ,1, r_λ,2, r_φ,2, ...], shape (n_test (1 + n_meas),)."""
        return np.vstack([self.r_lambda[None, :], self.r_phi]).T.ravel()

    @property
    def residual_norms(self) -> np.ndarray:
        """(r_λ,i² + ‖r_φ,i‖²)^½ per test mode, shape (n_test,)."""
        return np.sqrt(self.r_lambda**2 + np.sum(self.r_phi**2, axis=0))

    @property
    def n_profiled(self) -> int:
        """Data degrees of freedom the clusters' shape fits take, in all (0 without clusters)."""
        profiled = getattr(self, "profiled_by_mode", None)
        return 0 if profiled is None else int(np.sum(profiled))

    @property
    def misfit(self) -> float:
        """Σ_i (r_λ,i² + ‖r_φ,i‖²)."""
        return float(np.sum(self.r_lambda**2) + np.sum(self.r_phi**2))


@dataclass
class ModalFit(ModalResiduals):
    """Model modes paired with the test modes at one parameter vector.

    The fields of :class:`ModalResiduals`, and:

    Attributes
    ----------
    pairing : ndarray of int, shape (n_test,)
        0-based model mode paired with each test mode.
    jac : ndarray, shape (n_test (1 + n_meas), n_p) or None
        ∂r/∂p of :attr:`residual`, once computed.
    """

    pairing: np.ndarray
    jac: np.ndarray | None = None
    #: Model mode of each latent slot (the partners, then the clusters' twins).
    slots: np.ndarray | None = None
    #: Data degrees of freedom each mode's shape fit takes beyond one scale factor
    #: (``clusters.profiled_by_mode``), shape (n_test,); None: none.
    profiled_by_mode: np.ndarray | None = None


class _ModalProblem:
    """A model, test modes and their weights: model modes, pairing, residuals, Jacobian."""

    def __init__(self, model: ParametricModel, test: TestModes, n_extra_modes: int,
                 close_modes: bool = True):
        test.check_against(model.n_dof)
        self.close_modes = close_modes
        #: Clusters of close test modes (fixed at the first fit) and each one's extra modes.
        self.clusters: list | None = None
        if n_extra_modes < 0:
            raise ValueError(f"n_extra_modes must be >= 0, got {n_extra_modes}")
        self.model, self.test = model, test
        self.m = np.asarray(test.dofs, dtype=int)
        self.lam_t = test.eigenvalues
        self.t, self.s_lambda, self.s_phi, self.weights = modal_weights(test)
        n_t = test.n_modes
        self.n_candidates = n_t + int(n_extra_modes)
        self.n_solve = self.n_candidates + 1  # one more to check the gap above the highest
        n_flex = model.n_dof
        M = model.mass()
        # DOFs with a zero row of M: massless, no mode (a lower bound of n_massless)
        zero_rows = int(np.count_nonzero(abs(M).sum(axis=1) == 0))
        if self.n_solve > model.n_dof - 6 - zero_rows:  # count its modes once
            sol = solve_modes(model.stiffness(), M, 1)
            n_flex = model.n_dof - sol.n_rigid - sol.n_massless
        self.n_solve = min(self.n_solve, n_flex)
        self.n_candidates = min(self.n_candidates, self.n_solve)
        if self.n_candidates < n_t:
            raise EigensensitivityError(
                f"the model has {n_flex} flexible modes, fewer than the {n_t} test modes")
        self.n_eigensolutions = 0
        self.n_factorizations = 0

    def fit(self, p: np.ndarray) -> ModalFit:
        """Model modes at ``p``, paired to the test modes by MAC, and the residuals."""
        K, M = self.model.stiffness(p), self.model.mass(p)
        sol = solve_modes(K, M, self.n_solve)
        self.n_eigensolutions += 1
        lam, shapes = sol.eigenvalues, sol.shapes
        nc = self.n_candidates
        phi_m = shapes[self.m]
        f_t = self.test.frequencies_hz
        pairing = pair_modes(self.t, phi_m[:, :nc], f_t, sol.frequencies_hz[:nc],
                             frequency_weight=CLUSTER_FREQUENCY_WEIGHT if self.clusters else None)
        if np.any(pairing < 0):
            raise EigensensitivityError("a test mode found no model partner")
        slots = self._slots(pairing, lam[:nc])
        r_lambda, r_phi, msf, mac = clustered_residuals(
            lam[slots], phi_m[:, slots], self.lam_t, self.t, self.s_lambda, self.s_phi,
            self.clusters)
        return ModalFit(p=np.array(p, dtype=float), eigenvalues=lam, shapes=shapes, mac=mac,
                        msf=msf, r_lambda=r_lambda, r_phi=r_phi, pairing=slots[:pairing.size],
                        slots=slots, profiled_by_mode=profiled_by_mode(
                            self.clusters, self.test.n_modes,
                            bool(np.all(np.isfinite(self.s_phi)))))

    def _slots(self, pairing: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Model mode of each latent slot (:func:`~bayesupdate.estimate.clusters.model_slots`).

        The clusters are found at the first fit and kept.
        """
        if self.clusters is None:
            noise = None if self.test.perfect else self.s_lambda
            self.clusters = (model_clusters(self.lam_t, noise, pairing, lam, self.m.size)
                             if self.close_modes else [])
        return model_slots(self.clusters, pairing, lam)

    def jacobian(self, fit: ModalFit) -> None:
        """Fill ``fit.jac`` (Fox–Kapoor, Nelson and the MSF derivative)."""
        p = fit.p
        K, M = self.model.stiffness(p), self.model.mass(p)
        dK = self.model.stiffness_derivatives(p)
        dM = self.model.mass_derivatives(p)
        lam = fit.eigenvalues
        n_t, n_m, n_p = self.test.n_modes, self.m.size, self.model.n_params
        jac = np.zeros((n_t, 1 + n_m, n_p))
        in_cluster = np.zeros(n_t, dtype=bool)
        for c in self.clusters or ():
            modes = fit.slots[c.slots]
            modes = modes[np.argsort(lam[modes], kind="stable")]
            X = fit.shapes[:, modes]
            counter = [0]
            solvers = [ModeSolver(counter) for _ in modes]
            dmu, dX = cluster_derivatives(K, M, dK, dM, lam[modes], X, solvers, 1e-10)
            self.n_factorizations += counter[0]
            tt = c.tests
            chosen = chosen_ritz(lam[modes], self.lam_t[tt], self.s_lambda[tt])
            jac[tt] = cluster_jacobian(X[self.m], dX[:, self.m], dmu[chosen], self.t[:, tt],
                                       self.s_lambda[tt], self.s_phi[tt])
            in_cluster[tt] = True
        for i, j in enumerate(fit.pairing):
            if in_cluster[i]:
                continue
            self._check_distinct(i, int(j), lam)
            dlam, dphi = nelson_derivatives(K, M, float(lam[j]), fit.shapes[:, j], dK, dM)
            self.n_factorizations += 1
            jac[i] = modal_jacobian(fit.shapes[self.m, j], dphi[self.m], dlam, fit.msf[i],
                                    self.t[:, i], self.s_lambda[i], self.s_phi[i])
        fit.jac = jac.reshape(n_t * (1 + n_m), n_p)

    def _check_distinct(self, i: int, j: int, lam: np.ndarray) -> None:
        check_distinct(self.test.labels[i], j, lam)


def check_distinct(label: str, j: int, lam: np.ndarray) -> None:
    """Refuse a test mode paired with a repeated model eigenvalue (Nelson needs distinct ones).

    Parameters
    ----------
    label : str
        The test mode's name.
    j : int
        0-based index of its partner in ``lam``.
    lam : ndarray, shape (n_model,)
        The model's eigenvalues, ascending, (rad/s)².
    """
    for k in (j - 1, j + 1):
        if 0 <= k < lam.size and abs(lam[k] - lam[j]) <= REPEATED_RTOL * abs(lam[j]):
            raise EigensensitivityError(
                f"test mode {label} is paired with model mode {j + 1}, whose "
                f"eigenvalue is repeated (model modes {min(j, k) + 1} and {max(j, k) + 1} "
                f"differ by {abs(lam[k] - lam[j]) / abs(lam[j]):.2g} relative, below "
                f"{REPEATED_RTOL:g}); Nelson's eigenvector derivative needs distinct "
                "eigenvalues: drop one of these test modes or break the symmetry")


def _pairing_note(old: np.ndarray, new: np.ndarray, mac: np.ndarray, labels) -> str:
    changes = [f"test {labels[i]} -> model {new[i] + 1} (was {old[i] + 1}, MAC {mac[i]:.3f})"
               for i in range(new.size) if new[i] != old[i]]
    return "pairing changed: " + ", ".join(changes)


# ---------------------------------------------------------------- estimator
def update_eigensensitivity(
    model: ParametricModel,
    test: TestModes,
    *,
    max_iter: int = 50,
    tol: float = 1e-8,
    fixed: Sequence[str] | dict | None = None,
    start: np.ndarray | None = None,
    n_extra_modes: int = 4,
    keep_evaluation: bool = False,
    callback: Callable[[IterationRecord], None] | None = None,
    close_modes: bool = True,
) -> UpdateResult:
    """Update the parameters of ``model`` to ``test`` by inverse eigensensitivity.

    The peer of :func:`bayesupdate.estimate.update.update`: same inputs, same prior, same
    result type (``method="eigensensitivity"``, ``weighting="n/a"``), but the
    residuals are the differences between paired model and test eigenvalues
    and MSF-scaled mode shapes (module docstring).

    Parameters
    ----------
    model, test, max_iter, tol, fixed, start, callback
        As in :func:`~bayesupdate.estimate.update.update` (the test with both
        of A1/A2, or neither for perfect data with relative weights; ``max_iter``
        caps the Gauss–Newton iterations).
    n_extra_modes : int
        Model modes computed beyond the number of test modes, as candidates
        for the MAC pairing.
    close_modes : bool
        Fit clusters of close or repeated modes as subspaces
        (:mod:`bayesupdate.estimate.clusters`; ``diagnostics.clusters`` names them).
    keep_evaluation : bool
        Keep the final :class:`ModalFit` in ``diagnostics.fit``
        (``evaluation`` is always ``None``: there is no residual kernel).

    Returns
    -------
    UpdateResult
        ``diagnostics`` holds ``pairing`` (0-based model mode per test mode),
        ``mac``, ``model_frequencies_hz`` (paired), ``pairing_history`` (one
        array per iteration, the start first), ``mode_switches`` (tuples
        ``(iteration, test label, old model mode, new model mode)``, 1-based
        modes), ``weights``, ``eigensolutions`` and ``factorizations`` (counts).

    Raises
    ------
    EigensensitivityError
        Incomplete noise model, too few model modes, or a paired mode whose
        eigenvalue is repeated.
    """
    if fixed:
        model = fix_parameters(model, fixed, start)
    problem = _ModalProblem(model, test, n_extra_modes, close_modes)
    prec, t0, log = prior_in_t(model)
    p0 = model.initial
    positive = np.array([q.positive for q in model.parameters])

    def trial_fit(pp: np.ndarray, base: ModalFit) -> ModalFit | None:
        try:
            return problem.fit(pp)
        except ModalError:  # e.g. K not positive semi-definite far from p0
            return None

    p = p0.copy() if start is None else model.check_p(start).copy()
    fit = problem.fit(p)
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

    opt = levenberg_marquardt(fit, trial_fit, problem.jacobian, precision=prec, p0=t0,
                              positive=positive, max_iter=max_iter, tol=tol, callback=callback,
                              on_accept=on_accept, log=log)
    fit = opt.fit
    diagnostics = ModalDiagnostics(
        fit=fit if keep_evaluation else None,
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
