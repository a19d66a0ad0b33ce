"""The dense projector: least squares with explicit whitened operators (small models).

All test modes at once, on stacks of shape (k, n, c) for k modes, n DOFs and
c right-hand sides (Eq. 12 as normal equations, LAPACK dposv per mode), and
the null-space solve for a rank-deficient normal matrix.  Used by
:class:`~bayesupdate.kernel.residual.ResidualProblem` and by the condensed
projector's dense fallback (:mod:`.condensed`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..fem.dofs import ModelError

__all__ = ["NULL_PIVOT", "NULL_SV", "DenseStack", "NullSpaceSolve"]

_potrf, _potrs, _posv = sla.lapack.dpotrf, sla.lapack.dpotrs, sla.lapack.dposv


class DenseStack:
    """Least squares with explicit whitened operators (small models), all modes at once.

    ``split`` passes the measured and unmeasured columns (W Z_m, W Z_o) when
    the caller has them (shared by the stacks of one evaluation).  The normal
    matrices are factored by the first solve (LAPACK dposv: factor and solve
    in one call per mode); the identity projection of the Eq. 34 corrector is
    kept, so that the predictor's projection of φ_m reuses it.
    """

    def __init__(self, WZ: np.ndarray, q: np.ndarray, m: np.ndarray, o: np.ndarray,
                 split: tuple[np.ndarray, np.ndarray] | None = None):
        self.sq = np.sqrt(q)
        self.WZm, self.WZo = split if split is not None else (WZ[:, :, m], WZ[:, :, o])
        inv = 1.0 / self.sq[:, :, None]
        self.Am, self.Ao = self.WZm * inv, self.WZo * inv
        self.n_o = o.size
        self.N = np.matmul(np.swapaxes(self.Ao, 1, 2), self.Ao) if self.n_o else None
        self.L: list | None = None
        self._identity: tuple[np.ndarray, np.ndarray] | None = None

    def _factor(self, b: np.ndarray | None = None) -> np.ndarray | None:
        """Cholesky factors of N, one LAPACK call per mode (solving N x = b if given).

        A mode whose pivots show N numerically singular (a pivot below
        ``NULL_PIVOT`` of its diagonal, or a failed factorization) is checked
        by the SVD of its column-scaled Ẑ_o: when Ẑ_o has exact null directions
        (unmeasured DOFs the residual cannot see, e.g. the torsion of a straight
        free-free beam measured in translations, whose rigid rotation W = K⁺
        annihilates), that mode is solved by the pseudo-inverse (the
        minimum-norm φ_o: no component along the null directions).
        """
        self.L, out = [], []  # a loop over modes beats batched LU here
        for i, Ni in enumerate(self.N):
            # N is symmetric: its transpose is the Fortran-ordered view LAPACK takes uncopied
            if b is not None:
                c, x, info = _posv(Ni.T, b[i], lower=1)
            else:
                c, info = _potrf(Ni.T, lower=1, clean=0)
            if info != 0 or np.min(np.diag(c) ** 2 / np.diag(Ni)) < NULL_PIVOT:
                pinv = self._null_solver(i)
                if pinv is not None:
                    self.L.append(pinv)
                    if b is not None:
                        out.append(pinv.solve(b[i]))
                    continue
            if info != 0:
                # numerically rank-deficient Z_o (e.g. tiny residual weights): take the
                # minimum-norm-like solution of a slightly regularized normal matrix
                shift = 1e-10 * float(np.max(np.diag(Ni)))
                c, info = _potrf(Ni + shift * np.eye(Ni.shape[0]), lower=1, clean=0)
                if info != 0:
                    raise ModelError("the projection is singular: the unmeasured DOFs are not "
                                     "determined by the residual (Z_o has dependent columns)")
                if b is not None:
                    x = _potrs(c, b[i], lower=1)[0]
            self.L.append(c)
            if b is not None:
                out.append(x)
        return np.stack(out) if b is not None else None

    def _null_solver(self, i: int) -> NullSpaceSolve | None:
        """The pseudo-inverse of mode i's N if Ẑ_o has exact null directions, else None."""
        A = self.Ao[i]
        scale = np.linalg.norm(A, axis=0)
        if not np.all(scale > 0):       # a DOF with no stiffness and no mass: a model error
            return None
        s, vt = np.linalg.svd(A / scale, full_matrices=False)[1:]
        keep = s > NULL_SV * s[0]
        if np.all(keep):
            return None
        return NullSpaceSolve(self.N[i], scale, vt[keep].T, s[keep], vt[~keep].T)

    def _solve(self, b: np.ndarray) -> np.ndarray:
        if self.L is None:
            return self._factor(b)
        return np.stack([L.solve(bi) if isinstance(L, NullSpaceSolve)
                         else _potrs(L, bi, lower=1)[0] for L, bi in zip(self.L, b)])

    def project(self, Fm: np.ndarray, need_x: bool = True,
                identity: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """φ_o = P_o Fm and W Z [Fm; φ_o] for blocks Fm of shape (k, n_m, c).

        ``identity=True`` says that Fm is the identity (the corrector's P_i),
        which skips the products with it; its result is kept and a later call
        reuses it (the projection is linear in Fm).
        """
        if self._identity is not None and not identity:
            xI, yI = self._identity
            return np.matmul(xI, Fm), np.matmul(yI, Fm)
        WZm_F = self.WZm if identity else np.matmul(self.WZm, Fm)
        if self.n_o == 0:
            return np.zeros((Fm.shape[0], 0, Fm.shape[2])), WZm_F
        Am_F = self.Am if identity else np.matmul(self.Am, Fm)
        x = -self._solve(np.matmul(np.swapaxes(self.Ao, 1, 2), Am_F))
        y = WZm_F + np.matmul(self.WZo, x)
        if identity:
            self._identity = (x, y)
        return x, y

    def solve_N(self, h: np.ndarray) -> np.ndarray:
        """N⁻¹ h for every mode, N = Ẑ_oᵀẐ_o (h stacked over the modes)."""
        return self._solve(h) if self.n_o else h

    def logdet_N(self) -> np.ndarray:
        """log det N for every mode, shape (k,)."""
        if self.n_o == 0:
            return np.zeros(self.Ao.shape[0])
        if self.L is None:
            self._factor()
        return np.array([L.logdet if isinstance(L, NullSpaceSolve)
                         else 2.0 * np.sum(np.log(np.diag(L))) for L in self.L])

    def Ao_mul(self, x: np.ndarray) -> np.ndarray:
        """Ẑ_o x for every mode (x stacked over the modes)."""
        return np.matmul(self.Ao, x)

    def AoT_mul(self, r: np.ndarray) -> np.ndarray:
        """Ẑ_oᵀ r for every mode (r stacked over the modes)."""
        return np.matmul(np.swapaxes(self.Ao, 1, 2), r)


#: A Cholesky pivot of N below this fraction of its diagonal entry flags a possibly
#: singular N (exact null directions give ~1e-16; the examples' smallest is 2e-4).
NULL_PIVOT = 1e-12
#: Singular values of the column-scaled Ẑ_o below this fraction of the largest are
#: null directions (the rounding of W = K⁺ leaves them at ~1e-12; the examples' and
#: the cantilever's smallest are above 1e-5).
NULL_SV = 1e-9


class NullSpaceSolve:
    """N⁺ h for a rank-deficient N = Ẑ_oᵀẐ_o, from the SVD of the column-scaled Ẑ_o.

    With Ẑ_o C⁻¹ = U Σ Vᵀ (C the column norms, which make the threshold
    unit-free), a solution of N x = h is x = C⁻¹V Σ⁻² VᵀC⁻¹ h over the non-null
    singular values; the null directions Δ = C⁻¹V_null are then projected out
    (Euclidean), the rule of every kernel path: φ_o has no component along the
    directions that the residual cannot see.  The right-hand sides the kernel
    forms (Ẑ_oᵀ of something, or the coupling c) are orthogonal to Δ.
    ``logdet`` is log pdet N = log det(N + ΔΔᵀ), the product of its non-zero
    eigenvalues, so that the φ_o-marginal likelihood stays finite (the
    condensed path gives the same number through this class).
    """

    def __init__(self, N: np.ndarray, scale: np.ndarray, v: np.ndarray, s: np.ndarray,
                 v_null: np.ndarray):
        self.basis, self.s = v / scale[:, None], s
        self.null = np.linalg.qr(v_null / scale[:, None])[0]      # orthonormal Δ
        self.logdet = float(np.linalg.slogdet(N + self.null @ self.null.T)[1])

    def solve(self, h: np.ndarray) -> np.ndarray:
        """N⁺ h, the minimum-norm solution."""
        x = self.basis @ ((self.basis.T @ h) / (self.s**2)[:, None])
        return x - self.null @ (self.null.T @ x)
