"""A new user's first model, written by hand: a straight 10-CBAR cantilever with a tip CONM2.

Aluminium (E = 70 GPa, ρ = 2700 kg/m³) in N, mm, t, s: 1 m long along x, a
10 × 20 mm section (I1 = 20·10³/12 about the element z axis, I2 = 10·20³/12,
J = 4577 mm⁴ from the thin-rectangle formula), a 0.5 kg tip mass with
0.05 t·mm² rotary inertia (NASTRAN's lumped CBAR mass has none, so without
it the free–free beam's rigid torsion would carry neither mass nor strain
energy, a mechanism NASTRAN refuses too), clamped at
GRID 1 (SPC1 123456).  Measured in translations only (T1, T2, T3) at GRIDs 3, 5,
7, 9 and 11: the torsion DOFs (rx) of a straight beam are coupled to no sensor,
so the unmeasured DOFs contain a block that decouples from the measured ones
(issue 13, item 1).  ``free=True`` drops the SPC1 (a free–free beam with six
rigid-body modes, of which the torsional rotation is invisible to the sensors).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

SENSOR_GRIDS = (3, 5, 7, 9, 11)
#: True parameter ratios of the synthetic test (initial values are 1).
TRUTH = {"I1": 1.1, "I2": 0.9, "M_tip": 1.2}
SIGMA_OMEGA = 0.05          # rad/s
EXPECTED_MAC = 0.999
N_MODES = 4


def bdf_text(free: bool = False) -> str:
    """The bulk data deck, free-field format as a user types it."""
    lines = ["SOL 103", "CEND", "METHOD = 1"] + ([] if free else ["SPC = 1"]) + [
        "BEGIN BULK", "EIGRL,1,,,10"]
    lines += [f"GRID,{i + 1},,{100.0 * i:.1f},0.,0." for i in range(11)]
    lines += [f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0." for i in range(10)]
    lines += ["PBAR,1,1,200.,1666.7,6666.7,4577.", "MAT1,1,70000.,,0.33,2.7-9",
              "CONM2,100,11,,5.-4,0.,0.,0.", ",.05,0.,.05,0.,0.,.05"]
    if not free:
        lines.append("SPC1,1,123456,1")
    return "\n".join(lines + ["ENDDATA"]) + "\n"


CASE_TOML = """\
description = "10-CBAR cantilever with a CONM2 tip mass, translations at 5 grids"
model = "{model}"
test = "test.json"

[[parameter]]
name = "I1"
card = "PBAR"
id = 1
field = "I1"
prior_cov = 0.2

[[parameter]]
name = "I2"
card = "PBAR"
id = 1
field = "I2"
prior_cov = 0.2

[[parameter]]
name = "M_tip"
card = "CONM2"
id = 100
field = "M"
prior_cov = 0.3
"""


def components(translations: str = "ux,uy,uz") -> tuple[str, ...]:
    return tuple(translations.split(","))


def write_case(folder: Path, *, free: bool = False, comps: str = "ux,uy,uz",
               noisy: bool = True, seed: int = 1, extra: str = "") -> Path:
    """BDF, case.toml and a simulated test.json (at :data:`TRUTH`) in ``folder``.

    Returns the case file.
    """
    from bayesupdate.io.casefile import read_case_file
    from bayesupdate.io.jsonio import write_test_json
    from bayesupdate.measured.synthetic import simulate

    folder.mkdir(parents=True, exist_ok=True)
    name = "free.bdf" if free else "cantilever.bdf"
    (folder / name).write_text(bdf_text(free))
    case = folder / "case.toml"
    # a placeholder test so that the case (and its model) can be read
    (folder / "test.json").write_text(json.dumps(
        {"dofs": [0], "frequencies_hz": [1.0], "shapes": [[1.0]]}))
    case.write_text(CASE_TOML.format(model=name))
    model = read_case_file(case).model
    dofs = model.dofs.indices([(g, c) for g in SENSOR_GRIDS for c in components(comps)])
    test = simulate(model, dofs, N_MODES, truth=TRUTH,
                    sigma_omega=SIGMA_OMEGA if noisy else None,
                    expected_mac=EXPECTED_MAC if noisy else None, rng=seed)[0]
    write_test_json(folder / "test.json", test)
    doc = json.loads((folder / "test.json").read_text())
    doc["truth"] = dict(TRUTH)
    (folder / "test.json").write_text(json.dumps(doc))
    case.write_text(CASE_TOML.format(model=name) + extra)
    return case


def model_and_test(folder: Path, **kwargs):
    """(ParametricModel, TestModes) of :func:`write_case`."""
    from bayesupdate.io.casefile import read_case_file

    spec = read_case_file(write_case(folder, **kwargs))
    if not kwargs.get("noisy", True):
        # noise-free data: a test file without noise fields gets the Appendix's (the one
        # noise rule of every command); these tests want perfect data, relative weights
        return spec.model, spec.test.with_noise(None, None)
    return spec.model, spec.test


def rx_dofs(model) -> np.ndarray:
    """Indices of the torsion DOFs (the block no sensor sees)."""
    return np.array([i for i, (_, lab) in enumerate(model.dofs.free) if lab == "rx"])
