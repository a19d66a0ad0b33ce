"""Model assembly: parameters and exact derivatives, rigid links, input checking."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from bayesupdate.fem import (
    Bar,
    Beam2D,
    Beam3D,
    LumpedMass,
    Model,
    ModelError,
    ScalarSpring,
    Spring6,
)

# ------------------------------------------------ derivatives for every property
ROT = np.linalg.qr(np.array([[1.0, 2.0, 0.5], [0.0, 1.0, 3.0], [2.0, 0.0, 1.0]]))[0]
COORDS = {1: (0.0, 0.0, 0.0), 2: (300.0, 400.0, 0.0), 3: (300.0, 400.0, 120.0)}
BEAM3D = {"E": 2.0e5, "G": 7.0e4, "A": 766.0, "I1": 3.2e5, "I2": 6.1e5, "J": 6.4e5,
          "rho": 7.85e-9, "nsm": 1.0e-9}
SPRING = {"k_ux": 1.0e5, "k_uy": 2.0e5, "k_uz": 3.0e5, "k_rx": 1.0e8, "k_ry": 2.0e8,
          "k_rz": 3.0e8}

# kind: (element factory taking props, nominal props, properties to test)
ELEMENTS = {
    "bar": (lambda p: Bar(1, (1, 3), p), {"E": 2.0e5, "A": 100.0, "rho": 7.85e-9,
                                          "nsm": 1e-9}, ["E", "A", "rho", "nsm"]),
    "bar-2d-lumped": (lambda p: Bar(1, (1, 2), p, dim=2, lumped=True),
                      {"E": 2.0e5, "A": 100.0, "rho": 7.85e-9, "nsm": 1e-9},
                      ["E", "A", "rho", "nsm"]),
    "beam2d": (lambda p: Beam2D(1, (1, 2), p), {"E": 2.0e5, "A": 766.0, "I": 3.2e5,
                                                "rho": 7.85e-9, "nsm": 1e-9},
               ["E", "A", "I", "rho", "nsm"]),
    "beam3d": (lambda p: Beam3D(1, (1, 3), p, v=(0.0, 0.3, 1.0)), BEAM3D,
               ["E", "G", "A", "I1", "I2", "J", "rho", "nsm"]),
    "beam3d-ip-lumped": (lambda p: Beam3D(1, (1, 3), p, v=(1.0, 0.0, 0.0), lumped=True),
                         {**BEAM3D, "Ip": 9.0e5}, ["E", "I1", "I2", "Ip", "rho"]),
    "spring6": (lambda p: Spring6(1, (2, 3), p, axes=ROT), SPRING, [*SPRING, "k"]),
    "spring6-ground": (lambda p: Spring6(1, (3,), p), {"k_uy": 5.0, "k_rz": 7.0},
                       ["k_uy", "k_rz", "k"]),
    "scalar-spring": (lambda p: ScalarSpring(1, (1, 2), p, label="uz"), {"k": 3.0e3}, ["k"]),
    "lumped-mass": (lambda p: LumpedMass(1, (2,), p), {"m": 2.0, "Ixx": 3.0, "Iyy": 4.0,
                                                       "Izz": 5.0},
                    ["m", "Ixx", "Iyy", "Izz"]),
}
ALIASES = {"E": ("E", "G"), "k": tuple(SPRING) + ("k",)}


def one_element_model(make, props: dict) -> Model:
    m = Model()
    for n, xyz in COORDS.items():
        m.add_node(n, *xyz)
    m.add(make(dict(props)))
    return m


def scaled(props: dict, prop: str, factor: float) -> dict:
    """Props with ``prop`` (and the properties it aliases) multiplied by ``factor``."""
    names = ALIASES.get(prop, (prop,))
    return {q: v * factor if q in names else v for q, v in props.items()}


CASES = [(kind, prop) for kind, (_, _, props) in ELEMENTS.items() for prop in props]


@pytest.mark.parametrize("kind, prop", CASES)
def test_parameter_derivatives_match_finite_differences(kind, prop):
    # A parameter multiplying a property must reproduce the model rebuilt with the
    # property multiplied: K(p) equal, and dK/dp, dM/dp equal to central
    # differences of the rebuilt model (exact for matrices linear in p; round-off
    # only, hence rtol 1e-7 of the largest entry).
    make, props, _ = ELEMENTS[kind]
    m = one_element_model(make, props)
    m.add_parameter("p", prop, elements=(1,))
    pm = m.assemble()
    p0, h = 1.3, 1e-3

    def rebuilt(factor):
        q = one_element_model(make, scaled(props, prop, factor)).assemble()
        return q.stiffness(dense=True), q.mass(dense=True)

    K0, M0 = rebuilt(p0)
    np.testing.assert_allclose(pm.stiffness([p0], dense=True), K0, rtol=0,
                               atol=1e-12 * max(np.abs(K0).max(), 1.0))
    np.testing.assert_allclose(pm.mass([p0], dense=True), M0, rtol=0,
                               atol=1e-12 * max(np.abs(M0).max(), 1e-300))
    (Kp, Mp), (Km, Mm) = rebuilt(p0 + h), rebuilt(p0 - h)
    dK = pm.stiffness_derivatives([p0], dense=True)[0]
    dM = pm.mass_derivatives([p0], dense=True)[0]
    for exact, fd in ((dK, (Kp - Km) / (2 * h)), (dM, (Mp - Mm) / (2 * h))):
        scale = max(np.abs(fd).max(), np.abs(exact).max())
        np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-7 * scale if scale else 0.0)
    assert np.abs(dK).max() + np.abs(dM).max() > 0  # every tested property acts


def test_bilinear_parameters_on_E_and_A_of_one_bar():
    # K = pE pA K0 and M = pA M0: dK/dpE = pA K0, dK/dpA = pE K0, dM/dpE = 0,
    # checked against central differences of K(p) itself (exact for a bilinear
    # form up to round-off).
    m = one_element_model(ELEMENTS["bar"][0], {"E": 2.0e5, "A": 100.0, "rho": 7.85e-9})
    m.add_parameter("pE", "E", elements=(1,))
    m.add_parameter("pA", "A", elements=(1,))
    pm = m.assemble()
    assert not pm.is_affine
    assert set(pm.stiffness_terms) == {(0, 1)}
    p, h = np.array([1.3, 0.7]), 1e-3
    K1 = pm.stiffness([1.0, 1.0], dense=True)
    M1 = pm.mass([1.0, 1.0], dense=True)
    np.testing.assert_allclose(pm.stiffness(p, dense=True), 1.3 * 0.7 * K1, rtol=1e-14)
    dK = pm.stiffness_derivatives(p, dense=True)
    dM = pm.mass_derivatives(p, dense=True)
    np.testing.assert_allclose(dK[0], 0.7 * K1, rtol=1e-14)
    np.testing.assert_allclose(dK[1], 1.3 * K1, rtol=1e-14)
    np.testing.assert_array_equal(dM[0], 0.0)
    np.testing.assert_allclose(dM[1], M1, rtol=1e-14)
    for j in range(2):
        e = np.eye(2)[j] * h
        fd = (pm.stiffness(p + e, dense=True) - pm.stiffness(p - e, dense=True)) / (2 * h)
        np.testing.assert_allclose(dK[j], fd, rtol=0, atol=1e-8 * np.abs(fd).max())
    sparse = pm.stiffness_derivatives(p)
    np.testing.assert_allclose(sparse[0].toarray(), dK[0], rtol=1e-14)


def test_parameter_on_E_scales_G_and_refuses_a_second_G_parameter():
    m = one_element_model(ELEMENTS["beam3d"][0], BEAM3D)
    m.add_parameter("pE", "E", elements=(1,))
    m.add_parameter("pG", "G", elements=(1,))
    with pytest.raises(ModelError, match="both scale G of element 1"):
        m.assemble()


def test_k_alias_scales_scalar_and_six_component_springs():
    m = Model()
    for n, xyz in COORDS.items():
        m.add_node(n, *xyz)
    m.add(ScalarSpring(1, (1, 2), {"k": 3.0}, label="ux", group="springs"))
    m.add(Spring6(2, (2, 3), dict(SPRING), group="springs"))
    m.add_parameter("k", "k", group="springs")
    pm = m.assemble()
    K = pm.stiffness(dense=True)
    np.testing.assert_allclose(pm.stiffness([2.0], dense=True), 2.0 * K, rtol=1e-14)
    np.testing.assert_allclose(pm.stiffness_derivatives(dense=True)[0], K, rtol=1e-14)


# ----------------------------------------------------------------- rigid links
def skew(r: np.ndarray) -> np.ndarray:
    """Cross-product matrix: skew(r) @ x = r x x."""
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def test_rigid_link_moves_the_dependent_node_rigidly(rng):
    # u_dep = u + theta x r = u - skew(r) theta, so a point mass m at the dependent
    # node gives the independent node the rigid-body mass
    # m [[I, -S], [S, -S^2]] with S = skew(r): M = T^T diag(m) T for the rigid-body
    # kinematics T = [I, -S] (the point-mass inertia about the independent node).
    r = rng.standard_normal(3) * 100.0
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 500.0)
    m.add_node(3, *(np.array([500.0, 0.0, 0.0]) + r))
    m.add(Beam3D(1, (1, 2), dict(BEAM3D, rho=0.0, nsm=0.0), v=(0.0, 0.0, 1.0)))
    m.add(LumpedMass(2, (3,), {"m": 2.5}))
    m.add_rigid_link(2, [3])
    m.fix(1)
    pm = m.assemble()
    assert pm.n_dof == 6
    with pytest.raises(ModelError, match="dependent DOF of a rigid link to node 2"):
        pm.dofs.index(3, "ux")
    S = skew(r)
    expected = 2.5 * np.block([[np.eye(3), -S], [S, -S @ S]])
    idx = pm.dofs.indices([(2, lab) for lab in ("ux", "uy", "uz", "rx", "ry", "rz")])
    np.testing.assert_allclose(pm.mass(dense=True)[np.ix_(idx, idx)], expected, rtol=1e-12,
                               atol=1e-12 * np.abs(expected).max())
    assert sorted(pm.element_dofs[2]) == sorted(idx)


def test_cantilever_with_rigid_offset_mass_frequencies():
    # Massless cantilever (length L) with a point mass m on a rigid arm of length d
    # along the axis.  Static flexibility at the mass (tip shear F, moment F d):
    # delta = (L^3/3 + d L^2 + d^2 L) / (E I) (end-load and end-moment cantilever
    # deflections superposed, e.g. Roark's Formulas for Stress and Strain, Table
    # 8.1), so omega^2 = 1 / (m delta) in each bending plane
    # and EA / (m L) axially.  Hermite elements are exact for end loads, so the
    # check is to round-off.
    L, d, mass = 800.0, 150.0, 4.0e-3
    m = Model()
    n_el = 4
    for i in range(n_el + 1):
        m.add_node(i, i * L / n_el)
    m.add_node(99, L + d)
    props = dict(BEAM3D, rho=0.0, nsm=0.0)
    for i in range(n_el):
        m.add(Beam3D(i + 1, (i, i + 1), dict(props), v=(0.0, 0.0, 1.0)))
    m.add(LumpedMass(50, (99,), {"m": mass}))
    m.add_rigid_link(n_el, [99])
    m.fix(0)
    pm = m.assemble()
    mu = sla.eigh(pm.mass(dense=True), pm.stiffness(dense=True), eigvals_only=True)
    omega2 = np.sort(1.0 / mu[-3:])
    E = props["E"]
    flex = (L**3 / 3 + d * L**2 + d**2 * L) / E
    expected = np.sort([1 / (mass * flex / props["I1"]), 1 / (mass * flex / props["I2"]),
                        E * props["A"] / (mass * L)])
    np.testing.assert_allclose(omega2, expected, rtol=1e-9)
    assert np.abs(mu[:-3]).max() < 1e-12 * mu.max()  # the other DOFs carry no mass


def test_element_dofs_skip_constraints_and_follow_rigid_links():
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 500.0)
    m.add_node(3, 700.0)
    m.add(Beam3D(1, (1, 2), dict(BEAM3D), v=(0.0, 0.0, 1.0)))
    m.add(LumpedMass(2, (3,), {"m": 1.0}))
    m.add_rigid_link(2, [3])
    m.fix(1, ["ux", "uy", "uz"])
    pm = m.assemble()
    beam = [(1, lab) for lab in ("rx", "ry", "rz")] + [
        (2, lab) for lab in ("ux", "uy", "uz", "rx", "ry", "rz")]
    assert sorted(pm.element_dofs[1]) == sorted(pm.dofs.indices(beam))
    # r along x: u_dep = u, v_dep = v + theta_z r, w_dep = w - theta_y r
    linked = [(2, lab) for lab in ("ux", "uy", "uz", "ry", "rz")]
    assert sorted(pm.element_dofs[2]) == sorted(pm.dofs.indices(linked))


# ------------------------------------------------------------------- bad input
def two_nodes(distance: float = 1000.0) -> Model:
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, distance)
    return m


def test_unknown_node_in_an_element():
    with pytest.raises(ModelError, match="bar element 1 refers to unknown node 7"):
        two_nodes().add(Bar(1, (1, 7), {"E": 1.0, "A": 1.0}))


@pytest.mark.parametrize("element", [
    Bar(1, (1, 2), {"E": 1.0, "A": 1.0}),
    Beam2D(1, (1, 2), {"E": 1.0, "A": 1.0, "I": 1.0}),
    Beam3D(1, (1, 2), {"E": 1.0, "A": 1.0, "I1": 1.0, "I2": 1.0, "J": 1.0}, v=(0, 0, 1)),
])
def test_zero_length_element(element):
    with pytest.raises(ModelError, match="between nodes 1 and 2 has zero length"):
        two_nodes(0.0).add(element)


@pytest.mark.parametrize("make, message", [
    (lambda: Bar(1, (1, 2), {"E": 0.0, "A": 1.0}), "property E = 0.0 must be positive"),
    (lambda: Beam3D(1, (1, 2), {"E": 1.0, "A": 1.0, "I1": -2.0, "I2": 1.0, "J": 1.0},
                    v=(0, 0, 1)), "property I1 = -2.0 must be positive"),
    (lambda: Beam2D(1, (1, 2), {"E": 1.0, "A": 1.0, "I": 1.0, "rho": -1.0}),
     "property rho = -1.0 must be non-negative"),
    (lambda: ScalarSpring(1, (1, 2), {"k": 0.0}), "property k = 0.0 must be positive"),
    (lambda: LumpedMass(1, (1,), {"m": -1.0}), "property m = -1.0 must be non-negative"),
    (lambda: Spring6(1, (1, 2), {"k_ux": float("nan")}), "property k_ux = nan"),
])
def test_non_positive_property(make, message):
    with pytest.raises(ModelError, match=message):
        make()


def test_duplicate_node_id():
    with pytest.raises(ModelError, match="duplicate node id 2"):
        two_nodes().add_node(2, 5.0)


def test_parameter_that_names_no_element():
    m = two_nodes()
    m.add(Bar(1, (1, 2), {"E": 1.0, "A": 1.0}, group="chord"))
    with pytest.raises(ModelError, match="names no element \\(group 'web' is empty\\)"):
        m.add_parameter("E_web", "E", group="web")
    with pytest.raises(ModelError, match="none of its elements has property 'I1'"):
        m.add_parameter("I", "I1", group="chord")
    with pytest.raises(ModelError, match="names unknown elements \\[5\\]"):
        m.add_parameter("E5", "E", elements=(5,))


def test_orientation_vector_parallel_to_the_axis():
    m = two_nodes()
    with pytest.raises(ModelError, match="orientation vector v = \\[2.0, 0.0, 0.0\\] is "
                                         "parallel to the beam axis"):
        m.add(Beam3D(1, (1, 2), {"E": 1.0, "A": 1.0, "I1": 1.0, "I2": 1.0, "J": 1.0},
                     v=(2.0, 0.0, 0.0)))
    with pytest.raises(ModelError, match="needs an orientation vector v"):
        Beam3D(1, (1, 2), {"E": 1.0, "A": 1.0, "I1": 1.0, "I2": 1.0, "J": 1.0})


@pytest.mark.parametrize("make, message", [
    # different components at the two ends are legal (NASTRAN CELAS C1 != C2, issue 12);
    # the same DOF at both ends is not
    (lambda: ScalarSpring(1, (1, 1), {"k": 1.0}, label="uy"), "joins DOF uy of node 1 to itself"),
    (lambda: Spring6(1, (1, 2), {"k_ux": 1.0}, axes=np.ones((3, 3))), "orthonormal"),
    (lambda: Spring6(1, (1, 2), {"kx": 1.0}), "unknown properties \\['kx'\\]"),
    (lambda: LumpedMass(1, (1,), {"m": 1.0, "Ixx": 1.0}, dim=2), "not available with dim=2"),
    (lambda: Bar(1, (1, 2), {"E": 1.0}), "missing properties \\['A'\\]"),
])
def test_other_bad_element_input(make, message):
    with pytest.raises(ModelError, match=message):
        make()


def test_planar_beam_out_of_plane_is_refused():
    m = Model()
    m.add_node(1, 0.0)
    m.add_node(2, 1.0, 0.0, 1.0)
    with pytest.raises(ModelError, match="not parallel to the x-y plane"):
        m.add(Beam2D(1, (1, 2), {"E": 1.0, "A": 1.0, "I": 1.0}))


def test_bad_rigid_links():
    def frame():
        m = Model()
        for n in (1, 2, 3):
            m.add_node(n, 100.0 * n)
        m.add(Beam3D(1, (1, 2), dict(BEAM3D), v=(0.0, 0.0, 1.0)))
        m.add(LumpedMass(2, (3,), {"m": 1.0}))
        return m

    with pytest.raises(ModelError, match="node 2 cannot depend on itself"):
        frame().add_rigid_link(2, [2, 3])
    m = frame()
    m.add_rigid_link(2, [3])
    m.fix(3, "ux")
    with pytest.raises(ModelError, match="DOF ux of node 3 is both constrained"):
        m.assemble()
    m = frame()
    m.add_node(4, 500.0)
    m.add(LumpedMass(3, (4,), {"m": 1.0}))
    m.add_rigid_link(3, [4])
    m.add_rigid_link(2, [3])
    with pytest.raises(ModelError, match="rigid links are chained"):
        m.assemble()
