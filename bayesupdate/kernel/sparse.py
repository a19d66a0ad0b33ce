"""The sparse projector: the projection (Eq. 12) of each test mode by a sparse factorization.

For large models: one sparse LU of the symmetric Z_i per mode and n_m solves
(module docstring of :mod:`.residual`), never a dense n × n matrix.  Used by
:class:`~bayesupdate.kernel.residual.ResidualProblem` when the model is too large
for the dense projector (:mod:`.dense`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..fem.dofs import ModelError
from .dense import NULL_SV as _NULL_SV
from .weighting import Weight

__all__ = ["ModeFactor", "SparseProjector", "SparseStack"]


# Both strategies work on stacks over the test modes: arrays of shape
# (k, n, c) for k modes, n DOFs and c right-hand sides, so that the mode-level
# algebra (predictor–corrector, Jacobian) is written once, in ResidualProblem.
class ModeFactor:
    """What a mode's sparse projection needs that does not depend on Q_i.

    The null-space method: the columns of V = Z⁻¹ E_m T (n × n_m; one sparse
    LU of the symmetric dynamic stiffness Z and n_m solves) span the null
    space of Z_oᵀ, so range(Z_o) = {r : Vᵀ r = 0}, and Vᵀ Z_m = Tᵀ.  Every
    least-squares problem of the kernel then reduces to a small dense system
    of size n_m (+ n_r), and the expanded shape is φ = Z⁻¹ r.

    The basis change T (n_m × n_m) is what makes this accurate.  At a test
    eigenvalue Z is nearly singular: Z⁻¹ = Σ_k ψ_k ψ_kᵀ / (λ_k − λ) is
    dominated by the few model modes ψ_k with λ_k near λ, so every column of
    Z⁻¹E_m is nearly parallel to them and rounding errors of relative size
    ε‖Z‖/|λ_k − λ| (1e-5 on a frame in mm and rad) swamp the rest of the
    span.  With T = [H, H⊥] D, where H is an orthonormal basis of the measured
    partition of those near-null directions (two steps of block inverse
    iteration with the same LU), only the first columns carry the resonant
    part; the columns Z⁻¹E_m H⊥ have no component along it and are computed
    to the accuracy of a well-conditioned solve.  D normalizes the columns.
    The same near-null directions Ψ correct φ = Z⁻¹ r, whose rounding error
    lies along them, so that φ_m equals the measured shape.
    """

    #: Near-null directions set apart (the closest model modes to the test eigenvalue).
    n_resonant = 3

    def __init__(self, Z: sp.csc_matrix, w: Weight, m: np.ndarray, o: np.ndarray):
        from ..modal.factor import splu_symmetric

        n = Z.shape[0]
        self.Z, self.w, self.m, self.o, self.n = Z, w, m, o, n
        self.Zo = Z[:, o]
        try:
            self.lu = splu_symmetric(Z)
        except RuntimeError:
            raise ModelError("the dynamic stiffness K - lambda M is singular at a test "
                             "eigenvalue (the test frequency equals a model frequency exactly)"
                             ) from None
        n_m = m.size
        d = min(self.n_resonant, n_m, n)
        start = np.random.default_rng(0).standard_normal((n, d))
        Y = self.lu.solve(self.lu.solve(start))
        if not np.all(np.isfinite(Y)):
            raise ModelError("the dynamic stiffness K - lambda M is numerically singular at a "
                             "test eigenvalue")
        self.psi = np.linalg.qr(Y)[0]                        # (n, d) near-null directions
        T0 = np.linalg.qr(self.psi[m], mode="complete")[0]   # (n_m, n_m) orthogonal, [H, H⊥]
        Em_T = np.zeros((n, n_m))
        Em_T[m] = T0
        V = self.lu.solve(Em_T)
        scale = np.linalg.norm(V, axis=0)
        self.V = V / scale
        self.T = T0 / scale                                  # V = Z⁻¹ E_m T
        self.logabsdet_T = -float(np.sum(np.log(scale)))
        if w.is_identity:
            self.G = self.V
            self.R = np.zeros((n, 0))
        else:
            self.R = w.rigid_columns
            self.G = np.hstack([np.asarray(w.stiffness @ self.V), self.R])
        n_r = self.R.shape[1]
        # rigid-body directions the sensors cannot see (V^T R beta = 0, e.g. the torsion
        # of a straight free-free beam measured in translations) leave b and phi_o free
        # along them: b is kept to the visible directions Rb = R P and phi_o is made
        # orthogonal to Delta = Z^-1 R beta (the rule of the dense and condensed paths)
        self.Rb, self.null = self.R, None
        VR = self.V.T @ self.R
        if n_r:
            _, sv, vt = np.linalg.svd(VR, full_matrices=True)
            r = int(np.sum(sv > _NULL_SV * sv[0])) if sv.size else 0
            if r < n_r:
                self.Rb = self.R @ vt[:r].T
                VR = VR @ vt[:r].T
                delta = self.lu.solve(self.R @ vt[r:].T)[o]
                self.null = np.linalg.qr(delta)[0]
        self.Ehat = np.vstack([VR, np.zeros((n_r, VR.shape[1]))])         # (n_m + n_r, r)

    def K_w(self, t: np.ndarray) -> np.ndarray:
        """The stiffness that W inverts, applied to t (identity for W = I)."""
        return t if self.w.is_identity else np.asarray(self.w.stiffness @ t)

    def expand(self, r: np.ndarray, F: np.ndarray | None) -> np.ndarray:
        """φ = Z⁻¹ r (n, k) with its measured partition corrected to ``F`` (0 if None).

        The rounding error of the solve lies along the near-null directions Ψ;
        the component along them that makes φ_m miss F is removed.
        """
        phi = self.lu.solve(r)
        miss = phi[self.m] if F is None else phi[self.m] - F
        # directions that the sensors hardly see (singular values below 1e-8 of
        # the largest) are left alone: their coefficient would amplify rounding
        coef = np.linalg.lstsq(self.psi[self.m], miss, rcond=1e-8)[0]
        phi = phi - self.psi @ coef
        if self.null is not None:
            phi[self.o] -= self.null @ (self.null.T @ phi[self.o])
        return phi


class SparseProjector:
    """Least squares of one mode for one Q_i through a :class:`ModeFactor`.

    Minimizes ½ uᵀQ_u⁻¹u − tᵀr subject to Vᵀ r = TᵀF over r = K_W u + R b
    (u = W r, Rᵀu = 0), with Q_u = Q (or Q/m for W = M^½K⁺).  With t = 0 and
    F = φ_m this is the projection (Vᵀ Z_m φ_m = Tᵀφ_m); with F = 0 and
    t = Z⁻¹E_o h it gives x = N⁻¹ h.  The small saddle-point system is
    [S, −Ê; −Êᵀ, 0] with S = Gᵀ Q_u G, G = [K_W V, R].
    """

    def __init__(self, f: ModeFactor, q: np.ndarray):
        self.f, self.q = f, q
        self.sq = np.sqrt(q)
        w = f.w
        self.qu = q / w.m_sqrt**2 if w.m_sqrt is not None else q
        S = f.G.T @ (self.qu[:, None] * f.G)
        n_b = f.Ehat.shape[1]
        self.small = np.block([[S, -f.Ehat], [-f.Ehat.T, np.zeros((n_b, n_b))]])
        try:
            self.small_lu = sla.lu_factor(self.small, check_finite=True)
        except (ValueError, np.linalg.LinAlgError):
            raise ModelError("the projection is singular: the residual does not determine "
                             "the unmeasured DOFs") from None

    def _solve(self, F: np.ndarray | None, t: np.ndarray | None, k: int, need_x: bool = True):
        f = self.f
        n_m, n_r = f.m.size, f.R.shape[1]
        rhs = np.zeros((n_m + n_r + f.Rb.shape[1], k))
        Kt = None
        if t is not None:
            Kt = f.K_w(t)
            rhs[:n_m + n_r] = f.G.T @ (self.qu[:, None] * Kt)
            rhs[n_m + n_r:] = -(f.Rb.T @ t)
        if F is not None:
            rhs[:n_m] -= f.T.T @ F
        sol = sla.lu_solve(self.small_lu, rhs)
        lam, b = sol[:n_m + n_r], sol[n_m + n_r:]
        u = -(self.qu[:, None] * (f.G @ lam))
        if Kt is not None:
            u += self.qu[:, None] * Kt
        r = u if f.w.is_identity else f.K_w(u) + f.Rb @ b
        y = u if f.w.m_sqrt is None else f.w.m_sqrt[:, None] * u
        x = f.expand(r, F)[f.o] if need_x else None
        return x, y

    def project(self, Fm: np.ndarray, need_x: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Project the measured columns ``Fm`` (Eq. 12), as :meth:`.dense.DenseStack.project`."""
        return self._solve(Fm, None, Fm.shape[1], need_x)

    def solve_N(self, h: np.ndarray) -> np.ndarray:
        """N⁻¹ h, N = Ẑ_oᵀẐ_o."""
        if h.shape[0] == 0:
            return h
        Eo_h = np.zeros((self.f.n, h.shape[1]))
        Eo_h[self.f.o] = h
        return self._solve(None, self.f.lu.solve(Eo_h), h.shape[1])[0]

    def logdet_N(self) -> float:
        """log det N = 2 log|det Z| + log det S − 2 log|det T| − log det C.

        C = K_W Q K_W (Q for W = I).  From [Z_o, C V]ᵀ C⁻¹ [Z_o, C V] =
        diag(N, S) and |det [Z_o, C V]| = |det Z| |det T| det S (because
        Vᵀ = Tᵀ E_mᵀ Z⁻¹ and S = VᵀCV); W = I or a non-singular K_W only.
        """
        f = self.f
        if f.R.shape[1] or f.w.m_sqrt is not None:
            raise NotImplementedError("log det of the projection for a free-free or mass "
                                      "weighting needs the dense backend (backend='dense')")
        S = self.small
        logdet_C = float(np.sum(np.log(self.q)))
        if not f.w.is_identity:
            logdet_C += 2.0 * f.w.lu.logabsdet()
        return (2.0 * f.lu.logabsdet() + float(np.linalg.slogdet(S)[1])
                - 2.0 * f.logabsdet_T - logdet_C)

    def Ao_mul(self, x: np.ndarray) -> np.ndarray:
        """Ẑ_o x."""
        return self.f.w.apply(np.asarray(self.f.Zo @ x)) / self.sq[:, None]

    def AoT_mul(self, r: np.ndarray) -> np.ndarray:
        """Ẑ_oᵀ r."""
        return np.asarray(self.f.Zo.T @ self.f.w.apply_T(r / self.sq[:, None]))


class SparseStack:
    """The stacked interface over one :class:`SparseProjector` per mode."""

    def __init__(self, factors: list[ModeFactor], q: np.ndarray):
        self.parts = [SparseProjector(f, qi) for f, qi in zip(factors, q)]

    def _map(self, name: str, *arrays):
        return np.stack([getattr(pp, name)(*(a[i] for a in arrays))
                         for i, pp in enumerate(self.parts)])

    def project(self, Fm: np.ndarray, need_x: bool = True,
                identity: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Project the measured columns ``Fm`` of every mode (Eq. 12)."""
        out = [pp.project(Fm[i], need_x) for i, pp in enumerate(self.parts)]
        x = np.stack([x for x, _ in out]) if need_x else None
        return x, np.stack([y for _, y in out])

    def solve_N(self, h: np.ndarray) -> np.ndarray:
        """N⁻¹ h, N = Ẑ_oᵀẐ_o."""
        return self._map("solve_N", h)

    def logdet_N(self) -> np.ndarray:
        """log det N for every mode, shape (k,)."""
        return np.array([pp.logdet_N() for pp in self.parts])

    def Ao_mul(self, x: np.ndarray) -> np.ndarray:
        """Ẑ_o x."""
        return self._map("Ao_mul", x)

    def AoT_mul(self, r: np.ndarray) -> np.ndarray:
        """Ẑ_oᵀ r."""
        return self._map("AoT_mul", r)
