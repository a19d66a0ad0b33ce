"""Model reduction to a kept DOF set: Guyan (static) and Craig–Bampton.

Both reductions partition the DOFs into the kept set m (for example the
measured DOFs) and the omitted set o, and project K and M on a basis T,

    K_r = Tᵀ K T,    M_r = Tᵀ M T.

Guyan (static) condensation (Guyan, AIAA J. 3(2), 1965) uses the constraint
modes Ψ = −K_oo⁻¹ K_om, T = [I; Ψ]; it is exact for static loads applied at
the kept DOFs, and exact for the eigenvalues when the omitted DOFs carry no
mass.  Craig–Bampton (Craig and Bampton, AIAA J. 6(7), 1968; the Hurty/
Craig–Bampton reduction the paper suggests in Sec. IV) adds the lowest
fixed-interface modes Φ of (K_oo, M_oo), mass-normalized, as generalized DOFs,
T = [[I, 0], [Ψ, Φ]], so that the reduced model also predicts the lower modes
of the full one.  Rows of T are in the original DOF order; the first
``len(kept)`` reduced coordinates are the kept physical DOFs in the order given.

K_oo is factorized once by sparse LU (``scipy.sparse.linalg.splu``) after a
symmetric Jacobi scaling, which makes the singularity test independent of units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .eigen import (
    ModalError,
    check_pair,
    mass_normalize,
    sign_convention,
    sparse_lowest,
)
from .pencil import check_positive_definite as _check_positive_definite

__all__ = ["ReducedModel", "craig_bampton", "guyan"]

#: Smallest pivot of the Jacobi-scaled K_oo accepted as non-singular.
_SINGULAR_TOL = 1e-12


@dataclass(frozen=True)
class ReducedModel:
    """A reduced stiffness and mass pair and its transformation.

    Parameters
    ----------
    K : ndarray, shape (r, r)
        Reduced stiffness Tᵀ K T (symmetric).
    M : ndarray, shape (r, r)
        Reduced mass Tᵀ M T (symmetric).
    T : ndarray, shape (n_dof, r)
        Transformation from reduced to physical coordinates, u = T q.
    kept : ndarray of int, shape (n_kept,)
        Kept physical DOFs; reduced coordinate i is DOF ``kept[i]`` for
        i < n_kept (T[kept[i], i] = 1).
    n_generalized : int
        Number of generalized (fixed-interface modal) coordinates, r − n_kept
        (0 for Guyan).
    fixed_interface_eigenvalues : ndarray, shape (n_generalized,)
        Eigenvalues of the fixed-interface modes, (rad/s)², ascending.
    """

    K: np.ndarray
    M: np.ndarray
    T: np.ndarray
    kept: np.ndarray
    n_generalized: int
    fixed_interface_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def expand(self, q: np.ndarray) -> np.ndarray:
        """Physical displacements u = T q.

        Parameters
        ----------
        q : ndarray, shape (r,) or (r, k)
            Reduced coordinates (for example reduced-model mode shapes).

        Returns
        -------
        ndarray, shape (n_dof,) or (n_dof, k)
            The same vectors on all DOFs.
        """
        return self.T @ np.asarray(q)


def _check_kept(kept: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate kept DOF indices; return them and the sorted omitted set."""
    arr = np.atleast_1d(np.asarray(kept))
    if arr.ndim != 1 or arr.size == 0:
        raise ModalError("kept must be a non-empty 1-D list of DOF indices")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ModalError(f"kept must hold integer DOF indices, got dtype {arr.dtype}")
    if arr.min() < 0 or arr.max() >= n:
        bad = arr[(arr < 0) | (arr >= n)][0]
        raise ModalError(f"kept DOF index {int(bad)} is out of range [0, {n - 1}]")
    uniq, counts = np.unique(arr, return_counts=True)
    if np.any(counts > 1):
        raise ModalError(f"kept DOF index {int(uniq[counts > 1][0])} is listed more than once")
    mask = np.ones(n, dtype=bool)
    mask[arr] = False
    return arr.astype(int), np.flatnonzero(mask)


class _OmittedSolver:
    """Sparse LU of the Jacobi-scaled K_oo, with a singularity check."""

    def __init__(self, Koo: sp.csr_matrix) -> None:
        d = Koo.diagonal()
        msg = "K_oo is singular: the omitted DOFs are not restrained by the kept set"
        if np.any(d <= 0.0):
            raise ModalError(f"{msg} (an omitted DOF has no stiffness)")
        self.s = 1.0 / np.sqrt(d)
        S = sp.diags(self.s)
        try:
            self.lu = spla.splu(sp.csc_matrix(S @ Koo @ S))
        except RuntimeError as err:
            raise ModalError(msg) from err
        piv = np.abs(self.lu.U.diagonal())
        if piv.min() <= _SINGULAR_TOL * piv.max():
            raise ModalError(f"{msg} (smallest scaled pivot {piv.min():.3g})")
        self.n = Koo.shape[0]

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve K_oo x = b for b of shape (n_o,) or (n_o, k)."""
        s = self.s if b.ndim == 1 else self.s[:, None]
        return s * self.lu.solve(np.ascontiguousarray(s * b))

    def operator(self) -> spla.LinearOperator:
        """K_oo⁻¹ as a LinearOperator."""
        return spla.LinearOperator((self.n, self.n), matvec=self.solve, dtype=float)


def _partition(K: sp.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> sp.csr_matrix:
    return K[rows][:, cols]


def _project(A: sp.csr_matrix, T: np.ndarray) -> np.ndarray:
    """Symmetric Tᵀ A T."""
    r = T.T @ (A @ T)
    return 0.5 * (r + r.T)


def _constraint_modes(
    Kc: sp.csr_matrix, kept: np.ndarray, omit: np.ndarray
) -> tuple[_OmittedSolver | None, np.ndarray]:
    """Factor K_oo and return Ψ = −K_oo⁻¹ K_om, shape (n_o, n_kept)."""
    if omit.size == 0:
        return None, np.zeros((0, kept.size))
    solver = _OmittedSolver(_partition(Kc, omit, omit))
    Kom = _partition(Kc, omit, kept).toarray()
    return solver, -solver.solve(Kom)


def guyan(
    K: np.ndarray | sp.spmatrix, M: np.ndarray | sp.spmatrix, kept: np.ndarray
) -> ReducedModel:
    """Guyan (static) reduction of K, M to the kept DOFs.

    T = [I; −K_oo⁻¹ K_om] (rows in the original DOF order), K_r = Tᵀ K T,
    M_r = Tᵀ M T.  Exact for static loads at the kept DOFs: K_r⁻¹ f_m equals the
    full static solution at the kept DOFs.

    Parameters
    ----------
    K : ndarray or sparse matrix, shape (n_dof, n_dof)
        Stiffness matrix (symmetric).
    M : ndarray or sparse matrix, shape (n_dof, n_dof)
        Mass matrix (symmetric; may be singular, e.g. massless omitted DOFs).
    kept : array_like of int, shape (n_kept,)
        Kept DOF indices, distinct; their order is the order of the reduced DOFs.

    Returns
    -------
    ReducedModel
        With ``K``, ``M`` of shape (n_kept, n_kept), ``T`` of shape
        (n_dof, n_kept) and ``n_generalized = 0``.

    Raises
    ------
    ModalError
        On invalid matrices, kept indices out of range or repeated, or a
        singular K_oo ("the omitted DOFs are not restrained by the kept set").
    """
    Kc, Mc = check_pair(K, M)
    Kc, Mc = sp.csr_matrix(Kc), sp.csr_matrix(Mc)
    n = Kc.shape[0]
    kept_arr, omit = _check_kept(kept, n)
    _, psi = _constraint_modes(Kc, kept_arr, omit)
    T = np.zeros((n, kept_arr.size))
    T[kept_arr, np.arange(kept_arr.size)] = 1.0
    T[omit, :] = psi
    return ReducedModel(K=_project(Kc, T), M=_project(Mc, T), T=T, kept=kept_arr, n_generalized=0)


def _fixed_interface_modes(
    Koo: sp.csr_matrix,
    Moo: sp.csr_matrix,
    solver: _OmittedSolver,
    n_modes: int,
    dense_threshold: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``n_modes`` eigenpairs of (K_oo, M_oo), mass-normalized, ascending."""
    n_o = Koo.shape[0]
    if n_o > dense_threshold and n_modes < n_o - 1:
        lam, phi = sparse_lowest(Koo, Moo, n_modes, 0.0, op_inv=solver.operator())
    else:
        Kd, Md = Koo.toarray(), Moo.toarray()
        try:
            _check_positive_definite(Md)
            lam, phi = sla.eigh(Kd, Md, subset_by_index=[0, n_modes - 1])
        except ModalError:
            # Massless omitted DOFs: K_oo is positive definite, so solve
            # M φ = μ K φ for the largest μ = 1/λ instead (μ ≈ 0 is a massless mode).
            mu, phi = sla.eigh(Md, Kd, subset_by_index=[n_o - n_modes, n_o - 1])
            mu, phi = mu[::-1], phi[:, ::-1]
            n_fin = int(np.count_nonzero(mu > _SINGULAR_TOL * max(mu[0], 0.0)))
            if n_fin < n_modes:
                raise ModalError(
                    f"the omitted DOFs have only {n_fin} fixed-interface modes of finite "
                    f"frequency (massless DOFs), {n_modes} requested"
                ) from None
            lam = 1.0 / mu
    phi = sign_convention(mass_normalize(phi, Moo))
    return lam, phi


def craig_bampton(
    K: np.ndarray | sp.spmatrix,
    M: np.ndarray | sp.spmatrix,
    kept: np.ndarray,
    n_modes: int,
    *,
    dense_threshold: int = 600,
) -> ReducedModel:
    """Craig–Bampton reduction: constraint modes plus fixed-interface modes.

    T = [[I, 0], [Ψ, Φ]] with Ψ = −K_oo⁻¹ K_om and Φ the lowest ``n_modes``
    eigenvectors of K_oo Φ = M_oo Φ Λ, mass-normalized (Φᵀ M_oo Φ = I), so the
    modal block of K_r is Λ and that of M_r is I (Sec. IV of the paper; Craig and
    Bampton 1968).  With ``n_modes = 0`` this is the Guyan reduction; with every
    omitted mode it is an exact change of basis.

    Parameters
    ----------
    K : ndarray or sparse matrix, shape (n_dof, n_dof)
        Stiffness matrix (symmetric).
    M : ndarray or sparse matrix, shape (n_dof, n_dof)
        Mass matrix (symmetric).
    kept : array_like of int, shape (n_kept,)
        Kept (interface or measured) DOF indices, distinct, in reduced order.
    n_modes : int
        Number of fixed-interface modes, 0 <= n_modes <= n_dof − n_kept.
    dense_threshold : int, optional
        The fixed-interface eigenproblem is solved densely when it has at most
        this many DOFs, else by sparse shift-invert Lanczos about 0 reusing the
        LU factors of K_oo.

    Returns
    -------
    ReducedModel
        With ``K``, ``M`` of shape (n_kept + n_modes,) * 2, ``T`` of shape
        (n_dof, n_kept + n_modes), ``n_generalized = n_modes`` and the
        fixed-interface eigenvalues, (rad/s)².

    Raises
    ------
    ModalError
        As :func:`guyan`, and for an invalid ``n_modes``.
    """
    Kc, Mc = check_pair(K, M)
    Kc, Mc = sp.csr_matrix(Kc), sp.csr_matrix(Mc)
    n = Kc.shape[0]
    kept_arr, omit = _check_kept(kept, n)
    if isinstance(n_modes, bool) or not isinstance(n_modes, int | np.integer):
        raise ModalError(f"n_modes must be an integer, got {n_modes!r}")
    n_modes = int(n_modes)
    if not 0 <= n_modes <= omit.size:
        raise ModalError(
            f"n_modes = {n_modes} must be between 0 and the number of omitted DOFs ({omit.size})"
        )
    solver, psi = _constraint_modes(Kc, kept_arr, omit)
    nk = kept_arr.size
    T = np.zeros((n, nk + n_modes))
    T[kept_arr, np.arange(nk)] = 1.0
    T[omit, :nk] = psi
    lam = np.zeros(0)
    if n_modes and solver is not None:
        lam, phi = _fixed_interface_modes(
            _partition(Kc, omit, omit), _partition(Mc, omit, omit), solver, n_modes, dense_threshold
        )
        T[omit, nk:] = phi
    return ReducedModel(
        K=_project(Kc, T),
        M=_project(Mc, T),
        T=T,
        kept=kept_arr,
        n_generalized=n_modes,
        fixed_interface_eigenvalues=lam,
    )
