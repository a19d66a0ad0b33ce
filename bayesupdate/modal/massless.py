"""Eigen-solutions with a positive semi-definite mass matrix (massless DOFs).

NASTRAN's lumped CBAR mass leaves the rotations without mass, a CONM2 with an
offset and no inertia gives its grid a mass of rank 3, and a stick model of
massless beams carries all its mass in such CONM2s: M is positive
semi-definite, and K φ = λ M φ has an infinite eigenvalue (no mode) for every
direction of M's null space.  The finite eigenvalues are those of the statically
condensed problem

    K_c = K_aa − K_az K_zz⁻¹ K_za,    M_aa,    φ_z = −K_zz⁻¹ K_za φ_a,

with a the coordinates that carry mass and z the massless ones (Guyan's
reduction onto the massy set is exact when the omitted set has no mass).

:func:`split_mass` finds the massless coordinates: DOFs whose row of M is zero
and, where the DOFs with mass still leave M singular, the null directions of
each connected block of M (a grid's 6 × 6 block for lumped masses), found by
the eigen-decomposition of the Jacobi-scaled block and used as new coordinates
(a sparse change of basis B, φ = B φ̃).  :func:`dense_condensed` solves the
condensed problem densely; :func:`sparse_condensed` runs shift-invert Lanczos on
it without forming K_c: one sparse LU of K̃ − σM̃ applies (K_c − σM_aa)⁻¹ to a
right-hand side on a (the z rows carry zero), and the same solve recovers φ_z.

A coordinate with neither mass nor stiffness, or a massless set that K does
not restrain, is refused naming the DOFs (``dof_names``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from .pencil import PIVOT_TOL as _PIVOT_TOL
from .pencil import ModalError
from .pencil import check_positive_definite as _check_positive_definite
from .pencil import dense_lowest as _dense_lowest

__all__ = ["MAX_BLOCK", "MassSplit", "check_mass_diagonal", "dense_condensed",
           "dense_mass_coordinates", "dof_name", "sparse_condensed", "split_mass"]

#: Largest connected block of M (DOFs) split by a dense eigen-decomposition on the sparse path.
MAX_BLOCK = 600


def dof_name(k: int, dof_names: Sequence[str] | None) -> str:
    """``dof_names[k]`` (for example ``"GRID 12 component 5"``) or ``"DOF k"``."""
    if dof_names is not None and 0 <= k < len(dof_names):
        return str(dof_names[k])
    return f"DOF {k}"


def _listed(idx: Sequence[int], dof_names: Sequence[str] | None) -> str:
    names = ", ".join(dof_name(int(k), dof_names) for k in list(idx)[:4])
    return names + (f" and {len(idx) - 4} more" if len(idx) > 4 else "")


def check_mass_diagonal(K, M, dof_names: Sequence[str] | None) -> np.ndarray:
    """Check M's diagonal; the indices of the DOFs without mass (zero rows of M).

    Raises
    ------
    ModalError
        For a negative mass, a zero diagonal with off-diagonal mass (M not
        semi-definite), a DOF with neither mass nor stiffness, or an M that is zero.
    """
    d = M.diagonal()
    neg = np.flatnonzero(d < 0.0)
    if neg.size:
        k = int(neg[0])
        raise ModalError(f"M is not positive semi-definite: {dof_name(k, dof_names)} has "
                         f"negative mass {d[k]:.3g}")
    if not np.any(d > 0.0):
        raise ModalError("M is zero: no DOF has mass")
    zero = np.flatnonzero(d == 0.0)
    if zero.size:
        rows = sp.csr_matrix(M)[zero]
        rows.eliminate_zeros()
        coupled = np.flatnonzero(np.diff(rows.indptr))
        if coupled.size:
            raise ModalError(f"M is not positive semi-definite: "
                             f"{dof_name(int(zero[coupled[0]]), dof_names)} has no mass on the "
                             "diagonal but mass coupling to other DOFs")
        loose = zero[K.diagonal()[zero] <= 0.0]
        if loose.size:
            raise ModalError(f"{_listed(loose, dof_names)}: neither mass nor stiffness "
                             "(constrain the DOF or connect it)")
    return zero


@dataclass(frozen=True)
class MassSplit:
    """K̃ = BᵀKB, M̃ = BᵀMB with the coordinates split into massy (a) and massless (z).

    Attributes
    ----------
    K, M : csr_matrix, shape (n, n)
        The pencil in the new coordinates; the rows and columns z of M are zero.
    B : csr_matrix or None
        φ = B φ̃ (None: the coordinates are the DOFs).
    a, z : ndarray of int
        Coordinates with mass (M_aa positive definite) and without.
    """

    K: sp.csr_matrix
    M: sp.csr_matrix
    B: sp.csr_matrix | None
    a: np.ndarray
    z: np.ndarray

    def to_dofs(self, x: np.ndarray) -> np.ndarray:
        """Shapes on the DOFs, B x, shape (n, k)."""
        return x if self.B is None else np.asarray(self.B @ x)

    def motion(self, x: np.ndarray) -> np.ndarray:
        """A coordinate vector as DOF motion (for messages)."""
        return self.to_dofs(x[:, None])[:, 0]


def split_mass(K, M, zero: np.ndarray, dof_names: Sequence[str] | None, *,
               max_block: int | None = MAX_BLOCK) -> MassSplit:
    """Split a semi-definite M into coordinates with and without mass.

    Parameters
    ----------
    K, M : ndarray or sparse, shape (n, n)
        The pencil (checked by :func:`check_mass_diagonal`, whose zero rows are ``zero``).
    zero : ndarray of int
        DOFs without mass.
    dof_names : sequence of str or None
        Names for the messages.
    max_block : int or None
        Largest connected block of M split by a dense eigen-decomposition
        (None: any size, for the dense path).

    Raises
    ------
    ModalError
        For an indefinite block of M, or a singular block larger than ``max_block``.
    """
    n = K.shape[0]
    Ks, Ms = sp.csr_matrix(K), sp.csr_matrix(M)
    massy = np.setdiff1d(np.arange(n), zero)
    Maa = Ms[massy][:, massy]
    try:
        _check_positive_definite(Maa)
        return MassSplit(Ks, Ms, None, massy, zero)
    except ModalError:
        pass
    # Some combinations of the massy DOFs carry no mass: split each connected block.
    s = 1.0 / np.sqrt(Maa.diagonal())
    scaled = sp.csr_matrix(sp.diags(s) @ Maa @ sp.diags(s))
    n_comp, label = connected_components(scaled, directed=False)
    rows, cols, vals, null = [], [], [], []
    for comp in range(n_comp):
        local = np.flatnonzero(label == comp)
        idx = massy[local]
        if local.size == 1:
            rows.append(idx)
            cols.append(idx)
            vals.append(s[local])
            continue
        if max_block is not None and local.size > max_block:
            block = scaled[local][:, local]
            try:
                _check_positive_definite(block)
            except ModalError:
                raise ModalError(
                    f"M is singular on a connected set of {local.size} DOFs with mass (from "
                    f"{dof_name(int(idx[0]), dof_names)}); solve densely (dense_threshold >= "
                    f"{n}) or give the masses their rotary inertia") from None
            rows.append(np.repeat(idx, local.size))
            cols.append(np.tile(idx, local.size))
            vals.append(np.diag(s[local]).ravel())
            continue
        mu, Q = np.linalg.eigh(scaled[local][:, local].toarray())
        top = float(mu[-1])
        if mu[0] < -1e-10 * top:
            raise ModalError(f"M is not positive semi-definite on {_listed(idx, dof_names)} "
                             f"(eigenvalue {mu[0]:.3g} of the unit-diagonal block)")
        SQ = s[local, None] * Q  # column j becomes coordinate idx[j]
        rows.append(np.repeat(idx, local.size))
        cols.append(np.tile(idx, local.size))
        vals.append(SQ.ravel())
        null.append(idx[mu <= _PIVOT_TOL * top])
    rows += [zero]
    cols += [zero]
    vals += [np.ones(zero.size)]
    B = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    z = np.sort(np.concatenate([zero, *null])).astype(int)
    a = np.setdiff1d(np.arange(n), z)
    Kt = sp.csr_matrix(B.T @ Ks @ B)
    Mt = sp.lil_matrix(B.T @ Ms @ B)
    Mt[z, :] = 0.0
    Mt[:, z] = 0.0
    Mt = sp.csr_matrix(Mt)
    Mt.eliminate_zeros()
    return MassSplit(0.5 * (Kt + Kt.T), 0.5 * (Mt + Mt.T), B, a, z)


def dense_mass_coordinates(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates in which a dense positive semi-definite M is diagonal, massless ones at 0.

    The dense counterpart of :func:`split_mass`: the Jacobi-scaled M (unit
    diagonal on the DOFs with mass) is eigen-decomposed once, and its null
    directions (eigenvalue ≤ ``PIVOT_TOL`` × the largest, the rule of
    :func:`split_mass`) and the DOFs with a zero diagonal are the massless
    coordinates.

    Parameters
    ----------
    M : ndarray, shape (n, n)

    Returns
    -------
    B : ndarray, shape (n, n)
        φ = B φ̃; invertible, and Bᵀ M B = diag(mu) up to rounding.
    mu : ndarray, shape (n,)
        The coordinates' masses, exactly 0 for the massless ones.
    """
    n = M.shape[0]
    d = np.diagonal(M)
    has = np.flatnonzero(d > 0.0)
    if has.size == 0:
        return np.eye(n), np.zeros(n)
    s = 1.0 / np.sqrt(d[has])
    mu_h, Q = np.linalg.eigh(s[:, None] * M[np.ix_(has, has)] * s[None, :])
    mu_h[mu_h <= _PIVOT_TOL * float(mu_h[-1])] = 0.0
    B = np.zeros((n, n))
    B[np.ix_(has, np.arange(has.size))] = s[:, None] * Q
    rest = np.setdiff1d(np.arange(n), has)
    B[rest, has.size + np.arange(rest.size)] = 1.0
    return B, np.concatenate([mu_h, np.zeros(rest.size)])


def _unrestrained(split: MassSplit, Kzz: np.ndarray, dof_names) -> ModalError:
    """The error for a massless set that K does not restrain, naming its largest motions."""
    _, v = np.linalg.eigh(Kzz)
    x = np.zeros(split.K.shape[0])
    x[split.z] = v[:, 0]
    motion = split.motion(x)
    worst = [k for k in np.argsort(-np.abs(motion))[:3]
             if abs(motion[k]) > 1e-3 * np.abs(motion).max()]
    return ModalError(f"the massless DOFs are not restrained by the stiffness: a motion of "
                      f"{_listed(sorted(worst), dof_names)} has neither mass nor strain energy "
                      "(add mass or stiffness, or constrain it)")


def dense_condensed(split: MassSplit, dof_names: Sequence[str] | None,
                    ) -> Callable[[int], tuple[np.ndarray, np.ndarray]]:
    """The lowest-``k`` eigen-solver of the condensed problem (dense); shapes on the DOFs."""
    K = split.K.toarray()
    a, z = split.a, split.z
    Kzz = K[np.ix_(z, z)]
    try:
        chol = sla.cho_factor(Kzz, lower=True, check_finite=False)
        singular = np.min(np.diag(chol[0])) ** 2 <= _PIVOT_TOL * np.max(np.diag(Kzz))
    except np.linalg.LinAlgError:
        singular = True
    if singular:
        raise _unrestrained(split, Kzz, dof_names)
    recover = -sla.cho_solve(chol, K[np.ix_(z, a)], check_finite=False)
    Kc = K[np.ix_(a, a)] + K[np.ix_(a, z)] @ recover
    Kc = 0.5 * (Kc + Kc.T)
    Maa = split.M[a][:, a].toarray()

    def lowest(k: int) -> tuple[np.ndarray, np.ndarray]:
        lam, x = _dense_lowest(Kc, Maa, min(k, a.size))
        full = np.zeros((K.shape[0], x.shape[1]))
        full[a] = x
        full[z] = recover @ x
        return _refine(split, lam, full)

    return lowest


def _refine(split: MassSplit, lam: np.ndarray, vecs: np.ndarray,
            ) -> tuple[np.ndarray, np.ndarray]:
    """One block inverse-iteration step on the full pencil, then Rayleigh–Ritz.

    K_c = K_aa − K_az K_zz⁻¹ K_za loses digits to cancellation when the massless
    DOFs are stiff (eps ‖K‖ absolute, against λ_1 M_aa); one solve with the
    factor of K̃ − σM̃ (σ = −λ_min/2 over the clearly flexible λ) restores them,
    as on the sparse path.  Shapes on the DOFs.
    """
    top = float(np.max(np.abs(lam))) if lam.size else 0.0
    flexible = lam[lam > 1e-8 * top]
    sigma = -0.5 * float(flexible.min()) if flexible.size else -1.0
    try:
        lu = spla.splu(sp.csc_matrix(split.K - sigma * split.M))
    except RuntimeError:
        return lam, split.to_dofs(vecs)
    rhs = np.asarray(split.M @ vecs)
    better = np.column_stack([lu.solve(rhs[:, j]) for j in range(vecs.shape[1])])
    kr = better.T @ (split.K @ better)
    mr = better.T @ (split.M @ better)
    try:
        lam2, y = sla.eigh(0.5 * (kr + kr.T), 0.5 * (mr + mr.T))
    except np.linalg.LinAlgError:
        return lam, split.to_dofs(vecs)
    return lam2, split.to_dofs(better @ y)


def sparse_condensed(split: MassSplit, k: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``k`` finite eigenpairs by shift-invert Lanczos on the condensed problem.

    ARPACK runs on the massy coordinates with the definite M_aa, the operator
    (K_c − σM_aa)⁻¹ b being the a-part of (K̃ − σM̃)⁻¹ [b; 0].  Each Ritz vector
    is then mapped once more through (K̃ − σM̃)⁻¹ M̃ (one inverse-iteration step,
    which fills in its massless part), and a Rayleigh–Ritz step on the full
    pencil gives ascending, M-orthonormal pairs; shapes on the DOFs.
    """
    n = split.K.shape[0]
    a = split.a
    try:
        lu = spla.splu(sp.csc_matrix(split.K - sigma * split.M))
    except RuntimeError as err:
        raise ModalError(f"K - sigma*M is singular for the shift sigma = {sigma:.6g}: a massless "
                         "set is not restrained by the stiffness, or pass another shift") from err

    def solve_a(b: np.ndarray) -> np.ndarray:
        rhs = np.zeros(n)
        rhs[a] = b
        return lu.solve(rhs)[a]

    Maa = sp.csr_matrix(split.M[a][:, a])
    op = spla.LinearOperator((a.size, a.size), matvec=solve_a, dtype=float)
    shape_only = spla.LinearOperator((a.size, a.size), matvec=lambda x: x, dtype=float)
    v0 = np.random.default_rng(20250101).standard_normal(a.size)  # deterministic start
    try:
        _, va = spla.eigsh(shape_only, k=k, M=Maa, sigma=sigma, which="LM", mode="normal",
                           OPinv=op, v0=v0)
    except spla.ArpackNoConvergence as err:
        raise ModalError("the shift-invert Lanczos eigen-solution did not converge; "
                         "try another shift or a larger dense_threshold") from err
    rhs = np.zeros((n, k))
    rhs[a] = Maa @ va
    vecs = np.column_stack([lu.solve(rhs[:, j]) for j in range(k)])
    kr = vecs.T @ (split.K @ vecs)
    mr = vecs.T @ (split.M @ vecs)
    lam, y = sla.eigh(0.5 * (kr + kr.T), 0.5 * (mr + mr.T))
    return lam, split.to_dofs(vecs @ y)
