"""Normal modes of the undamped structure, K φ = λ M φ (Eq. 2).

:func:`solve_modes` returns the lowest flexible modes of a stiffness and mass
pair, mass-normalized (φᵀ M φ = I), with the rigid-body modes of a free or
partly free structure detected and set apart.  Small models (``n_dof <=
dense_threshold``) are solved densely with LAPACK (``scipy.linalg.eigh`` with
``subset_by_index``); larger ones with shift-invert Lanczos (ARPACK through
``scipy.sparse.linalg.eigsh``) about a small negative shift, so that a
singular K (rigid-body modes) can be factorized (and, for a free structure,
once more about −λ_1 when the tiny shift has cost accuracy).  Both paths end with the same
Rayleigh–Ritz clean-up, rigid-body detection and sign convention, so they give
the same answer to round-off.

Rigid-body modes
----------------
A computed mode φ is rigid when its strain energy is zero to round-off: the
energy φᵀKφ is a sum of element terms, and for a rigid motion they cancel, so

    |φᵀ K φ| ≤ rigid_tol · |φ|ᵀ |K| |φ|      (|·| elementwise).

The test looks at the mode alone, not at the other eigenvalues computed, so the
count does not depend on how many modes are asked for, nor on units or DOF
scaling.  Measured on the built-in examples and on free–free beams, rigid modes
sit at 1e-19 to 6e-17 of their absolute energy (dense and sparse paths, up to
2,952 DOFs) and the lowest flexible mode of a free–free beam of N cubic
elements at about 1e-11 (N/1000)^-4; the default ``rigid_tol = 1e-12`` lies
between.

Massless DOFs
-------------
A positive semi-definite M is legal (NASTRAN's lumped CBAR mass leaves the
rotations massless).  The dense path condenses the massless set statically,
K_c = K_rr − K_rn K_nn⁻¹ K_nr in a basis that splits M into its range (r) and
null space (n) (exact for the finite eigenvalues), and recovers
φ_n = −K_nn⁻¹ K_nr φ_r; the sparse path runs shift-invert Lanczos, which
needs only K − σM to be non-singular, and purifies the Ritz vectors with one
more application of (K − σM)⁻¹ M.  A DOF with neither mass nor stiffness, or a
massless set that K does not restrain, has no finite eigenvalue and is refused,
naming the DOF when ``dof_names`` is given.

Units: the eigenvalues λ = ω² are in (rad/s)² when K and M are in consistent
units (N/m and kg, or N/mm and t); frequencies are f = ω / 2π in Hz.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .factor import factor_definite
from .pencil import ModalError
from .pencil import dense_lowest as _dense_lowest
from .pencil import is_definite as _is_definite

if TYPE_CHECKING:
    from .massless import MassSplit

__all__ = ["FewerModesError", "ModalError", "ModalSolution", "mass_normalize", "solve_modes"]


class FewerModesError(ModalError):
    """The model has fewer flexible modes (or DOFs) than were asked for.

    A caller that asks for spare modes may ask for fewer; every other
    :class:`ModalError` (an indefinite K, an unrestrained massless set) says the
    model itself cannot be solved, and asking for fewer modes only hides it.
    """

#: Rigid-body modes set apart beyond the requested flexible ones (a free 3-D body has 6).
_MAX_RIGID = 6
#: Additional modes computed for a clean spectral gap.
_EXTRA = 4
#: Relative asymmetry above which K or M is refused.
_SYM_TOL = 1e-8
#: Backward error of a sparse-path mode above which it is recomputed about a better shift.
_BACKWARD_TOL = 1e-14
#: Default rigid-body tolerance: |φᵀKφ| / (|φ|ᵀ|K||φ|) below it is a rigid mode.
RIGID_TOL = 1e-12


@dataclass(frozen=True)
class ModalSolution:
    """Lowest flexible modes of K φ = λ M φ (Eq. 2), with the rigid-body modes apart.

    Parameters
    ----------
    eigenvalues : ndarray, shape (n,)
        Flexible eigenvalues λ = ω², (rad/s)², ascending.
    frequencies_hz : ndarray, shape (n,)
        Natural frequencies f = √λ / 2π, Hz.
    shapes : ndarray, shape (n_dof, n)
        Flexible mode shapes, mass-normalized (φᵀ M φ = I), each with its
        largest-magnitude component positive.
    rigid_shapes : ndarray, shape (n_dof, n_rigid)
        A mass-orthonormal basis of the rigid-body (zero-frequency) modes.
    n_rigid : int
        Number of rigid-body modes detected.
    n_massless : int
        Dimension of the null space of M (infinite eigenvalues, no mode): exact
        on the dense path; on the sparse path the number of DOFs without mass
        (a lower bound).  The model has at most ``n_dof - n_rigid - n_massless``
        flexible modes.
    """

    eigenvalues: np.ndarray
    frequencies_hz: np.ndarray
    shapes: np.ndarray
    rigid_shapes: np.ndarray
    n_rigid: int
    n_massless: int = 0

    @property
    def n_modes(self) -> int:
        """Number of flexible modes held."""
        return int(self.eigenvalues.size)

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies ω = √λ, rad/s, shape (n,)."""
        return np.sqrt(self.eigenvalues)


# ---------------------------------------------------------------------------
# input checks (shared with reduction.py)
# ---------------------------------------------------------------------------


def _as_matrix(a: object, name: str) -> np.ndarray | sp.csr_matrix:
    """Return ``a`` as a real float ndarray or csr_matrix, or raise ModalError."""
    if sp.issparse(a):
        if np.iscomplexobj(a.data):
            raise ModalError(f"{name} must be real, got a complex matrix")
        out: np.ndarray | sp.csr_matrix = sp.csr_matrix(a, dtype=float)
        data = out.data
    else:
        arr = np.asarray(a)
        if np.iscomplexobj(arr):
            raise ModalError(f"{name} must be real, got a complex matrix")
        try:
            out = arr.astype(float)
        except (TypeError, ValueError) as err:
            raise ModalError(f"{name} must be a numeric matrix") from err
        data = out
    if out.ndim != 2 or out.shape[0] != out.shape[1]:
        raise ModalError(f"{name} must be a square matrix, got shape {out.shape}")
    if out.shape[0] == 0:
        raise ModalError(f"{name} is empty")
    if not np.all(np.isfinite(data)):
        raise ModalError(f"{name} contains NaN or inf")
    return out


def _max_abs(a: np.ndarray | sp.csr_matrix) -> float:
    """Largest absolute entry of a dense or sparse matrix (0 for an empty one)."""
    data = a.data if sp.issparse(a) else a
    return float(np.max(np.abs(data))) if data.size else 0.0


def _check_symmetric(a: np.ndarray | sp.csr_matrix, name: str) -> None:
    """Raise ModalError if max|A − Aᵀ| / max|A| exceeds 1e-8."""
    scale = _max_abs(a)
    if scale == 0.0:
        return
    asym = _max_abs(a - a.T) / scale
    if asym > _SYM_TOL:
        raise ModalError(f"{name} is not symmetric (relative asymmetry {asym:.3g} > {_SYM_TOL:g})")


def check_pair(K: object, M: object) -> tuple[np.ndarray | sp.csr_matrix, ...]:
    """Validate a stiffness/mass pair: real, finite, square, same shape, symmetric."""
    Kc = _as_matrix(K, "K")
    Mc = _as_matrix(M, "M")
    if Kc.shape != Mc.shape:
        raise ModalError(f"K has shape {Kc.shape} but M has shape {Mc.shape}")
    _check_symmetric(Kc, "K")
    _check_symmetric(Mc, "M")
    return Kc, Mc


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def mass_normalize(phi: np.ndarray, M: np.ndarray | sp.spmatrix) -> np.ndarray:
    """Scale mode shapes to unit modal mass, φᵢᴴ M φᵢ = 1.

    Parameters
    ----------
    phi : ndarray, shape (n_dof,) or (n_dof, k)
        Mode shapes (real or complex), one per column.
    M : ndarray or sparse matrix, shape (n_dof, n_dof)
        Mass matrix (symmetric).

    Returns
    -------
    ndarray, same shape as ``phi``
        The shapes divided column by column by √(φᵢᴴ M φᵢ).

    Raises
    ------
    ModalError
        If the shapes do not match M, or a modal mass is not positive.
    """
    p = np.asarray(phi)
    one_d = p.ndim == 1
    p2 = p[:, None] if one_d else p
    if p2.ndim != 2 or p2.shape[0] != M.shape[0]:
        raise ModalError(f"phi has shape {p.shape}, expected ({M.shape[0]}, k)")
    modal_mass = np.real(np.einsum("ik,ik->k", p2.conj(), M @ p2))
    if np.any(~np.isfinite(modal_mass)) or np.any(modal_mass <= 0.0):
        raise ModalError("a mode shape has zero or negative modal mass φᴴMφ")
    out = p2 / np.sqrt(modal_mass)
    return out[:, 0] if one_d else out


def sign_convention(phi: np.ndarray) -> np.ndarray:
    """Flip each column so that its largest-magnitude component is positive.

    Among components within a relative 1e-6 of the largest magnitude, the one
    with the lowest index decides, so that symmetric shapes (two equal extremes)
    get the same sign on every solver path.
    """
    if phi.shape[1] == 0:
        return phi
    a = np.abs(phi)
    big = a >= (1.0 - 1e-6) * a.max(axis=0, keepdims=True)
    idx = np.argmax(big, axis=0)
    sgn = np.sign(phi[idx, np.arange(phi.shape[1])])
    sgn[sgn == 0] = 1.0
    return phi * sgn


def _spectral_scale(K: np.ndarray | sp.csr_matrix, M: np.ndarray | sp.csr_matrix) -> float:
    """A rough size of the eigenvalues, max|K| / max|M| (1 when either is zero)."""
    k, m = _max_abs(K), _max_abs(M)
    return k / m if k > 0.0 and m > 0.0 else 1.0


def _default_shift(K: np.ndarray | sp.csr_matrix, M: np.ndarray | sp.csr_matrix) -> float:
    """Small negative shift σ = −1e-10 · min_i(K_ii / M_ii) for shift-invert.

    By the Rayleigh quotient the lowest eigenvalue is at most min K_ii / M_ii, so σ
    lies well below the flexible spectrum (good separation of 1/(λ − σ)) while
    K − σM stays factorizable when K is singular.
    """
    kd, md = K.diagonal(), M.diagonal()
    ok = (kd > 0.0) & (md > 0.0)
    base = float(np.min(kd[ok] / md[ok])) if np.any(ok) else _spectral_scale(K, M)
    return -1e-10 * base


def sparse_lowest(
    K: sp.csr_matrix,
    M: sp.csr_matrix,
    k: int,
    sigma: float,
    op_inv: spla.LinearOperator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``k`` eigenpairs by shift-invert Lanczos about ``sigma``, Ritz-refined.

    ``op_inv`` applies (K − σM)⁻¹ when a factorization is already at hand;
    otherwise K − σM is factorized here (:func:`bayesupdate.modal.factor.factor_definite`:
    a Cholesky factor where σ lies below the spectrum and CHOLMOD is
    installed, else a sparse LU, in a symmetric fill-reducing order; SuperLU's
    default COLAMD ordering with partial pivoting fills far more on shell-like
    patterns).  M must be positive definite (ARPACK's M-inner product); a
    semi-definite M goes through :func:`bayesupdate.modal.massless.sparse_condensed`.
    """
    n = K.shape[0]
    if op_inv is None:
        try:
            lu = factor_definite(K - sigma * M)
        except RuntimeError as err:
            raise ModalError(
                f"K - sigma*M is singular for the shift sigma = {sigma:.6g}; pass another shift"
            ) from err
        op_inv = spla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    v0 = np.random.default_rng(20250101).standard_normal(n)  # deterministic start
    try:
        _, vecs = spla.eigsh(
            K, k=k, M=M, sigma=sigma, which="LM", mode="normal", OPinv=op_inv, v0=v0
        )
    except spla.ArpackNoConvergence as err:
        raise ModalError(
            "the shift-invert Lanczos eigen-solution did not converge; "
            "try another shift or a larger dense_threshold"
        ) from err
    # Rayleigh-Ritz on the converged subspace: M-orthonormal vectors, ascending λ.
    kr = vecs.T @ (K @ vecs)
    mr = vecs.T @ (M @ vecs)
    lam, y = sla.eigh(0.5 * (kr + kr.T), 0.5 * (mr + mr.T))
    return lam, vecs @ y


def _energy_ratio(K: np.ndarray | sp.csr_matrix, phi: np.ndarray) -> np.ndarray:
    """|φᵀKφ| / (|φ|ᵀ|K||φ|) per column: 0 to round-off for a rigid-body motion."""
    absK = abs(K) if sp.issparse(K) else np.abs(K)
    energy = np.einsum("ik,ik->k", phi, K @ phi)
    scale = np.einsum("ik,ik->k", np.abs(phi), absK @ np.abs(phi))
    return np.abs(energy) / np.where(scale > 0.0, scale, 1.0)


def _classify(
    K: np.ndarray | sp.csr_matrix, lam: np.ndarray, phi: np.ndarray, rigid_tol: float
) -> np.ndarray:
    """Flag rigid-body modes: zero strain energy to round-off (see the module docstring).

    Raises ModalError for a clearly negative eigenvalue (K not semi-definite).
    """
    ratio = _energy_ratio(K, phi)
    rigid = ratio <= rigid_tol
    bad = np.flatnonzero((lam < 0.0) & ~rigid)
    if bad.size:
        j = int(bad[0])
        raise ModalError(
            f"K is not positive semi-definite: eigenvalue {lam[j]:.6g} < 0 "
            f"(strain energy {ratio[j]:.3g} of its absolute size, above the rigid-body "
            f"tolerance {rigid_tol:g})"
        )
    return rigid


def _backward_error(
    K: sp.csr_matrix, M: sp.csr_matrix, lam: np.ndarray, phi: np.ndarray
) -> np.ndarray:
    """Normwise backward error ‖Kφ − λMφ‖₁ / ((‖K‖₁ + |λ| ‖M‖₁) ‖φ‖₁) per column."""
    r = K @ phi - (M @ phi) * lam
    nk, nm = spla.norm(K, 1), spla.norm(M, 1)
    return np.abs(r).sum(axis=0) / ((nk + np.abs(lam) * nm) * np.abs(phi).sum(axis=0))


# ---------------------------------------------------------------------------
# the solver
# ---------------------------------------------------------------------------


def solve_modes(
    K: np.ndarray | sp.spmatrix,
    M: np.ndarray | sp.spmatrix,
    n_modes: int,
    *,
    dense_threshold: int = 600,
    shift: float | None = None,
    rigid_tol: float = RIGID_TOL,
    dof_names: Sequence[str] | None = None,
) -> ModalSolution:
    """Lowest ``n_modes`` flexible modes of K φ = λ M φ (Eq. 2).

    Parameters
    ----------
    K : ndarray or sparse matrix, shape (n_dof, n_dof)
        Stiffness matrix, symmetric positive semi-definite (singular for a free
        or partly free structure).
    M : ndarray or sparse matrix, shape (n_dof, n_dof)
        Mass matrix, symmetric positive semi-definite; DOFs without mass
        (massless rotations, for example) are condensed or handled by
        shift-invert (module docstring).
    n_modes : int
        Number of flexible modes wanted (rigid-body modes are not counted).
    dense_threshold : int, optional
        Models with ``n_dof <= dense_threshold`` are solved densely
        (``scipy.linalg.eigh``); larger ones by sparse shift-invert Lanczos.
    shift : float or None, optional
        Shift σ, (rad/s)², of the sparse path; it must lie below the lowest
        eigenvalue wanted.  The default is −1e-10 · min_i(K_ii / M_ii) over the
        DOFs with mass, which keeps K − σM factorizable when K is singular; when
        rigid-body modes are found and the flexible modes show round-off from
        that tiny shift (backward error > 1e-14), they are solved again about
        σ = −λ_1.
    rigid_tol : float, optional
        A mode is rigid when |φᵀKφ| ≤ rigid_tol · |φ|ᵀ|K||φ| (its strain energy
        cancels to round-off); the test does not depend on ``n_modes``.
    dof_names : sequence of str, optional
        A name per DOF (for example ``"GRID 12 component 5"``) for the messages.

    Returns
    -------
    ModalSolution
        Flexible eigenvalues, frequencies (Hz) and mass-normalized shapes, and
        the rigid-body shapes set apart.  Each shape has its largest-magnitude
        component positive; within a repeated eigenvalue the basis is arbitrary.

    Raises
    ------
    ModalError
        On non-square, mismatched, non-finite or non-symmetric matrices, an M
        that is not positive semi-definite, a DOF (or massless motion) with
        neither mass nor stiffness, a K with a clearly negative eigenvalue, or
        when the model has fewer than ``n_modes`` flexible modes (then the
        subclass :class:`FewerModesError`).
    """
    Kc, Mc = check_pair(K, M)
    n_modes = _check_request(n_modes, rigid_tol, Kc.shape[0])
    pencil = _Pencil.of(Kc, Mc, dense_threshold, shift, dof_names)
    k, lam, vecs, rigid = _lowest_classified(pencil, n_modes, rigid_tol)
    if pencil.sparse_path(k) and shift is None:
        lam, vecs, rigid = _solve_again_about_first(pencil, k, lam, vecs, rigid, rigid_tol)
    return _solution(pencil, n_modes, lam, vecs, rigid)


def _check_request(n_modes: object, rigid_tol: float, n: int) -> int:
    """``n_modes`` as an int, checked against the ``n`` DOFs; ``rigid_tol`` checked."""
    if isinstance(n_modes, bool) or not isinstance(n_modes, int | np.integer) or n_modes < 1:
        raise ModalError(f"n_modes must be a positive integer, got {n_modes!r}")
    if not rigid_tol > 0.0:
        raise ModalError(f"rigid_tol must be positive, got {rigid_tol!r}")
    n_modes = int(n_modes)
    if n_modes > n:
        raise FewerModesError(f"n_modes = {n_modes} exceeds the number of DOFs ({n})")
    return n_modes


@dataclass
class _Pencil:
    """The pair K, M as :func:`solve_modes` solves it: path, massless split and shift.

    ``K`` and ``M`` are csr matrices on the sparse path (``dense`` False);
    ``split`` is the massless split of :func:`bayesupdate.modal.massless.split_mass`
    (None for a definite M); ``n_finite`` is the number of finite eigenvalues.
    """

    K: np.ndarray | sp.csr_matrix
    M: np.ndarray | sp.csr_matrix
    dense: bool
    split: MassSplit | None
    n_massless: int
    n_finite: int
    sigma: float
    dof_names: Sequence[str] | None
    dense_solver: Callable[[int], tuple[np.ndarray, np.ndarray]] | None = None

    @classmethod
    def of(cls, Kc: np.ndarray | sp.csr_matrix, Mc: np.ndarray | sp.csr_matrix,
           dense_threshold: int, shift: float | None,
           dof_names: Sequence[str] | None) -> _Pencil:
        """The pencil of a checked pair, with the path of ``dense_threshold``."""
        from .massless import MAX_BLOCK, check_mass_diagonal, split_mass

        n = Kc.shape[0]
        zero = check_mass_diagonal(Kc, Mc, dof_names)
        definite = zero.size == 0 and _is_definite(Mc)
        dense = n <= dense_threshold
        split = None if definite else split_mass(Kc, Mc, zero, dof_names,
                                                 max_block=None if dense else MAX_BLOCK)
        n_massless = 0 if split is None else int(split.z.size)
        sigma = 0.0
        if not dense:
            sigma = _default_shift(Kc, Mc) if shift is None else float(shift)
            Kc, Mc = sp.csr_matrix(Kc), sp.csr_matrix(Mc)
        return cls(Kc, Mc, dense, split, n_massless, n - n_massless, sigma, dof_names)

    def sparse_path(self, k: int) -> bool:
        """Whether ``k`` pairs are solved by sparse Lanczos (else densely)."""
        return not self.dense and k < self.n_finite - 1

    def lowest(self, k: int, about: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The lowest k pairs: sparse Lanczos about σ (or ``about``), else dense."""
        from .massless import dense_condensed, sparse_condensed

        if self.sparse_path(k):
            at = self.sigma if about is None else about
            if self.split is None:
                return sparse_lowest(self.K, self.M, k, at)
            return sparse_condensed(self.split, k, at)
        if self.dense_solver is None:  # dense, or a sparse model asked for (nearly) all modes
            if self.split is None:
                pair = tuple(a.toarray() if sp.issparse(a) else a for a in (self.K, self.M))
                self.dense_solver = lambda j: _dense_lowest(*pair, j)
            else:
                self.dense_solver = dense_condensed(self.split, self.dof_names)
        return self.dense_solver(k)


def _lowest_classified(pencil: _Pencil, n_modes: int, rigid_tol: float
                       ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """The lowest k pairs with at least ``n_modes`` flexible ones (or all finite ones).

    Returns
    -------
    k : int
        Pairs computed.
    lam : ndarray, shape (k,)
        Eigenvalues, (rad/s)², ascending.
    vecs : ndarray, shape (n_dof, k)
        Their vectors.
    rigid : ndarray of bool, shape (k,)
        The rigid-body modes (:func:`_classify`).
    """
    k = min(pencil.n_finite, n_modes + _MAX_RIGID + _EXTRA)
    while True:
        lam, vecs = pencil.lowest(k)
        rigid = _classify(pencil.K, lam, vecs, rigid_tol)
        n_flex = int(np.count_nonzero(~rigid))
        if n_flex >= n_modes or k >= pencil.n_finite:
            return k, lam, vecs, rigid
        k = min(pencil.n_finite, 2 * k)  # more zero-energy modes than expected: ask for more


def _solve_again_about_first(pencil: _Pencil, k: int, lam: np.ndarray, vecs: np.ndarray,
                         rigid: np.ndarray, rigid_tol: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sparse-path pairs again about σ = −λ_1 when the default shift has cost accuracy.

    The tiny default shift makes ‖(K − σM)⁻¹‖ ≈ 1/|σ| when K is singular, and
    round-off of that size pollutes the flexible vectors (backward error
    ~ eps λ / |σ|).  If it shows (rigid modes found, backward error above
    1e-14), solve again about σ = −λ_1 (the first flexible eigenvalue just
    found), where the operator is well scaled; else the pairs as they are.
    """
    if not (rigid.any() and np.count_nonzero(~rigid) > 0):
        return lam, vecs, rigid
    lam1 = float(lam[~rigid][0])
    if np.max(_backward_error(pencil.K, pencil.M, lam[~rigid], vecs[:, ~rigid])) > _BACKWARD_TOL:
        lam, vecs = pencil.lowest(k, -lam1)
        rigid = _classify(pencil.K, lam, vecs, rigid_tol)
    return lam, vecs, rigid


def _solution(pencil: _Pencil, n_modes: int, lam: np.ndarray, vecs: np.ndarray,
              rigid: np.ndarray) -> ModalSolution:
    """The lowest ``n_modes`` flexible pairs, mass-normalized and signed, and the rigid ones."""
    n_flex = int(np.count_nonzero(~rigid))
    if n_flex < n_modes:
        massless = f", {pencil.n_massless} massless" if pencil.n_massless else ""
        raise FewerModesError(
            f"the model has only {n_flex} flexible modes ({int(rigid.sum())} rigid-body"
            f"{massless}), {n_modes} requested"
        )
    Mc = pencil.M
    flex_idx = np.flatnonzero(~rigid)[:n_modes]
    rigid_idx = np.flatnonzero(rigid)
    shapes = sign_convention(mass_normalize(vecs[:, flex_idx], Mc))
    rshapes = vecs[:, rigid_idx]
    if rshapes.shape[1]:
        rshapes = sign_convention(mass_normalize(rshapes, Mc))
    eig = lam[flex_idx].copy()
    return ModalSolution(
        eigenvalues=eig,
        frequencies_hz=np.sqrt(np.maximum(eig, 0.0)) / (2.0 * np.pi),
        shapes=shapes,
        rigid_shapes=rshapes,
        n_rigid=int(rigid_idx.size),
        n_massless=pencil.n_massless,
    )
