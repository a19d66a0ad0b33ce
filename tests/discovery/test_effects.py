"""Candidate effects: element matrices, candidate generation, the registry, --hide parsing.

Closed-form references: the element matrices of a model sum to its assembled
K and M (the assembly is a sum over elements, exact to rounding); a rigid
translation of the ladder carries its total mass ρ A L + 16 sensor masses
exactly (consistent beam mass); a candidate at its no-effect value leaves K
and M unchanged and its derivative is its dK.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.discovery.effects import (
    ADDITIVE_START,
    EFFECTS,
    MASS_FRACTION,
    MIN_MEMBER_SHARE,
    SUPPORT_FRACTION,
    EffectError,
    EffectKind,
    Locations,
    element_matrix,
    generate_candidates,
    local_mass,
    register_effect,
    total_mass,
)
from bayesupdate.discovery.hide import parse_hide
from bayesupdate.discovery.kinds import ElementKind
from bayesupdate.errors import InputError
from bayesupdate.fem import Beam3D, Model, Spring6
from bayesupdate.fem.examples import (
    LADDER_RAIL,
    LADDER_RUNG,
    LADDER_SENSOR_MASS,
    LADDER_STEEL,
    LADDER_TUBE,
    example,
    tube_section,
)
from bayesupdate.fem.parametric import ParametricModel


@pytest.fixture(scope="module")
def ladder():
    return example("ladder-frame").assemble()


def _dense(a):
    return a.toarray() if sp.issparse(a) else np.asarray(a)


def test_element_matrices_sum_to_the_assembled_model(ladder):
    K = sum(element_matrix(ladder, e) for e in ladder.geometry.elements)
    M = sum(element_matrix(ladder, e, which="mass") for e in ladder.geometry.elements)
    assert abs(K - ladder.stiffness()).max() <= 1e-12 * abs(ladder.stiffness()).max()
    assert abs(M - ladder.mass()).max() <= 1e-12 * abs(ladder.mass()).max()


def test_total_mass_is_tube_plus_sensors(ladder):
    area = tube_section(*LADDER_TUBE)["A"]
    tube = LADDER_STEEL["rho"] * area * 2 * (LADDER_RAIL + LADDER_RUNG)
    expected = tube + 16 * LADDER_SENSOR_MASS
    assert total_mass(ladder) == pytest.approx(expected, rel=1e-12)
    # a sensor node between two 100 mm elements: half of each + the sensor (lumped view)
    half = LADDER_STEEL["rho"] * area * 100.0
    assert local_mass(ladder, 1006) == pytest.approx(half + LADDER_SENSOR_MASS, rel=1e-12)


def test_candidates_at_a_joint_node(ladder):
    cands = generate_candidates(ladder, Locations(nodes=(1002,)))
    names = [c.name for c in cands]
    assert len(names) == len(set(names))
    joint = [c for c in cands if c.kind == "joint_spring" and c.release is None]
    assert [c.dof for c in joint] == ["ux", "uy", "uz", "rx", "ry", "rz"]
    assert all(c.element == 45 and c.nodes == (1002, 3000) for c in joint)
    # and the rail members meeting there may be semi-rigid: every component set of each end
    released = [c for c in cands if c.kind == "joint_spring" and c.release is not None]
    rails = sorted(e.id for e in ladder.geometry.elements.values()
                   if 1002 in e.nodes and e.kind == "beam3d")
    assert sorted({c.element for c in released}) == rails
    assert sorted(c.dof for c in released if c.element == rails[0]) == sorted(
        ["456", "4", "5", "6", "123"])
    assert all(c.upper == math.inf and c.lower == 0.0 and not c.multiplier for c in released)
    rz = next(c for c in joint if c.dof == "rz")
    assert "rotational joint spring about z at node 1002" in rz.description
    assert rz.initial == rz.zero == 1.0 and rz.prior_std == 1.0 and rz.multiplier
    assert abs(rz.dK - element_matrix(ladder, 45, ("k_rz",))).max() == 0.0
    # the joint spring itself is not offered as an element stiffness loss
    loss = {c.element for c in cands if c.kind == "stiffness_loss"}
    assert 45 not in loss and loss == {e.id for e in ladder.geometry.elements.values()
                                       if 1002 in e.nodes and e.kind == "beam3d"}
    kinds = {c.kind for c in cands}
    assert kinds == {"joint_spring", "added_mass", "support_spring", "stiffness_loss",
                     "missing_element"}
    support = [c for c in cands if c.kind == "support_spring"]
    # a free grid: springs to ground on its translations only (no moment connection)
    assert [c.dof for c in support] == ["ux", "uy", "uz"]
    diag = ladder.stiffness().diagonal()
    for c in support:
        i = ladder.dofs.index(1002, c.dof)
        assert c.scale == pytest.approx(SUPPORT_FRACTION * diag[i])
        assert _dense(c.dK)[i, i] == pytest.approx(c.scale) and c.dK.nnz == 1


def test_added_mass_candidate(ladder):
    (c,) = generate_candidates(ladder, Locations(nodes=(1006,)), kinds=["added_mass"])
    m_s = MASS_FRACTION * total_mass(ladder)
    assert c.scale == pytest.approx(m_s) and c.zero == 0.0 and c.positive
    idx = [ladder.dofs.index(1006, lab) for lab in ("ux", "uy", "uz")]
    dM = _dense(c.dM)
    assert np.allclose(dM[np.ix_(idx, idx)], m_s * np.eye(3)) and c.dM.nnz == 3
    assert c.initial == ADDITIVE_START and c.prior_std == 1.0
    # half-normal prior on p >= 0: its normalizer is log 2 (to the start value's offset)
    assert c.log_prior_normalizer() == pytest.approx(math.log(2.0), abs=1e-3)
    assert c.value(0.1) == pytest.approx(0.1 * m_s)
    text = c.describe(0.1, 0.01)
    assert "GRID 1006" in text and "% of the local mass" in text


def test_attach_leaves_the_model_unchanged_at_the_no_effect_value(ladder):
    cands = generate_candidates(ladder, Locations(nodes=(1002, 1006), elements=(3,)))
    for c in [c for c in cands if c.release is None][::5]:
        new = c.attach(ladder)
        assert new.names[-1] == c.name and new.initial[-1] == c.initial
        p = np.append(ladder.initial, c.zero)
        assert abs(new.stiffness(p) - ladder.stiffness()).max() <= 1e-6
        assert abs(new.mass(p) - ladder.mass()).max() <= 1e-18
        dK = new.stiffness_derivatives(p)[-1]
        ref = c.dK if c.dK is not None else sp.csr_matrix(dK.shape)
        assert abs(dK - ref).max() == 0.0


def test_missing_element_only_between_unconnected_neighbours(ladder):
    """On a frame the missing member is a beam of the section of the most parallel member."""
    cands = generate_candidates(ladder, Locations(nodes=(1002,)), kinds=["missing_element"])
    pairs = {c.nodes for c in cands}
    # 3001 is 100 mm up the rung, 1001/1003 are rail neighbours already joined
    assert (1002, 3001) in pairs
    assert all(1001 not in p and 1003 not in p and 3000 not in p for p in pairs)
    c = next(c for c in cands if c.nodes == (1002, 3001))
    i = [ladder.dofs.index(n, lab) for n in (1002, 3001) for lab in ("ux", "uy", "uz")]
    K = _dense(c.dK)
    # axial stiffness along y of a 100 mm rung-section member, p = 1 a full member
    rung = next(e for e in ladder.geometry.elements.values() if e.kind == "beam3d" and abs(
        ladder.geometry.nodes[e.nodes[1]][1] - ladder.geometry.nodes[e.nodes[0]][1]) > 0)
    ea = rung.props["E"] * rung.props["A"] / 100.0
    assert K[i[1], i[1]] == pytest.approx(ea) and K[i[1], i[4]] == pytest.approx(-ea)
    assert c.dM is not None and c.zero == 0.0 and c.prior_std == 1.0
    assert str(rung.id) in c.quantity
    # a rigid translation strains nothing
    e = np.zeros(ladder.n_dof)
    e[[ladder.dofs.index(n, "uy") for n in ladder.geometry.nodes]] = 1.0
    assert np.abs(c.dK @ e).max() <= 1e-9 * np.abs(K).max()


def test_a_missing_member_thinner_than_one_percent_is_evidence_for_another_effect(ladder):
    """A brace of 0.3 % of a beam from a fixed grid fits as a support spring at its end.

    A fit that wants a member under MIN_MEMBER_SHARE of its neighbour's section
    disqualifies the candidate (a tie or a spring, not a missing member); one of
    a few % is a member.
    """
    (c,) = [c for c in generate_candidates(ladder, Locations(nodes=(1002,)),
                                           kinds=["missing_element"]) if c.nodes == (1002, 3001)]
    assert c.lower == MIN_MEMBER_SHARE == 0.01
    assert "evidence for another effect" in c.out_of_bounds(0.003)
    assert c.out_of_bounds(0.02) == "" and c.out_of_bounds(1.0) == ""
    truss = example("planar-truss").assemble()
    bar = generate_candidates(truss, Locations(nodes=tuple(truss.geometry.nodes)),
                              kinds=["missing_element"])[0]
    assert bar.out_of_bounds(0.003) and not bar.out_of_bounds(0.05)


def test_missing_bar_on_a_truss():
    pm = example("planar-truss").assemble()
    cands = generate_candidates(pm, Locations(nodes=tuple(pm.geometry.nodes)),
                                kinds=["missing_element"])
    assert cands and all(c.quantity == "EA" and c.dM is None for c in cands)
    c = cands[0]
    a, b = c.nodes
    geo = pm.geometry
    length = float(np.linalg.norm(geo.nodes[b] - geo.nodes[a]))
    ee = np.outer(*(2 * [(geo.nodes[b] - geo.nodes[a]) / length]))
    labs = [lab for lab in ("ux", "uy", "uz") if (a, lab) in pm.dofs._index]
    i = [pm.dofs.index(n, lab) for n in (a, b) for lab in labs]
    k = c.scale / length
    sub = ee[: len(labs), : len(labs)]
    assert np.allclose(_dense(c.dK)[np.ix_(i, i)], k * np.block([[sub, -sub], [-sub, sub]]))


def _two_groups() -> Model:
    model = Model(name="tee")
    for nid, xyz in ((1, (0, 0, 0)), (2, (100, 0, 0)), (3, (200, 0, 0)), (4, (100, 100, 0))):
        model.add_node(nid, *xyz)
    props = {"E": 2e5, "G": 8e4, "A": 100.0, "I1": 1e3, "I2": 1e3, "J": 1e3, "rho": 7.85e-9}
    model.add(Beam3D(1, (1, 2), dict(props), group="beam", v=(0, 0, 1)))
    model.add(Beam3D(2, (2, 3), dict(props), group="beam", v=(0, 0, 1)))
    model.add(Beam3D(3, (2, 4), dict(props), group="post", v=(0, 0, 1)))
    return model


def test_whole_joint_release_where_three_members_meet():
    """At a grid of three members the whole joint is a candidate: all but the stiffest released."""
    pm = _two_groups().assemble()
    cands = generate_candidates(pm, Locations(nodes=(2, 1)), kinds=["joint_spring"])
    names = {c.name for c in cands}
    # node 1 holds one member only: releasing it would leave GRID 1 without mass
    assert not any(c.node == 1 for c in cands)
    assert {"joint_spring:2:456", "joint_spring:2:123"} <= names
    whole = next(c for c in cands if c.name == "joint_spring:2:456")
    assert len(whole.release.ends) == 2 and whole.element is None
    assert "semi-rigid joint at GRID 2" in whole.description
    # the released model at a stiff spring approaches the rigid one
    new = whole.attach(pm)
    assert new.n_dof == pm.n_dof + 6
    from bayesupdate.modal.eigen import solve_modes

    f0 = solve_modes(pm.stiffness(), pm.mass(), 4).frequencies_hz
    f_stiff = solve_modes(new.stiffness(np.append(pm.initial, 1e6)),
                          new.mass(np.append(pm.initial, 1e6)), 4).frequencies_hz
    f_soft = solve_modes(new.stiffness(np.append(pm.initial, 0.1)),
                         new.mass(np.append(pm.initial, 0.1)), 4).frequencies_hz
    np.testing.assert_allclose(f_stiff, f0, rtol=1e-4)
    assert np.all(f_soft < f0 * (1 + 1e-9))


def test_rotational_support_springs_only_at_a_support():
    """A pinned grid may be semi-rigid in rotation; a free grid is restrained in translation."""
    model = _two_groups()
    model.fix(1, ("ux", "uy", "uz"))
    pm = model.assemble()
    cands = generate_candidates(pm, Locations(nodes=(1, 2)), kinds=["support_spring"])
    assert [c.dof for c in cands if c.node == 1] == ["rx", "ry", "rz"]
    assert [c.dof for c in cands if c.node == 2] == ["ux", "uy", "uz"]


def test_rigid_link_dofs_are_refused():
    model = _two_groups()
    model.add_node(5, 100, 100, 10)
    model.add(Spring6(4, (4, 5), {"k_ux": 1.0, "k_rz": 1.0}))
    model.add_rigid_link(4, [5])
    pm = model.assemble()
    with pytest.raises(EffectError, match="rigid link"):
        element_matrix(pm, 4)
    # the kinds skip what they cannot build instead of failing
    names = [c.name for c in generate_candidates(pm, Locations(nodes=(5, 4)))]
    assert "added_mass:5" not in names and "joint_spring:e4:ux" not in names
    assert "added_mass:4" in names


class _Probe(EffectKind):
    name = "probe"

    def candidates(self, model, locations):
        return [c for c in EFFECTS["added_mass"].candidates(model, locations)]


def test_registry_is_open():
    probe = _Probe()
    register_effect(probe)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_effect(_Probe())
        pm = _two_groups().assemble()
        assert [c.name for c in generate_candidates(pm, Locations(nodes=(4,)), ["probe"])] == [
            "added_mass:4"]
    finally:
        EFFECTS.pop("probe")
    with pytest.raises(EffectError, match="unknown effect kinds"):
        generate_candidates(_two_groups().assemble(), Locations(nodes=(1,)), ["probe"])
    with pytest.raises(TypeError):
        register_effect(object())


def test_parse_hide_builds_the_hidden_matrices(ladder):
    dk, dm, text = parse_hide("joint_spring:1002:rz:0.1", ladder)
    assert dm is None and "0.1" in text and "45" in text
    assert abs(dk + 0.9 * element_matrix(ladder, 45, ("k_rz",))).max() <= 1e-6
    dk2, _, _ = parse_hide("joint_spring:e45:6:0.1", ladder)  # element id, NASTRAN component
    assert abs(dk2 - dk).max() == 0.0
    dk, dm, text = parse_hide("added_mass:1006:1e-4", ladder)
    idx = [ladder.dofs.index(1006, lab) for lab in ("ux", "uy", "uz")]
    assert dk is None and np.allclose(_dense(dm)[np.ix_(idx, idx)], 1e-4 * np.eye(3))
    dk, dm, _ = parse_hide("support_spring:1005:z:100", ladder)
    i = ladder.dofs.index(1005, "uz")
    assert dm is None and dk.nnz == 1 and _dense(dk)[i, i] == 100.0
    dk, _, _ = parse_hide("stiffness_loss:e3:0.7", ladder)
    assert abs(dk + 0.3 * element_matrix(ladder, 3)).max() <= 1e-6
    dk, _, _ = parse_hide("missing_element:1002-3001:1e6", ladder)
    j = ladder.dofs.index(1002, "uy"), ladder.dofs.index(3001, "uy")
    assert _dense(dk)[j[0], j[0]] == pytest.approx(1e6 / 100.0)
    assert _dense(dk)[j[0], j[1]] == pytest.approx(-1e6 / 100.0)


@pytest.mark.parametrize("spec, match", [
    ("joint:1002:rz:0.1", "unknown kind"),
    ("joint_spring:1002:0.1", "expected 4 fields"),
    ("joint_spring:1002:qq:0.1", "unknown direction"),
    ("joint_spring:1005:rz:0.1", "no two-node joint spring"),
    ("joint_spring:1002:rz:-1", "non-negative"),
    ("added_mass:x7:1", "not an integer"),
    ("added_mass:99999:1e-4", "no free translational DOF"),
    ("support_spring:1005:uz:abc", "not a number"),
    ("stiffness_loss:e9999:0.5", "no element 9999"),
    ("missing_element:1002:1e6", "A-B"),
    ("missing_element:1002-1002:1e6", "two distinct nodes"),
])
def test_parse_hide_refuses_bad_specs(ladder, spec, match):
    with pytest.raises(InputError, match=match):
        parse_hide(spec, ladder)


def test_parse_hide_without_geometry():
    pm = ParametricModel.from_matrices(np.diag([2.0, 2.0]), np.eye(2))
    _, dm, _ = parse_hide("added_mass:0:0.5", pm)
    assert _dense(dm)[0, 0] == 0.5
    with pytest.raises(InputError, match="needs a model with elements"):
        parse_hide("joint_spring:0:ux:0.5", pm)
    with pytest.raises(InputError, match="no geometry"):
        parse_hide("stiffness_loss:1:0.5", pm)


def test_element_kinds_offer_nothing_without_elements():
    pm = ParametricModel.from_matrices(np.diag([2.0, 2.0]), np.eye(2))
    where = Locations(nodes=(0, 1), elements=(1,))
    for name in ("joint_spring", "stiffness_loss", "missing_element"):
        assert isinstance(EFFECTS[name], ElementKind)
        assert EFFECTS[name].candidates(pm, where) == []
    assert [c.kind for c in generate_candidates(pm, where)] == ["added_mass"] * 2 + [
        "support_spring"] * 2
