"""Condensed (Schur-complement) projection for the dense kernel path.

The dense strategy of :mod:`bayesupdate.kernel.residual` solves the projection
(Eq. 12) through the n_o × n_o normal matrix N = Ẑ_oᵀẐ_o of every mode.  This
module gives the same numbers through systems of the size n_m of the *measured*
set, built from the unmeasured block Z_oo of Z = K − λM only (DESIGN.md §2).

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
import scipy.linalg as sla

from .condensed_plan import CondensedPlan
from .dense import NULL_SV, DenseStack
from .weighting import Weight

__all__ = ["CondensedPlan", "CondensedFactor", "CondensedStack", "COND_MAX", "REFINE_COND"]

_potrf, _potrs, _potri = sla.lapack.dpotrf, sla.lapack.dpotrs, sla.lapack.dpotri
_trtri, _syrk = sla.lapack.dtrtri, sla.blas.dsyrk

#: Largest condition (Skeel's, for the rounding of K − λM) of a Z_oo block that the
#: condensed strategy accepts; beyond it the dense projector is used.
COND_MAX = 1e6
#: Estimated scaled condition number of T above which every solve is refined once.
REFINE_COND = 1e5
#: T of at most this size is factored and inverted explicitly (batched); larger T
#: uses LAPACK per mode (syrk and potrf; potrs, or potri when a solve has many
#: right-hand sides).
_SMALL_T = 48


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


class CondensedStack:
    """The projection of every mode for one set of residual variances Q_i.

    Same interface as the dense and sparse stacks of :mod:`bayesupdate.kernel.residual`
    for what a likelihood evaluation needs (``project``, ``logdet_N``); the
    Jacobian path keeps the dense projector.

    Parameters
    ----------
    f : CondensedFactor
    q : ndarray, shape (k, n)
        Residual variances (diagonal of Q_i, Eq. 34).

    Raises
    ------
    numpy.linalg.LinAlgError
        If T is not numerically positive definite.
    """

    def __init__(self, f: CondensedFactor, q: np.ndarray):
        self.f, self.q = f, q
        plan, wd = f.plan, f.wd
        n_m, k, n_r = plan.n_m, plan.k, wd.n_r
        self.N = N = n_m + n_r
        self.qp = qp = q[:, plan.perm]                                     # block order
        sVm = None
        # Q H by row blocks (kept: u = (QH) λ), and T = Hᵀ(QH) assembled from them
        if f.V is not None:
            self.qV = qp[:, :, None] * f.V
            T = f.V.swapaxes(1, 2) @ self.qV
        else:
            qm = qp[:, :n_m]
            if f.Vm is None:
                T = np.zeros((k, N, N))
                T[:, np.arange(n_m), np.arange(n_m)] = qm
                self.qVm = None
            else:
                if N <= _SMALL_T:
                    self.qVm = qm[:, :, None] * f.Vm
                    T = f.Vm.swapaxes(1, 2) @ self.qVm
                else:       # the measured rows: by _factor (syrk per mode); no Q_m V_m
                    self.qVm, T = None, None
                    sVm = np.empty((k, n_m + n_r, N))
                    np.multiply(np.sqrt(qm)[:, :, None], f.Vm, out=sVm[:, :n_m])
            self.qVg = [qp[:, sl].reshape(v.shape[:3])[..., None] * v
                        for sl, v in zip(plan.row_slices[1:], f.Vg)]
            blocks = [v.swapaxes(-1, -2) @ a for v, a in zip(f.Vg, self.qVg)]
            Ts = None
            if plan.sparse_groups:
                Ts = plan.scatter(("T", n_r), (N, N), lambda: [
                    c[:, :, None] * N + c[:, None, :]
                    for c in (plan.ext_cols(n_r)[i] for i in plan.sparse_groups)],
                    [blocks[i] for i in plan.sparse_groups])
            if T is None:
                T, Ts = (np.zeros((k, N, N)) if Ts is None else Ts), None
            for i in plan.full_groups:      # its extended columns are all of T's
                T += blocks[i][:, 0]
            if Ts is not None:
                T += Ts
        if n_r:
            # Augmented Lagrangian: T + ρÊÊᵀ has the same saddle solution (Êᵀλ = 0) and
            # the same log det of the saddle matrix, but no near-null directions: at a
            # low test eigenvalue K_W U Φ_r,m ≈ λR, so [K_W U, R] is nearly rank
            # deficient along directions that Êᵀλ = 0 excludes.  ρ makes ρÊÊᵀ of
            # unit size in the metric of diag(T).
            E = f.E
            diag = np.diagonal(T, axis1=1, axis2=2)[:, :n_m]
            if sVm is not None:
                top = sVm[:, :n_m, :n_m]
                diag = diag + np.einsum("kri,kri->ki", top, top)
            with np.errstate(divide="ignore"):          # a zero column fails the Cholesky
                self.rho = E.shape[2] / np.einsum("kma,km->k", E * E, 1.0 / diag)
            if N <= _SMALL_T:
                T[:, :n_m, :n_m] += self.rho[:, None, None] * (E @ E.swapaxes(1, 2))
            elif sVm is not None:               # ρÊÊᵀ in the same rank update
                r = E.shape[2]
                sVm[:, n_m:n_m + r, :n_m] = np.sqrt(self.rho)[:, None, None] * E.swapaxes(1, 2)
                sVm[:, n_m:, n_m:] = 0.0
                sVm[:, n_m + r:, :n_m] = 0.0
        if N <= _SMALL_T:
            self.T = T
            self.L = np.linalg.cholesky(T)
            diag = np.diagonal(T, axis1=1, axis2=2)
        else:
            self.T, self.L, diag = None, *self._factor(T, sVm)
        piv = np.diagonal(self.L, axis1=1, axis2=2) ** 2 / diag
        self.refine = bool(np.max(piv) > REFINE_COND * np.min(piv))
        self.Tinv = None
        self.YE = None
        self._cache_I = None

    def _factor(self, T: np.ndarray,
                sVm: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Cholesky factors of T (+ ρÊÊᵀ) by LAPACK per mode, overwriting T (k, N, N).

        With ``sVm`` = [Q_m^½ V_m; ρ^½ Êᵀ] (k, n_m + n_r, N), the measured rows'
        part V_mᵀQ_mV_m and ρÊÊᵀ are added here by one symmetric rank update
        (half the flops of the product; only the triangle the factorization
        reads is formed); without it ρÊÊᵀ is added by a product.  The
        factor of each mode is written in place, in Fortran order, so that the
        per-mode solves take it without a copy.  Returns the lower factors L
        (k, N, N) (a view of T) and diag(T + ρÊÊᵀ) (k, N).

        Raises
        ------
        numpy.linalg.LinAlgError
            If a T is not numerically positive definite.
        """
        n_m, n_r = self.f.plan.n_m, self.f.wd.n_r
        diag = np.empty(T.shape[:2])
        if n_r and sVm is None:
            E = self.f.E
            rE = self.rho[:, None, None] * E
            Et = np.ascontiguousarray(E.swapaxes(1, 2))
        for i, Ti in enumerate(T):
            if sVm is not None:                 # the lower triangle of Ti.T (Fortran)
                _syrk(1.0, sVm[i].T, beta=1.0, c=Ti.T, lower=1, overwrite_c=1)
            elif n_r:
                Ti[:n_m, :n_m] += rE[i] @ Et[i]
            diag[i] = np.diagonal(Ti)
            _, info = _potrf(Ti.T, lower=1, overwrite_a=1, clean=1)
            if info:
                raise np.linalg.LinAlgError("T is not positive definite")
        return T.swapaxes(1, 2), diag

    # ------------------------------------------------------------- solves
    def _solve(self, B: np.ndarray) -> np.ndarray:
        """T⁻¹ B for B of shape (k, N, c)."""
        if self.Tinv is None and (self.N <= _SMALL_T or B.shape[2] > self.N // 4):
            if self.N <= _SMALL_T:
                self.Tinv = np.linalg.inv(self.T)
            else:
                Ti = np.stack([_potri(L, lower=1)[0] for L in self.L])
                iu = np.triu_indices(self.N, 1)
                Ti[:, iu[0], iu[1]] = Ti[:, iu[1], iu[0]]
                self.Tinv = Ti
        if self.Tinv is not None:
            return self.Tinv @ B
        return np.stack([_potrs(L, b, lower=1)[0] for L, b in zip(self.L, B)])

    def _border(self, B: np.ndarray | None = None) -> np.ndarray | None:
        """YE = T⁻¹Ê and C = ÊᵀT⁻¹Ê (inverted), for the saddle's border.

        With ``B`` (k, N, c), T⁻¹B is solved in the same call and returned.
        """
        f = self.f
        n_m, n_r = f.plan.n_m, f.E.shape[2]       # n_r: the visible rigid directions
        Ehat = np.zeros((f.plan.k, self.N, n_r))
        Ehat[:, :n_m] = f.E
        c = 0 if B is None else B.shape[2]
        sol = self._solve(Ehat if B is None else np.concatenate([B, Ehat], axis=2))
        self.YE = sol[:, :, c:]
        self.C = f.E.swapaxes(1, 2) @ self.YE[:, :n_m]
        self.Cinv = np.linalg.inv(self.C)
        return None if B is None else sol[:, :, :c]

    def _solve_saddle(self, r1: np.ndarray, r2: np.ndarray | None):
        """[T, Ê; Êᵀ, 0] [λ; b] = [r1; r2] (r2 = 0 when None), through T + ρÊÊᵀ."""
        n_m, n_r = self.f.plan.n_m, self.f.E.shape[2]
        k, _, c = r1.shape
        if not n_r:
            return self._solve(r1), np.zeros((k, 0, c))
        E = self.f.E
        if r2 is not None:
            r1 = r1.copy()
            r1[:, :n_m] += self.rho[:, None, None] * (E @ r2)
        lam = self._solve(r1) if self.YE is not None else self._border(r1)
        b = E.swapaxes(1, 2) @ lam[:, :n_m]
        if r2 is not None:
            b -= r2
        b = self.Cinv @ b
        return lam - self.YE @ b, b

    def _saddle(self, SF: np.ndarray):
        """λ (k, N, c), b (k, n_r, c) and u = QHλ (k, n, c) of the saddle system for S F.

        With ``refine``, one step of iterative refinement with the residual of
        the constraints Hᵀu + Êb = [SF; 0], Êᵀλ = 0 evaluated from the row
        blocks of H (never from the formed T): the corrected semi-normal
        equations, whose error grows with cond(Q^½H) instead of cond(T).
        """
        k, n_m, c = SF.shape
        rhs = np.zeros((k, self.N, c))
        rhs[:, :n_m] = SF
        lam, b = self._solve_saddle(rhs, None)
        u = self._residual(lam)
        if self.refine:
            r1 = rhs - self._residual_T(u)
            r2 = None
            if self.f.wd.n_r:
                r1[:, :n_m] -= self.f.E @ b
                r2 = -(self.f.E.swapaxes(1, 2) @ lam[:, :n_m])
            dlam, db = self._solve_saddle(r1, r2)
            lam, b = lam + dlam, b + db
            u = u + self._residual(dlam)
        if self.f.P is not None:            # b of the visible rigid directions -> all n_r
            b = self.f.P @ b
        return lam, b, u

    # ------------------------------------------------------ products with H
    def _residual(self, lam: np.ndarray) -> np.ndarray:
        """u = Q H λ, the weighted residual W Z φ in block order, shape (k, n, c)."""
        f, plan = self.f, self.f.plan
        if f.V is not None:
            return self.qV @ lam
        k, _, c = lam.shape
        u = np.empty((k, plan.n, c))
        sl = plan.row_slices
        if f.Vm is None:
            u[:, sl[0]] = self.qp[:, sl[0], None] * lam[:, :plan.n_m]
        elif self.qVm is None:
            u[:, sl[0]] = self.qp[:, sl[0], None] * (f.Vm @ lam)
        else:
            u[:, sl[0]] = self.qVm @ lam
        for s_, cols, qv in zip(sl[1:], plan.ext_cols(f.wd.n_r), self.qVg):
            u[:, s_] = (qv @ lam[:, cols]).reshape(k, -1, c)
        return u

    def _residual_T(self, u: np.ndarray) -> np.ndarray:
        """Hᵀu (k, N, c) for u in block order (T λ = Hᵀ(QHλ) without forming T)."""
        f, plan = self.f, self.f.plan
        n_m, n_r = plan.n_m, f.wd.n_r
        if f.V is not None:
            return f.V.swapaxes(1, 2) @ u
        k, _, c = u.shape
        sl = plan.row_slices
        out = np.empty((k, self.N, c))
        um = u[:, sl[0]]
        out[:, :n_m] = um if f.Hm is None else f.Hm.swapaxes(1, 2) @ um
        v = [h.swapaxes(-1, -2) @ u[:, s_].reshape(h.shape[:3] + (c,))
             for s_, h in zip(sl[1:], f.Hg)]
        for i in plan.full_groups:
            out[:, :n_m] += v[i][:, 0]
        if plan.sparse_groups:
            out[:, :n_m] += plan.scatter(("HT", c), (n_m, c), lambda: [
                plan.groups[i].cols[:, :, None] * c + np.arange(c) for i in plan.sparse_groups],
                [v[i] for i in plan.sparse_groups])
        if n_r:
            out[:, n_m:] = f.wd.RbarT @ u
        return out

    def _expand(self, u: np.ndarray, b: np.ndarray, F: np.ndarray) -> np.ndarray:
        """φ_o = Z_oo⁻¹(f_o − Z_om F), f = K_W D⁻¹u + R b (u in block order), (k, n_o, c)."""
        f, plan, wd = self.f, self.f.plan, self.f.wd
        k, _, c = u.shape
        v = u
        if wd.d_perm is not None:
            v = u / wd.d_perm[:, None]
        elif wd.Dinv is not None:
            v = (wd.Dinv @ u[:, plan.inv_perm])[:, plan.perm]
        x = np.empty((k, plan.n_o, c))
        fo_all = None
        if wd.kw_o is not None:
            n_m, n_r = plan.n_m, wd.n_r
            fo_all = wd.kw_o @ np.moveaxis(v, 0, 1).reshape(plan.n, k * c)     # (n_o, k c)
            if n_r:
                fo_all += wd.R_o @ np.moveaxis(b, 0, 1).reshape(n_r, k * c)
            fo_all = np.moveaxis(fo_all.reshape(plan.n_o, k, c), 1, 0)
        for i, (g, s_) in enumerate(zip(plan.groups, plan.row_slices[1:])):
            nb, s, t = g.shape
            if fo_all is not None:
                fo = fo_all[:, s_.start - n_m:s_.stop - n_m].reshape(k, nb, s, c)
            else:
                fo = v[:, s_].reshape(k, nb, s, c)
            if not wd.identity and fo_all is None:
                fo = wd.kw_bb[i] @ fo + wd.kw_bm[i] @ v[:, g.cols]
                if wd.n_r:
                    fo = fo + wd.Rg[i] @ b[:, None]
            xg = f.Zi[i] @ (fo - f.Zom[i] @ F[:, g.cols])
            x[:, g.opos.ravel()] = xg.reshape(k, nb * s, c)
        if f.null is not None:              # no component along what the residual cannot see
            x -= f.null @ (f.null.swapaxes(1, 2) @ x)
        return x

    # ---------------------------------------------------------- interface
    def project(self, Fm: np.ndarray, need_x: bool = True,
                identity: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
        """φ_o = P_o Fm and W Z [Fm; φ_o] for blocks Fm of shape (k, n_m, c).

        ``identity=True`` says that Fm is the identity (the corrector's P_i);
        its solution is kept, and a later call reuses it (a projection is
        linear in Fm).
        """
        if identity:
            _, b, u = self._saddle(self.f.S)
            self._cache_I = (b, u)
        elif self._cache_I is not None:
            bI, uI = self._cache_I
            b, u = bI @ Fm, uI @ Fm
        else:
            _, b, u = self._saddle(self.f.S_times(Fm))
        x = self._expand(u, b, Fm) if need_x else None
        return x, u[:, self.f.plan.inv_perm]

    def logdet_N(self) -> np.ndarray:
        """log det(Ẑ_oᵀẐ_o) per mode, shape (k,) (module docstring for the formula).

        With invisible rigid-body directions (:meth:`CondensedFactor._visible`)
        N is singular; its log pseudo-determinant is taken from the dense
        projector, so that both paths give the same number.
        """
        f = self.f
        if f.null is not None:
            return f.dense_stack(self.q).logdet_N()
        out = 2.0 * f.logdet_Zoo()
        out += self._logdet_T()
        if f.wd.n_r:
            if self.YE is None:
                self._border()
            out += np.linalg.slogdet(self.C)[1]
        out -= np.sum(np.log(self.q), axis=1)
        out += 2.0 * f.wd.logdet_D - 2.0 * f.wd.logdet_B
        return out

    def _logdet_T(self) -> np.ndarray:
        """log det T per mode, to the accuracy of Q^½H rather than of the formed T.

        The small pivots of an ill-conditioned T carry its rounding (ε cond(T),
        1e-7 on the ladder's K⁺ weighting).  With ``refine``, the Cholesky
        factor L of the formed T is corrected by G = L⁻¹ T L⁻ᵀ evaluated from
        Y = H L⁻ᵀ (G = YᵀQY + ρ L⁻¹ÊÊᵀL⁻ᵀ ≈ I, well conditioned):
        log det T = 2 log det L + log det G.
        """
        out = 2.0 * np.sum(np.log(np.diagonal(self.L, axis1=1, axis2=2)), axis=1)
        if not self.refine:
            return out
        f, plan = self.f, self.f.plan
        n_m, n_r = plan.n_m, f.wd.n_r
        H = self.f.V if self.f.V is not None else self._dense_H()
        Linv = np.stack([_trtri(L, lower=1)[0] for L in self.L])
        Linv = np.tril(Linv)
        Y = H @ Linv.swapaxes(1, 2)                                  # (k, n, N)
        G = Y.swapaxes(1, 2) @ (self.qp[:, :, None] * Y)
        if n_r:
            Zt = Linv[:, :, :n_m] @ f.E                                  # L⁻¹Ê, (k, N, n_r)
            G += self.rho[:, None, None] * (Zt @ Zt.swapaxes(1, 2))
        return out + 2.0 * np.sum(np.log(np.diagonal(np.linalg.cholesky(G), axis1=1, axis2=2)),
                                  axis=1)

    def _dense_H(self) -> np.ndarray:
        """H = D⁻¹[K_W U, R] as a dense (k, n, N) array in block order, from its row blocks."""
        f, plan = self.f, self.f.plan
        k, N, n_r = plan.k, self.N, f.wd.n_r
        H = np.zeros((k, plan.n, N))
        sl = plan.row_slices
        if f.Vm is None:
            H[:, np.arange(plan.n_m), np.arange(plan.n_m)] = 1.0
        else:
            H[:, sl[0]] = f.Vm
        for g, s_, cols, v in zip(plan.groups, sl[1:], plan.ext_cols(n_r), f.Vg):
            nb, s, t = g.shape
            blk = np.zeros((k, nb, s, N))
            np.put_along_axis(blk, np.broadcast_to(cols[None, :, None, :], v.shape), v, axis=-1)
            H[:, s_] = blk.reshape(k, nb * s, N)
        return H
