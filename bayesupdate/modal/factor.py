"""Sparse LU factors of symmetric matrices with a fill-reducing ordering chosen by pattern.

:func:`splu_symmetric` factors a symmetric (possibly indefinite) sparse matrix
with SuperLU, symmetric ordering and static pivoting, probe-checked; the
ordering (:func:`fill_reducing_ordering`) is METIS nested dissection
(:func:`nested_dissection`, by ``pymetis``) on 2-D-like patterns — shells,
double-layer grids, whose factors fill like a 2-D mesh — and SuperLU's
minimum degree on banded ones (towers), told apart by the mean front of the
reverse Cuthill–McKee order (:func:`mean_front`).  Used by the modal solvers,
the residual weightings and the latent-mode fits alike (issue 32).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["cholesky_available", "factor_definite", "fill_reducing_ordering", "mean_front",
           "nested_dissection", "splu_symmetric"]


class _ColumnSolver:
    """A SuperLU factorization whose multi-column solves run column by column.

    SciPy's SuperLU solves a wide block of right-hand sides several times
    slower than narrow ones; blocks of 8 columns were fastest at 10^4 DOFs
    (96 right-hand sides: 0.17 s in blocks of 8, 0.35 s one by one, 1.55 s
    in one block), so wide blocks are split into blocks of that width.
    """

    block = 8

    def __init__(self, lu, order: np.ndarray | None = None):
        self.lu = lu
        #: The factors are of A[order][:, order] (None: of A, SuperLU's own ordering).
        self.order = order

    @property
    def ordering(self) -> np.ndarray:
        """The symmetric fill-reducing ordering q of these factors (for :func:`splu_symmetric`).

        The factors are those of A[q][:, q]; another matrix of the same
        sparsity pattern factored in that order fills the same.
        """
        if self.order is not None:
            return self.order
        return np.argsort(self.lu.perm_c)

    def logabsdet(self) -> float:
        """log |det A| from the factors (L has a unit diagonal)."""
        return float(np.sum(np.log(np.abs(self.lu.U.diagonal()))))

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        q = self.order
        if q is not None:
            b = b[q]
        if b.ndim == 1:
            out = self.lu.solve(b)
        else:
            out = np.empty_like(b)
            for j in range(0, b.shape[1], self.block):
                out[:, j:j + self.block] = self.lu.solve(
                    np.asfortranarray(b[:, j:j + self.block]))
        if q is None:
            return out
        x = np.empty_like(out)
        x[q] = out
        return x


class _CholeskySolver:
    """A CHOLMOD supernodal Cholesky factor L Lᵀ = A[q][:, q] (scikit-sparse).

    Same interface as :class:`_ColumnSolver` (``solve``, ``ordering``,
    ``logabsdet``); it holds L alone, about half the memory of SuperLU's L
    and U of the same symmetric matrix.
    """

    def __init__(self, factor, order: np.ndarray):
        self.factor = factor
        #: The factor is of A[order][:, order].
        self.order = order

    @property
    def ordering(self) -> np.ndarray:
        """The symmetric ordering q of the factor (A[q][:, q] = L Lᵀ)."""
        return self.order

    def logabsdet(self) -> float:
        """log det A (= 2 Σ log L_ii, positive definite)."""
        return float(self.factor.logdet())

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        out = np.asarray(self.factor(np.ascontiguousarray(b[self.order])))
        x = np.empty_like(out)
        x[self.order] = out
        return x


#: Matrices from this many rows up are factored by CHOLMOD where it is installed; smaller
#: ones by SuperLU.  With CHOLMOD on every factor, the test suite (models of 10^2-10^4
#: DOFs, BLAS threads at their default) took 834 s on Python 3.11, against 537 s for the
#: same suite on 3.13 with SuperLU in the same CI run; its slowest test, a discovery
#: run, 155 s against 22 s.  The gain in time and memory is at 10^5 DOFs.
CHOLMOD_MIN_DOF = 20_000


def cholesky_available() -> bool:
    """Whether CHOLMOD (``scikit-sparse``, extra ``bayesupdate[cholmod]``) can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def factor_definite(A, *, ordering: np.ndarray | None = None,
                    min_dof: int | None = None):
    """Factor a symmetric matrix that should be positive definite (K − σM, σ below the band).

    With CHOLMOD installed (``scikit-sparse``), a supernodal Cholesky factor
    in the symmetric fill-reducing order of :func:`fill_reducing_ordering`
    (CHOLMOD's AMD where that is SuperLU's minimum degree).  On K of the
    99,798-DOF double-layer grid of ``benchmarks/bench_shell.py``, side by
    side with SuperLU in the same nested-dissection order (OpenBLAS, one
    thread): factor 2.5 s against 5.7 s, 16 solves 0.20 s against 0.49 s,
    0.22 GB against 0.96 GB.  Without CHOLMOD, or when A is not positive
    definite, or below ``min_dof`` rows, :func:`splu_symmetric`.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)
        Symmetric.
    ordering : ndarray of int, shape (n,), optional
        A symmetric ordering to reuse (the ``ordering`` of an earlier factor
        of the same pattern).
    min_dof : int, optional
        Rows from which CHOLMOD is used (default :data:`CHOLMOD_MIN_DOF`).

    Returns
    -------
    object with ``solve(b)`` (``b`` of shape (n,) or (n, k)), ``ordering`` and ``logabsdet()``
    """
    A = sp.csc_matrix(A)
    least = CHOLMOD_MIN_DOF if min_dof is None else int(min_dof)
    if A.shape[0] >= least and cholesky_available():
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, analyze, cholesky

        try:
            if ordering is None or ordering.size != A.shape[0]:
                ordering = fill_reducing_ordering(A)
                if ordering is None:
                    ordering = np.asarray(analyze(A, ordering_method="amd",
                                                  mode="supernodal").P(), dtype=int)
            q = np.asarray(ordering)
            factor = cholesky(sp.csc_matrix(A[q][:, q]), ordering_method="natural",
                              mode="supernodal")
            return _CholeskySolver(factor, q)
        except CholmodNotPositiveDefiniteError:
            pass
    return splu_symmetric(A, definite=True, ordering=ordering)


#: Columns with more than this many times √n entries (the borders of a bordered matrix) are
#: ordered last, outside the nested dissection (it would cut through them).
DENSE_FACTOR = 10.0
#: Mean RCM front, in units of √n, above which a pattern is ordered by nested dissection
#: (below it SuperLU's minimum degree ``MMD_AT_PLUS_A``).  Measured fronts/√n: frame
#: towers 2.1, 0.72, 0.23 at 10^3, 10^4, 10^5 DOFs; double-layer grids 2.5, 2.3, 2.3.
FRONT_RATIO = 1.0


def _dense_columns(S: sp.csr_matrix) -> np.ndarray:
    """Mask of the columns of a symmetric pattern with more than ``DENSE_FACTOR √n`` entries."""
    n = S.shape[0]
    return np.diff(S.indptr) > max(16.0, DENSE_FACTOR * np.sqrt(n))


def _pattern(A) -> sp.csr_matrix:
    """The pattern of A + Aᵀ + I as a CSR matrix of ones."""
    S = sp.csr_matrix(A)
    S = sp.csr_matrix((np.ones(S.nnz), S.indices, S.indptr), shape=S.shape)
    return sp.csr_matrix(S + S.T + sp.eye(S.shape[0], format="csr"))


def mean_front(A) -> float:
    """Mean front (envelope row width) of A's sparse part in reverse Cuthill–McKee order.

    The dense columns (:data:`DENSE_FACTOR`) are left out.  A banded,
    1-D-like graph (a tower) has a front independent of n; a 2-D-like one
    (a shell, a double-layer grid) a front growing like √n.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)

    Returns
    -------
    float
        Σᵢ (i − min{j : A_ij ≠ 0, j ≤ i}) / n, in rows.
    """
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    S = _pattern(A)
    keep = np.flatnonzero(~_dense_columns(S))
    S = sp.csr_matrix(S[keep][:, keep])
    if S.shape[0] == 0:
        return 0.0
    p = reverse_cuthill_mckee(S, symmetric_mode=True)
    P = sp.csr_matrix(S[p][:, p])
    rows = np.arange(P.shape[0])
    first = np.minimum.reduceat(P.indices, P.indptr[:-1])
    return float(np.sum(rows - np.minimum(first, rows))) / P.shape[0]


def fill_reducing_ordering(A) -> np.ndarray | None:
    """The symmetric ordering :func:`splu_symmetric` factors A in, or None for SuperLU's own.

    Nested dissection (:func:`nested_dissection`) where A's graph is 2-D-like
    (its :func:`mean_front` above ``FRONT_RATIO √n``); ``None`` (SuperLU's
    minimum degree on A + Aᵀ, ``MMD_AT_PLUS_A``) where it is banded.  Measured
    with ``benchmarks/bench_shell.py`` (refactor in a given ordering, nnz(L + U)):
    on the 99,798-DOF double-layer grid nested dissection 5.4 s, 4.6e7 against
    minimum degree 15.9 s, 1.0e8 (COLAMD 34 s, 1.4e8); on the 10^5-DOF frame
    tower minimum degree 0.67 s, 1.2e7 against nested dissection 0.94 s, 1.8e7.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)

    Returns
    -------
    ndarray of int, shape (n,), or None
    """
    n = A.shape[0]
    if n < 2 or mean_front(A) <= FRONT_RATIO * np.sqrt(n):
        return None
    return nested_dissection(A)


def nested_dissection(A) -> np.ndarray:
    """Symmetric fill-reducing ordering q of A's pattern by METIS nested dissection.

    METIS orders the graph of A + Aᵀ (compressing vertices of equal
    adjacency, such as the DOFs of a node, itself); the dense columns (more
    than ``DENSE_FACTOR √n`` entries, the borders −Mχ of a bordered matrix)
    are left out and ordered last.  Nested dissection is the
    ordering of a 2-D-like graph (a shell or a double-layer grid): on the
    99,798-DOF grid of ``benchmarks/bench_shell.py`` it fills half as much as
    SuperLU's minimum degree ``MMD_AT_PLUS_A`` (on a banded tower 1.5 times
    as much: :func:`fill_reducing_ordering` chooses).

    Parameters
    ----------
    A : sparse matrix, shape (n, n)

    Returns
    -------
    ndarray of int, shape (n,)
        q such that A[q][:, q] factors with little fill.

    Raises
    ------
    ImportError
        ``pymetis`` is not installed.
    """
    try:
        import pymetis
    except ImportError as err:
        raise ImportError("the nested-dissection ordering needs pymetis (a dependency of "
                          "bayesupdate): pip install pymetis") from err
    S = _pattern(A)
    dense = _dense_columns(S)
    keep = np.flatnonzero(~dense)
    S = sp.csr_matrix(S[keep][:, keep])
    S.setdiag(0.0)
    S.eliminate_zeros()
    # no vertex weights: with them METIS does not compress vertices of equal adjacency
    # (the DOFs of a node), and filled 10 % more on the 10^4-DOF double-layer grid
    order_sparse = np.arange(keep.size)
    if keep.size > 1:
        perm = pymetis.nested_dissection(pymetis.CSRAdjacency(S.indptr, S.indices))[0]
        order_sparse = np.asarray(perm, dtype=int)
    return np.concatenate([keep[order_sparse], np.flatnonzero(dense)])


def splu_symmetric(A, *, definite: bool = False, backward_tol: float = 1e-12,
                   componentwise: bool = False,
                   ordering: np.ndarray | None = None) -> _ColumnSolver:
    """Sparse LU of a symmetric matrix with a symmetric fill-reducing ordering.

    Static pivoting (no row interchanges, as in NASTRAN's LDLᵀ of K − σM)
    keeps the symmetric ordering and its small fill; when a pivot is too
    small, the factorization falls back to threshold partial pivoting.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)
        Symmetric (positive definite when ``definite``), non-singular.
    definite : bool
        Documentation only: the static-pivoting path is exact in exact
        arithmetic for a positive definite A, and usually adequate for the
        indefinite dynamic stiffness away from its eigenvalues.
    backward_tol : float
        Largest normwise backward error of a probe solve accepted from the
        static-pivoting factorization.
    componentwise : bool
        Also require the probe's componentwise (Oettli–Prager) backward error,
        max_i |r_i| / (|A||x| + |b|)_i, to be below ``backward_tol``: the
        normwise test, scaled by max|A| and Σ|x|, can pass a saddle-point
        factorization whose residual is 1e-3 of |A||x| in some rows.
    ordering : ndarray of int, shape (n,), optional
        A symmetric ordering to use instead of computing one (the
        ``ordering`` of an earlier factor of a matrix of the same pattern).
        On the 10^5-DOF frame tower the minimum-degree ordering was three
        quarters of the factorization's time (2.4 s against 0.64 s for the
        numeric factorization in a given order, the same fill).  Without it
        the ordering is :func:`fill_reducing_ordering`'s: nested dissection
        on 2-D-like patterns, SuperLU's minimum degree on banded ones.

    Returns
    -------
    object with ``solve(b)`` for ``b`` of shape (n,) or (n, k)
    """
    A = sp.csc_matrix(A)
    try:
        if ordering is None or ordering.size != A.shape[0]:
            ordering = fill_reducing_ordering(A)
        if ordering is not None:
            q = np.asarray(ordering)
            solver = _ColumnSolver(spla.splu(sp.csc_matrix(A[q][:, q]), permc_spec="NATURAL",
                                             diag_pivot_thresh=0.0,
                                             options={"SymmetricMode": True}), q)
        else:
            solver = _ColumnSolver(spla.splu(A, permc_spec="MMD_AT_PLUS_A",
                                             diag_pivot_thresh=0.0,
                                             options={"SymmetricMode": True}))
        probe = np.linspace(1.0, 2.0, A.shape[0])
        x = solver.solve(probe)
        # normwise backward error (Rigal-Gaches); independent of the conditioning of A
        scale = abs(A).max() * np.abs(x).sum() + np.abs(probe).max()
        err = np.abs(A @ x - probe).max() / scale
        if componentwise and np.all(np.isfinite(x)):
            row_scale = abs(A) @ np.abs(x) + np.abs(probe)
            err = max(err, float(np.max(np.abs(A @ x - probe) / row_scale)))
        if np.all(np.isfinite(x)) and err < backward_tol:
            return solver
    except RuntimeError:
        pass
    return _ColumnSolver(spla.splu(A))
