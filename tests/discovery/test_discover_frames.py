"""Discovery on a model it was not developed on: a free–free CBAR grillage of one property.

The grillage and its truth variants are written here as NASTRAN bulk data
(free-field cards) and read by the project's reader; the test modes come from
the truth deck's own modes (an independent model: the hidden effect is
written as cards — a GRID, an RBE2 and a CBUSH for a semi-rigid joint, a
CELAS2 to ground for a support spring — not built by the effect library),
measured in uz at every grid with the Appendix noise.  Each check is one
honest draw with a fixed seed.

* A semi-rigid joint (one member end on its own grid, tied to the grid by an
  RBE2 on five components and a rotational CBUSH on the sixth) is found as a
  semi-rigid joint of that member at that grid, and the gap closes.
* A support spring to ground lifts a rigid-body mode to a test frequency: the
  gap table names that test mode as a lifted rigid-body mode, and the right
  spring (place and component) is found first, alone.
* A spurious first pick is pruned: after a correct second effect makes it
  redundant, re-testing drops it.
* A stiffness "loss" whose estimate wants to rise above nominal is
  disqualified, not reported.
* When nothing of the library explains the data (a mass hidden while only
  stiffness kinds are searched) the result says so plainly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.discovery.discover import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    discover,
    format_report,
)
from bayesupdate.discovery.effects import Locations, generate_candidates
from bayesupdate.discovery.evidence import ModalData, modal_state
from bayesupdate.discovery.scoring import score_candidates
from bayesupdate.io.nastran import read_bdf_model
from bayesupdate.measured import draw_noisy_modes
from bayesupdate.measured.modes import TestModes
from bayesupdate.modal.eigen import solve_modes

NX, NY, SPACING = 5, 4, 300.0  # grids along x and y, mm
N_MODES = 8
E, NU, RHO = 2.1e5, 0.3, 7.85e-9  # N/mm^2, -, t/mm^3
AREA, I1, I2, J = 1200.0, 4.0e4, 3.6e5, 1.26e5  # flat bar 60 x 20 mm: weak out of plane
FAST = {"n_refine": 3, "max_iter": 10}


def _num(x: float) -> str:
    """A real field NASTRAN reads as real (with a decimal point or exponent)."""
    return f"{float(x):.8E}"


def _gid(i: int, j: int) -> int:
    return 1 + i + NX * j


def _members() -> list[tuple[int, int, int]]:
    out, eid = [], 1
    for j in range(NY):
        for i in range(NX - 1):
            out.append((eid, _gid(i, j), _gid(i + 1, j)))
            eid += 1
    for i in range(NX):
        for j in range(NY - 1):
            out.append((eid, _gid(i, j), _gid(i, j + 1)))
            eid += 1
    return out


def write_grillage(path: Path, *, joint=None, spring=None, mass=None, loss=None,
                   drop=None) -> Path:
    """A free–free grillage deck, optionally with one hidden effect written as cards.

    joint = (element, grid, component, k): the member's end at ``grid`` moved to a
    coincident grid 900, RBE2 900 on the other five components, CBUSH rate k;
    spring = (grid, component, k): CELAS2 to ground; mass = (grid, m): CONM2;
    loss = (element, factor): the member on its own PBAR with I1, I2, J and A
    scaled; drop = element: the member left out.
    """
    lines = ["SOL 103", "CEND", "BEGIN BULK"]
    for j in range(NY):
        for i in range(NX):
            lines.append(f"GRID,{_gid(i, j)},,{i * SPACING:.1f},{j * SPACING:.1f},0.0")
    lines.append(f"MAT1,1,{E},,{NU},{RHO}")
    lines.append(f"PBAR,1,1,{AREA},{I1},{I2},{J}")
    for eid, a, b in _members():
        if drop == eid:
            continue
        pid = 1
        if loss is not None and loss[0] == eid:
            f = loss[1]
            lines.append(f"MAT1,2,{E},,{NU},{RHO / f}")  # the same mass per length
            lines.append(f"PBAR,2,2,{AREA * f},{I1 * f},{I2 * f},{J * f}")
            pid = 2
        if joint is not None and joint[0] == eid:
            g = joint[1]
            a, b = (900, b) if a == g else (a, 900)
            xyz = [ln for ln in lines if ln.startswith(f"GRID,{g},")][0].split(",")[3:6]
            lines.append(f"GRID,900,,{','.join(xyz)}")
            comp = str(joint[2])
            others = "".join(c for c in "123456" if c != comp)
            lines.append(f"RBE2,901,{g},{others},900")
            ks = ["" if str(c) != comp else _num(joint[3]) for c in "123456"]
            lines.append(f"PBUSH,3,K,{','.join(ks)}")
            lines.append(f"CBUSH,902,3,{g},900,,,,0")
        lines.append(f"CBAR,{eid},{pid},{a},{b},0.0,0.0,1.0")
    if spring is not None:
        lines.append(f"CELAS2,950,{_num(spring[2])},{spring[0]},{spring[1]}")
    if mass is not None:
        lines.append(f"CONM2,960,{mass[0]},0,{_num(mass[1])}")
    lines.append("ENDDATA")
    path.write_text("\n".join(lines) + "\n")
    return path


def _updating(tmp_path: Path, drop=None):
    deck = write_grillage(tmp_path / "grillage.bdf", drop=drop)
    model = read_bdf_model(deck, parameters=[("E", "MAT1", 1, "E", 0.05)]).assemble()
    return model


def _test_modes(model, truth_deck: Path, rng, n_modes: int = N_MODES) -> TestModes:
    """The truth deck's lowest n_modes flexible modes at uz of every grid, Appendix noise."""
    truth = read_bdf_model(truth_deck).assemble()
    grids = [_gid(i, j) for j in range(NY) for i in range(NX)]
    t_idx = truth.dofs.indices([(g, "uz") for g in grids])
    m_idx = model.dofs.indices([(g, "uz") for g in grids])
    sol = solve_modes(truth.stiffness(), truth.mass(), 3 * n_modes)
    visible = [k for k in range(sol.n_modes)
               if np.linalg.norm(sol.shapes[t_idx, k]) > 0.2 * np.linalg.norm(sol.shapes[:, k])]
    keep = visible[:n_modes]
    assert len(keep) == n_modes
    f, shapes = draw_noisy_modes(sol.frequencies_hz[keep], sol.shapes[t_idx][:, keep],
                                 sigma_omega=APPENDIX_SIGMA_OMEGA,
                                 expected_mac=APPENDIX_EXPECTED_MAC, rng=rng)[0][:2]
    return TestModes(f, shapes, m_idx, APPENDIX_SIGMA_OMEGA, APPENDIX_EXPECTED_MAC,
                     meta={"frequencies_hz_true": sol.frequencies_hz[keep]})


def test_semi_rigid_joint_on_a_one_property_grillage(tmp_path, rng):
    model = _updating(tmp_path)
    # member 6 runs along x from grid 7 to grid 8 (interior grids); its end at grid 7
    # bends out of plane about global y: a rotational spring about y at that end
    k_ref = 4 * E * I1 / SPACING
    truth = write_grillage(tmp_path / "truth.bdf", joint=(6, 7, 5, 0.4 * k_ref))
    test = _test_modes(model, truth, rng)
    res = discover(model, test, **FAST)
    assert res.found, res.stop_reason
    first = res.found[0].candidate
    assert first.kind == "joint_spring" and first.release is not None
    assert first.element == 6 and first.node == 7
    assert first.dof in ("6", "456")  # element z is global -y for this member
    if first.dof == "6":  # the fixity of a spring of 0.4 k_ref: 0.4 / 1.4
        assert res.found[0].as_dict()["value"] == pytest.approx(0.4 / 1.4, abs=0.05)
    before, after = res.gaps[0].max_freq_err_pct, res.gaps[-1].max_freq_err_pct
    assert before >= 5.0 * after
    assert res.states[-1].test.passed
    doc = res.as_dict()
    assert doc["found"][0]["kind"] == "joint_spring" and doc["verdict"]["agrees"]
    assert "semi-rigid joint" in doc["found"][0]["description"]


def test_released_joint_model_equals_the_nastran_deck(tmp_path):
    """The release built by the library has the modes of the deck with GRID + RBE2 + CBUSH."""
    model = _updating(tmp_path)
    k = 0.3 * 4 * E * I1 / SPACING
    truth = read_bdf_model(write_grillage(tmp_path / "t.bdf", joint=(6, 7, 5, k))).assemble()
    (cand,) = [c for c in generate_candidates(model, Locations(nodes=(7,)), ["joint_spring"])
               if c.element == 6 and c.dof == "6"]
    new = cand.attach(model)
    assert new.n_dof == model.n_dof + 1 and new.dofs.free[-1][0] < 0
    kappa = k / cand.release.ends[0].k_ref[0]
    p = np.append(model.initial, kappa)
    f_lib = solve_modes(new.stiffness(p), new.mass(p), 10).frequencies_hz
    f_deck = solve_modes(truth.stiffness(), truth.mass(), 10).frequencies_hz
    np.testing.assert_allclose(f_lib, f_deck, rtol=1e-9)
    # the screening linearization is the derivative in the compliance q = 1/kappa at rigid
    lam0 = solve_modes(model.stiffness(), model.mass(), 3)
    q = 1e-3  # small enough for the linear term, large enough for rounding
    p = np.append(model.initial, 1.0 / q)
    lam_q = solve_modes(new.stiffness(p), new.mass(p), 3).eigenvalues
    phi = lam0.shapes[:, 0]
    pred = float(phi @ (cand.dK @ phi) - lam0.eigenvalues[0] * (phi @ (cand.dM @ phi)))
    assert (lam_q[0] - lam0.eigenvalues[0]) / q == pytest.approx(pred, rel=1e-2)


def test_lifted_rigid_body_mode_is_named_and_the_right_spring_found(tmp_path, rng):
    model = _updating(tmp_path)
    truth = write_grillage(tmp_path / "truth.bdf", spring=(1, 3, 60.0))
    test = _test_modes(model, truth, rng, n_modes=N_MODES + 1)
    assert test.frequencies_hz[0] < 0.5 * test.frequencies_hz[1]  # the lifted mode
    res = discover(model, test, **FAST)
    assert res.gaps[0].unmatched and res.gaps[0].unmatched[0][0] == 1
    assert "rigid-body mode" in res.gaps[0].unmatched[0][1]
    assert "| 1 |" not in format_report(res).split("## Gap")[1].split("\n")[3]
    assert res.found and res.found[0].candidate.name == "support_spring:1:uz"
    assert len(res.found) == 1 and not res.gaps[-1].unmatched
    assert res.states[-1].test.passed
    ranking = res.found[0].ranking
    gains = [r.log_evidence_gain for r in ranking if r.qualified]
    assert gains[0] - gains[1] > 3.0  # no tie of the wrong springs with the right one


def test_a_spurious_first_pick_is_pruned(tmp_path, rng):
    """The issue's case: a wrong support spring first, the right one second; the first goes.

    Step 1 may choose among support springs everywhere but at the true grid
    (a spring at a neighbour lifts the rigid-body mode too, roughly: a real
    gain); step 2 adds the right one, after which the first is redundant and
    re-testing drops it.
    """
    model = _updating(tmp_path)
    truth = write_grillage(tmp_path / "truth.bdf", spring=(8, 3, 150.0))
    test = _test_modes(model, truth, rng, n_modes=N_MODES + 1)
    data = ModalData(test)
    st = modal_state(model, data)
    others = tuple(g for g in range(1, NX * NY + 1) if g != 8)
    wrong_set = generate_candidates(model, Locations(nodes=others), ["support_spring"])
    wrong = next(r for r in score_candidates(st, data, wrong_set, **FAST) if r.qualified)
    assert wrong.log_evidence_gain > 3.0 and wrong.candidate.node != 8
    import bayesupdate.discovery.discover as dmod
    from bayesupdate.discovery.discover import Step

    found = [Step(1, wrong, [wrong])]
    springs = generate_candidates(wrong.state.model, Locations(nodes=(8,)), ["support_spring"])
    # the workflow also tries every candidate with the effects already added set back to
    # no effect (``neutral``): a wrong first pick need not block the right second one
    right = next(r for r in score_candidates(wrong.state, data, springs,
                                             neutral={1: wrong.candidate.neutral}, **FAST)
                 if r.qualified)
    assert right.candidate.name == "support_spring:8:uz" and right.log_evidence_gain > 3.0
    found.append(Step(2, right, [right]))
    opts = dmod.DiscoverOptions(min_gain=3.0, alpha=0.01, max_iter=10)
    state, dropped = dmod._prune(right.state, model, model.n_params, found, data, opts, 2)
    assert [d.step.candidate.name for d in dropped] == [wrong.candidate.name]
    assert dropped[0].cost < 3.0
    assert state.model.names == ["E", "support_spring:8:uz"]
    assert state.test.passed
    # and the whole workflow keeps only the right spring
    res = discover(model, test, **FAST)
    assert [s.candidate.name for s in res.found] == ["support_spring:8:uz"]


def test_a_stiffening_is_not_reported_as_a_loss(tmp_path, rng):
    """A missing stiffness shows as a "loss" estimate above nominal: disqualified."""
    model = _updating(tmp_path)
    truth = write_grillage(tmp_path / "truth.bdf", loss=(6, 1.8))  # member 6 stiffer
    test = _test_modes(model, truth, rng)
    data = ModalData(test)
    st = modal_state(model, data)
    losses = generate_candidates(model, Locations(elements=(6,)), ["stiffness_loss"])
    (r,) = [s for s in score_candidates(st, data, losses, n_refine=1, per_kind=1)
            if s.candidate.element == 6]
    assert r.log_evidence_gain is not None
    assert r.estimate > 1.0 and r.disqualified and not r.qualified
    assert "above the range" in r.note
    res = discover(model, test, kinds=["stiffness_loss"], **FAST)
    assert all(s.score.estimate <= 1.0 for s in res.found)


def test_honest_stop_when_no_candidate_explains_the_data(tmp_path, rng):
    model = _updating(tmp_path)
    truth = write_grillage(tmp_path / "truth.bdf", mass=(13, 0.02))
    test = _test_modes(model, truth, rng)
    res = discover(model, test, kinds=["support_spring"], **FAST)
    assert not res.states[-1].test.passed and res.unexplained
    v = res.as_dict()["verdict"]
    assert v["agrees"] is False and v["explained"] is False
    assert "no candidate of the library explains" in v["message"]
    assert v["nodes_eq7"]
    text = format_report(res)
    assert "## Not explained" in text and "no candidate of the library explains" in text
    assert "nan" not in text.split("## Gap")[1].split("\n")[3]  # the prior-mean row
    assert math.isfinite(res.gaps[0].max_freq_err_pct)
