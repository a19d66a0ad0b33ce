"""An engineer's own deck, end to end on the command line (issue 31, items 1 and 2).

A hand-written NASTRAN cantilever (5 CBAR, a tip CONM2) and a case that names its
sensors by grid: ``simulate`` makes the test data from the bare case, ``update`` fits
it and gives the deck back with the updated fields.
"""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.io.nastran import read_bdf_model
from bayesupdate.modal import solve_modes

DECK = """$ A hand-written cantilever: 5 CBARs along x, steel, a tip mass (N, mm, t, s)
SOL 103
CEND
SPC = 1
BEGIN BULK
GRID,1,,0.,0.,0.
GRID,2,,200.,0.,0.
GRID,3,,400.,0.,0.
GRID,4,,600.,0.,0.
GRID,5,,800.,0.,0.
GRID,6,,1000.,0.,0.
CBAR,11,10,1,2,0.,0.,1.
CBAR,12,10,2,3,0.,0.,1.
CBAR,13,10,3,4,0.,0.,1.
CBAR,14,10,4,5,0.,0.,1.
CBAR,15,10,5,6,0.,0.,1.
PBAR,10,20,400.,2.0+4,1.2+4,3.0+4
MAT1,20,2.1+5,,0.3,7.85-9
CONM2,30,6,,0.002
SPC1,1,123456,1
ENDDATA
"""
PARAMS = "".join(f'[[parameter]]\nname = "{n}"\ncard = "PBAR"\nid = 10\nfield = "{f}"\n'
                 "prior_cov = 0.3\n\n" for n, f in (("EI1", "I1"), ("EI2", "I2")))
SENSORS = [[g, d] for d in ("uy", "uz") for g in range(2, 7)]
TRUTH = {"EI1": 0.8, "EI2": 1.15}


def simulate_bare(root, truth=("EI1=0.8", "EI2=1.15")):
    """The deck and its bare case (sensors, 4 modes, noise) in ``root``; ``sim/test_000.json``."""
    (root / "beam.bdf").write_text(DECK)
    (root / "bare.toml").write_text(
        f'model = "beam.bdf"\nsensors = {json.dumps(SENSORS)}\nn_modes = 4\n'
        f"sigma_omega = 0.5\nexpected_mac = 0.999\n\n{PARAMS}")
    assert main(["simulate", str(root / "bare.toml"), "--replicates", "1", "--truth",
                 *truth, "--seed", "1", "--out", str(root / "sim"), "--quiet"]) == 0


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    root = tmp_path_factory.mktemp("own")
    simulate_bare(root)
    (root / "case.toml").write_text(
        f'model = "beam.bdf"\ntest = "sim/test_000.json"\n\n{PARAMS}')
    return root


def test_simulate_writes_the_sensors_by_grid(own):
    doc = json.loads((own / "sim" / "test_000.json").read_text())
    assert doc["sensors"] == SENSORS and "dofs" not in doc
    assert doc["truth"] == TRUTH and len(doc["frequencies_hz"]) == 4


def test_update_refuses_a_case_without_test_data_in_one_line(own, capsys):
    assert main(["update", str(own / "bare.toml"), "--out", str(own / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "gives sensors but no test data" in err and "bayesupdate simulate" in err
    assert "\n" not in err and not (own / "x").exists()


def test_update_fits_and_gives_the_deck_back_updated(own):
    out = own / "u"
    assert main(["update", str(own / "case.toml"), "--out", str(out), "--no-report",
                 "--no-compare", "--quiet"]) == 0
    doc = json.loads((out / "result.json").read_text())
    est = {r["name"]: r["estimate"] for r in doc["parameters"]}
    for r in doc["parameters"]:
        assert abs(r["estimate"] - TRUTH[r["name"]]) < 3 * r["std"], r
    deck = out / "beam_updated.bdf"
    assert stat.S_IMODE(os.stat(deck).st_mode) == 0o666 & ~_umask()
    specs = [("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]
    # the updated deck at its own values (multipliers 1) is the model at the estimate
    updated = read_bdf_model(deck, parameters=specs).assemble()
    original = read_bdf_model(own / "beam.bdf", parameters=specs).assemble()
    p_hat = np.array([est["EI1"], est["EI2"]])
    f_new = solve_modes(updated.stiffness(), updated.mass(), 4).frequencies_hz
    f_est = solve_modes(original.stiffness(p_hat), original.mass(p_hat), 4).frequencies_hz
    np.testing.assert_allclose(f_new, f_est, rtol=1e-10)
    # result.json lists the updated model's frequencies: the updated deck's own modes
    np.testing.assert_allclose(f_new, doc["updated_frequencies_hz"][:4], rtol=1e-4)
    assert len(doc["updated_frequencies_hz"]) >= 4


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_discover_reads_the_sensors_by_grid(own):
    # the same test.json straight to discover (no case file): its sensors map through the
    # deck (it was refused before: "read it with its model"), and the gap is reported
    out = own / "d"
    assert main(["discover", str(own / "beam.bdf"), "--test", str(own / "sim" / "test_000.json"),
                 "--out", str(out), "--kinds", "added_mass", "--quiet"]) == 0
    doc = json.loads((out / "discovery.json").read_text())
    assert doc["nominal_gap"]["diff_pct"]


def test_simulate_at_sensors_named_on_the_command_line(own):
    # issue 31 item 1: from a case with the deck and its parameters only (no test data, no
    # sensors), simulate --sensors GRID:COMPONENTS --modes N makes the test data
    (own / "plain.toml").write_text(f'model = "beam.bdf"\n\n{PARAMS}')
    out = own / "cli_sim"
    assert main(["simulate", str(own / "plain.toml"), "--sensors", "2:23,4:23,6:23",
                 "--modes", "4", "--replicates", "1", "--truth", "EI1=0.8", "EI2=1.15",
                 "--sigma-omega", "0.5", "--expected-mac", "0.999", "--seed", "1",
                 "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "test_000.json").read_text())
    assert doc["sensors"] == [[2, "uy"], [2, "uz"], [4, "uy"], [4, "uz"], [6, "uy"],
                              [6, "uz"]]
    assert len(doc["frequencies_hz"]) == 4 and doc["truth"] == TRUTH


@pytest.mark.parametrize("argv,words", [
    (["--sensors", "2:27"], "GRID:COMPONENTS"),
    (["--sensors", "x:1"], "GRID:COMPONENTS"),
    (["--sensors", "2:3"], "--modes"),
    (["--modes", "3"], "--modes goes with --sensors"),
    (["--sensors", "99:3", "--modes", "2"], "99"),
])
def test_bad_sensors_are_one_line(own, capsys, argv, words):
    (own / "plain.toml").write_text(f'model = "beam.bdf"\n\n{PARAMS}')
    args = ["simulate", str(own / "plain.toml"), "--replicates", "1", "--out",
            str(own / "bad"), "--quiet", *argv]
    if "--sensors" not in argv:
        args[1] = str(own / "case.toml")
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err, err
    assert not (own / "bad").exists()


def test_a_square_section_is_fitted_pair_by_pair(tmp_path, capsys):
    # I1 = I2: the y- and z-bending modes come in exactly repeated pairs, whose shapes are
    # any basis of their plane (modalfit/clusters.py); the update says which it fitted so
    (tmp_path / "sq.bdf").write_text(DECK.replace("PBAR,10,20,400.,2.0+4,1.2+4,3.0+4",
                                                  "PBAR,10,20,400.,2.0+4,2.0+4,3.0+4"))
    (tmp_path / "sq.toml").write_text(
        'model = "sq.bdf"\n\n[[parameter]]\nname = "E"\ncard = "MAT1"\nid = 20\n'
        'field = "E"\nprior_cov = 0.3\n')
    assert main(["simulate", str(tmp_path / "sq.toml"), "--sensors",
                 "2:23,3:23,4:23,5:23,6:23", "--modes", "4", "--replicates", "1", "--truth",
                 "E=0.9", "--sigma-omega", "0.5", "--expected-mac", "0.999", "--seed", "2",
                 "--out", str(tmp_path / "sim"), "--quiet"]) == 0
    (tmp_path / "case.toml").write_text(
        (tmp_path / "sq.toml").read_text().replace(
            'model = "sq.bdf"', 'model = "sq.bdf"\ntest = "sim/test_000.json"'))
    assert main(["update", str(tmp_path / "case.toml"), "--out", str(tmp_path / "u"),
                 "--no-report", "--no-compare"]) == 0
    out = capsys.readouterr().out
    assert "close or repeated modes fitted as one subspace each: 1+2, 3+4" in out
    doc = json.loads((tmp_path / "u" / "result.json").read_text())
    assert doc["close_modes"] == [["1", "2"], ["3", "4"]]
    est = doc["parameters"][0]
    assert abs(est["estimate"] - 0.9) < 3 * est["std"]
