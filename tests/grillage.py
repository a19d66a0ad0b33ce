"""A free–free CBAR grillage measured out of plane only (issue 13, item 1).

Nine GRIDs on a 250 mm square mesh in the x–y plane (N, mm, t, s), twelve
aluminium CBARs (E = 70 GPa, ρ = 2700 kg/m³, A = 200 mm², J = 4577 mm⁴;
PBAR 1 along x with I1 = 1666.7 mm⁴, PBAR 2 along y with I1 = 2200 mm⁴, so
no two of the first modes coincide), no SPC: six rigid-body modes.  Measured
in uz at every GRID.  The in-plane DOFs (ux, uy, rz) decouple from the
out-of-plane ones and touch no sensor, and three of the rigid-body motions
(the in-plane ones) are invisible to the sensors.  NASTRAN's lumped CBAR
mass leaves every rotation massless; ``conm2=True`` adds a CONM2 with
rotary inertia on every GRID, so that M is positive definite.
"""

from __future__ import annotations

import json
from pathlib import Path

N_SIDE, PITCH = 3, 250.0
#: True parameter ratios of the synthetic test (initial values are 1).
TRUTH = {"I_x": 1.1, "I_y": 0.9, "J_x": 1.05}
SIGMA_OMEGA = 0.05          # rad/s
EXPECTED_MAC = 0.999
N_MODES = 4

CASE_TOML = """\
description = "free-free 3 x 3 CBAR grillage measured in uz"
model = "grillage.bdf"
test = "test.json"

[[parameter]]
name = "I_x"
card = "PBAR"
id = 1
field = "I1"
prior_cov = 0.2

[[parameter]]
name = "I_y"
card = "PBAR"
id = 2
field = "I1"
prior_cov = 0.2

[[parameter]]
name = "J_x"
card = "PBAR"
id = 1
field = "J"
prior_cov = 0.2
"""


def grid_id(i: int, j: int) -> int:
    """GRID number of the node in column ``i`` (along x) and row ``j`` (along y)."""
    return 1 + i + N_SIDE * j


def bdf_text(conm2: bool = False) -> str:
    """The bulk data deck (free field, no SPC)."""
    lines = ["SOL 103", "CEND", "METHOD = 1", "BEGIN BULK", "EIGRL,1,,,12"]
    lines += [f"GRID,{grid_id(i, j)},,{PITCH * i:.1f},{PITCH * j:.1f},0."
              for j in range(N_SIDE) for i in range(N_SIDE)]
    eid = 1
    for j in range(N_SIDE):
        for i in range(N_SIDE - 1):
            lines.append(f"CBAR,{eid},1,{grid_id(i, j)},{grid_id(i + 1, j)},0.,0.,1.")
            eid += 1
    for i in range(N_SIDE):
        for j in range(N_SIDE - 1):
            lines.append(f"CBAR,{eid},2,{grid_id(i, j)},{grid_id(i, j + 1)},0.,0.,1.")
            eid += 1
    lines += ["PBAR,1,1,200.,1666.7,6666.7,4577.", "PBAR,2,1,200.,2200.,6666.7,4577.",
              "MAT1,1,70000.,,0.33,2.7-9"]
    if conm2:
        for g in range(1, N_SIDE * N_SIDE + 1):
            lines += [f"CONM2,{100 + g},{g},,1.-4,0.,0.,0.", ",.01,0.,.01,0.,0.,.01"]
    return "\n".join(lines + ["ENDDATA"]) + "\n"


def write_case(folder: Path, *, conm2: bool = False, seed: int = 1) -> Path:
    """BDF, case.toml and a simulated noisy test.json (at :data:`TRUTH`); returns the case."""
    from bayesupdate.io.casefile import read_case_file
    from bayesupdate.io.jsonio import write_test_json
    from bayesupdate.measured.synthetic import simulate

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "grillage.bdf").write_text(bdf_text(conm2))
    (folder / "test.json").write_text(json.dumps(
        {"dofs": [0], "frequencies_hz": [1.0], "shapes": [[1.0]]}))  # placeholder
    case = folder / "case.toml"
    case.write_text(CASE_TOML)
    model = read_case_file(case).model
    dofs = model.dofs.indices([(g, "uz") for g in range(1, N_SIDE * N_SIDE + 1)])
    test = simulate(model, dofs, N_MODES, truth=TRUTH, sigma_omega=SIGMA_OMEGA,
                    expected_mac=EXPECTED_MAC, rng=seed)[0]
    write_test_json(folder / "test.json", test)
    doc = json.loads((folder / "test.json").read_text())
    doc["truth"] = dict(TRUTH)
    (folder / "test.json").write_text(json.dumps(doc))
    return case
