"""The Q-dependent half of the condensed projection: T, its Cholesky factor, the solves.

:class:`~bayesupdate.kernel.condensed.CondensedFactor` holds what does not depend
on the residual variances Q (the blocks of Z_oo, U, S, H); a
:class:`CondensedStack` is built from it for one Q and assembles
T = HᵀQH, factors it (batched, or by LAPACK per mode for a large T) and gives the
projection, the whitened residual and log det N.  The derivation, the accuracy
measures (augmented Lagrangian, one refinement step) and the determinant lemma
are in the docstring of :mod:`bayesupdate.kernel.condensed`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

if TYPE_CHECKING:
    from .condensed import CondensedFactor

__all__ = ["CondensedStack", "REFINE_COND"]

_potrf, _potrs, _potri = sla.lapack.dpotrf, sla.lapack.dpotrs, sla.lapack.dpotri
_trtri, _syrk = sla.lapack.dtrtri, sla.blas.dsyrk

#: Estimated scaled condition number of T above which every solve is refined once.
REFINE_COND = 1e5
#: T of at most this size is factored and inverted explicitly (batched); larger T
#: uses LAPACK per mode (syrk and potrf; potrs, or potri when a solve has many
#: right-hand sides).
_SMALL_T = 48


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
