"""The modal-data misfit: whitened eigenvalue and scaled-shape residuals, and their Jacobian.

For test mode i and its model (or latent) partner (eigenvalue λ, shape a at the
sensors):

* eigenvalue: r_λ,i = (λ − λ_E,i) / s_λ,i;
* shape: r_φ,i = (α_i a − t_i) / s_φ,i, with t_i the unit test shape and
  α_i = aᵀt_i / aᵀa the modal scale factor; ‖α a − t‖² = 1 − MAC.

A cluster of close or repeated test modes is fitted to a subspace instead
(:mod:`bayesupdate.modalfit.clusters`).  The whitening s_λ, s_φ are those of
:func:`bayesupdate.modalfit.data.modal_weights`.  This is the one definition of the
misfit that the default estimator, eigensensitivity, discovery and the modal density
evaluate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .clusters import cluster_residuals

__all__ = ["ModalResiduals", "clustered_residuals", "modal_jacobian", "modal_residuals"]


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

    The members of a cluster (:class:`~bayesupdate.modalfit.clusters.Cluster`)
    get :func:`~bayesupdate.modalfit.clusters.cluster_residuals`: the sorted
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



@dataclass
class ModalResiduals:
    """Modes fitted to the test modes at one parameter vector, and their whitened residuals.

    The fields shared by :class:`ModalFit` (eigen-solutions) and
    :class:`~bayesupdate.modalfit.latent.LatentFit` (latent modes).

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


