"""Reduced-basis reanalysis: the modes of a model changed locally, without a new eigen-solution.

The secant screen of :mod:`.scoring` evaluates each candidate effect at a few
values of its parameter; a full eigen-solution per value would cost as much as
the update itself, so :class:`Reanalysis` projects the changed pencil on the
current modes and the static corrections of the DOFs the change touches.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..modal.eigen import FewerModesError, ModalError, solve_modes
from .evidence import ModalState
from .modal_fit import RIGID_TOL, RobustFit, dense_ok, paired_fit

__all__ = ["Reanalysis"]


class Reanalysis:
    """Modes of K + ΔK, M + ΔM for local changes ΔK, ΔM, by Rayleigh–Ritz.

    The basis: the state's lowest modes (rigid-body modes included, so that a
    lifted one is seen) and the static corrections (K − σM)⁻¹ E at the DOFs
    the change touches (E: their unit vectors), M-orthonormalized against the
    modes — the classical modal-plus-residual-flexibility reanalysis, exact
    for a change of rank ≤ the corrections when every mode is kept, accurate
    to O((λ/λ_cut)²) otherwise.
    """

    def __init__(self, state: ModalState, n_extra_modes: int = 4, n_more: int = 16):
        model, data = state.model, state.data
        p = state.estimate
        self.data = data
        self.n_candidates = data.n_modes + n_extra_modes
        self.n_solve = self.n_candidates + 1
        self.dense = dense_ok(model)
        self.exact = 0  # > 0: few modes; every change is solved in full for that many
        n = model.n_dof
        if self.dense:
            K, M = model.stiffness(p, dense=True), model.mass(p, dense=True)
            lam, phi = sla.eigh(K, M, check_finite=False)
        else:
            K, M = model.stiffness(p).tocsc(), model.mass(p).tocsc()
            k = min(self.n_solve + n_more, n - 7)
            while True:  # massless DOFs (lumped CBAR rotations): fewer modes than DOFs
                try:
                    sol = solve_modes(K, M, k)
                    break
                except FewerModesError:
                    if k <= self.n_solve:
                        raise
                    k -= 1
                    # every mode is in the basis: a static correction M-orthogonal to
                    # them has no mass, and the reduced pencil is numerical noise
                    self.exact = k
            lam = np.concatenate([np.zeros(sol.n_rigid), sol.eigenvalues])
            phi = np.hstack([sol.rigid_shapes, sol.shapes])
        ref = lam[:min(lam.size, self.n_solve + 10)]
        self.thresh = RIGID_TOL * float(np.max(np.abs(ref)))
        n_rigid = int(np.count_nonzero(np.abs(ref) < self.thresh))
        self.cut = data.window_lambda
        n_win = int(np.count_nonzero(lam[n_rigid:] <= 1.3 * self.cut))
        m = min(lam.size, n_rigid + max(self.n_solve, n_win) + n_more)
        self.lam, self.phi = lam[:m], phi[:, :m]
        flex = lam[n_rigid:]
        sigma = -0.5 * float(flex[0]) if flex.size and flex[0] > 0 else -1.0
        self.K, self.M = K, M
        if self.exact:  # no static corrections (basis), no factor
            self.factor = None
        elif self.dense:
            self.factor = sla.lu_factor(K - sigma * M, check_finite=False)
        else:
            from scipy.sparse.linalg import splu

            self.factor = splu((K - sigma * M).tocsc())

    def _solve(self, E: np.ndarray) -> np.ndarray:
        if self.dense:
            return sla.lu_solve(self.factor, E, check_finite=False)
        return self.factor.solve(E)

    def basis(self, rows: np.ndarray):
        """The reduced basis for changes on ``rows``: (V at the sensors, V at rows, K_r).

        On a model with fewer modes than the basis wants (:attr:`exact`) there
        is no reduction: (None, rows, None), and :meth:`modes` solves in full.
        """
        if self.exact:
            return None, np.asarray(rows), None
        n = self.K.shape[0]
        E = np.zeros((n, rows.size))
        E[rows, np.arange(rows.size)] = 1.0
        Y = self._solve(E)
        MY = self.M @ Y
        Y = Y - self.phi @ (self.phi.T @ MY)
        G = Y.T @ (self.M @ Y)
        G = 0.5 * (G + G.T)
        w, U = np.linalg.eigh(G)
        keep = w > 1e-12 * max(float(w.max()), 1e-300)
        Y = Y @ (U[:, keep] / np.sqrt(w[keep]))
        KY = self.K @ Y
        Kpy = self.phi.T @ KY
        Kyy = Y.T @ KY
        Kr = np.block([[np.diag(self.lam), Kpy], [Kpy.T, 0.5 * (Kyy + Kyy.T)]])
        V_m = np.hstack([self.phi[self.data.m], Y[self.data.m]])
        V_r = np.hstack([self.phi[rows], Y[rows]])
        return V_m, V_r, Kr

    def modes(self, V_m, V_r, Kr, dk: np.ndarray, dm: np.ndarray):
        """Flexible eigenvalues and sensor shapes of the changed model (None if it fails)."""
        if Kr is None:
            return self._full_modes(V_r, dk, dm)
        Kc = Kr + V_r.T @ dk @ V_r
        Mc = np.eye(Kr.shape[0]) + V_r.T @ dm @ V_r
        try:
            lam, y = sla.eigh(0.5 * (Kc + Kc.T), 0.5 * (Mc + Mc.T), check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        ref = lam[:min(lam.size, self.n_solve + 10)]
        thresh = RIGID_TOL * float(np.max(np.abs(ref)))
        if lam[0] < -thresh:
            return None
        flex = np.abs(lam) >= thresh
        lam_f = lam[flex]
        keep = max(self.n_solve, int(np.count_nonzero(lam_f <= self.cut)) + 1)
        return lam_f[:keep], V_m @ y[:, flex][:, :keep]

    def fit(self, V_m, V_r, Kr, dk: np.ndarray, dm: np.ndarray) -> RobustFit | None:
        """The changed model's modes paired with the test (the base parameters held).

        None where the changed pencil cannot be solved or is indefinite.
        """
        out = self.modes(V_m, V_r, Kr, dk, dm)
        if out is None:
            return None
        nc = max(self.n_candidates, int(np.count_nonzero(out[0] <= self.cut)))
        return paired_fit(self.data, None, out[0], None, out[1], nc)

    def _full_modes(self, rows: np.ndarray, dk: np.ndarray, dm: np.ndarray):
        """The changed model's modes by a full eigen-solution (a small model)."""
        n = self.K.shape[0]
        P = sp.csr_matrix((np.ones(rows.size), (rows, np.arange(rows.size))),
                          shape=(n, rows.size))
        K = self.K + P @ sp.csr_matrix(dk) @ P.T
        M = self.M + P @ sp.csr_matrix(dm) @ P.T
        try:
            sol = solve_modes(K.tocsc(), M.tocsc(), self.exact)
        except (ModalError, np.linalg.LinAlgError, ValueError, RuntimeError):
            return None
        return sol.eigenvalues, sol.shapes[self.data.m]

    def match(self, cand, V_m, V_r, Kr, modes: Sequence[int]) -> list[float]:
        """Values of an added quantity that put a model mode on each unmatched test mode.

        Along a log grid of the value (six decades about its prior scale) the
        model mode of largest MAC with the test mode (MAC ≥ 0.5) is followed;
        where its eigenvalue crosses the test eigenvalue, bisection finds the
        value.  An unmatched mode is matched only inside a few σ of its
        frequency, a basin a coarse search misses.
        """
        data = self.data
        top = 3 if cand.share_unit is None else 3 + math.log10(cand.share_unit)
        grid = cand.prior_std * np.logspace(-3, top, int(6 * (top + 3)) + 1)

        def track(v, i):
            _, dk, dm = cand.local_change(v)
            out = self.modes(V_m, V_r, Kr, dk, dm)
            if out is None:
                return None
            lam, a = out
            aa = np.sum(a**2, axis=0)
            mac = (data.t[:, i] @ a) ** 2 / np.where(aa > 0, aa, 1.0)
            k = int(np.argmax(mac))
            return (float(lam[k] - data.lam_t[i]), float(mac[k])) if mac[k] >= 0.5 else None

        found = []
        for i in modes:
            prev = None
            for v in grid:
                cur = track(v, i)
                if cur is not None and prev is not None and np.sign(cur[0]) != np.sign(prev[1][0]):
                    lo, hi, f_lo = prev[0], v, prev[1][0]
                    for _ in range(14):
                        mid = math.sqrt(lo * hi)
                        t = track(mid, i)
                        if t is None:
                            break
                        if np.sign(t[0]) == np.sign(f_lo):
                            lo, f_lo = mid, t[0]
                        else:
                            hi = mid
                    found.append(math.sqrt(lo * hi))
                    break
                prev = (v, cur) if cur is not None else None
        return found
