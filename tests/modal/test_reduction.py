"""Tests of bayesupdate.modal.reduction: Guyan and Craig-Bampton reduction."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bayesupdate.modal import ModalError, ReducedModel, craig_bampton, guyan
from tests.chains import chain_stiffness


def chain(masses, k: float = 1.0, *, fixed: bool = True):
    """Spring-mass chain: springs k between neighbours (and to the ground at DOF 0 when
    fixed), the last mass free; masses may be zero (massless DOFs)."""
    m = np.asarray(masses, dtype=float)
    return chain_stiffness(m.size, k, fixed=fixed), sp.diags(m, format="csr")


def reduced_eigenvalues(red: ReducedModel) -> np.ndarray:
    return sla.eigvalsh(red.K, red.M)


# ---------------------------------------------------------------------------
# Guyan
# ---------------------------------------------------------------------------


def test_guyan_exact_for_static_loads_at_kept_dofs(rng):
    # Static condensation is exact for loads at the kept DOFs: K_r⁻¹ f_m equals the
    # full solution at the kept DOFs, and T q equals it everywhere (Guyan 1965;
    # Craig and Kurdila, Fundamentals of Structural Dynamics, Sec. 16.2).
    # Tolerance 1e-10 relative: both are direct solves of a cond ~ 1e4 system.
    n = 60
    K, M = chain(rng.uniform(0.5, 1.5, n), k=3.0)
    kept = rng.choice(n, size=7, replace=False)  # unsorted on purpose
    red = guyan(K, M, kept)
    assert red.K.shape == (7, 7) and red.T.shape == (n, 7) and red.n_generalized == 0
    np.testing.assert_array_equal(red.kept, kept)
    np.testing.assert_array_equal(red.T[kept], np.eye(7))
    f_m = rng.standard_normal(7)
    f = np.zeros(n)
    f[kept] = f_m
    u = spla.spsolve(sp.csc_matrix(K), f)
    q = np.linalg.solve(red.K, f_m)
    np.testing.assert_allclose(q, u[kept], rtol=1e-10)
    np.testing.assert_allclose(red.expand(q), u, rtol=1e-10)
    # reduced matrices exactly symmetric
    assert np.array_equal(red.K, red.K.T) and np.array_equal(red.M, red.M.T)


def test_guyan_dense_input_and_all_kept(rng):
    # Dense input gives the same result as sparse; keeping every DOF is the
    # identity transformation (K_r = K exactly up to the DOF order).
    n = 12
    K, M = chain(rng.uniform(0.5, 1.5, n))
    kept = np.array([3, 0, 7])
    a, b = guyan(K, M, kept), guyan(K.toarray(), M.toarray(), kept)
    np.testing.assert_allclose(a.K, b.K, rtol=1e-14)
    perm = rng.permutation(n)
    full = guyan(K, M, perm)
    np.testing.assert_allclose(full.K, K.toarray()[np.ix_(perm, perm)], rtol=1e-15)
    np.testing.assert_allclose(full.M, M.toarray()[np.ix_(perm, perm)], rtol=1e-15)


def test_guyan_exact_eigenvalues_when_omitted_dofs_are_massless():
    # With M_oo = 0 and M_om = 0 the omitted DOFs follow the kept ones statically
    # in every mode, so Guyan reduction is exact for all finite eigenvalues.
    # Reference: the pencil M φ = μ K φ (K positive definite) by LAPACK, λ = 1/μ for
    # μ > 0.  Tolerance 1e-10 relative (cond(K) ~ 1e3).
    n = 30
    masses = np.zeros(n)
    kept = np.arange(2, n, 3)
    masses[kept] = np.linspace(1.0, 2.0, kept.size)
    K, M = chain(masses, k=2.0)
    mu = sla.eigvalsh(M.toarray(), K.toarray())
    lam_exact = np.sort(1.0 / mu[mu > 1e-12 * mu.max()])
    assert lam_exact.size == kept.size
    red = guyan(K, M, kept)
    np.testing.assert_allclose(reduced_eigenvalues(red), lam_exact, rtol=1e-10)


def test_guyan_overestimates_when_omitted_dofs_have_mass():
    # Sanity check of the previous test: with mass on omitted DOFs Guyan is a
    # Rayleigh-Ritz approximation, so its eigenvalues are upper bounds, not exact.
    n = 30
    K, M = chain(np.ones(n))
    kept = np.arange(2, n, 3)
    lam_g = reduced_eigenvalues(guyan(K, M, kept))
    lam = sla.eigvalsh(K.toarray(), M.toarray())[: kept.size]
    assert np.all(lam_g >= lam * (1 - 1e-12))
    assert np.max(lam_g / lam - 1) > 1e-3


# ---------------------------------------------------------------------------
# Craig-Bampton
# ---------------------------------------------------------------------------

# Fixed-free chain of 40 unit masses, kept DOFs 6, 17, 30, 39 (39 the free end).
# The omitted set splits into fixed-fixed segments of 6, 10, 12 and 8 masses, with
# fixed-interface eigenvalues 2k(1 - cos(jπ/(L+1))), L + 1 = 7, 11, 13, 9
# (Strang, Introduction to Applied Mathematics, Sec. 1.5, the second-difference
# matrix): no value is shared between segments, so each fixed-interface mode set is
# unique up to sign and the Craig-Bampton bases are nested as modes are added.
CB_N = 40
CB_KEPT = np.array([6, 17, 30, 39])
CB_SEGMENTS = (6, 10, 12, 8)


def cb_fixed_interface_exact(k: float = 1.0) -> np.ndarray:
    lam = [
        2 * k * (1 - np.cos(j * np.pi / (length + 1)))
        for length in CB_SEGMENTS
        for j in range(1, length + 1)
    ]
    return np.sort(lam)


def test_craig_bampton_converges_monotonically_to_full_model():
    # Adding fixed-interface modes enlarges the Rayleigh-Ritz subspace, so each CB
    # eigenvalue decreases monotonically towards the full one (Courant-Fischer),
    # staying an upper bound; with all 36 omitted modes T is square and
    # non-singular, so the reduced model is exact.  Tolerances: monotone to 1e-12
    # (round-off on λ), exact to 1e-8 relative as required.
    K, M = chain(np.ones(CB_N))
    lam_full = sla.eigvalsh(K.toarray(), M.toarray())
    n_o = CB_N - CB_KEPT.size
    errs = []
    for nm in range(n_o + 1):
        red = craig_bampton(K, M, CB_KEPT, nm)
        lam_r = reduced_eigenvalues(red)
        errs.append(lam_r[:3] / lam_full[:3] - 1.0)
    errs = np.array(errs)
    assert np.all(errs > -1e-12)  # upper bounds
    assert np.all(np.diff(errs, axis=0) <= 1e-12)  # monotone
    assert errs[0].min() > 1e-5  # Guyan (no modes) is visibly off ...
    assert errs[-1].max() < 1e-8  # ... and all modes recover the full model
    assert errs[8].max() < 0.5 * errs[0].max()  # and the error really decreases
    red = craig_bampton(K, M, CB_KEPT, n_o)
    np.testing.assert_allclose(reduced_eigenvalues(red), lam_full, rtol=1e-8)


def test_craig_bampton_structure_and_fixed_interface_modes():
    # The modal block is (Λ, I) for mass-normalized fixed-interface modes, the
    # fixed-interface eigenvalues match the closed form of the segments (1e-10),
    # and the constraint-mode block equals Guyan (n_modes = 0) exactly.
    K, M = chain(np.ones(CB_N))
    nm = 7
    red = craig_bampton(K, M, CB_KEPT, nm)
    nk = CB_KEPT.size
    assert red.K.shape == (nk + nm, nk + nm) and red.n_generalized == nm
    np.testing.assert_allclose(
        red.fixed_interface_eigenvalues, cb_fixed_interface_exact()[:nm], rtol=1e-10
    )
    np.testing.assert_allclose(red.M[nk:, nk:], np.eye(nm), atol=1e-12)
    np.testing.assert_allclose(
        red.K[nk:, nk:], np.diag(red.fixed_interface_eigenvalues), atol=1e-12
    )
    # fixed-interface modes vanish at the kept DOFs and the kept-kept block is I
    np.testing.assert_array_equal(red.T[CB_KEPT, nk:], 0.0)
    np.testing.assert_array_equal(red.T[CB_KEPT, :nk], np.eye(nk))
    assert np.array_equal(red.K, red.K.T) and np.array_equal(red.M, red.M.T)
    g = guyan(K, M, CB_KEPT)
    cb0 = craig_bampton(K, M, CB_KEPT, 0)
    np.testing.assert_allclose(cb0.K, g.K, rtol=1e-15)
    np.testing.assert_allclose(red.K[:nk, :nk], g.K, rtol=1e-12)


def test_craig_bampton_sparse_and_dense_paths_agree(rng):
    # A 400-DOF chain with random masses, 5 kept DOFs: fixed-interface modes by
    # shift-invert Lanczos (dense_threshold=0) and by LAPACK agree; reduced
    # eigenvalues to 1e-10 relative (both paths converge to round-off).
    n = 400
    K, M = chain(rng.uniform(0.5, 1.5, n))
    kept = np.array([50, 130, 210, 300, 399])
    dense = craig_bampton(K, M, kept, 12, dense_threshold=1000)
    sparse = craig_bampton(K, M, kept, 12, dense_threshold=0)
    np.testing.assert_allclose(
        sparse.fixed_interface_eigenvalues, dense.fixed_interface_eigenvalues, rtol=1e-10
    )
    np.testing.assert_allclose(reduced_eigenvalues(sparse), reduced_eigenvalues(dense), rtol=1e-10)
    np.testing.assert_allclose(sparse.M[5:, 5:], np.eye(12), atol=1e-10)


def test_craig_bampton_with_massless_omitted_dofs():
    # Omitted DOFs without mass: the fixed-interface problem has only as many
    # finite modes as massive omitted DOFs.  Keeping them all is exact (compare
    # M φ = μ K φ, λ = 1/μ, 1e-9 relative); asking for more is refused.
    n = 24
    masses = np.ones(n)
    masses[1::2] = 0.0  # every other DOF massless
    kept = np.array([4, 12, 22])  # kept DOFs carry mass
    K, M = chain(masses)
    omit = np.setdiff1d(np.arange(n), kept)
    n_massive = int(np.count_nonzero(masses[omit]))
    red = craig_bampton(K, M, kept, n_massive)
    mu = sla.eigvalsh(M.toarray(), K.toarray())
    lam_exact = np.sort(1.0 / mu[mu > 1e-12 * mu.max()])
    np.testing.assert_allclose(reduced_eigenvalues(red), lam_exact, rtol=1e-9)
    with pytest.raises(ModalError, match="finite"):
        craig_bampton(K, M, kept, n_massive + 1)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("reduce", [guyan, lambda K, M, kept: craig_bampton(K, M, kept, 1)])
def test_kept_index_errors(reduce):
    K, M = chain(np.ones(6))
    with pytest.raises(ModalError, match="out of range"):
        reduce(K, M, [0, 6])
    with pytest.raises(ModalError, match="out of range"):
        reduce(K, M, [-1, 2])
    with pytest.raises(ModalError, match="more than once"):
        reduce(K, M, [2, 3, 2])
    with pytest.raises(ModalError, match="integer"):
        reduce(K, M, [1.0, 2.0])
    with pytest.raises(ModalError, match="non-empty"):
        reduce(K, M, [])


def test_omitted_dofs_not_restrained():
    # A free-free chain is restrained by any single kept DOF, but a planar square
    # truss kept at one DOF still has two rigid motions of the omitted set.
    K, M = chain(np.ones(5), fixed=False)
    guyan(K, M, [2])  # fine
    # unit square, 4 sides + 2 diagonals; bar stiffness c cᵀ with unit EA/L
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    Kt = np.zeros((8, 8))
    for a, b in [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]:
        d = nodes[b] - nodes[a]
        length = np.linalg.norm(d)
        kb = np.outer(d, d) / length**3
        for i, j, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            Kt[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] += sgn * kb
    with pytest.raises(ModalError, match="not restrained by the kept set"):
        guyan(Kt, np.eye(8), [0])
    with pytest.raises(ModalError, match="not restrained by the kept set"):
        craig_bampton(Kt, np.eye(8), [0], 2)
    # an omitted DOF with no stiffness at all
    K0 = sp.block_diag([K, sp.csr_matrix((1, 1))], format="csr")
    with pytest.raises(ModalError, match="not restrained"):
        guyan(K0, sp.identity(6), [0])


def test_matrix_and_n_modes_errors():
    K, M = chain(np.ones(6))
    Kd = K.toarray()
    bad = Kd.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ModalError, match="NaN"):
        guyan(bad, M, [0])
    bad = Kd.copy()
    bad[0, 1] += 1e-3
    with pytest.raises(ModalError, match="not symmetric"):
        guyan(bad, M, [0])
    with pytest.raises(ModalError, match="shape"):
        guyan(Kd, np.eye(5), [0])
    with pytest.raises(ModalError, match="n_modes"):
        craig_bampton(K, M, [0, 5], 5)
    with pytest.raises(ModalError, match="n_modes"):
        craig_bampton(K, M, [0, 5], -1)
    with pytest.raises(ModalError, match="integer"):
        craig_bampton(K, M, [0, 5], 1.5)
