"""Residual weighting W of the generalized dynamic residual (Eq. 32).

``identity``
    W = I: the dynamic force residual of the basic SB-EBE method (Eq. 4).
``flexibility``
    W = K⁺ held at the initial parameters: the dynamic displacement residual
    (Eq. 32).  For a free–free model K is singular and K⁺ is the *elastic
    flexibility* G_e = Σ_f φ_f φ_fᵀ / λ_f over the flexible modes (the
    pseudo-inverse in the mass metric), applied exactly through the bordered
    system [K, MΦ_r; (MΦ_r)ᵀ, 0], whose inverse's leading block is G_e.
``flexibility-updated``
    The same, recomputed from K(p) at every iteration (Table 2, last row).
``mass-flexibility``
    W = M^½ K⁺ (Eq. 32, second form); M^½ needs a diagonal (lumped) mass on
    large models and is computed densely on small ones.

W is never formed as a dense inverse for a large model: :class:`Weight` holds
a sparse LU factorization and applies W (or Wᵀ) to vectors and blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..modal.factor import splu_symmetric

__all__ = ["WEIGHTINGS", "Weight", "make_weight", "rigid_body_modes"]

WEIGHTINGS = ("identity", "flexibility", "flexibility-updated", "mass-flexibility")


def rigid_body_modes(K, M, *, rtol: float = 1e-8) -> np.ndarray:
    """Mass-normalized rigid-body modes Φ_r of (K, M), shape ``(n_dof, n_r)``.

    Uses :func:`bayesupdate.modal.solve_modes`, which sets rigid-body modes
    apart from the flexible ones.
    """
    from ..modal.eigen import solve_modes

    sol = solve_modes(K, M, 1)
    return np.asarray(sol.rigid_shapes, dtype=float).reshape(K.shape[0], -1)


@dataclass
class Weight:
    """A weighting operator W of shape ``(n_dof, n_dof)``.

    Attributes
    ----------
    kind : str
        One of :data:`WEIGHTINGS`.
    dense : ndarray or None
        W as a dense matrix (small models), or ``None``.
    border : sparse matrix or None
        The bordered matrix B (sparse models): W = E₁ᵀ B⁻¹ E₁ (times M^½).
    lu : object or None
        Sparse LU factorization of ``border``.
    n_dof, n_rigid : int
    m_sqrt : ndarray or None
        Diagonal of M^½ for ``mass-flexibility`` on sparse models.
    stiffness : sparse matrix or None
        The K that W inverts (sparse models).
    rigid_columns : ndarray, shape (n_dof, n_r), or None
        M Φ_r, the border of the free–free case (sparse models).
    """

    kind: str
    n_dof: int
    dense: np.ndarray | None = None
    border: sp.csc_matrix | None = None
    lu: object | None = None
    n_rigid: int = 0
    m_sqrt: np.ndarray | None = None
    stiffness: sp.csc_matrix | None = None
    rigid_columns: np.ndarray | None = None

    @property
    def is_identity(self) -> bool:
        """True for W = I."""
        return self.kind == "identity"

    def apply(self, v: np.ndarray) -> np.ndarray:
        """W v for ``v`` of shape ``(n_dof,)`` or ``(n_dof, k)``."""
        if self.is_identity:
            return v
        if self.dense is not None:
            return self.dense @ v
        out = self._solve(v)
        if self.m_sqrt is not None:
            out = (self.m_sqrt * out.T).T
        return out

    def apply_T(self, v: np.ndarray) -> np.ndarray:
        """Wᵀ v for ``v`` of shape ``(n_dof,)`` or ``(n_dof, k)``."""
        if self.is_identity:
            return v
        if self.dense is not None:
            return self.dense.T @ v
        if self.m_sqrt is not None:
            v = (self.m_sqrt * v.T).T
        return self._solve(v)

    def _solve(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        n, nb = self.n_dof, self.n_dof + self.n_rigid
        rhs = np.zeros((nb,) + v.shape[1:])
        rhs[:n] = v
        return self.lu.solve(rhs)[:n]  # type: ignore[union-attr]


def make_weight(kind: str, K, M, *, dense: bool, rigid: np.ndarray | None = None) -> Weight:
    """Build the weighting operator of ``kind`` from K and M.

    Parameters
    ----------
    kind : str
        One of :data:`WEIGHTINGS` (``flexibility-updated`` builds the same
        operator as ``flexibility``; the caller decides when to rebuild it).
    K, M : sparse or ndarray, shape (n_dof, n_dof)
        Stiffness and mass at the parameters where W is evaluated.
    dense : bool
        Form W densely (small models) or keep a sparse factorization.
    rigid : ndarray, shape (n_dof, n_r), optional
        Mass-normalized rigid-body modes; found with :func:`rigid_body_modes`
        when not given.

    Returns
    -------
    Weight
    """
    if kind not in WEIGHTINGS:
        raise ValueError(f"unknown weighting {kind!r}; use one of {', '.join(WEIGHTINGS)}")
    n = K.shape[0]
    if kind == "identity":
        return Weight("identity", n)
    if rigid is None:
        rigid = rigid_body_modes(K, M)
    n_r = rigid.shape[1]
    Ks = sp.csc_matrix(K)
    Ms = sp.csc_matrix(M)
    if kind == "mass-flexibility":
        massless = int(np.sum(Ms.diagonal() <= 0.0))
        if massless:
            from ..errors import InputError

            raise InputError(
                f"mass-flexibility weighting (W = M^1/2 K+) needs a positive definite M; this "
                f"model has {massless} massless DOFs, whose residual rows it would drop: use "
                "flexibility")
    if n_r:
        C = sp.csc_matrix(Ms @ rigid)
        border = sp.bmat([[Ks, C], [C.T, None]], format="csc")
    else:
        border = Ks
    if dense:
        Bd = border.toarray()
        rhs = np.zeros((n + n_r, n))
        rhs[:n] = np.eye(n)
        G = sla.solve(Bd, rhs, assume_a="sym")[:n]
        G = 0.5 * (G + G.T)
        if kind == "mass-flexibility":
            # M^½ of a symmetric positive (semi-)definite M: V diag(√w) Vᵀ, the
            # round-off negatives of w set to 0
            w, V = np.linalg.eigh(Ms.toarray())
            G = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T @ G
        return Weight(kind, n, dense=G, n_rigid=n_r)
    m_sqrt = None
    if kind == "mass-flexibility":
        off = Ms - sp.diags(Ms.diagonal())
        if off.count_nonzero() and abs(off).max() > 1e-12 * abs(Ms.diagonal()).max():
            raise ValueError("mass-flexibility weighting on a large model needs a lumped "
                             "(diagonal) mass matrix")
        m_sqrt = np.sqrt(Ms.diagonal())
    # the free-free border [K, MΦ_r; (MΦ_r)ᵀ, 0] is a saddle-point matrix: static
    # pivoting can pass the normwise probe with a relative residual of 5e-4 (a free-free
    # CBAR grillage, tests/kernel/test_decoupled.py), so its probe is checked row by row
    lu = splu_symmetric(border, definite=n_r == 0, componentwise=n_r > 0)
    return Weight(kind, n, border=border, lu=lu, n_rigid=n_r, m_sqrt=m_sqrt, stiffness=Ks,
                  rigid_columns=np.asarray(Ms @ rigid) if n_r else np.zeros((n, 0)))
