"""Condensed (Schur-complement) projection for the dense kernel path.

The dense strategy of :mod:`bayesupdate.kernel.residual` solves the projection
(Eq. 12) through the n_o × n_o normal matrix N = Ẑ_oᵀẐ_o of every mode.  This
module gives the same numbers through systems of the size n_m of the *measured*
set, built from the unmeasured block Z_oo of Z = K − λM only (docs/DESIGN.md §2).

Null space of Z_oᵀ.  With X = −Z_oo⁻¹ Z_om and U = [I; X] (rows in (m, o)
order), Z U = [S; 0] with the Schur complement S = Z_mm + Z_mo X, so U spans
the null space of Z_oᵀ and f = Z φ ranges, as φ_o varies, over {f : Uᵀ f = S φ_m}.
When the sensors cut the structure, Z_oo is block diagonal (one block per
unmeasured substructure) and X, S, U are assembled block by block.

The weighted residual.  Write W = D G with D = I, or D = M^½ (``mass-
flexibility``), and G the inverse of the stiffness K_W that W inverts; for a
free–free K_W, G = K_W⁺ is the leading block of the bordered inverse
B⁻¹, B = [K_W, R; Rᵀ, 0] with R = M Φ_r (:mod:`bayesupdate.kernel.weighting`).  Every f
is f = K_W v + R b with Rᵀ v = 0 and v = G f, so the projection

    min ‖Q^{-½} W Z φ‖²  over φ_o

is min uᵀQ⁻¹u over u = D v subject to Uᵀ(K_W v + R b) = S φ_m, Rᵀ v = 0.  With
H = D⁻¹[K_W U, R] (n × (n_m + n_r); H = U for W = I), T = HᵀQH and
Ê = [UᵀR; 0], its Lagrange conditions are the saddle system

    [T, Ê; Êᵀ, 0] [λ; b] = [S φ_m; 0; 0],        u = Q H λ,

and the expanded shape follows from the unmeasured rows of f = Z φ:
φ_o = Z_oo⁻¹(f_o − Z_om φ_m) with f = K_W D⁻¹u + R b (f = u for W = I).  The
whitened residual is R̂ = Q^{-½} u.  T is (n_m + n_r)²; it is assembled from
block-local pieces of H (the rows of an unmeasured block touch only the sensors
of that block) and factored by a batched Cholesky over all modes (for a large
T, by LAPACK per mode, with the measured rows added by a symmetric rank update).

Accuracy.  For W = I, T = UᵀQU is well conditioned.  For W = K⁺ its columns
K_W U are forces, and T carries the square of the spread of the condensed
stiffness (scaled cond(T) ≈ 1e9 on the ladder frame with the Eq. 34 weights).
Two measures keep the results at the accuracy of the dense path:

* the saddle is solved through T + ρÊÊᵀ (augmented Lagrangian: the same
  solution since Êᵀλ = 0, and the same determinant), which removes the
  near-null directions K_W U Φ_r,m ≈ λR at low test eigenvalues;
* when the Cholesky pivots show cond(T) > ``REFINE_COND``, one step of
  iterative refinement with the constraint residual Hᵀu + Êb − [Sφ_m; 0]
  evaluated from the row blocks of H (the corrected semi-normal equations),
  whose error grows with cond(Q^½H) rather than cond(T) = cond(Q^½H)².

Log-determinant of N (the φ_o-marginal likelihood).  Treating the border as the
limit of a weight diag(Q_u, ε⁻¹I) on the bordered space, the determinant lemma
for complementary subspaces gives exactly

    log det N = 2 log|det Z_oo| + log det T + log det(ÊᵀT⁻¹Ê)
                − Σ_k log q_k + 2 log|det D| − 2 log|det B|,

(B = K_W without rigid modes, B = I for W = I; T may be T + ρÊÊᵀ).  For W = I
it reads log det N = 2 log|det Z_oo| + log det(UᵀQU) − Σ log q.

Neither Z⁻¹ nor N is formed.  When a block of Z_oo is numerically singular (a
test frequency at a frequency of the structure clamped at the sensors), or T
is not numerically positive definite, the stack falls back to the dense
normal-equation projector of :mod:`bayesupdate.kernel.residual`, which gives the same
numbers the slow way.
"""

from __future__ import annotations

import numpy as np

from .condensed_plan import CondensedPlan
from .condensed_stack import REFINE_COND, CondensedStack
from .dense import NULL_SV, DenseStack
from .weighting import Weight

__all__ = ["CondensedPlan", "CondensedFactor", "CondensedStack", "COND_MAX", "REFINE_COND"]

#: Largest condition (Skeel's, for the rounding of K − λM) of a Z_oo block that the
#: condensed strategy accepts; beyond it the dense projector is used.
COND_MAX = 1e6


class CondensedFactor:
    """The Q-independent part of the condensed kernel at one p, for all modes.

    Parameters
    ----------
    plan : CondensedPlan
    problem : ResidualProblem
    w : Weight
        The weight of the evaluation (``problem.weight(p)``).
    p : ndarray, shape (n_p,)

    Attributes
    ----------
    ok : bool
        False when a block of Z_oo is numerically singular: every stack then
        uses the dense projector.
    WM : ndarray, shape (n, n)
        W M(p), for the Eq. 34 variances.
    """

    def __init__(self, plan: CondensedPlan, problem, w: Weight, p: np.ndarray):
        self.plan, self.problem, self.w, self.p = plan, problem, w, p
        self.lam = lam = problem.lam
        if problem.weighting == "flexibility-updated":
            plan.forget_weight()
        self.wd = wd = plan.weight_data(problem, w)
        ck, cm = plan.coefficients(p)
        self._ck, self._cm = ck, cm
        self._WKm = self._WM = None
        kv, mv = ck @ plan.VK, cm @ plan.VM
        if not wd.held:
            wd.kw_mm, wd.kw_bb, wd.kw_bm = plan.split(kv)   # K_W = K(p)
            wd.kw_o = None
        # Z = K − λM on the blocks and their sensor columns, (k, L); Z_mm (most of
        # the layout) is not formed here: S F needs only K_mm F and M_mm F
        self._kv, self._mv = kv, mv
        a = plan.n_m * plan.n_m
        zv = np.empty((lam.size, plan.L))
        np.multiply.outer(-lam, mv[a:], out=zv[:, a:])
        zv[:, a:] += kv[a:]
        _, self.Zoo, self.Zom = plan.split(zv)
        self._dense = None
        self.ok = self._invert(kv, mv)
        if self.ok:
            self._assemble()

    # ------------------------------------------------------------ assembly
    def _invert(self, kv: np.ndarray, mv: np.ndarray) -> bool:
        """Z_oo⁻¹ by blocks; False if a block is singular or ill-conditioned (COND_MAX).

        The condition measured is Skeel's for the rounding of Z = K − λM:
        max row sum of |Z_bb⁻¹| (|K_bb| + λ|M_bb|), which is large when λ is
        close to a frequency of the block clamped at the sensors.
        """
        plan = self.plan
        n_m, rs = plan.n_m, plan.bb_rowsum
        # the row sums of |K_bb| + λ|M_bb| of every block, (k, n_o) in block order:
        # the condition is the max of |Z_bb⁻¹|(|K_bb| + λ|M_bb|) 1
        scale_all = (rs @ np.abs(kv))[None] + self.lam[:, None] * (rs @ np.abs(mv))[None]
        self.Zi = []
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for Zbb, sl in zip(self.Zoo, plan.row_slices[1:]):
                scale = scale_all[:, sl.start - n_m:sl.stop - n_m].reshape(Zbb.shape[:3] + (1,))
                if Zbb.shape[-1] == 1:
                    Zi = 1.0 / Zbb
                    kappa = np.max(np.abs(Zi) * scale) if Zi.size else 0.0
                else:
                    try:
                        Zi = np.linalg.inv(Zbb)
                    except np.linalg.LinAlgError:
                        return False
                    kappa = np.max(np.abs(Zi) @ scale) if Zi.size else 0.0
                if not kappa < COND_MAX:
                    return False
                self.Zi.append(Zi)
        return True

    def _assemble(self) -> None:
        """X, S, E = UᵀR and the row blocks of H = D⁻¹[K_W U, R] for every mode."""
        plan, wd = self.plan, self.wd
        n_m, k, groups = plan.n_m, plan.k, plan.groups
        self.X = X = [-(Zi @ Zbm) for Zi, Zbm in zip(self.Zi, self.Zom)]
        XT = [x.swapaxes(-1, -2) for x in X]
        self._S = None                  # S = Z_mm + Σ_b Z_bmᵀ X_b, formed when needed
        self.P = self.null = None       # invisible rigid-body directions (_visible)
        n_r = wd.n_r
        if n_r:
            contrib = [xt @ r for xt, r in zip(XT, wd.Rg)]                  # (k, nb, t, n_r)
            E = np.broadcast_to(wd.Rm, (k, n_m, n_r)).copy()
            for i in plan.full_groups:
                E += contrib[i][:, 0]
            if plan.sparse_groups:
                E += plan.scatter("E", (n_m, n_r), lambda: [
                    groups[i].cols[:, :, None] * n_r + np.arange(n_r)
                    for i in plan.sparse_groups], [contrib[i] for i in plan.sparse_groups])
            self.E = self._visible(E)
            if self.E is None:
                self.ok = False
                return
        else:
            self.E = np.zeros((k, n_m, 0))
        if wd.identity:
            self.Hm, self.Hg = None, X
            self.Vm, self.Vg, self.V = None, X, None
            return
        Hm = plan.sensor_sum("mm", np.broadcast_to(wd.kw_mm, (k, n_m, n_m)),
                             [b.swapaxes(-1, -2) @ x for b, x in zip(wd.kw_bm, X)])
        Hg = [b + a @ x for a, b, x in zip(wd.kw_bb, wd.kw_bm, X)]
        if wd.Dinv is not None:
            # a dense M^½: H = D⁻¹[K_W U, R] has no block structure; one dense row block
            H = np.zeros((k, plan.n, n_m + n_r))
            H[:, plan.m, :n_m] = Hm
            for g, h in zip(groups, Hg):
                nb, s, t = g.shape
                blk = np.zeros((k, nb, s, n_m))
                np.put_along_axis(blk, np.broadcast_to(g.cols[None, :, None, :], (k, nb, s, t)),
                                  h, axis=-1)
                H[:, g.rows.ravel(), :n_m] = blk.reshape(k, nb * s, n_m)
            H[:, :, n_m:] = wd.R
            self.V = (wd.Dinv @ H)[:, plan.perm]                       # block order
            self.Hm = self.Hg = self.Vm = self.Vg = None
            return
        if wd.d is not None:
            Hm = Hm / wd.d[plan.m][None, :, None]
            Hg = [h / wd.d[g.rows][None, :, :, None] for h, g in zip(Hg, groups)]
        self.Hm, self.Hg, self.V = Hm, Hg, None
        # row blocks of H with the border columns appended: [H_m, R̄_m] and [H_b, R̄_b]
        self.Vm = np.concatenate([Hm, np.broadcast_to(wd.Rbar_m, (k, n_m, n_r))], axis=2)
        self.Vg = [np.concatenate([h, np.broadcast_to(r, (k,) + r.shape)], axis=3)
                   for h, r in zip(Hg, wd.Rbar_g)]

    def _visible(self, E: np.ndarray) -> np.ndarray | None:
        """Ê restricted to the rigid-body directions the sensors see, (k, n_m, r).

        A rigid-body mode β with Ê β = UᵀR β = 0 (the torsion of a straight
        free–free beam measured in translations: its unmeasured block couples to
        no sensor) is invisible: W = K⁺ annihilates M Φ_r β, so the projection
        leaves φ_o free along Δ = Z_oo⁻¹R_o β, and b along β.  The saddle is then
        solved with b in the visible directions P (Ê P has full column rank;
        ``self.P``, (k, n_r, r)), and φ_o is made orthogonal to Δ (``self.null``,
        an orthonormal (k, n_o, n_r − r) basis), the rule of the dense and
        sparse paths.  Returns None (use the dense projector) if the number of
        visible directions differs between modes.
        """
        plan, wd = self.plan, self.wd
        k, n_m, n_r = E.shape
        _, s, vt = np.linalg.svd(E, full_matrices=True)
        sv = np.zeros((k, n_r))
        sv[:, :s.shape[1]] = s
        r = np.sum(sv > NULL_SV * sv[:, :1], axis=1)
        if np.all(r == n_r):
            return E
        if np.any(r != r[0]):
            return None
        r = int(r[0])
        self.P = vt[:, :r].swapaxes(1, 2)                                   # (k, n_r, r)
        beta = vt[:, r:].swapaxes(1, 2)                                     # (k, n_r, nn)
        delta = np.zeros((k, plan.n_o, n_r - r))
        for g, Zi, Rb in zip(plan.groups, self.Zi, wd.Rg):
            nb, s_, _ = g.shape
            d = Zi @ (Rb[None] @ beta[:, None])                             # (k, nb, s, nn)
            delta[:, g.opos.ravel()] = d.reshape(k, nb * s_, n_r - r)
        self.null = np.linalg.qr(delta)[0]
        return E @ self.P

    # ----------------------------------------------------------- interface
    @property
    def S(self) -> np.ndarray:
        """The Schur complement S = Z_mm + Σ_b Z_bmᵀ X_b, shape (k, n_m, n_m) (formed once)."""
        if self._S is None:
            plan, a = self.plan, self.plan.n_m * self.plan.n_m
            n_m = plan.n_m
            Zmm = (self._kv[None, :a] - self.lam[:, None] * self._mv[None, :a]).reshape(
                -1, n_m, n_m)
            self._S = plan.sensor_sum("mm", Zmm, [
                b.swapaxes(-1, -2) @ x for b, x in zip(self.Zom, self.X)], inplace=True)
        return self._S

    def S_times(self, F: np.ndarray) -> np.ndarray:
        """S F for F of shape (k, n_m, c), from K_mm F, M_mm F and the blocks if S is not formed."""
        if self._S is not None:
            return self._S @ F
        plan = self.plan
        k, n_m, c = F.shape
        a = n_m * n_m
        Fc = F.transpose(1, 0, 2).reshape(n_m, k * c)           # all modes in one product
        KF = (self._kv[:a].reshape(n_m, n_m) @ Fc).reshape(n_m, k, c).transpose(1, 0, 2)
        MF = (self._mv[:a].reshape(n_m, n_m) @ Fc).reshape(n_m, k, c).transpose(1, 0, 2)
        out = KF - self.lam[:, None, None] * MF
        v = [b.swapaxes(-1, -2) @ (x @ F[:, g.cols])
             for b, x, g in zip(self.Zom, self.X, plan.groups)]       # (k, nb, t, c)
        for i in plan.full_groups:
            out += v[i][:, 0]
        if plan.sparse_groups:
            out += plan.scatter(("HT", c), (n_m, c), lambda: [
                plan.groups[i].cols[:, :, None] * c + np.arange(c) for i in plan.sparse_groups],
                [v[i] for i in plan.sparse_groups])
        return out

    def _weighted(self) -> None:
        """W K(p) E_m (n, n_m) and W M(p) (n, n), for the Eq. 34 variances only."""
        plan, wd, p = self.plan, self.wd, self.p
        n, n_m = plan.n, plan.n_m
        if wd.held:
            self._WKm = (self._ck @ wd.WKm_terms).reshape(n, n_m)
            self._WM = (self._cm @ wd.WM_terms).reshape(n, n)
        else:
            K, M = self.problem.model.stiffness(p), self.problem.model.mass(p)
            W = wd.W
            self._WKm = np.asarray((K[:, plan.m].T @ W.T).T)
            self._WM = np.asarray((M.T @ W.T).T)

    @property
    def WKm(self) -> np.ndarray:
        """W K(p) at the measured columns, shape (n, n_m)."""
        if self._WKm is None:
            self._weighted()
        return self._WKm

    @property
    def WM(self) -> np.ndarray:
        """W M(p), shape (n, n) (formed when first needed: not with Q_i held)."""
        if self._WM is None:
            self._weighted()
        return self._WM

    def weighted_measured_columns(self) -> np.ndarray:
        """Σ_j (W Z_i)²_rj over the measured columns j, shape (k, n) (Eq. 34 predictor).

        From W Z_m = W K_m − λ_i W M_m by the expansion a² − 2λab + λ²b² of
        three row sums (one pass over (n, n_m) for all modes, not k); where it
        would cancel by more than 1e6 (a row of W Z_m much smaller than those
        of W K_m and λ W M_m) the columns are formed instead.
        """
        a, b = self.WKm, self.WM[:, self.plan.m]
        aa = np.einsum("ij,ij->i", a, a)
        ab = np.einsum("ij,ij->i", a, b)
        bb = np.einsum("ij,ij->i", b, b)
        lam = self.lam[:, None]
        out = aa[None] - 2.0 * lam * ab[None] + lam**2 * bb[None]
        scale = aa[None] + 2.0 * lam * np.abs(ab)[None] + lam**2 * bb[None]
        top = np.max(out, axis=1, keepdims=True)
        if np.any(scale > 1e6 * np.maximum(out, self.problem.q_floor * top)):
            WZm = a[None] - lam[:, :, None] * b[None]
            return np.einsum("kij,kij->ki", WZm, WZm)
        return out

    def stack(self, q: np.ndarray):
        """The projector of every mode for residual variances ``q`` (k, n).

        A :class:`CondensedStack`, or the dense normal-equation projector when
        the condensed one is not reliable here.
        """
        if self.ok:
            try:
                return CondensedStack(self, q)
            except np.linalg.LinAlgError:
                pass
        return self.dense_stack(q)

    def dense_stack(self, q: np.ndarray):
        """The dense normal-equation projector (:class:`.dense.DenseStack`)."""
        if self._dense is None:
            WK, WM = self.problem.weighted_dense(self.w, self.p)
            self._dense = WK[None] - self.lam[:, None, None] * WM[None]
        return DenseStack(self._dense, q, self.plan.m, self.plan.o)

    def logdet_Zoo(self) -> np.ndarray:
        """log|det Z_oo| per mode, shape (k,)."""
        out = np.zeros(self.plan.k)
        for Zbb in self.Zoo:
            out += np.sum(np.linalg.slogdet(Zbb)[1], axis=-1)
        return out
