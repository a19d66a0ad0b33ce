"""Eigenpair derivatives of one model mode: Fox–Kapoor, Nelson, modal expansion.

* Fox and Kapoor (AIAA J. 6(12), 1968): ∂λ/∂p_j = φᵀ(∂K_j − λ ∂M_j)φ for a
  mass-normalized φ;
* Nelson (AIAA J. 14(9), 1976): (K − λM) v_j = −(∂K_j − λ ∂M_j)φ + (∂λ/∂p_j) M φ
  with v_j,k = 0 at one DOF, ∂φ/∂p_j = v_j + c_j φ (sparse; one LU per mode);
* the complete modal expansion (Fox and Kapoor; dense models with every mode):
  ∂φ_g = Σ_{k≠g} φ_k φ_kᵀ F / (λ_g − λ_k) − ½ (φ_gᵀ ∂M φ_g) φ_g.

All need a distinct eigenvalue; :func:`check_distinct` refuses a repeated one by
name (clusters of close modes have derivatives of their own,
:func:`bayesupdate.modalfit.clusters.cluster_derivatives`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..modal.factor import splu_symmetric
from .data import ModalDataError

__all__ = ["REPEATED_RTOL", "check_distinct", "eigenvalue_derivatives",
           "expansion_derivatives", "nelson_derivatives"]

#: Relative eigenvalue gap |λ_j − λ_k| / λ_j below which a paired mode counts as repeated.
REPEATED_RTOL = 1e-6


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
    K, M, lam: float, phi: np.ndarray, dK: Sequence, dM: Sequence,
    ordering: np.ndarray | None = None,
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
    ordering : ndarray of int, shape (n_dof,), optional
        A symmetric fill-reducing ordering of K − λM's pattern (nested dissection
        of a shell-like model, :func:`~bayesupdate.modal.factor.fill_reducing_ordering`):
        the LU is then :func:`~bayesupdate.modal.factor.splu_symmetric`'s in that
        order.  Without it SuperLU's COLAMD (on banded models it fills less than
        minimum degree on A + Aᵀ, which filled a 3-D frame 20×; on a 3·10^4-DOF
        shell-like grid it took 5.7 s a factor).

    Returns
    -------
    dlam : ndarray, shape (n_p,)
        ∂λ/∂p_j (Fox–Kapoor).
    dphi : ndarray, shape (n_dof, n_p)
        ∂φ/∂p_j of the mass-normalized shape.

    Raises
    ------
    ModalDataError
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
        lu = (spla.splu(A.tocsc()) if ordering is None
              else splu_symmetric(A, backward_tol=1e-10, ordering=ordering))
    except RuntimeError:
        raise ModalDataError(
            f"Nelson's method: K - lambda M with DOF {k} removed is singular at lambda = "
            f"{lam:.6g}; the eigenvalue is repeated") from None
    F[k, :] = 0.0
    v = lu.solve(F) if n_p else np.zeros((n, 0))
    v[k, :] = 0.0
    if not np.all(np.isfinite(v)):
        raise ModalDataError(
            f"Nelson's method gave non-finite derivatives at lambda = {lam:.6g} "
            "(a repeated eigenvalue?)")
    c = -(Mphi @ v) - 0.5 * (phi @ dMphi)
    return dlam, v + np.outer(phi, c)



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
            raise ModalDataError(
                f"test mode {label} is paired with model mode {j + 1}, whose "
                f"eigenvalue is repeated (model modes {min(j, k) + 1} and {max(j, k) + 1} "
                f"differ by {abs(lam[k] - lam[j]) / abs(lam[j]):.2g} relative, below "
                f"{REPEATED_RTOL:g}); Nelson's eigenvector derivative needs distinct "
                "eigenvalues: drop one of these test modes or break the symmetry")




def expansion_derivatives(lam: np.ndarray, phi: np.ndarray, g: int, SK, SM, n_c: int
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of mode ``g`` by the complete modal expansion (a dense model, every mode).

    With F_j = (∂K_j − λ_g ∂M_j) φ_g and G = Φᵀ F: ∂λ_g = G_g (Fox–Kapoor) and
    ∂φ_g = Φ C with C_k = G_k / (λ_g − λ_k) for k ≠ g and C_g = −½ φ_gᵀ ∂M_j φ_g
    (which keeps φ_gᵀMφ_g = 1).

    Parameters
    ----------
    lam : ndarray, shape (n,)
        Every eigenvalue of the model, ascending, (rad/s)².
    phi : ndarray, shape (n_dof, n)
        Their mass-normalized shapes Φ.
    g : int
        The mode (index into ``lam``), distinct (:func:`check_distinct`).
    SK, SM : sparse matrix, shape (n_c n_dof, n_dof), or None
        ∂K/∂θ_j and ∂M/∂θ_j stacked by rows (None: all zero).
    n_c : int
        Number of θ_j.

    Returns
    -------
    dlam : ndarray, shape (n_c,)
        ∂λ_g/∂θ_j, (rad/s)² per unit of θ_j.
    C : ndarray, shape (n, n_c)
        Modal coordinates of ∂φ_g/∂θ_j (∂φ_g = Φ C).
    """
    n = phi.shape[0]
    lam_g, phi_g = float(lam[g]), phi[:, g]
    G = np.zeros((phi.shape[1], n_c))
    Fm = None
    if SK is not None:
        G += phi.T @ (SK @ phi_g).reshape(n_c, n).T
    if SM is not None:
        Fm = (SM @ phi_g).reshape(n_c, n)
        G -= lam_g * (phi.T @ Fm.T)
    dlam = G[g].copy()
    denom = lam_g - lam
    denom[g] = np.inf
    C = G / denom[:, None]
    C[g] = -0.5 * (Fm @ phi_g) if Fm is not None else 0.0
    return dlam, C
