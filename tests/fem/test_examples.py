"""Built-in example models: sizes, rigid-body modes, frequencies, closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from bayesupdate.fem import DOF_LABELS, ModelError
from bayesupdate.fem.examples import (
    EXAMPLES,
    example,
    measured_dofs,
    shear_building,
    space_frame,
    space_frame_node,
    tube_section,
)


def spectrum(pm, p=None):
    """Dense generalized eigenvalues and vectors at parameters p."""
    return sla.eigh(pm.stiffness(p, dense=True), pm.mass(p, dense=True))


def n_rigid(lam: np.ndarray) -> int:
    # rigid-body eigenvalues are round-off; flexible ones are > 1e-8 of the largest
    return int(np.sum(np.abs(lam) < 1e-10 * lam[-1]))


def test_space_frame_counts_numbering_and_clamped_base():
    nx, ny, nz = 3, 2, 2
    model = space_frame(nx, ny, nz, {"E": 2.0e5, "A": 1.0e4, "I1": 1.0e8, "I2": 1.0e8,
                                     "J": 2.0e8, "rho": 7.85e-9},
                        group=lambda axis, i, j, k: axis, bay=1000.0)
    assert len(model.nodes) == nx * ny * nz
    # members: (nx-1) ny nz along x, nx (ny-1) nz along y, nx ny (nz-1) along z
    groups = [el.group for el in model.elements.values()]
    assert [groups.count(a) for a in "xyz"] == [8, 6, 6]
    np.testing.assert_array_equal(model.nodes[space_frame_node(2, 1, 1, nx, ny)],
                                  [2000.0, 1000.0, 1000.0])
    model.add_parameter("E", "E", group="z")
    pm = model.assemble()
    assert pm.n_dof == 6 * nx * ny * (nz - 1)  # the base level clamped
    assert n_rigid(spectrum(pm)[0]) == 0


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_measured_dofs_exist_in_the_model(name):
    pm = example(name).assemble()
    idx = pm.dofs.indices(measured_dofs(name))
    assert len(set(idx.tolist())) == len(idx)


def test_planar_truss_size_rigid_modes_and_separated_modes():
    m = example("planar-truss")
    assert len(m.nodes) == 22
    pm = m.assemble()
    assert pm.n_dof == 44
    assert pm.names == ["E1", "E2"]
    assert all(q.prior_cov is None for q in pm.parameters)
    lam, phi = spectrum(pm)
    assert n_rigid(lam) == 3
    f = np.sqrt(lam[3:8]) / (2 * np.pi)
    assert np.all(np.diff(f) / f[:-1] > 0.1)  # lowest 5 flexible modes >= 10 % apart
    # the 7 standard DOFs tell the 5 modes apart (off-diagonal auto-MAC < 0.05)
    sel = phi[pm.dofs.indices(measured_dofs("planar-truss"))][:, 3:8]
    mac = (sel.T @ sel) ** 2 / np.outer((sel**2).sum(0), (sel**2).sum(0))
    assert len(measured_dofs("planar-truss")) == 7
    assert np.abs(mac - np.eye(5)).max() < 0.05
    # both moduli are seen by the lowest modes
    dK = pm.stiffness_derivatives(dense=True)
    for j in range(2):
        sens = np.einsum("im,ij,jm->m", phi[:, 3:8], dK[j], phi[:, 3:8]) / lam[3:8]
        assert sens.max() > 0.1


def test_ladder_frame_rigid_modes_first_frequency_and_parameters():
    m = example("ladder-frame")
    pm = m.assemble()
    lam, _ = spectrum(pm)
    assert n_rigid(lam) == 6
    f1 = np.sqrt(lam[6]) / (2 * np.pi)
    assert 70.0 < f1 < 90.0  # paper's test: 78.97 Hz (Table 4)
    assert pm.names == ["K_ux", "K_uy", "K_uz", "K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
    assert [q.prior_cov for q in pm.parameters] == [1.0] * 6 + [0.03] * 3
    dofs = measured_dofs("ladder-frame")
    assert len(dofs) == 96 and len({n for n, _ in dofs}) == 16
    assert {lab for _, lab in dofs} == set(DOF_LABELS)
    # every parameter changes K; the I1, I2 parameters also scale the torsional mass
    dK = pm.stiffness_derivatives(dense=True)
    assert all(np.abs(d).max() > 0 for d in dK)
    dM = pm.mass_derivatives(dense=True)
    assert [np.abs(d).max() > 0 for d in dM] == [False] * 6 + [True, True, False]
    # the joints carry the Table 3 rates (sum of a rate over the four springs)
    springs = [e for e in m.elements.values() if e.group == "joint"]
    assert len(springs) == 4
    assert all(e.props["k_rz"] == 4.80e8 and e.props["k_uy"] == 6.01e6 for e in springs)


def test_ladder_tube_section_from_geometry():
    # 3 in x 2 in x 0.125 in tube, sharp corners: A = b h - (b-2t)(h-2t); Bredt
    # J = 4 A_m^2 t / s (Bredt–Batho; Roark's Formulas for Stress and Strain, Table 10.1).
    # Table 3 of the paper (rounded tube corners): I1 3.11e5, I2 5.89e5, J 6.15e5.
    s = tube_section(76.2, 50.8, 3.175)
    assert s["A"] == pytest.approx(766.13, rel=1e-4)
    assert s["I1"] == pytest.approx(3.2125e5, rel=1e-4)
    assert s["I2"] == pytest.approx(6.1066e5, rel=1e-4)
    assert s["J"] == pytest.approx(6.3659e5, rel=1e-4)
    for key, table in (("I1", 3.11e5), ("I2", 5.89e5), ("J", 6.15e5)):
        assert abs(s[key] / table - 1) < 0.05
    with pytest.raises(ModelError, match="does not fit"):
        tube_section(10.0, 10.0, 6.0)


def test_two_storey_shear_building_closed_form():
    # ground -k- m -k- m: lambda = (k/m) (3 -+ sqrt(5)) / 2 (Chopra, Dynamics of
    # Structures, Ch. 10, two-storey shear frame); with storey multipliers
    # K = [[k1 + k2, -k2], [-k2, k2]] and a = (k1 + k2)/m + k2/m,
    # lambda = (a -+ sqrt(a^2 - 4 k1 k2 / m^2)) / 2.  Round-off only.
    m = shear_building(2)
    pm = m.assemble()
    assert pm.n_dof == 2 and pm.names == ["k1", "k2"]
    k = m.elements[1].props["k"]
    mass = m.elements[3].props["m"]
    lam, _ = spectrum(pm)
    np.testing.assert_allclose(lam, k / mass * (3 + np.array([-1, 1]) * np.sqrt(5)) / 2,
                               rtol=1e-12)
    p = np.array([0.8, 1.5])
    k1, k2 = p * k
    a = (k1 + k2) / mass + k2 / mass
    disc = np.sqrt(a * a - 4 * k1 * k2 / mass**2)
    np.testing.assert_allclose(spectrum(pm, p)[0], [(a - disc) / 2, (a + disc) / 2],
                               rtol=1e-12)
    assert measured_dofs("shear-building", n_stories=2) == [(1, "ux"), (2, "ux")]


def test_shear_building_stiffness_is_tridiagonal():
    pm = shear_building(5).assemble()
    K = pm.stiffness(dense=True)
    k = 4.0e8
    expected = k * (2 * np.eye(5) - np.eye(5, k=1) - np.eye(5, k=-1))
    expected[-1, -1] = k
    np.testing.assert_allclose(K, expected, rtol=1e-14)
    assert measured_dofs("shear-building") == [(1, "ux"), (3, "ux"), (5, "ux")]
    for j, d in enumerate(pm.stiffness_derivatives(dense=True)):
        assert np.count_nonzero(d) == (1 if j == 0 else 4)


def test_unknown_example_name():
    with pytest.raises(ModelError, match="unknown example 'bridge'"):
        example("bridge")
    with pytest.raises(ModelError, match="at least one storey"):
        shear_building(0)


def test_frame_tower_size_sensors_and_clamped_modes():
    """72 free DOFs per storey, 96 translational sensors, no rigid modes (clamped base)."""
    from bayesupdate.modal import solve_modes

    pm = example("frame-tower", levels=10).assemble()
    assert pm.n_dof == 72 * 10 and pm.n_params == 9
    dofs = measured_dofs("frame-tower", levels=10)
    assert len(dofs) == 96 and {lab for _, lab in dofs} == {"ux", "uy", "uz"}
    sol = solve_modes(pm.stiffness(), pm.mass(), 6)
    assert sol.n_rigid == 0 and sol.frequencies_hz[0] > 0.1
    with pytest.raises(ModelError, match="at least 8 storeys"):
        example("frame-tower", levels=5)
