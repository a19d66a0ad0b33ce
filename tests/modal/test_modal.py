"""Tests of bayesupdate.modal.eigen against closed-form spring-mass and truss results."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesupdate.modal import ModalError, ModalSolution, mass_normalize, solve_modes
from tests.chains import chain_stiffness

# ---------------------------------------------------------------------------
# tiny model builders (independent of bayesupdate.fem on purpose)
# ---------------------------------------------------------------------------


def chain(n: int, k: float = 1.0, m: float = 1.0, *, fixed: bool) -> tuple[sp.csr_matrix, ...]:
    """Spring-mass chain of n equal masses m and springs k.

    fixed=True: a spring k from the ground to mass 1, the last mass free
    (n springs).  fixed=False: free-free, n - 1 springs between the masses.
    """
    K = chain_stiffness(n, k, fixed=fixed)
    M = sp.identity(n, format="csr") * m
    return K, M


def bar_truss(nodes, bars, ea: float = 1.0, rho_a: float = 1.0):
    """Dense K, lumped M of a pin-jointed truss in 2-D or 3-D (node rows = coordinates).

    Bar stiffness (EA/L) c cᵀ with c the unit direction; half the bar mass ρA L
    lumped on each end node (Cook et al., Concepts and Applications of FEA, Sec. 2.4).
    """
    x = np.asarray(nodes, dtype=float)
    nn, d = x.shape
    K = np.zeros((nn * d, nn * d))
    m = np.zeros(nn * d)
    for a, b in bars:
        dx = x[b] - x[a]
        length = np.linalg.norm(dx)
        c = dx / length
        kb = ea / length * np.outer(c, c)
        ia, ib = slice(a * d, a * d + d), slice(b * d, b * d + d)
        K[ia, ia] += kb
        K[ib, ib] += kb
        K[ia, ib] -= kb
        K[ib, ia] -= kb
        m[ia] += 0.5 * rho_a * length
        m[ib] += 0.5 * rho_a * length
    return K, np.diag(m)


def rigid_basis(nodes) -> np.ndarray:
    """Analytic rigid-body motions: translations and infinitesimal rotations ω × r."""
    x = np.asarray(nodes, dtype=float)
    nn, d = x.shape
    cols = []
    for j in range(d):
        t = np.zeros((nn, d))
        t[:, j] = 1.0
        cols.append(t.ravel())
    if d == 2:
        cols.append(np.column_stack([-x[:, 1], x[:, 0]]).ravel())
    else:
        for axis in np.eye(3):
            cols.append(np.cross(axis, x).ravel())
    return np.column_stack(cols)


def square_truss():
    """Four nodes on a unit square, four sides and both diagonals (6 bars)."""
    nodes = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    bars = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]
    return nodes, bars


def planar_truss_beam(bays: int):
    """A Warren-like planar truss beam: two chords, verticals and one diagonal per bay."""
    nodes = [(float(i), float(j)) for i in range(bays + 1) for j in (0, 1)]
    bars = []
    for i in range(bays):
        b0, t0, b1, t1 = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
        bars += [(b0, b1), (t0, t1), (b0, t1)]
    bars += [(2 * i, 2 * i + 1) for i in range(bays + 1)]
    return nodes, bars


def space_tower(bays: int):
    """A square space-truss tower: per level 4 sides and a plan diagonal, per bay
    4 verticals and 4 face diagonals (statically determinate plus one bar per bay)."""
    corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    nodes = [(cx, cy, float(z)) for z in range(bays + 1) for cx, cy in corners]
    bars = []
    for lev in range(bays + 1):
        n0 = 4 * lev
        bars += [(n0 + c, n0 + (c + 1) % 4) for c in range(4)] + [(n0, n0 + 2)]
        if lev < bays:
            bars += [(n0 + c, n0 + 4 + c) for c in range(4)]
            bars += [(n0 + c, n0 + 4 + (c + 1) % 4) for c in range(4)]
    return nodes, bars


def eig_residual(K, M, sol: ModalSolution) -> float:
    """max_i ‖K φ_i − λ_i M φ_i‖ / (λ_i ‖M φ_i‖)."""
    mphi = M @ sol.shapes
    r = K @ sol.shapes - mphi * sol.eigenvalues
    return float(
        np.max(np.linalg.norm(r, axis=0) / (sol.eigenvalues * np.linalg.norm(mphi, axis=0)))
    )


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------


def test_two_dof_closed_form():
    # Masses m1, m2; spring k1 ground-m1, k2 m1-m2.  det(K - λM) = 0 gives
    # m1 m2 λ² - (m1 k2 + m2 (k1 + k2)) λ + k1 k2 = 0 (any vibrations text,
    # e.g. Rao, Mechanical Vibrations, Sec. 5.3); shape ratio φ2/φ1 = k2/(k2 - λ m2).
    # Tolerance: LAPACK on a 2x2 well-conditioned pencil, 1e-12 relative.
    m1, m2, k1, k2 = 2.0, 1.0, 3.0, 1.0
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    M = np.diag([m1, m2])
    a, b, c = m1 * m2, -(m1 * k2 + m2 * (k1 + k2)), k1 * k2
    disc = np.sqrt(b * b - 4 * a * c)
    lam_exact = np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    sol = solve_modes(K, M, 2)
    assert sol.n_rigid == 0
    np.testing.assert_allclose(sol.eigenvalues, lam_exact, rtol=1e-12)
    np.testing.assert_allclose(sol.frequencies_hz, np.sqrt(lam_exact) / (2 * np.pi), rtol=1e-12)
    ratio = sol.shapes[1] / sol.shapes[0]
    np.testing.assert_allclose(ratio, k2 / (k2 - lam_exact * m2), rtol=1e-10)
    np.testing.assert_allclose(sol.shapes.T @ M @ sol.shapes, np.eye(2), atol=1e-12)


def test_free_free_chain_one_rigid_mode():
    # Free-free chain of N masses, N - 1 springs: λ_j = (2k/m)(1 - cos(jπ/N)),
    # j = 0..N-1, j = 0 the rigid translation (e.g. Strang, Introduction to
    # Applied Mathematics, Sec. 2.2, the free-free second difference matrix).
    # Tolerance 1e-10 relative: cond ~ λ_max/λ_1 ~ 1e3 times machine epsilon.
    n, k, m = 50, 3.0, 2.0
    K, M = chain(n, k, m, fixed=False)
    sol = solve_modes(K, M, 8)
    assert sol.n_rigid == 1
    j = np.arange(1, 9)
    np.testing.assert_allclose(sol.eigenvalues, 2 * k / m * (1 - np.cos(j * np.pi / n)), rtol=1e-10)
    # rigid mode: uniform translation, mass-normalized 1/sqrt(N m), positive
    np.testing.assert_allclose(sol.rigid_shapes[:, 0], np.full(n, 1 / np.sqrt(n * m)), rtol=1e-10)
    # flexible modes M-orthogonal to the rigid one
    np.testing.assert_allclose(sol.rigid_shapes.T @ (M @ sol.shapes), 0.0, atol=1e-12)


@pytest.mark.parametrize("dense_threshold", [600, 0])
def test_square_planar_truss_three_rigid_modes(dense_threshold):
    # A free planar truss has 3 rigid-body modes (2 translations, 1 rotation);
    # the square with both diagonals has 8 DOF - 3 = 5 flexible modes.  The rigid
    # subspace must equal span{tx, ty, rot} (principal angles < 1e-8 rad:
    # eigenvector accuracy eps * λ_max / gap, gap = λ_1).
    nodes, bars = square_truss()
    K, M = bar_truss(nodes, bars)
    sol = solve_modes(K, M, 5, dense_threshold=dense_threshold)
    assert sol.n_rigid == 3
    assert sol.rigid_shapes.shape == (8, 3)
    assert np.max(sla.subspace_angles(sol.rigid_shapes, rigid_basis(nodes))) < 1e-8
    lam_all = sla.eigvalsh(K, M)
    np.testing.assert_allclose(sol.eigenvalues, lam_all[3:], rtol=1e-10)
    with pytest.raises(ModalError, match="only 5 flexible modes"):
        solve_modes(K, M, 6)


@pytest.mark.parametrize("dense_threshold", [2000, 0])
def test_planar_truss_beam_rigid_modes_both_paths(dense_threshold):
    # 31-bay planar truss beam, 128 DOF, free: 3 rigid modes on the dense and the
    # sparse path.  Reference: full dense LAPACK spectrum; 1e-9 relative (the first
    # flexible λ is ~1e-4 of λ_max, so round-off ~ eps / 1e-4 ~ 1e-12).
    nodes, bars = planar_truss_beam(31)
    K, M = bar_truss(nodes, bars)
    sol = solve_modes(sp.csr_matrix(K), sp.csr_matrix(M), 6, dense_threshold=dense_threshold)
    assert sol.n_rigid == 3
    np.testing.assert_allclose(sol.eigenvalues, sla.eigvalsh(K, M)[3:9], rtol=1e-9)
    assert np.max(sla.subspace_angles(sol.rigid_shapes, rigid_basis(nodes))) < 1e-7
    assert eig_residual(K, M, sol) < 1e-9


def test_space_tower_six_rigid_modes_dense_and_sparse_agree():
    # A free 3-D space truss has 6 rigid-body modes.  Dense (LAPACK) and sparse
    # (shift-invert Lanczos, forced by dense_threshold=0) must agree: eigenvalues
    # to 1e-9 relative, rigid subspaces equal (angles < 1e-7 rad), and every shape
    # an eigenvector to 1e-9 (round-off ~ eps λ_max / λ_1 ~ 1e-12).
    nodes, bars = space_tower(20)
    K, M = bar_truss(nodes, bars)
    Ks, Ms = sp.csr_matrix(K), sp.csr_matrix(M)
    dense = solve_modes(Ks, Ms, 10, dense_threshold=1000)
    sparse = solve_modes(Ks, Ms, 10, dense_threshold=0)
    assert dense.n_rigid == 6 and sparse.n_rigid == 6
    np.testing.assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-9)
    np.testing.assert_allclose(dense.eigenvalues, sla.eigvalsh(K, M)[6:16], rtol=1e-9)
    for sol in (dense, sparse):
        assert np.max(sla.subspace_angles(sol.rigid_shapes, rigid_basis(nodes))) < 1e-7
        assert eig_residual(K, M, sol) < 1e-9
        np.testing.assert_allclose(sol.shapes.T @ M @ sol.shapes, np.eye(10), atol=1e-10)


def test_fixed_free_chain_1000_dof_dense_and_sparse_agree_with_closed_form():
    # Fixed-free chain: ground spring k to mass 1, N masses m, mass N free.  With
    # φ_i = sin(iθ) the interior equations give λ = (2k/m)(1 - cos θ); the free end
    # k(φ_N - φ_{N-1}) = λ m φ_N equals the interior equation with φ_{N+1} = φ_N,
    # i.e. sin((N+1)θ) = sin(Nθ) <=> cos((2N+1)θ/2) = 0, so
    #   θ_j = (2j - 1)π / (2N + 1),  λ_j = (2k/m)(1 - cos θ_j),  j = 1..N,
    # and Σ_i sin²(iθ_j) = (2N+1)/4 gives the unit-modal-mass shape
    # φ_i = sqrt(4 / ((2N+1) m)) sin(iθ_j).  (Derivation above; the same result as
    # the fixed-free string of Rayleigh, Theory of Sound, vol. 1, Sec. 120.)
    # Tolerance: λ_1 ≈ 2.5e-6 λ_max, so the dense error is ~eps λ_max/λ_1 ~ 1e-10;
    # 1e-8 relative on λ, 1e-8 absolute on shape components (~0.03 in size).
    n, k, m = 1000, 4.0, 0.5
    K, M = chain(n, k, m, fixed=True)
    j = np.arange(1, 13)
    theta = (2 * j - 1) * np.pi / (2 * n + 1)
    lam_exact = 2 * k / m * (1 - np.cos(theta))
    phi_exact = np.sqrt(4 / ((2 * n + 1) * m)) * np.sin(np.outer(np.arange(1, n + 1), theta))
    sparse = solve_modes(K, M, 12)  # n > dense_threshold: shift-invert Lanczos
    dense = solve_modes(K, M, 12, dense_threshold=n)
    for sol in (sparse, dense):
        assert sol.n_rigid == 0
        assert sol.rigid_shapes.shape == (n, 0)
        np.testing.assert_allclose(sol.eigenvalues, lam_exact, rtol=1e-8)
        sign = np.sign(np.sum(sol.shapes * phi_exact, axis=0))
        np.testing.assert_allclose(sol.shapes, phi_exact * sign, atol=1e-8)
    np.testing.assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-9)
    # same deterministic sign convention on both paths
    np.testing.assert_allclose(sparse.shapes, dense.shapes, atol=1e-8)


def test_free_free_chain_sparse_path_rigid_mode():
    # 1000-DOF free-free chain through the sparse path (singular K: the negative
    # shift makes K - σM factorizable).  Closed form as in the free-free test;
    # λ_1 = 2(1 - cos(π/N)) ≈ 1e-5 λ_max, tolerance 1e-8 relative.
    n = 1000
    K, M = chain(n, fixed=False)
    sol = solve_modes(K, M, 6)
    assert sol.n_rigid == 1
    j = np.arange(1, 7)
    np.testing.assert_allclose(sol.eigenvalues, 2 * (1 - np.cos(j * np.pi / n)), rtol=1e-8)
    np.testing.assert_allclose(sol.rigid_shapes[:, 0], 1 / np.sqrt(n), rtol=1e-8)


def test_sign_convention_and_accepts_dense_and_sparse():
    # Largest-magnitude component of every shape is positive (ties within 1e-6,
    # as in symmetric shapes, go to the lowest index); the same answer for
    # ndarray and csr input (exact same dense path, so 1e-12).
    nodes, bars = planar_truss_beam(4)
    K, M = bar_truss(nodes, bars)
    a = solve_modes(K, M, 5)
    b = solve_modes(sp.csr_matrix(K), sp.csr_matrix(M), 5)
    np.testing.assert_allclose(a.eigenvalues, b.eigenvalues, rtol=1e-12)
    np.testing.assert_allclose(a.shapes, b.shapes, atol=1e-12)
    # the decisive component: the first one within 1e-6 of the largest magnitude
    big = np.abs(a.shapes) >= (1 - 1e-6) * np.abs(a.shapes).max(axis=0)
    idx = np.argmax(big, axis=0)
    assert np.all(a.shapes[idx, np.arange(5)] > 0)
    assert a.n_modes == 5
    np.testing.assert_allclose(a.omega, 2 * np.pi * a.frequencies_hz, rtol=1e-14)


def test_mass_normalize(rng):
    # Unit modal mass after scaling (exact up to round-off, 1e-12).
    n = 6
    A = rng.standard_normal((n, n))
    M = A @ A.T + n * np.eye(n)
    phi = rng.standard_normal((n, 3))
    out = mass_normalize(phi, M)
    np.testing.assert_allclose(np.diag(out.T @ M @ out), 1.0, rtol=1e-12)
    np.testing.assert_allclose(out / phi, np.broadcast_to(out[0] / phi[0], out.shape), rtol=1e-12)
    v = mass_normalize(phi[:, 0], sp.csr_matrix(M))
    assert v.shape == (n,)
    np.testing.assert_allclose(v @ M @ v, 1.0, rtol=1e-12)
    with pytest.raises(ModalError, match="modal mass"):
        mass_normalize(np.zeros(n), M)
    with pytest.raises(ModalError, match="expected"):
        mass_normalize(np.ones(n + 1), M)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


def _good_pair():
    K = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    return K, np.eye(3)


def test_rejects_non_square_and_mismatched():
    K, M = _good_pair()
    with pytest.raises(ModalError, match="square"):
        solve_modes(K[:, :2], M, 1)
    with pytest.raises(ModalError, match="shape"):
        solve_modes(K, np.eye(2), 1)


@pytest.mark.parametrize("which", ["K", "M"])
def test_rejects_nan(which):
    K, M = _good_pair()
    (K if which == "K" else M)[0, 0] = np.nan
    with pytest.raises(ModalError, match=f"{which} contains NaN"):
        solve_modes(K, M, 1)
    with pytest.raises(ModalError, match=f"{which} contains NaN"):
        solve_modes(sp.csr_matrix(K), sp.csr_matrix(M), 1)


def test_rejects_asymmetric():
    K, M = _good_pair()
    K[0, 1] *= 1.0 + 1e-6
    with pytest.raises(ModalError, match="K is not symmetric"):
        solve_modes(K, M, 1)
    K, M = _good_pair()
    K[0, 1] *= 1.0 + 1e-12  # below the 1e-8 relative tolerance: accepted
    assert solve_modes(K, M, 1).n_modes == 1
    M2 = M.copy()
    M2[0, 2] = 1e-3
    with pytest.raises(ModalError, match="M is not symmetric"):
        solve_modes(sp.csr_matrix(K), sp.csr_matrix(M2), 1)


@pytest.mark.parametrize("dense_threshold", [600, 0])
def test_rejects_mass_not_positive_semi_definite(dense_threshold):
    K, _ = _good_pair()
    indefinite = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    coupled = np.array([[1.0, 0.5, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for M, words in ((indefinite, "not positive semi-definite"),
                     (-np.eye(3), "DOF 0 has negative mass"),
                     (coupled, "DOF 1 has no mass on the diagonal but mass coupling")):
        with pytest.raises(ModalError, match=words):
            solve_modes(sp.csr_matrix(K), sp.csr_matrix(M), 1, dense_threshold=dense_threshold)


def test_rejects_bad_n_modes_complex_and_indefinite_k():
    K, M = _good_pair()
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ModalError, match="n_modes"):
            solve_modes(K, M, bad)
    with pytest.raises(ModalError, match="exceeds"):
        solve_modes(K, M, 4)
    with pytest.raises(ModalError, match="real"):
        solve_modes(K + 0j, M, 1)
    with pytest.raises(ModalError, match="positive semi-definite"):
        solve_modes(-K, M, 1)
    assert issubclass(ModalError, ValueError)


# ---------------------------------------------------------------------------
# rigid-body detection independent of n_modes
# ---------------------------------------------------------------------------


def test_a_stiff_and_a_soft_dof_are_both_flexible():
    # Issue 12, defect 1: the old test |λ| < 1e-6 max(computed λ) made λ = 1 rigid
    # beside λ = 1e7.  Neither DOF can move without strain energy (K is definite).
    sol = solve_modes(np.diag([1.0, 1e7]), np.eye(2), 1)
    assert sol.n_rigid == 0
    np.testing.assert_allclose(sol.eigenvalues, [1.0], rtol=1e-15)
    both = solve_modes(np.diag([1.0, 1e7]), np.eye(2), 2)
    assert both.n_rigid == 0
    np.testing.assert_allclose(both.eigenvalues, [1.0, 1e7], rtol=1e-15)


def _soft_mounted_tower():
    """Space tower on 4 soft springs to ground (no rigid mode) and the same tower free."""
    nodes, bars = space_tower(6)
    K, M = bar_truss(nodes, bars, ea=1e6)
    soft = K.copy()
    for dof in range(12):  # the four base nodes, 3 directions, 1e-2 of a bar's EA/L
        soft[dof, dof] += 1e4
    return sp.csr_matrix(K), sp.csr_matrix(soft), sp.csr_matrix(M)


_TOWER_SPECTRA: dict = {}


@pytest.mark.parametrize("dense_threshold", [600, 0])
@settings(max_examples=12, deadline=None, database=None)
@given(n_modes=st.integers(min_value=1, max_value=60))
def test_rigid_count_and_frequencies_do_not_depend_on_n_modes(dense_threshold, n_modes):
    # Property: for any n, the same rigid count (free: 6, soft-mounted: 0) and the
    # first n eigenvalues of the 60-mode solution (1e-10 relative: the same solver
    # on a different subset), which match the full dense spectrum to 1e-9 (λ_1 is
    # about 1e-5 λ_max, so round-off is ~eps λ_max / λ_1 ~ 1e-11).
    K, soft, M = _soft_mounted_tower()
    for stiffness, n_rigid in ((K, 6), (soft, 0)):
        key = (dense_threshold, n_rigid)
        if key not in _TOWER_SPECTRA:
            ref = solve_modes(stiffness, M, 60, dense_threshold=dense_threshold)
            full = sla.eigvalsh(stiffness.toarray(), M.toarray())[n_rigid:n_rigid + 60]
            np.testing.assert_allclose(ref.eigenvalues, full, rtol=1e-9)
            _TOWER_SPECTRA[key] = ref
        ref = _TOWER_SPECTRA[key]
        sol = solve_modes(stiffness, M, n_modes, dense_threshold=dense_threshold)
        assert sol.n_rigid == ref.n_rigid == n_rigid
        np.testing.assert_allclose(sol.eigenvalues, ref.eigenvalues[:n_modes], rtol=1e-10)


# ---------------------------------------------------------------------------
# massless DOFs (positive semi-definite M)
# ---------------------------------------------------------------------------


def massless_chain(n_mass: int, k: float = 2.0, m: float = 3.0):
    """Fixed-free chain of 2 n_mass springs k whose odd nodes carry no mass.

    Node 2i+1 (massless) sits between the masses at nodes 2i and 2i+2, so each pair
    of springs acts as one spring k/2 (series): the chain of n_mass masses m and
    springs k/2, fixed-free, whose closed form is that of the fixed-free test above.
    """
    n = 2 * n_mass
    K, _ = chain(n, k, 1.0, fixed=True)
    masses = np.zeros(n)
    masses[1::2] = m  # DOF i is node i+1: nodes 2, 4, ... carry mass
    return K, sp.diags(masses, format="csr")


@pytest.mark.parametrize(("n_mass", "dense_threshold"), [(40, 600), (500, 600)])
def test_massless_chain_condensation_and_shift_invert_give_the_closed_form(n_mass,
                                                                          dense_threshold):
    # Closed form: fixed-free chain of N masses m and springs k/2 (derived in the
    # fixed-free test): λ_j = (k/m)(1 - cos θ_j), θ_j = (2j - 1)π / (2N + 1).
    # N = 40 runs the dense condensation, N = 500 (1000 DOFs) shift-invert Lanczos
    # with purification.  1e-9 relative (λ_1 / λ_max ~ 1e-5).
    k, m = 2.0, 3.0
    K, M = massless_chain(n_mass, k, m)
    j = np.arange(1, 9)
    theta = (2 * j - 1) * np.pi / (2 * n_mass + 1)
    exact = k / m * (1 - np.cos(theta))
    sol = solve_modes(K, M, 8, dense_threshold=dense_threshold)
    assert sol.n_rigid == 0 and sol.n_massless == n_mass
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-9)
    np.testing.assert_allclose(sol.shapes.T @ (M @ sol.shapes), np.eye(8), atol=1e-10)
    # the massless nodes follow statically: K φ = λ M φ holds on every DOF
    r = K @ sol.shapes - (M @ sol.shapes) * sol.eigenvalues
    assert np.abs(r).max() < 1e-9 * np.abs(K @ sol.shapes).max()


def test_massless_chain_dense_and_sparse_agree():
    K, M = massless_chain(300)
    dense = solve_modes(K, M, 10, dense_threshold=1000)
    sparse = solve_modes(K, M, 10, dense_threshold=0)
    np.testing.assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-10)
    np.testing.assert_allclose(sparse.shapes, dense.shapes, atol=1e-8)
    with pytest.raises(ModalError, match="only 300 flexible modes .*300 massless"):
        solve_modes(K, M, 301, dense_threshold=1000)


def offset_bodies(k_x, k_y, k_t, m, r):
    """Planar bodies (ux, uy, θ) on grounded springs, each carrying a point mass m at
    offset (0, r) and no rotary inertia: M = m [[1, 0, -r], [0, 1, 0], [-r, 0, r²]] has
    rank 2 with no zero diagonal.  The mass sees q = ux - r θ, restrained by kx and
    kθ in series through the lever r: λ = k_eff / m, k_eff = 1 / (1/kx + r²/kθ); and
    uy alone: λ = ky / m (statics of the massless combination, derived here).
    """
    blocks_k, blocks_m, lam = [], [], []
    for kx, ky, kt, mi, ri in zip(k_x, k_y, k_t, m, r):
        blocks_k.append(np.diag([kx, ky, kt]))
        blocks_m.append(mi * np.array([[1.0, 0.0, -ri], [0.0, 1.0, 0.0], [-ri, 0.0, ri * ri]]))
        lam += [1.0 / (1.0 / kx + ri * ri / kt) / mi, ky / mi]
    # sparse blocks: scipy 1.18 warns that block_diag of dense blocks returns an array from 1.20
    return (sp.block_diag([sp.coo_matrix(b) for b in blocks_k], format="csr"),
            sp.block_diag([sp.coo_matrix(b) for b in blocks_m], format="csr"), np.sort(lam))


@pytest.mark.parametrize(("n_bodies", "dense_threshold"), [(5, 600), (400, 600)])
def test_offset_mass_without_inertia_rank_deficient_mass(rng, n_bodies, dense_threshold):
    K, M, exact = offset_bodies(rng.uniform(1, 2, n_bodies) * 1e4, rng.uniform(3, 4, n_bodies)
                                * 1e4, rng.uniform(1, 2, n_bodies) * 1e2,
                                rng.uniform(1, 2, n_bodies), rng.uniform(0.05, 0.2, n_bodies))
    sol = solve_modes(K, M, 6, dense_threshold=dense_threshold)
    assert sol.n_rigid == 0
    np.testing.assert_allclose(sol.eigenvalues, exact[:6], rtol=1e-10)
    if K.shape[0] <= dense_threshold:
        assert sol.n_massless == n_bodies


def test_a_dof_with_neither_mass_nor_stiffness_is_named():
    K = np.diag([1.0, 0.0, 1.0])
    M = np.diag([1.0, 0.0, 1.0])
    names = ["GRID 1 component 1", "GRID 1 component 5", "GRID 2 component 1"]
    for threshold in (600, 0):
        with pytest.raises(ModalError, match="GRID 1 component 5: neither mass nor stiffness"):
            solve_modes(K, M, 1, dense_threshold=threshold, dof_names=names)
    # a massless pair that only moves together: no stiffness on that motion
    K = np.array([[2.0, -1.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0],
                  [0.0, 0.0, -1.0, 1.0]])
    M = np.diag([1.0, 1.0, 0.0, 0.0])
    with pytest.raises(ModalError, match="not restrained .*DOF 2, DOF 3"):
        solve_modes(K, M, 1)
