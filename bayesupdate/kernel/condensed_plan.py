"""The plan of the condensed projector: the DOF blocks of Z_oo and the pieces of W it needs.

Built once per model and DOF split by :class:`~bayesupdate.kernel.residual.ResidualProblem`
and kept; :class:`~bayesupdate.kernel.condensed.CondensedFactor` evaluates the projection
(Eq. 12) with it at each p (the method is in the docstring of :mod:`.condensed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..fem.parametric import ParametricModel
from .weighting import Weight

__all__ = ["CondensedPlan"]


@dataclass
class _Group:
    """Unmeasured blocks of one shape (s DOFs, touching t sensors).

    Attributes
    ----------
    opos : ndarray of int, shape (nb, s)
        Positions of the block DOFs in the unmeasured set ``o``.
    rows : ndarray of int, shape (nb, s)
        The same DOFs as model DOF indices.
    cols : ndarray of int, shape (nb, t)
        Positions in the measured set ``m`` of the sensors each block touches.
    full : bool
        One block touching every sensor in order (no scatter needed).
    """

    opos: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    full: bool

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nb, s, t)."""
        return self.rows.shape + (self.cols.shape[1],)


class CondensedPlan:
    """The p-independent structure of the condensed kernel of one problem.

    Parameters
    ----------
    model : ParametricModel
    m, o : ndarray of int
        Measured DOFs (test order) and unmeasured DOFs (sorted).
    n_modes : int
        Number of test modes k (sizes the batched scatter indices).

    Notes
    -----
    The blocks of Z_oo are the connected components of the unmeasured DOFs in
    the union sparsity pattern of all stiffness and mass terms.  Every term's
    entries on Z_mm, on the blocks of Z_oo and on their sensor columns are
    stored once, so that an evaluation at p combines them with the term
    coefficients in one matrix product and builds no sparse matrix.
    """

    def __init__(self, model: ParametricModel, m: np.ndarray, o: np.ndarray, n_modes: int):
        self.model = model
        self.n, self.m, self.o = model.n_dof, np.asarray(m), np.asarray(o)
        self.n_m, self.n_o, self.k = self.m.size, self.o.size, int(n_modes)
        kterms = list(model.stiffness_terms.items())
        mterms = list(model.mass_terms.items())
        self.k_keys = [key for key, _ in kterms]
        self.m_keys = [key for key, _ in mterms]
        # affine terms: coefficient = [1, p...][index]
        affine = all(len(key) <= 1 for key in self.k_keys + self.m_keys)
        self._k_idx = self._m_idx = None
        if affine:
            self._k_idx = np.array([key[0] + 1 if key else 0 for key in self.k_keys], dtype=int)
            self._m_idx = np.array([key[0] + 1 if key else 0 for key in self.m_keys], dtype=int)
        pattern = sp.csr_matrix((self.n, self.n))
        for _, mat in kterms + mterms:
            pattern = pattern + abs(mat)
        pattern = (pattern + pattern.T).tocsr()
        self.groups = self._blocks(pattern)
        self.max_block = max(g.shape[1] for g in self.groups) if self.groups else 0
        # the stacks keep their n-vectors in "block order": the measured DOFs, then
        # the DOFs of each group of blocks, so that a block's rows are a slice
        self.perm = np.concatenate([self.m] + [g.rows.ravel() for g in self.groups])
        self.inv_perm = np.argsort(self.perm)
        sizes = np.cumsum([0, self.n_m] + [g.rows.size for g in self.groups])
        self.row_slices = [slice(int(a), int(b)) for a, b in zip(sizes[:-1], sizes[1:])]
        # flat layout of the entries an evaluation needs: Z_mm, then per group the
        # blocks Z_bb (nb, s, s) and their sensor columns Z_bm (nb, s, t)
        sizes = [self.n_m * self.n_m]
        for g in self.groups:
            nb, s, t = g.shape
            sizes += [nb * s * s, nb * s * t]
        self._offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.L = int(self._offsets[-1])
        # the row sums over the blocks Z_bb of flat values, as one sparse (n_o, L)
        # product (rows in block order), for the conditioning check of Z_oo
        rows, cols, base = [np.zeros(0, dtype=int)], [np.zeros(0, dtype=int)], 0
        for i, g in enumerate(self.groups):
            nb, s, _ = g.shape
            e = np.arange(nb * s * s)
            rows.append(base + e // s)
            cols.append(self._offsets[1 + 2 * i] + e)
            base += nb * s
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self.bb_rowsum = sp.csr_matrix((np.ones(rows.size), (rows, cols)),
                                       shape=(self.n_o, self.L))
        self.VK = np.array([self.extract(mat.toarray()) for _, mat in kterms]).reshape(-1, self.L)
        self.VM = np.array([self.extract(mat.toarray()) for _, mat in mterms]).reshape(-1, self.L)
        self.sparse_groups = [i for i, g in enumerate(self.groups) if not g.full]
        self.full_groups = [i for i, g in enumerate(self.groups) if g.full]
        n_m = self.n_m
        self.mm_parts = [self.groups[i].cols[:, :, None] * n_m + self.groups[i].cols[:, None, :]
                         for i in self.sparse_groups]
        self._scatter_cache: dict = {}
        self._weight_cache: tuple[Weight, _WeightData] | None = None

    # ------------------------------------------------------------- structure
    def _blocks(self, pattern: sp.csr_matrix) -> list[_Group]:
        o, m = self.o, self.m
        n_blocks, label = connected_components(pattern[o][:, o], directed=False)
        pom = pattern[o][:, m].tocsr()
        by_shape: dict[tuple[int, int], list] = {}
        for b in range(n_blocks):
            opos = np.flatnonzero(label == b)
            cols = np.unique(pom[opos].indices)
            by_shape.setdefault((opos.size, cols.size), []).append((opos, cols))
        groups = []
        for (s, t), members in sorted(by_shape.items()):
            # t = 0: blocks coupled to no sensor (the torsion of a straight beam
            # measured in bending) are legal; their X, H rows are empty
            opos = np.array([a for a, _ in members], dtype=int).reshape(len(members), s)
            cols = np.array([c for _, c in members], dtype=int).reshape(len(members), t)
            full = len(members) == 1 and t == self.n_m and np.array_equal(cols[0], np.arange(t))
            groups.append(_Group(opos, o[opos], cols, bool(full)))
        return groups

    def extract(self, A: np.ndarray) -> np.ndarray:
        """The entries of a dense (n, n) matrix in the flat layout, shape (L,)."""
        m = self.m
        parts = [A[np.ix_(m, m)].ravel()]
        for g in self.groups:
            r = g.rows
            parts.append(A[r[:, :, None], r[:, None, :]].ravel())
            parts.append(A[r[:, :, None], m[g.cols][:, None, :]].ravel())
        return np.concatenate(parts)

    def split(self, v: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """Views of flat values ``v`` (..., L): Z_mm, and the Z_bb and Z_bm of each group."""
        lead = v.shape[:-1]
        off = self._offsets
        mm = v[..., off[0]:off[1]].reshape(lead + (self.n_m, self.n_m))
        bb, bm = [], []
        for i, g in enumerate(self.groups):
            nb, s, t = g.shape
            a, b, c = off[1 + 2 * i], off[2 + 2 * i], off[3 + 2 * i]
            bb.append(v[..., a:b].reshape(lead + (nb, s, s)))
            bm.append(v[..., b:c].reshape(lead + (nb, s, t)))
        return mm, bb, bm

    def ext_cols(self, n_r: int) -> list[np.ndarray]:
        """Per group, the columns of T its row blocks touch: the sensors, then the border."""
        key = ("ext", n_r)
        if key not in self._scatter_cache:
            self._scatter_cache[key] = [
                np.hstack([g.cols, np.broadcast_to(self.n_m + np.arange(n_r),
                                                   (g.cols.shape[0], n_r))])
                for g in self.groups]
        return self._scatter_cache[key]

    def coefficients(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The coefficients of the stiffness and mass terms at p."""
        if self._k_idx is not None:
            pe = np.concatenate(([1.0], p))
            return pe[self._k_idx], pe[self._m_idx]
        coef = self.model.coefficient
        return (np.array([coef(key, p) for key in self.k_keys]),
                np.array([coef(key, p) for key in self.m_keys]))

    def scatter(self, key, shape: tuple[int, int], parts, vals) -> np.ndarray:
        """Σ of block contributions ``vals`` (k, ...) at flat targets ``parts`` → (k, *shape).

        ``parts`` (a callable returning the target arrays) is only used the
        first time ``key`` is seen; the per-mode offset indices are cached.
        """
        size = shape[0] * shape[1]
        flat = self._scatter_cache.get(key)
        if flat is None:
            idx = np.concatenate([np.ravel(i) for i in parts()])
            flat = (np.arange(self.k)[:, None] * size + idx[None, :]).ravel()
            self._scatter_cache[key] = flat
        w = np.concatenate([v.reshape(self.k, -1) for v in vals], axis=1)
        return np.bincount(flat, weights=w.ravel(), minlength=self.k * size).reshape(
            (self.k,) + shape)

    def sensor_sum(self, key, base: np.ndarray, contrib: list[np.ndarray],
                   inplace: bool = False) -> np.ndarray:
        """base (k, n_m, n_m) + Σ_b of per-block (t × t) contributions at the sensors.

        With ``inplace``, the sum is formed in ``base`` (which is returned).
        """
        out = base if inplace else base.copy()
        for i in self.full_groups:
            out += contrib[i][:, 0]
        if self.sparse_groups:
            out += self.scatter(key, (self.n_m, self.n_m), lambda: self.mm_parts,
                                [contrib[i] for i in self.sparse_groups])
        return out

    # -------------------------------------------------------------- weights
    def forget_weight(self) -> None:
        """Drop the kept W data (W = K(p)⁺ changes with p when it is updated)."""
        self._weight_cache = None

    def weight_data(self, problem, w: Weight) -> _WeightData:
        """What the condensed kernel needs of W (kept while W is the same object)."""
        if self._weight_cache is not None and self._weight_cache[0] is w:
            return self._weight_cache[1]
        data = _WeightData(self, problem, w)
        self._weight_cache = (w, data)
        return data


class _WeightData:
    """The pieces of W = D G (G the bordered inverse of K_W) the condensed kernel uses.

    Also the terms W K_j E_m and W M_j, so that one product with the term
    coefficients gives the W K, W M of the Eq. 34 variances (W held; for an
    updated W these are formed per p).
    """

    def __init__(self, plan: CondensedPlan, problem, w: Weight):
        n, m, groups = plan.n, plan.m, plan.groups
        self.identity = w.is_identity
        self.held = problem.weighting != "flexibility-updated"
        self.d = self.Dinv = self.kw_o = None
        self.logdet_D = 0.0
        self._logdet_B: float | None = 0.0 if self.identity else None
        if self.identity:
            self.n_r = 0
            self.R = np.zeros((n, 0))
            WKm = [mat[:, m].toarray() for mat in problem.model.stiffness_terms.values()]
            WM = [mat.toarray() for mat in problem.model.mass_terms.values()]
        else:
            at = problem.weight_point
            K = problem.model.stiffness(at)
            M = problem.model.mass(at)
            rigid = problem.rigid_modes if problem.rigid_modes is not None else np.zeros((n, 0))
            self.n_r = rigid.shape[1]
            self.R = np.asarray(M @ rigid) if self.n_r else np.zeros((n, 0))
            if w.kind == "mass-flexibility":
                Md = M.toarray()
                if not np.any(Md - np.diag(np.diag(Md))):
                    self.d = np.sqrt(np.diag(Md))
                    self.logdet_D = float(np.sum(np.log(self.d)))
                else:
                    Dm = np.real(sla.sqrtm(Md))             # as make_weight forms M^½
                    self.Dinv = np.linalg.inv(Dm)
                    self.logdet_D = float(np.linalg.slogdet(Dm)[1])
            Kd = K.toarray()
            zero = np.zeros((self.n_r, self.n_r))
            self._B = np.block([[Kd, self.R], [self.R.T, zero]]) if self.n_r else Kd
            kw = plan.extract(Kd)
            self.kw_mm, self.kw_bb, self.kw_bm = plan.split(kw)
            # the unmeasured rows of K_W and R in block order (rows and columns), so
            # that f_o = K_W,o v + R_o b is one product over all blocks and modes
            rows_o = plan.perm[plan.n_m:]
            self.kw_o = np.ascontiguousarray(Kd[np.ix_(rows_o, plan.perm)])
            self.R_o = np.ascontiguousarray(self.R[rows_o])
            W = self.W = w.dense
            if self.held:
                WKm = [np.asarray((mat[:, m].T @ W.T).T)
                       for mat in problem.model.stiffness_terms.values()]
                WM = [np.asarray((mat.T @ W.T).T) for mat in problem.model.mass_terms.values()]
        # the border: R on the rows of each block, and D⁻¹R
        self.Rm = self.R[m]
        self.Rg = [self.R[g.rows] for g in groups]
        Rbar = self.R
        if self.d is not None:
            Rbar = self.R / self.d[:, None]
        elif self.Dinv is not None:
            Rbar = self.Dinv @ self.R
        self.Rbar = Rbar
        self.RbarT = np.ascontiguousarray(Rbar[plan.perm].T)    # block order
        self.d_perm = None if self.d is None else self.d[plan.perm]
        self.Rbar_m = Rbar[m]
        self.Rbar_g = [Rbar[g.rows] for g in groups]
        if self.held:
            self.WKm_terms = np.array(WKm).reshape(len(WKm), n * plan.n_m)
            self.WM_terms = np.array(WM).reshape(len(WM), n * n)

    @property
    def logdet_B(self) -> float:
        """log|det B| of the bordered stiffness (computed when first needed)."""
        if self._logdet_B is None:
            self._logdet_B = float(np.linalg.slogdet(self._B)[1])
        return self._logdet_B
