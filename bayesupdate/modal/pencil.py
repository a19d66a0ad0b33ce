"""Checks and dense solves of a matrix pencil (K, M) shared by the modal solvers.

:mod:`.eigen` and :mod:`.massless` both use them; they live here so that
neither imports the other's private names.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError

__all__ = ["PIVOT_TOL", "ModalError", "check_positive_definite", "dense_lowest", "is_definite"]

#: Smallest pivot of the Jacobi-scaled mass matrix accepted as positive.
PIVOT_TOL = 1e-12


class ModalError(InputError):
    """Matrices or arguments that the modal tools cannot use (one clear message)."""


def check_positive_definite(M: np.ndarray | sp.csr_matrix) -> None:
    """Raise ModalError("M is not positive definite") unless M is numerically SPD.

    M is scaled to unit diagonal (Jacobi) and factorized, densely by Cholesky or
    sparsely by CHOLMOD's Cholesky where it is installed, else by LDLᵀ-like LU with
    symmetric pivoting only; a failed factorization, a row interchange or a scaled
    pivot below 1e-12 means M is not positive definite.
    """
    d = M.diagonal()
    if np.any(d <= 0.0):
        bad = int(np.flatnonzero(d <= 0.0)[0])
        raise ModalError(
            f"M is not positive definite (diagonal entry {bad} is {d[bad]:.3g}; "
            "every DOF needs mass for this eigen-solution)"
        )
    s = 1.0 / np.sqrt(d)
    if sp.issparse(M):
        # the ordering of splu_symmetric (nested dissection on 2-D-like patterns, minimum
        # degree on banded ones): a consistent M has K's pattern, and on the 10^5-DOF
        # double-layer grid of benchmarks/bench_shell.py minimum degree filled twice as much
        from .factor import CHOLMOD_MIN_DOF, cholesky_available, fill_reducing_ordering

        Ms = sp.csc_matrix(sp.diags(s) @ M @ sp.diags(s))
        q = fill_reducing_ordering(Ms)
        if q is not None:
            Ms = sp.csc_matrix(Ms[q][:, q])
        if Ms.shape[0] >= CHOLMOD_MIN_DOF and cholesky_available():
            _cholmod_check(Ms, q)
            return
        try:
            lu = spla.splu(
                Ms,
                permc_spec="MMD_AT_PLUS_A" if q is None else "NATURAL",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as err:
            raise ModalError("M is not positive definite (singular factorization)") from err
        ok = np.array_equal(lu.perm_r, lu.perm_c)
        piv = lu.U.diagonal()
    else:
        Ms = M * s[:, None] * s[None, :]
        try:
            L = sla.cholesky(Ms, lower=True, check_finite=False)
        except np.linalg.LinAlgError as err:
            raise ModalError("M is not positive definite (Cholesky factorization failed)") from err
        ok = True
        piv = np.diag(L) ** 2
    if not ok or np.min(piv) <= PIVOT_TOL:
        raise ModalError("M is not positive definite (factorization has a non-positive pivot)")


def _cholmod_check(Ms: sp.csc_matrix, q: np.ndarray | None) -> None:
    """The pivots of CHOLMOD's Cholesky factor of the scaled M (in order ``q``, else AMD).

    Half the memory of SuperLU's LU of the same matrix: at 10^6 DOFs that LU of a
    consistent mass alone was about 11 GB (``benchmarks/README.md``).
    """
    from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

    try:
        factor = cholesky(Ms, ordering_method="natural" if q is not None else "amd",
                          mode="supernodal")
    except CholmodNotPositiveDefiniteError as err:
        raise ModalError("M is not positive definite (Cholesky factorization failed)") from err
    if np.min(factor.D()) <= PIVOT_TOL:
        raise ModalError("M is not positive definite (factorization has a non-positive pivot)")


def is_definite(M: np.ndarray | sp.csr_matrix) -> bool:
    """True when M is numerically positive definite (see :func:`check_positive_definite`)."""
    try:
        check_positive_definite(M)
    except ModalError:
        return False
    return True


def dense_lowest(K: np.ndarray, M: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``k`` eigenpairs of a dense pencil (LAPACK, subset by index)."""
    n = K.shape[0]
    k = min(k, n)
    return sla.eigh(K, M, subset_by_index=[0, k - 1], check_finite=False)
