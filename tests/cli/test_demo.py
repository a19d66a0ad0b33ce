"""The LADDER demo: shipped data reproducible, sensor units, ``run_demo`` outputs."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from bayesupdate.cli.demo import (
    LADDER_TRUTH,
    add_subcommands,
    cmd_demo,
    data_dir,
    ladder_case_path,
    make_ladder_demo_data,
    run_demo,
    sensor_units,
)
from bayesupdate.io.casefile import read_case_file
from bayesupdate.io.nastran import LADDER_BDF_PARAMETERS, read_bdf_model
from bayesupdate.modal.eigen import solve_modes


def test_regenerated_data_equal_the_shipped_files(tmp_path):
    """The shipped files are what ``make_ladder_demo_data(seed=0)`` writes.

    The case and the BDF must match byte for byte.  The UFF holds eigen-solution
    output at the 6 significant digits of E13.5; modes 2 and 3 are 0.05 % apart,
    so the small (rotational) components of their shapes move in the sixth digit
    with another BLAS thread count.  The UFF must give the same frequencies to
    1e-6 and the same shapes to MAC > 1 − 1e-9.
    """
    from bayesupdate.io.uff import read_uff_modes

    paths = make_ladder_demo_data(tmp_path, seed=0)
    for key in ("case", "model"):
        shipped = data_dir() / paths[key].name
        assert paths[key].read_bytes() == shipped.read_bytes(), paths[key].name
    dofmap = read_bdf_model(paths["model"], parameters=LADDER_BDF_PARAMETERS).assemble().dofs
    new = read_uff_modes(paths["test"], dofmap)
    old = read_uff_modes(data_dir() / paths["test"].name, dofmap)
    np.testing.assert_array_equal(new.dofs, old.dofs)
    np.testing.assert_allclose(new.frequencies_hz, old.frequencies_hz, rtol=1e-6)
    a, b = new.shapes, old.shapes
    mac_diag = (np.sum(a * b, axis=0) ** 2) / (np.sum(a * a, axis=0) * np.sum(b * b, axis=0))
    assert np.all(mac_diag > 1.0 - 1e-9)
    other = make_ladder_demo_data(tmp_path / "seed1", seed=1)["test"]
    assert other.read_bytes() != paths["test"].read_bytes()


def test_shipped_case_reads_as_the_paper_set_up():
    spec = read_case_file(ladder_case_path())
    assert spec.model.names == ["K_uy", "K_thx", "K_thy", "K_thz", "I1", "I2", "J"]
    assert [100 * q.prior_cov for q in spec.model.parameters] == [100] * 4 + [3] * 3
    assert spec.test.n_modes == 14 and spec.test.n_meas == 96
    assert spec.test.sigma_omega == pytest.approx(np.sqrt(0.1140), rel=1e-5)
    assert spec.test.expected_mac == 0.999
    assert spec.truth == LADDER_TRUTH
    used = sorted({m for st in spec.stages for m in st.modes})
    assert used == list(range(1, 13))  # 13 and 14 withheld
    assert [st.modes[-1] for st in spec.stages] == [8, 9, 12]
    assert [st.reduction for st in spec.stages] == ["guyan", "guyan", "none"]


def test_sensor_units_keep_frequencies_and_scale_rotations():
    spec = read_case_file(ladder_case_path())
    scaled = sensor_units(spec, 50.0)
    p = spec.model.initial
    f0 = solve_modes(spec.model.stiffness(p), spec.model.mass(p), 6).frequencies_hz
    f1 = solve_modes(scaled.model.stiffness(p), scaled.model.mass(p), 6).frequencies_hz
    np.testing.assert_allclose(f1, f0, rtol=1e-9)
    rot = np.array([spec.model.dofs.pair(int(k))[1].startswith("r") for k in spec.test.dofs])
    ratio = scaled.test.shapes / spec.test.shapes
    np.testing.assert_allclose(ratio[rot], 50.0)
    np.testing.assert_allclose(ratio[~rot], 1.0)
    dK = scaled.model.stiffness_derivatives(p)[1] - spec.model.stiffness_derivatives(p)[1]
    assert abs(dK).max() > 0  # rotational terms changed units


def test_subcommand_is_added():
    parser = argparse.ArgumentParser()
    add_subcommands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["demo", "--out", "somewhere", "--quiet"])
    assert args.func is cmd_demo and args.out == "somewhere" and args.quiet
    assert parser.parse_args(["demo"]).out == "bayesupdate-demo"


def test_run_demo_writes_the_report(tmp_path, capsys):
    # its run time is printed by the command itself (a timed assertion would only
    # measure the machine's load; see README for the measured figure)
    path = run_demo(tmp_path / "demo", quiet=True)
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed == [str(path)]
    assert path == tmp_path / "demo" / "report.html" and path.is_file()
    page = path.read_text()
    for title in ("Table 4 Initial model test comparison", "Table 5 Parameter update results",
                  "Table 6 Final model test comparison"):
        assert title in page
    assert "http://" not in page and 'src="figures/' not in page
    assert (tmp_path / "demo" / "report.md").is_file()

    doc = json.loads((tmp_path / "demo" / "result.json").read_text())
    assert doc["converged"] and len(doc["stages"]) == 3
    final = {r["test_mode"]: r for r in doc["correlation"]}
    assert max(abs(final[m]["diff_pct"]) for m in range(1, 13)) < 2.0

    # the updated BDF read at p = 1 is the case's model at the estimate
    estimate = doc["estimate"]
    updated = read_bdf_model(tmp_path / "demo" / "ladder_updated.bdf").assemble()
    original = read_bdf_model(data_dir() / "ladder.bdf",
                              parameters=LADDER_BDF_PARAMETERS).assemble()
    p = original.check_p([estimate.get(n, 1.0) for n in original.names])
    K0, K1 = original.stiffness(p), updated.stiffness()
    assert abs(K1 - K0).max() <= 1e-6 * abs(K0).max()
