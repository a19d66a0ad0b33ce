"""One sparse factor for every latent mode: a deflated preconditioner of the bordered matrices.

A lone latent mode (λ̃, χ) solves with its bordered matrix
A = [[K − λ̃M, −Mχ], [−χᵀM, 0]] (:mod:`bayesupdate.modalfit.bordered`).  With
one sparse LU per mode, the 12 modes of a 10^5-DOF shell-like grid held 12
factors of about 0.5 GB each.  If (θ_j, d_j) were the exact eigenpairs of
(K, M), A would have the exact inverse

    μ = −χᵀb,   b' = b + Mχ μ,
    x = −c χ + Σ_{j ≠ i} d_j (d_jᵀ b') / (θ_j − λ̃)          (all modes j),

for A [x; μ] = [b; c].  The preconditioner here keeps the sum over a small
basis D of Rayleigh–Ritz vectors (the latent modes themselves) and replaces
the rest of the spectrum by one factor F of K₀ − σM₀, made once:

    x ≈ −c χ + D_{≠i} W (Dᵀ b') + Q F⁻¹ Qᵀ b',   Q = I − D DᵀM,

W = diag(1/(θ_j − λ̃)).  On the complement of D the preconditioned operator
has the eigenvalues (μ_j − σ)/(μ_j − λ̃) of the modes not in D: near 1 for the
many modes far above the band, a few outliers for unmeasured modes inside it
(a GMRES iteration each) and, as the parameters move from where F was made, a
perturbation of the size of the stiffness change.  Right-preconditioned GMRES
(:func:`~bayesupdate.modalfit.krylov.gmres_columns`) makes the solves exact to the
tolerance asked; the factor is made again at the current parameters when GMRES
does not converge within :data:`KRYLOV_MAX` iterations.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..modal.factor import factor_definite
from .krylov import gmres_columns

__all__ = ["KRYLOV_MAX", "SHARED_MIN_DOF", "ModeBlock", "SharedFactor"]

#: GMRES iterations with the shared preconditioner before its factor is made again.
KRYLOV_MAX = 30
#: Relative residual of a Newton step solved with the shared factor (an inexact Newton
#: forcing term: each step gains about four digits, each solve a few GMRES iterations).
SHARED_FORCING = 1e-4
#: Bytes the Krylov bases of one block solve may take (columns beyond go to a next block).
KRYLOV_MEMORY = 2**30
#: Relative residual accepted where GMRES stalls above the tolerance asked (the floor of
#: the arithmetic: 1e-10 is below it on many models, as for a direct solve; the
#: one-LU-per-mode solver accepts stalls up to the same level, ``bordered.MAX_FLOOR``).
STALL_FLOOR = 1e-8
#: Models of at least this many DOFs share one factor among their lone latent modes by
#: default (smaller ones keep one LU per mode: cheap, and the fewest Krylov iterations).
SHARED_MIN_DOF = 20_000


class SharedFactor:
    """One LU of K − σM and a Ritz basis of the latent modes, shared by their solvers.

    Parameters
    ----------
    counter : list of int
        ``[n]``, the problem's count of sparse factorizations (incremented here).
    sigma : float
        Shift of the factor, (rad/s)²: below the band of the modes (the start's
        is half the lowest test eigenvalue).
    """

    def __init__(self, counter: list[int], sigma: float):
        self.counter = counter
        self.lu = None
        self.ordering = None
        #: p at which the factor was made (``None``: not yet).
        self.p: np.ndarray | None = None
        self.basis: np.ndarray | None = None  # D, shape (n_dof, s), DᵀMD = I
        self.m_basis: np.ndarray | None = None  # M D
        self.theta: np.ndarray | None = None  # Ritz values, shape (s,)
        #: Vectors added to every basis, shape (n_dof, e): the start's Ritz vectors of the
        #: modes just above the band, which would otherwise be GMRES's largest outliers.
        self.extra: np.ndarray | None = None
        self.sigma = float(sigma)
        #: (K, M, p) of the current basis: where a factor is made again.
        self._current: tuple | None = None

    def set_factor(self, lu, p: np.ndarray) -> None:
        """Adopt ``lu``, a factor of K(p) − σM(p) made elsewhere (the start's)."""
        self.lu, self.p = lu, np.array(p, dtype=float)
        if self.ordering is None:
            self.ordering = getattr(lu, "ordering", None)

    def refactor(self) -> bool:
        """Make the factor again where the basis was set (the ordering is reused).

        Returns
        -------
        bool
            False where the factor already is at those parameters (nothing to gain).
        """
        if self._current is None:
            return False
        K, M, p = self._current
        if self.p is not None and np.array_equal(self.p, p):
            return False
        self.lu = factor_definite(K - self.sigma * M, ordering=self.ordering)
        if self.ordering is None:
            self.ordering = self.lu.ordering
        self.p = np.array(p, dtype=float)
        self.counter[0] += 1
        return True

    def set_basis(self, K, M, shapes: np.ndarray, p: np.ndarray) -> None:
        """The Rayleigh–Ritz basis of span(``shapes``) on (K(p), M(p)), shape (n_dof, s)."""
        self._current = (K, M, np.array(p, dtype=float))
        if self.extra is not None:
            shapes = np.hstack([shapes, self.extra])
        pairs = _rayleigh_ritz(K, M, shapes)
        if pairs is None:
            self.basis = None
            return
        self.theta, self.basis, self.m_basis = pairs

    def refine_extra(self, K, M, shapes: np.ndarray, sweeps: int) -> None:
        """Sharpen :attr:`extra` by block inverse iteration with the factor.

        Y ← (K − σM)⁻¹ M Y on Y = [``shapes``, extra], ``sweeps`` times, then
        Rayleigh–Ritz on span(Y): the Ritz vectors that are not the latent modes
        (each latent mode takes the one it overlaps most in the mass inner
        product) become the extra vectors, lowest first.  They converge to the
        modes next to the band, unmeasured ones inside it included, which are the
        largest outliers of the preconditioned operator.  With accurate ones,
        the GMRES iterations of a 10^4-DOF grid's Newton steps fell from 10–13 to 4–5.
        """
        if self.extra is None or self.lu is None or not self.extra.shape[1]:
            return
        Y = np.hstack([shapes, self.extra])
        for _ in range(sweeps):
            Y = self.lu.solve(np.asfortranarray(M @ Y)).reshape(Y.shape)
            Y /= np.maximum(np.linalg.norm(Y, axis=0), 1e-300)
        pairs = _rayleigh_ritz(K, M, Y)
        if pairs is None:
            return
        theta, ritz, m_ritz = pairs
        overlap = np.abs(m_ritz.T @ shapes)  # (Ritz vectors, latent modes)
        taken = set()
        for i in np.argsort(-overlap.max(axis=0)):
            order = np.argsort(-overlap[:, i])
            taken.add(int(next(j for j in order if j not in taken)))
        rest = [j for j in range(theta.size) if j not in taken]
        self.extra = ritz[:, rest[:self.extra.shape[1]]]

    def block(self, K, M, lam: np.ndarray, chi: np.ndarray, Mchi: np.ndarray) -> ModeBlock:
        """Bordered matrices and preconditioners of modes λ̃ (k,), χ (n_dof, k)."""
        return ModeBlock(self, K, M, lam, chi, Mchi)

    def solve_block(self, block: ModeBlock, B: np.ndarray, mode_of: np.ndarray, rtol: float,
                    x0: np.ndarray | None = None) -> np.ndarray | None:
        """X with ‖b_j − A_{m(j)} x_j‖ ≤ rtol ‖b_j‖ for every column j, by GMRES in lockstep.

        Parameters
        ----------
        block : ModeBlock
        B : ndarray, shape (n_dof + 1, k)
        mode_of : ndarray of int, shape (k,)
            m(j), the mode (column of ``block``) whose bordered matrix column j solves with.
        rtol : float
        x0 : ndarray, shape (n_dof + 1, k), optional
            Start of GMRES (the derivatives at the previous estimate).

        Returns
        -------
        ndarray or None
            ``None`` where GMRES does not converge, also with a new factor.
        """
        if self.basis is None or (self.lu is None and not self.refactor()):
            return None
        starts = np.zeros_like(B) if x0 is None else x0
        width = max(1, int(KRYLOV_MEMORY // (8 * (KRYLOV_MAX + 1) * B.shape[0])))
        out = np.empty_like(B)
        for first in range(0, B.shape[1], width):
            part = slice(first, first + width)
            x = self._solve_part(block, B[:, part], mode_of[part], rtol, starts[:, part])
            if x is None:
                return None
            out[:, part] = x
        return out

    def _solve_part(self, block, B, mode_of, rtol, x0) -> np.ndarray | None:
        for attempt in range(2):
            found = gmres_columns(lambda Z, cols: block.apply(Z, mode_of[cols]),
                                  lambda V, cols: block.precondition(V, mode_of[cols]),
                                  B, x0, rtol, KRYLOV_MAX, STALL_FLOOR)
            if found is not None:
                return found[0]
            if attempt or not self.refactor():
                break
        return None

    def solve(self, A, b: np.ndarray, rtol: float, mode: tuple,
              x0: np.ndarray | None = None) -> np.ndarray | None:
        """:meth:`solve_block` for one mode (λ̃, χ, Mχ) = ``mode``, b of shape (n_dof + 1[, k])."""
        lam, chi, Mchi = mode
        if self.basis is None:
            return None
        block = ModeBlock(self, A, None, np.array([lam]), chi[:, None], Mchi[:, None])
        cols = b.reshape(b.shape[0], -1)
        out = self.solve_block(block, cols, np.zeros(cols.shape[1], dtype=int), rtol,
                               None if x0 is None else x0.reshape(cols.shape))
        return None if out is None else out.reshape(b.shape)


def _rayleigh_ritz(K, M, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Ritz values θ (s,), M-orthonormal Ritz vectors D and M D (n_dof, s) of (K, M) on span(Y)."""
    Q, _ = np.linalg.qr(Y)
    MQ = np.asarray(M @ Q)
    Kr, Mr = Q.T @ np.asarray(K @ Q), Q.T @ MQ
    try:
        theta, V = sla.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    except (np.linalg.LinAlgError, ValueError):
        return None
    return theta, Q @ V, MQ @ V


class ModeBlock:
    """Bordered matrices A_k = [[K − λ̃_k M, −Mχ_k], [−χ_kᵀM, 0]] and their preconditioners.

    ``apply(Z, modes)`` and ``precondition(V, modes)``: A_{m_j} z_j and the
    deflated approximate inverse (module docstring) for the columns of a block,
    shape (n_dof + 1, len(modes)), column j with mode m_j; the shared factor
    solves all columns at once.

    Parameters
    ----------
    shared : SharedFactor
        With its basis set.
    K, M : sparse matrix, shape (n_dof, n_dof)
        (Or K: one mode's bordered matrix, M: ``None``.)
    lam : ndarray, shape (k,)
    chi, Mchi : ndarray, shape (n_dof, k)
    """

    def __init__(self, shared: SharedFactor, K, M, lam: np.ndarray, chi: np.ndarray,
                 Mchi: np.ndarray):
        self.shared, self.K, self.M = shared, K, M
        self.lam, self.chi, self.mchi = lam, chi, Mchi
        D, theta = shared.basis, shared.theta
        gap = theta[:, None] - lam[None, :]
        # the basis vector of each mode itself (the one χ lies along) is left out
        own = np.argmax(np.abs(D.T @ Mchi), axis=0)
        gap[own, np.arange(lam.size)] = np.inf
        self.weight = 1.0 / np.where(np.abs(gap) > 1e-300, gap, 1e-300)  # (s, k)

    def apply(self, Z: np.ndarray, modes: np.ndarray) -> np.ndarray:
        """A_{m_j} z_j for the columns of Z, shape (n_dof + 1, len(modes))."""
        if self.M is None:  # one mode, its bordered matrix given
            return np.asarray(self.K @ Z)
        n = self.chi.shape[0]
        x, mu = Z[:n], Z[n]
        top = (np.asarray(self.K @ x) - np.asarray(self.M @ x) * self.lam[modes]
               - self.mchi[:, modes] * mu)
        return np.vstack([top, -np.einsum("ij,ij->j", self.mchi[:, modes], x)])

    def precondition(self, V: np.ndarray, modes: np.ndarray) -> np.ndarray:
        """P_{m_j}⁻¹ v_j for the columns of V, shape (n_dof + 1, len(modes)); one factor solve."""
        n = self.chi.shape[0]
        s = self.shared
        b, c = V[:n], V[n]
        chi, mchi = self.chi[:, modes], self.mchi[:, modes]
        mu = -np.einsum("ij,ij->j", chi, b)
        b1 = b + mchi * mu
        coef = s.basis.T @ b1
        y = s.lu.solve(np.asfortranarray(b1 - s.m_basis @ coef)).reshape(n, -1)
        y = y - s.basis @ (s.m_basis.T @ y)
        x = y + s.basis @ (self.weight[:, modes] * coef) - chi * c
        return np.vstack([x, mu])


def newton_together(K, M, lam: np.ndarray, chi: np.ndarray, max_steps: int,
                    shared: SharedFactor, tol: float) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray, int]:
    """Newton steps on the constraints of several lone modes at once, by the shared factor.

    The steps of :func:`~bayesupdate.modalfit.bordered.newton_on_constraint`
    (A_k [δχ_k; δλ̃_k] = −[(K − λ̃_k M)χ_k; ½(1 − χ_kᵀMχ_k)], to the relative
    residual the forcing term :data:`SHARED_FORCING`), every mode's step in one
    :meth:`SharedFactor.solve_block`.  A mode leaves the block when its
    constraint meets ``tol``, when it stalls (the residual falls by less than
    half), or after ``max_steps``.

    Parameters
    ----------
    K, M : sparse matrix, shape (n_dof, n_dof)
    lam : ndarray, shape (k,)
    chi : ndarray, shape (n_dof, k)
        Start, modified in place.
    max_steps : int
    shared : SharedFactor
        With its basis set.
    tol : float

    Returns
    -------
    lam, chi : ndarray
    constraint : ndarray, shape (k,)
        Relative constraint residual of each mode (as ``bordered.relative_constraint``).
    steps : int
        Newton steps summed over the modes.
    """
    lam = np.array(lam, dtype=float)
    n, k = chi.shape
    abs_k, abs_m = abs(K), abs(M)
    prev = np.full(k, np.inf)
    rel = np.full(k, np.inf)
    active = np.ones(k, dtype=bool)
    steps = 0
    for step in range(max_steps + 1):
        idx = np.flatnonzero(active)
        X = chi[:, idx]
        KX, MX = np.asarray(K @ X), np.asarray(M @ X)
        R = KX - MX * lam[idx]
        A_ = np.abs(X)
        scale = (np.linalg.norm(np.asarray(abs_k @ A_), axis=0)
                 + np.abs(lam[idx]) * np.linalg.norm(np.asarray(abs_m @ A_), axis=0))
        rel[idx] = np.linalg.norm(R, axis=0) / np.maximum(scale, 1e-300)
        norm_err = 0.5 * (1.0 - np.einsum("ij,ij->j", X, MX))
        done = (((rel[idx] < tol) & (np.abs(norm_err) < tol)) | (rel[idx] > 0.5 * prev[idx])
                | (step == max_steps))
        active[idx[done]] = False
        keep = ~done
        if not keep.any():
            break
        idx, R, MX, norm_err = idx[keep], R[:, keep], MX[:, keep], norm_err[keep]
        prev[idx] = rel[idx]
        block = shared.block(K, M, lam[idx], chi[:, idx], MX)
        D = shared.solve_block(block, -np.vstack([R, norm_err]), np.arange(idx.size),
                               SHARED_FORCING)
        if D is None:
            break
        chi[:, idx] += D[:n]
        lam[idx] += D[n]
        steps += idx.size
    return lam, chi, rel, steps
