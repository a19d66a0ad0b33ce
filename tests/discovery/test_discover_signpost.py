"""Discovery of a missing mass that the step-0 update has absorbed into a modulus.

A signpost written as NASTRAN bulk data: a clamped steel CBEAM mast (4 m), an
aluminium CBEAM arm at its top joined by a CBUSH, a 12 kg CONM2 sign at the
arm's tip.  Three parameters are updated (E of each material, the joint's
rotational rate K6).  The truth deck adds a 4 kg CONM2 at mid-mast (GRID 5)
that the updating deck lacks; the test modes are the truth deck's own six
lowest modes at 12 translational sensors, with A1/A2 noise (σ_ω = 0.05 rad/s,
E[MAC] = 0.999).

At step 0 the mast modulus falls to imitate the mass, so with the parameters
held at that estimate any added mass at GRID 5 makes the fit worse, and the
reduced-basis (secant) screen, which holds them, ranks it last among the
masses; the score test, which moves them with the candidate, ranks it first.
Found on a model the workflow was not developed on (session of 2026-12-23):
before the score test's best of each kind was also refined, two rotational
support springs (at GRIDs 5 and 6) were reported instead, and the fit test
passed with them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bayesupdate.discovery.discover import discover
from bayesupdate.io.nastran import read_bdf_model
from bayesupdate.measured import simulate

PARAMETERS = [
    {"name": "mast_E", "card": "MAT1", "id": 1, "field": "E", "prior_cov": 0.3},
    {"name": "arm_E", "card": "MAT1", "id": 2, "field": "E", "prior_cov": 0.3},
    {"name": "joint_rz", "card": "PBUSH", "id": 3, "field": "K6", "prior_cov": 1.0},
]
TRUTH = {"mast_E": 0.9, "arm_E": 1.2, "joint_rz": 0.5}
SENSORS = [(g, c) for g in (3, 5, 7, 9) for c in ("ux", "uy")] + [
    (g, c) for g in (22, 24) for c in ("uy", "uz")]
HIDDEN_MASS = 4.0  # kg at GRID 5


def write_signpost(path: Path, hidden_mass: float | None = None) -> Path:
    """The signpost deck (SI units); ``hidden_mass`` adds a CONM2 at GRID 5."""
    cards = ["SOL 103", "CEND", "SPC = 1", "BEGIN BULK"]
    cards += [f"GRID,{1 + i},,0.0,0.0,{0.5 * i}" for i in range(9)]
    cards += [f"CBEAM,{1 + i},1,{1 + i},{2 + i},1.,0.,0." for i in range(8)]
    cards += ["GRID,20,,0.0,0.0,4.0"] + [f"GRID,{21 + i},,{0.375 * (i + 1)},0.0,4.0"
                                         for i in range(4)]
    cards += ["CBEAM,20,2,20,21,0.,0.,1."] + [f"CBEAM,{21 + i},2,{21 + i},{22 + i},0.,0.,1."
                                             for i in range(3)]
    cards += ["CBUSH,30,3,9,20,,,,0", "PBUSH,3,K,1.e9,1.e9,1.e9,2.e5,2.e5,2.e5",
              "CONM2,40,24,,12.0", "SPC1,1,123456,1",
              "MAT1,1,2.1e11,,0.3,7850.", "MAT1,2,7.0e10,,0.33,2700.",
              "PBEAM,1,1,3.0e-3,4.0e-6,4.0e-6,,8.0e-6",
              "PBEAM,2,2,1.0e-3,5.0e-7,5.0e-7,,1.0e-6"]
    if hidden_mass is not None:
        cards.append(f"CONM2,41,5,,{hidden_mass:.6E}")
    path.write_text("\n".join([*cards, "ENDDATA"]) + "\n")
    return path


def test_a_missing_mass_absorbed_at_step_0_is_found(tmp_path):
    model = read_bdf_model(write_signpost(tmp_path / "signpost.bdf"),
                           parameters=PARAMETERS).assemble()
    truth = read_bdf_model(write_signpost(tmp_path / "truth.bdf", HIDDEN_MASS),
                           parameters=PARAMETERS).assemble()
    test = simulate(truth, truth.dofs.indices(SENSORS), 6, truth=TRUTH, sigma_omega=0.05,
                    expected_mac=0.999, rng=5)[0]
    res = discover(model, test)
    assert [s.candidate.name for s in res.found] == ["added_mass:5"]
    found = res.found[0].as_dict()
    lo, hi = found["interval_95"]  # kg
    assert lo <= HIDDEN_MASS <= hi, found
    # the largest frequency error closes at least 5x (3 % -> 0.05 % in this draw)
    assert res.gaps[0].max_freq_err_pct > 5.0 * res.gaps[-1].max_freq_err_pct
    np.testing.assert_array_less(0.01, res.states[-1].test.pvalue)
