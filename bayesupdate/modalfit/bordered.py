"""Newton steps on one latent mode's constraint, and solves with its bordered matrix.

The constrained estimator (:mod:`bayesupdate.estimate.constrained`, docs/DESIGN.md §4c)
holds every test mode's latent eigenpair (λ̃, χ) on
(K − λ̃M)χ = 0, χᵀMχ = 1.  Both the Newton step on that constraint and the
implicit-function derivatives solve with the bordered matrix

    A = [[K − λ̃M,  −Mχ],
         [−χᵀM,      0 ]],

non-singular for a simple eigenvalue also where K − λ̃M is singular.  This
module holds A (:func:`bordered`), the constraint's backward error
(:func:`relative_constraint`), the Newton iteration
(:func:`newton_on_constraint`) and the per-mode solver that keeps one sparse LU
and reuses it as a preconditioner — block refinement, and right-preconditioned
GMRES (:func:`gmres`) — while it serves (:class:`ModeSolver`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..modal.factor import splu_symmetric
from .krylov import gmres
from .shared import SHARED_FORCING, SharedFactor

__all__ = ["CONSTRAINT_TOL", "ModeSolver", "bordered", "gmres", "newton_on_constraint",
           "relative_constraint"]

#: Backward error of the constraint, ‖(K − λ̃M)χ‖ / (‖|K||χ|‖ + |λ̃| ‖|M||χ|‖), accepted as
#: converged.  (Relative to ‖Kχ‖ instead, the floor the arithmetic allows grows with the
#: conditioning: 1e-9 on a 10^4-DOF tower, above 1e-7 on 10^5 DOFs and a 256-bay mast.)
CONSTRAINT_TOL = 1e-12
#: Iterative-refinement sweeps with an older factor before a new one is made.
MAX_REFINE = 8
#: GMRES iterations preconditioned by an older factor tried (per column) before a new one.
KRYLOV_MAX = 10
#: Least contraction of the refinement residual per sweep that keeps the older factor.
CONTRACTION = 0.25
#: Relative residual of a linear solve at which stalled refinement is accepted as rounding,
#: and the most a mode's measured floor may raise it to.
FLOOR = 1e-10
MAX_FLOOR = 1e-8


def bordered(K, M, lam: float, Mchi: np.ndarray) -> sp.csc_matrix:
    """A = [[K − λM, −Mχ], [−χᵀM, 0]], shape (n_dof + k, n_dof + k).

    ``Mchi`` of shape (n_dof,) (one mode, k = 1) or (n_dof, k) (a cluster's basis:
    :mod:`bayesupdate.modalfit.clusters`).
    """
    n = K.shape[0]
    col = sp.csc_matrix(-Mchi.reshape(n, -1))
    return sp.bmat([[sp.csc_matrix(K - lam * M), col], [col.T, None]], format="csc")


class ModeSolver:
    """Solves with one mode's bordered matrix A, reusing an older factor while it serves.

    A factor F of A at an earlier state (λ̃, χ, p) is an excellent
    preconditioner of A at nearby states: iterative refinement
    x ← x + F⁻¹(b − A x) contracts the error by about ‖F⁻¹(A − F)‖ per sweep,
    which is small once the steps are, and GMRES on F⁻¹ copes also with the
    few outlying eigenvalues a moved neighbouring mode leaves.  One right-hand
    side (a Newton step) goes to GMRES (:func:`gmres`, at most
    :data:`KRYLOV_MAX` iterations); several (the derivatives) to block
    refinement.  A new sparse LU is made only when
    these fail (refinement contracting by less than :data:`CONTRACTION` per
    sweep, or no convergence after :data:`MAX_REFINE` sweeps) — and not when it stalls where
    a fresh factor of this mode stalled too (``floor``): on 10^5 DOFs the
    refinement of a near-singular K − λ̃M ends near 1e-9, and refactoring
    for every Newton step at that level doubled the factorizations for nothing.
    The fill-reducing ordering is computed once and shared (``ordering``): on
    the 10^5-DOF tower it was three quarters of each factorization's time.
    """

    def __init__(self, counter: list[int], ordering: list | None = None,
                 shared: SharedFactor | None = None):
        self.lu = None
        #: The factor shared by the problem's lone modes (:mod:`bayesupdate.modalfit.shared`),
        #: tried first where a solve names its mode; ``None``: this mode's own LU only.
        self.shared = shared
        self.counter = counter
        #: ``[q]``, the fill-reducing ordering shared by the modes of one problem (their
        #: bordered matrices have one pattern): computed by the first factor, reused after.
        self.ordering = [None] if ordering is None else ordering
        #: Relative residual below which a stalled refinement is accepted: the
        #: arithmetic's floor, or ten times where a fresh factor's refinement ended.
        self.floor = FLOOR

    def forcing(self, rel: float) -> float:
        """Relative residual asked of a Newton step's solve at constraint error ``rel``.

        With a factor of the mode's own, 1e-3 rel (quadratic convergence; the
        refinement's digits are cheap); with the shared factor a constant
        :data:`SHARED_FORCING` (superlinear: every GMRES digit costs a solve).
        """
        if self.shared is not None and self.lu is None:
            return SHARED_FORCING
        return max(1e-3 * min(1.0, rel), FLOOR)

    def solve(self, A: sp.csc_matrix, b: np.ndarray, rtol: float,
              refactor: bool = True, mode: tuple | None = None,
              x0: np.ndarray | None = None) -> np.ndarray | None:
        """x with ‖b − A x‖ ≤ rtol ‖b‖ (or the best a fresh factor gives).

        With ``refactor=False`` no new factor of the mode's own is made: ``None``
        where the older one does not reach ``rtol`` (or its floor).  ``mode``,
        (λ̃, χ, Mχ) of a lone mode's A, lets the shared factor serve first
        (its GMRES from ``x0``, where given).

        Raises
        ------
        RuntimeError
            SuperLU: A is exactly singular (a repeated eigenvalue).
        """
        b = np.asfortranarray(b)
        bnorm = max(float(np.linalg.norm(b)), 1e-300)
        if mode is not None and self.shared is not None and self.lu is None:
            x = self.shared.solve(A, b, max(rtol, self.floor), mode, x0)
            if x is not None:
                return x
        if self.lu is not None and b.ndim == 1 and KRYLOV_MAX:
            out = gmres(A, self.lu, b, np.zeros_like(b), max(rtol, self.floor), KRYLOV_MAX)
            if out is not None:
                return out[0]
        elif self.lu is not None:
            x = self.lu.solve(b)
            prev = np.inf
            for sweep in range(MAX_REFINE):
                res = b - A @ x
                rel = float(np.linalg.norm(res)) / bnorm
                if not np.isfinite(rel):
                    break
                if rel <= rtol:
                    return x
                if rel > CONTRACTION * prev:
                    if rel < self.floor:  # stalled at rounding: a new factor would do no better
                        return x
                    break
                if np.isfinite(prev) and (np.log(max(rtol, self.floor) / rel)
                                          / np.log(rel / prev) > MAX_REFINE - 1 - sweep):
                    break  # at this rate it would not arrive within the sweeps left
                prev = rel
                x = x + self.lu.solve(np.asfortranarray(res))
            # no GMRES column by column here: with the shared ordering a new factor costs
            # about 30 single solves at 10^5 DOFs, less than GMRES on ten columns (where it
            # was tried, it was 1/5 of the estimator's time at 10^5 DOFs)
        if not refactor:
            return None
        # symmetric ordering, static pivoting, probe-checked (modal.factor.splu_symmetric): on a
        # 10^4-DOF tower 1.5x less fill than COLAMD and 2x faster solves; the accuracy a
        # small pivot of a near-singular K - lam M costs is restored by the refinement
        self.lu = splu_symmetric(A, backward_tol=1e-10, ordering=self.ordering[0])
        if self.ordering[0] is None:
            self.ordering[0] = self.lu.ordering
        self.counter[0] += 1
        x = self.lu.solve(b)
        for _ in range(3):
            res = b - A @ x
            rel = float(np.linalg.norm(res)) / bnorm
            if rel <= rtol:
                break
            x = x + self.lu.solve(np.asfortranarray(res))
        else:
            rel = float(np.linalg.norm(b - A @ x)) / bnorm
            if np.isfinite(rel) and rel > rtol:  # where this mode's refinement ends
                self.floor = min(max(FLOOR, 10.0 * rel), MAX_FLOOR)
        return x


def relative_constraint(K, M, lam: float, chi: np.ndarray) -> tuple[float, np.ndarray,
                                                                      np.ndarray]:
    """Backward error of (K − λ̃M)χ = 0: ‖r‖ / (‖|K||χ|‖ + |λ̃| ‖|M||χ|‖).

    Returns
    -------
    error : float
    r : ndarray, shape (n_dof,)
        (K − λ̃M)χ.
    Mchi : ndarray, shape (n_dof,)
    """
    Kchi = np.asarray(K @ chi).ravel()
    Mchi = np.asarray(M @ chi).ravel()
    r = Kchi - lam * Mchi
    a = np.abs(chi)
    scale = (np.linalg.norm(abs(K) @ a) + abs(lam) * np.linalg.norm(abs(M) @ a))
    return float(np.linalg.norm(r) / max(scale, 1e-300)), r, Mchi


def newton_on_constraint(K, M, lam: float, chi: np.ndarray, max_steps: int,
                         solver: ModeSolver, tol: float = CONSTRAINT_TOL,
                         refactor: bool = True):
    """Newton steps on (K − λ̃M)χ = 0, χᵀMχ = 1 from (λ̃, χ).

    Each step solves A [δχ; δλ̃] = −[(K − λ̃M)χ; ½(1 − χᵀMχ)].  From the test
    shape and λ_E the first step is one inverse-iteration step:
    χ + δχ = δλ̃ (K − λ_E M)⁻¹ Mχ.  With ``refactor=False`` only the mode's
    existing factor is used, and the steps end where it no longer serves.

    Returns
    -------
    lam : float
    chi : ndarray, shape (n_dof,)
    Mchi : ndarray, shape (n_dof,)
    constraint : float
        Relative constraint residual at the returned state.
    steps : int
    """
    n = chi.size
    steps = 0
    prev = np.inf
    while True:
        rel, r, Mchi = relative_constraint(K, M, lam, chi)
        norm_err = 0.5 * (1.0 - float(chi @ Mchi))
        if rel < tol and abs(norm_err) < tol:
            return lam, chi, Mchi, rel, steps
        if steps >= max_steps or rel > 0.5 * prev:
            # out of steps, or stalled: the floor the arithmetic allows for this mode
            # (the lowest modes of a tall 10^4-DOF tower stop near 1e-9)
            return lam, chi, Mchi, rel, steps
        prev = rel
        A = bordered(K, M, lam, Mchi)
        d = solver.solve(A, -np.append(r, norm_err), solver.forcing(rel), refactor,
                         mode=(lam, chi, Mchi))
        if d is None:
            return lam, chi, Mchi, rel, steps
        chi = chi + d[:n]
        lam = lam + float(d[n])
        steps += 1
