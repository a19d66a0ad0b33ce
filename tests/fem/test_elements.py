"""Element matrices against closed-form vibration results.

Every reference value names its source; tolerances are stated with the
discretization error they allow for.  Eigenvalues come from dense
``scipy.linalg.eigh(K, M)`` (no dependence on bayesupdate.modal).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from bayesupdate.fem import (
    DOF_LABELS,
    Bar,
    Beam2D,
    Beam3D,
    LumpedMass,
    Model,
    ScalarMass,
    ScalarSpring,
    Spring6,
)

# Euler–Bernoulli beta_n L: Blevins, Formulas for Natural Frequency and Mode Shape
# (1979), Table 8-1 (clamped-free, free-free); digits from the roots of
# cos(x) cosh(x) = -1 and cos(x) cosh(x) = 1.
BETA_L_CANTILEVER = np.array([1.875104068711961, 4.694091132974175, 7.854757438237613])
BETA_L_FREE_FREE = np.array([4.730040744862704, 7.853204624095838, 10.995607838001671])

BEAM3D_PROPS = {"E": 2.0e5, "G": 7.7e4, "A": 766.0, "I1": 3.2e5, "I2": 6.1e5, "J": 6.4e5,
                "rho": 7.85e-9}


def eigenvalues(model: Model) -> np.ndarray:
    """Sorted generalized eigenvalues of the assembled model (dense)."""
    pm = model.assemble()
    return sla.eigh(pm.stiffness(dense=True), pm.mass(dense=True), eigvals_only=True)


def line_model(n_el: int, length: float, make, direction=(1.0, 0.0, 0.0)) -> Model:
    """Nodes 0..n_el on a straight line, element ``i`` from ``make(id, (a, b))``."""
    m = Model()
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    for i in range(n_el + 1):
        m.add_node(i, *(i * length / n_el * d))
    for i in range(n_el):
        m.add(make(i + 1, (i, i + 1)))
    return m


def keep_only(model: Model, labels: set[str]) -> None:
    """Constrain every DOF label not in ``labels`` at every node."""
    for n in model.nodes:
        drop = [lab for lab in DOF_LABELS if lab not in labels]
        if drop:
            model.fix(n, drop)


# ----------------------------------------------------------------------- bar
@pytest.mark.parametrize("lumped", [False, True])
def test_bar_fixed_free_axial_frequencies(lumped):
    # omega_n = (2n-1) pi / (2 L) sqrt(E / rho): Rao, Vibration of Continuous
    # Systems (2007), Ch. 9 (longitudinal vibration, fixed-free bar).  Linear
    # elements, h = L/200: dispersion error (k h)^2 / 24 <= 6.5e-5 for n <= 3,
    # from above for the consistent mass and from below for the lumped mass.
    E, A, rho, L = 2.0e11, 1.0e-4, 7850.0, 2.0
    m = line_model(200, L, lambda i, n: Bar(i, n, {"E": E, "A": A, "rho": rho}, lumped=lumped))
    keep_only(m, {"ux"})
    m.fix(0, "ux")
    omega = np.sqrt(eigenvalues(m)[:3])
    exact = (2 * np.arange(1, 4) - 1) * np.pi / (2 * L) * np.sqrt(E / rho)
    np.testing.assert_allclose(omega, exact, rtol=1e-4)
    assert np.all(omega > exact) if not lumped else np.all(omega < exact)


# ---------------------------------------------------------------------- beams
def beam2d(lumped=False):
    props = {"E": 2.0e5, "A": 766.0, "I": 3.2e5, "rho": 7.85e-9}
    return lambda i, n: Beam2D(i, n, dict(props), lumped=lumped), props["I"]


def beam3d_plane(plane: int):
    """A Beam3D along x with v = z; plane 1 bends along global z (I1), plane 2 along y (I2)."""
    make = lambda i, n: Beam3D(i, n, dict(BEAM3D_PROPS), v=(0.0, 0.0, 1.0))  # noqa: E731
    labels = {"uz", "ry"} if plane == 1 else {"uy", "rz"}
    return make, labels, BEAM3D_PROPS["I1" if plane == 1 else "I2"]


def bending_omega(beta_l, E, inertia, rho, A, L):
    """omega = (beta L)^2 sqrt(E I / (rho A L^4))."""
    return beta_l**2 * np.sqrt(E * inertia / (rho * A * L**4))


CASES = ["beam2d", "beam3d-plane1", "beam3d-plane2"]


def bending_model(case: str, n_el: int, L: float):
    if case == "beam2d":
        make, inertia = beam2d()
        m = line_model(n_el, L, make)
        keep_only(m, {"uy", "rz"})
    else:
        make, labels, inertia = beam3d_plane(1 if case.endswith("1") else 2)
        m = line_model(n_el, L, make)
        keep_only(m, labels)
    return m, inertia


@pytest.mark.parametrize("case", CASES)
def test_cantilever_bending_frequencies(case):
    # Blevins Table 8-1; 40 Hermite elements: relative frequency error < 1e-6
    # for the first three modes (h^4 convergence, see the convergence test).
    L = 1000.0
    m, inertia = bending_model(case, 40, L)
    m.fix(0)
    omega = np.sqrt(eigenvalues(m)[:3])
    exact = bending_omega(BETA_L_CANTILEVER, 2.0e5, inertia, 7.85e-9, 766.0, L)
    np.testing.assert_allclose(omega, exact, rtol=1e-5)


@pytest.mark.parametrize("case", CASES)
def test_free_free_bending_frequencies(case):
    # Blevins Table 8-1 (free-free); two rigid-body modes in the bending plane.
    L = 1000.0
    m, inertia = bending_model(case, 40, L)
    lam = eigenvalues(m)
    assert np.all(np.abs(lam[:2]) < 1e-8 * lam[2])
    omega = np.sqrt(lam[2:5])
    exact = bending_omega(BETA_L_FREE_FREE, 2.0e5, inertia, 7.85e-9, 766.0, L)
    np.testing.assert_allclose(omega, exact, rtol=1e-5)


@pytest.mark.parametrize("lumped, expected", [(False, 4.0), (True, 2.0)])
def test_cantilever_mesh_convergence_order(lumped, expected):
    # Consistent-mass Hermite beams converge in frequency as h^4 (Strang & Fix,
    # An Analysis of the Finite Element Method, Ch. 6: eigenvalue error
    # h^(2(k+1-m)) with cubic k = 3, m = 2); the HRZ lumped mass drops to h^2.
    # Fit over n = 4, 8, 16 elements, modes 1 and 2, slope within +-0.2.
    L, ns = 1.0, np.array([4, 8, 16])
    errors = []
    for n in ns:
        m = line_model(n, L, lambda i, nd: Beam2D(i, nd, {"E": 1.0, "A": 1.0, "I": 1.0,
                                                         "rho": 1.0}, lumped=lumped))
        keep_only(m, {"uy", "rz"})
        m.fix(0)
        errors.append(np.abs(np.sqrt(eigenvalues(m)[:2]) / BETA_L_CANTILEVER[:2] ** 2 - 1))
    errors = np.array(errors)
    for mode in range(2):
        slope = np.polyfit(np.log(L / ns), np.log(errors[:, mode]), 1)[0]
        assert expected - 0.2 < slope < expected + 0.2, (mode, slope)


def test_beam3d_frequencies_invariant_under_rotation(rng):
    # Rotating the beam together with its orientation vector leaves K and M's
    # spectrum unchanged (free-free, all 12 DOFs per element, 6 rigid modes).
    def build(rot):
        v = rot @ np.array([0.3, 0.0, 1.0])
        return line_model(8, 1000.0, lambda i, n: Beam3D(i, n, dict(BEAM3D_PROPS), v=v),
                          direction=rot @ np.array([1.0, 0.0, 0.0]))

    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    lam0, lam1 = eigenvalues(build(np.eye(3))), eigenvalues(build(q))
    assert np.sum(np.abs(lam0) < 1e-8 * lam0[-1]) == 6
    np.testing.assert_allclose(lam1[6:], lam0[6:], rtol=1e-9)


def test_beam3d_orientation_selects_plane():
    # v = z: plane 1 (I1) is x-z; turning v to y moves I1 to the x-y plane.
    L = 1000.0
    for v, labels in (((0.0, 0.0, 1.0), {"uz", "ry"}), ((0.0, 1.0, 0.0), {"uy", "rz"})):
        m = line_model(40, L, lambda i, n, v=v: Beam3D(i, n, dict(BEAM3D_PROPS), v=v))
        keep_only(m, labels)
        m.fix(0)
        omega = np.sqrt(eigenvalues(m)[0])
        exact = bending_omega(BETA_L_CANTILEVER[0], 2.0e5, BEAM3D_PROPS["I1"], 7.85e-9,
                              766.0, L)
        assert omega == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize("ip", [None, 4.0e5])
def test_torsional_shaft_fixed_free(ip):
    # omega_n = (2n-1) pi / (2 L) sqrt(G J / (rho Ip)): Rao, Vibration of
    # Continuous Systems, Ch. 10 (torsional vibration, fixed-free shaft).  Ip defaults to
    # I1 + I2; 200 linear elements: error (k h)^2/24 <= 6.5e-5 for n <= 3.
    props = dict(BEAM3D_PROPS)
    if ip is not None:
        props["Ip"] = ip
    L = 1000.0
    m = line_model(200, L, lambda i, n: Beam3D(i, n, dict(props), v=(0.0, 0.0, 1.0)))
    keep_only(m, {"rx"})
    m.fix(0)
    omega = np.sqrt(eigenvalues(m)[:3])
    polar = props["I1"] + props["I2"] if ip is None else ip
    exact = ((2 * np.arange(1, 4) - 1) * np.pi / (2 * L)
             * np.sqrt(props["G"] * props["J"] / (props["rho"] * polar)))
    np.testing.assert_allclose(omega, exact, rtol=1e-4)


def test_beam3d_default_shear_modulus():
    b = Beam3D(1, (1, 2), {"E": 2.6, "A": 1.0, "I1": 1.0, "I2": 1.0, "J": 1.0}, v=(0, 0, 1))
    assert b.props["G"] == pytest.approx(1.0)  # E / (2 (1 + 0.3))
    b = Beam3D(1, (1, 2), {"E": 3.0, "nu": 0.25, "A": 1.0, "I1": 1.0, "I2": 1.0, "J": 1.0},
               v=(0, 0, 1))
    assert b.props["G"] == pytest.approx(3.0 / 2.5)


# ------------------------------------------------------------- rigid-body modes
def rigid_body_vectors(model: Model, pm) -> np.ndarray:
    """Six rigid-body motions (3 translations, 3 rotations about the origin) on the free DOFs."""
    out = np.zeros((pm.n_dof, 6))
    for k, (node, lab) in enumerate(pm.dofs.free):
        x = model.nodes[node]
        a = DOF_LABELS.index(lab)
        for j in range(3):
            if a < 3:
                out[k, j] = float(a == j)
                theta = np.eye(3)[j]
                out[k, 3 + j] = np.cross(theta, x)[a]
            else:
                out[k, 3 + j] = float(a - 3 == j)
    return out


def space_frame() -> Model:
    """A free 3D frame: a box of Beam3D members with assorted v, a joint spring and masses."""
    m = Model()
    corners = [(0, 0, 0), (800, 0, 0), (800, 600, 0), (0, 600, 0),
               (0, 0, 500), (800, 0, 500), (800, 600, 500), (0, 600, 500)]
    for i, c in enumerate(corners, start=1):
        m.add_node(i, *c)
    m.add_node(9, 800, 600, 500)  # coincident with 7, joined by a spring
    edges = [(1, 2), (2, 3), (3, 4), (4, 1), (5, 6), (6, 9), (7, 8), (8, 5),
             (1, 5), (2, 6), (3, 7), (4, 8), (1, 7)]
    for eid, (a, b) in enumerate(edges, start=1):
        v = (0.2, 1.0, 0.3) if eid % 2 else (1.0, 0.1, -0.4)
        m.add(Beam3D(eid, (a, b), dict(BEAM3D_PROPS), v=v))
    q = np.linalg.qr(np.array([[1.0, 2, 0], [0, 1, 3], [2, 0, 1]]))[0]
    m.add(Spring6(20, (7, 9), {"k_ux": 1e5, "k_uy": 2e5, "k_uz": 3e5, "k_rx": 1e8,
                               "k_ry": 2e8, "k_rz": 3e8}, axes=q))
    m.add(LumpedMass(21, (3,), {"m": 1e-3, "Ixx": 1.0, "Izz": 2.0}))
    return m


def test_free_space_frame_has_six_rigid_body_modes():
    m = space_frame()
    pm = m.assemble()
    K, M = pm.stiffness(dense=True), pm.mass(dense=True)
    rb = rigid_body_vectors(m, pm)
    # K annihilates rigid motion up to round-off relative to |K|.
    assert np.abs(K @ rb).max() < 1e-9 * np.abs(K).max() * np.abs(rb).max()
    lam = sla.eigh(K, M, eigvals_only=True)
    n_rigid = np.sum(np.abs(lam) < 1e-10 * lam[-1])
    assert n_rigid == 6
    assert lam[6] > 1e3 * np.abs(lam[:6]).max()


def test_free_planar_frame_has_three_rigid_body_modes():
    m = Model()
    for i, (x, y) in enumerate([(0, 0), (1, 0), (1, 1), (0, 1)], start=1):
        m.add_node(i, x, y)
    props = {"E": 1.0, "A": 1.0, "I": 0.1, "rho": 1.0}
    for eid, (a, b) in enumerate([(1, 2), (2, 3), (3, 4), (4, 1)], start=1):
        m.add(Beam2D(eid, (a, b), dict(props)))
    lam = eigenvalues(m)
    assert np.sum(np.abs(lam) < 1e-10 * lam[-1]) == 3
    assert lam[3] > 1e-4 * lam[-1]


# ---------------------------------------------------------- mass of rigid motion
@pytest.mark.parametrize("lumped", [False, True])
def test_rigid_translation_carries_the_element_mass(lumped, rng):
    # u^T M u for a unit rigid translation equals the physical mass (rho A + nsm) L,
    # in any direction and orientation; a rigid rotation about the axis gives
    # rho Ip L.  (Definition of the mass matrix: kinetic energy 1/2 u'^T M u'.)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    L = 700.0
    coords = np.array([[10.0, 20.0, 30.0], [10.0, 20.0, 30.0] + L * q[0]])
    props = dict(BEAM3D_PROPS, nsm=2e-9)
    b = Beam3D(1, (1, 2), props, v=q[1] + 0.3 * q[0], lumped=lumped)
    M = sum(t.matrix for t in b.terms(coords)[1])
    total = (props["rho"] * props["A"] + props["nsm"]) * L
    for d in rng.standard_normal((3, 3)):
        u = np.tile(np.r_[d / np.linalg.norm(d), 0, 0, 0], 2)
        assert u @ M @ u == pytest.approx(total, rel=1e-12)
    spin = np.tile(np.r_[0, 0, 0, q[0]], 2)
    assert spin @ M @ spin == pytest.approx(props["rho"] * (props["I1"] + props["I2"]) * L,
                                            rel=1e-12)
    b2 = Beam2D(1, (1, 2), {"E": 1.0, "A": 3.0, "I": 1.0, "rho": 2.0}, lumped=lumped)
    c2 = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    M2 = sum(t.matrix for t in b2.terms(c2)[1])
    u = np.array([0.6, 0.8, 0.0, 0.6, 0.8, 0.0])
    assert u @ M2 @ u == pytest.approx(2.0 * 3.0 * 5.0, rel=1e-12)


# -------------------------------------------------------------- springs, masses
def test_two_dof_spring_mass_closed_form():
    # ground -k1- m1 -k2- m2: lambda = (a +- sqrt(a^2 - 4 k1 k2 / (m1 m2))) / 2 with
    # a = (k1 + k2)/m1 + k2/m2 (characteristic polynomial of the 2x2 problem;
    # Inman, Engineering Vibration, Ch. 4).  Exact up to round-off.
    k1, k2, m1, m2 = 3.0e4, 1.2e4, 2.0, 0.7
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 1.0)
    m.add(ScalarSpring(1, (1,), {"k": k1}, label="ux"))
    m.add(ScalarSpring(2, (1, 2), {"k": k2}, label=("1", "x")))
    m.add(LumpedMass(3, (1,), {"m": m1}, dim=1))
    m.add(LumpedMass(4, (2,), {"m": m2}, dim=1))
    a = (k1 + k2) / m1 + k2 / m2
    disc = np.sqrt(a * a - 4 * k1 * k2 / (m1 * m2))
    np.testing.assert_allclose(eigenvalues(m), [(a - disc) / 2, (a + disc) / 2], rtol=1e-12)


def test_spring6_to_ground_in_rotated_axes(rng):
    # A grounded Spring6 with local rates k_d and an isotropic mass/inertia has
    # eigenvalues k_d / m and k_rd / I whatever the orientation of its axes.
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    rates = {"k_ux": 1.0, "k_uy": 4.0, "k_uz": 9.0, "k_rx": 2.0, "k_ry": 3.0, "k_rz": 5.0}
    m = Model()
    m.add_node(1, 1.0, 2.0, 3.0)
    m.add(Spring6(1, (1,), rates, axes=q))
    m.add(LumpedMass(2, (1,), {"m": 0.5, "Ixx": 0.25, "Iyy": 0.25, "Izz": 0.25}))
    expected = np.sort([1.0 / 0.5, 4.0 / 0.5, 9.0 / 0.5, 2.0 / 0.25, 3.0 / 0.25, 5.0 / 0.25])
    np.testing.assert_allclose(eigenvalues(m), expected, rtol=1e-12)


def test_spring6_dofs_follow_its_rates():
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 0.0)
    s = Spring6(1, (1, 2), {"k_ux": 1.0, "k_uz": 2.0})
    assert s.dofs == ("ux", "uy", "uz")
    assert Spring6(2, (1, 2), {"k_ry": 1.0}).dofs == DOF_LABELS
    K = s.terms(m.coords((1, 2)))[0]
    assert [t.props for t in K] == [("k_ux",), ("k_uz",)]


def test_lumped_mass_dofs_and_terms():
    assert LumpedMass(1, (1,), {"m": 1.0}).dofs == ("ux", "uy", "uz")
    assert LumpedMass(1, (1,), {"m": 1.0, "Izz": 2.0}, dim=2).dofs == ("ux", "uy", "rz")
    mass = LumpedMass(1, (1,), {"m": 1.0, "Iyy": 2.0})
    assert mass.dofs == ("ux", "uy", "uz", "ry")
    _, terms = mass.terms(np.zeros((1, 3)))
    np.testing.assert_array_equal(terms[0].matrix, np.diag([1.0, 1, 1, 0]))
    np.testing.assert_array_equal(terms[1].matrix, np.diag([0.0, 0, 0, 2]))
    assert [t.props for t in terms] == [("m",), ("Iyy",)]


def test_scalar_spring_and_mass_between_different_components():
    # NASTRAN CELAS/CMASS with C1 != C2: k (u_a - u_b)^2 and m (u_a - u_b)^2 on the two
    # DOFs; grounded: k u_a^2, m u_a^2.  Two nodes, spring uz(1)-ux(2) k, grounded springs
    # k0 on both, grounded masses m1 on uz(1), m2 on ux(2): K = [[k0+k, -k], [-k, k0+k]],
    # M = diag(m1, m2) (+ the coupled CMASS mc: M += mc [[1, -1], [-1, 1]]).
    k, k0, m1, m2, mc = 50.0, 20.0, 2.0, 3.0, 0.5
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 1.0)
    m.add(ScalarSpring(1, (1, 2), {"k": k}, label=("uz", "ux")))
    m.add(ScalarSpring(2, (1,), {"k": k0}, label="uz"))
    m.add(ScalarSpring(3, (2,), {"k": k0}, label="ux"))
    m.add(ScalarMass(4, (1,), {"m": m1}, label="uz"))
    m.add(ScalarMass(5, (2,), {"m": m2}, label="ux"))
    m.add(ScalarMass(6, (1, 2), {"m": mc}, label=("3", "1")))
    m.fix(1, ["ux"])
    m.fix(2, ["uz"])
    pm = m.assemble()
    assert pm.dofs.free == ((1, "uz"), (2, "ux"))
    K = np.array([[k0 + k, -k], [-k, k0 + k]])
    M = np.diag([m1, m2]) + mc * np.array([[1.0, -1.0], [-1.0, 1.0]])
    np.testing.assert_allclose(pm.stiffness(dense=True), K, rtol=1e-15)
    np.testing.assert_allclose(pm.mass(dense=True), M, rtol=1e-15)
    np.testing.assert_allclose(eigenvalues(m), sla.eigh(K, M, eigvals_only=True), rtol=1e-12)


def test_timoshenko_cantilever_tip_flexibility_is_exact():
    # One shear-flexible Beam3D (k1, k2), clamped: the tip flexibility of the stiffness
    # matrix is that of the Timoshenko beam, L³/(3EI) + L/(kGA), in each plane (exact for
    # end loads; Przemieniecki Eq. 5.115); k = 0 gives Euler-Bernoulli L³/(3EI).
    E, G, A, I1, I2, J, L = 2.0e5, 8.0e4, 50.0, 400.0, 900.0, 300.0, 120.0
    for shear in ((5 / 6, 0.9), (0.0, 0.0)):
        m = Model()
        m.add_node(1, 0.0)
        m.add_node(2, L)
        m.add(Beam3D(1, (1, 2), dict(E=E, G=G, A=A, I1=I1, I2=I2, J=J), v=(0, 1, 0),
                     shear=shear))
        m.fix(1)
        pm = m.assemble()
        F = np.linalg.inv(pm.stiffness(dense=True))
        for label, inertia, k in (("uy", I1, shear[0]), ("uz", I2, shear[1])):
            i = pm.dofs.index(2, label)
            exact = L**3 / (3 * E * inertia) + (L / (k * G * A) if k else 0.0)
            assert F[i, i] == pytest.approx(exact, rel=1e-12)
