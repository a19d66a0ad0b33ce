"""Discovery on a small hand-written portal frame whose lumped CBARs leave rotations massless.

The frame (two columns of three CBARs, a beam of four, a CONM2 on the beam,
planar in x–z, bases pinned with ry free) is written here as NASTRAN bulk
data; the truth deck adds a CELAS2 about ry at base grid 1 (a base that is
not a pin).  Its 29 DOFs carry 18 modes: the 11 massless rotations have
none.  The secant screen's reanalysis asked for 22 and failed, which
silently turned the screen off; the spring at the base then ranked 10th by
its score test and was never fitted, and two wrong effects were reported.
Test data: the truth deck's own modes at ux, uz of grids 2–10, Appendix noise.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.discovery.discover import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    discover,
)
from bayesupdate.discovery.evidence import ModalData, modal_state
from bayesupdate.discovery.findings import Pruned
from bayesupdate.discovery.reanalysis import Reanalysis
from bayesupdate.io.nastran import read_bdf_model
from bayesupdate.measured import draw_noisy_modes
from bayesupdate.measured.modes import TestModes
from bayesupdate.modal.eigen import solve_modes
from bayesupdate.report.plots_discover import plot_discovery

K_BASE = 1.0e10  # N mm / rad; a column's 4EI/L is 6.7e9
GRIDS = {1: (0, 0), 2: (0, 1000), 3: (0, 2000), 4: (0, 3000), 5: (1000, 3000),
         6: (2000, 3000), 7: (3000, 3000), 8: (4000, 3000), 9: (4000, 2000),
         10: (4000, 1000), 11: (4000, 0)}


def write_portal(path: Path, spring: float | None = None) -> Path:
    """The portal deck (mm, t, s), with a rotational base spring at grid 1 when given."""
    lines = ["SOL 103", "CEND", "SPC = 1", "BEGIN BULK"]
    lines += [f"GRID,{g},,{x:.1f},0.0,{z:.1f}" for g, (x, z) in GRIDS.items()]
    lines += ["MAT1,1,2.1E5,,0.3,7.85E-9", "PBAR,1,1,2400.0,8.0E6,2.0E6,3.0E6",
              "PBAR,2,1,3000.0,1.2E7,2.5E6,4.0E6"]
    columns = [(1, 2), (2, 3), (3, 4), (11, 10), (10, 9), (9, 8)]
    beam = [(4, 5), (5, 6), (6, 7), (7, 8)]
    lines += [f"CBAR,{101 + i},1,{a},{b},1.0,0.0,0.0" for i, (a, b) in enumerate(columns)]
    lines += [f"CBAR,{107 + i},2,{a},{b},0.0,0.0,1.0" for i, (a, b) in enumerate(beam)]
    lines += ["CONM2,201,6,,0.05", "SPC1,1,12346,1,11", "SPC1,1,246,2,3,4,5,6,7",
              "SPC1,1,246,8,9,10"]
    if spring is not None:
        lines.append(f"CELAS2,301,{spring:.6E},1,5")
    path.write_text("\n".join([*lines, "ENDDATA"]) + "\n")
    return path


@pytest.fixture(scope="module")
def portal(tmp_path_factory):
    root = tmp_path_factory.mktemp("portal")
    params = [("E", "MAT1", 1, "E", 0.1)]
    model = read_bdf_model(write_portal(root / "portal.bdf"), parameters=params).assemble()
    truth = read_bdf_model(write_portal(root / "truth.bdf", K_BASE)).assemble()
    sensors = [(g, c) for g in range(2, 11) for c in ("ux", "uz")]
    sol = solve_modes(truth.stiffness(), truth.mass(), 6)
    f, shapes = draw_noisy_modes(sol.frequencies_hz, sol.shapes[truth.dofs.indices(sensors)],
                                 sigma_omega=APPENDIX_SIGMA_OMEGA,
                                 expected_mac=APPENDIX_EXPECTED_MAC,
                                 rng=np.random.default_rng(3))[0][:2]
    test = TestModes(f, shapes, model.dofs.indices(sensors), APPENDIX_SIGMA_OMEGA,
                     APPENDIX_EXPECTED_MAC)
    return model, test


def test_the_reanalysis_of_a_model_with_massless_rotations(portal):
    model, test = portal
    assert model.n_dof == 29
    re = Reanalysis(modal_state(model, ModalData(test), model.initial))
    assert re.lam.size <= 18  # no more modes than DOFs with mass


@pytest.fixture(scope="module")
def result(portal):
    model, test = portal
    return discover(model, test, n_refine=3, max_iter=10)


def test_a_rotational_base_spring_is_found(result):
    res = result
    assert res.found, res.stop_reason
    first = res.found[0]
    assert first.candidate.name == "support_spring:1:ry" and len(res.found) == 1
    lo, hi = first.as_dict()["interval_95"]
    assert lo <= K_BASE <= hi
    assert res.states[-1].test.passed
    assert res.gaps[0].max_freq_err_pct >= 5.0 * res.gaps[-1].max_freq_err_pct


def test_the_gap_figure_labels_a_step_whose_effect_was_pruned(result, tmp_path):
    """found is shorter than the steps when a later effect made an earlier one redundant."""
    pruned = dataclasses.replace(result, found=[], pruned=[Pruned(result.found[0], 2, 0.5)])
    written = plot_discovery(pruned, tmp_path)
    assert (tmp_path / "frequency_errors.png") in written
