"""The command line: modes, export-case and update on the built-in examples."""

from __future__ import annotations

import json

import pytest

from bayesupdate.cli import main
from tests.truss_case import export_truss_case


def test_modes_planar_truss_json(capsys):
    assert main(["modes", "planar-truss", "--json", "--n", "5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_dof"] == 44
    assert doc["rigid_body_modes"] == 3
    assert len(doc["frequencies_hz"]) == 5


def test_modes_ladder_frame_json(capsys):
    assert main(["modes", "ladder-frame", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rigid_body_modes"] == 6
    assert 70.0 <= doc["frequencies_hz"][0] <= 90.0


def test_export_case_then_update_recovers_truth(tmp_path, capsys):
    case, out = tmp_path / "case", tmp_path / "out"
    export_truss_case(case)
    assert main(["update", str(case), "--out", str(out), "--no-report"]) == 0
    text = capsys.readouterr().out
    assert "Table 4" in text and "Table 5" in text and "Table 6" in text
    doc = json.loads((out / "result.json").read_text())
    est = {p["name"]: p["estimate"] for p in doc["parameters"]}
    assert est["E1"] == pytest.approx(0.6, rel=1e-6)
    assert est["E2"] == pytest.approx(1.4, rel=1e-6)
    assert doc["converged"] and doc["method"] == "constrained"  # the default (issue 16)
    assert {"test_mode", "test_hz", "model_mode", "model_hz", "diff_pct", "mac"} <= set(
        doc["correlation"][0])
    assert max(abs(r["diff_pct"]) for r in doc["correlation"]) < 1e-4


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["update", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "missing" in err
    assert not (tmp_path / "o").exists()
    assert main(["export-case", "planar-truss", str(tmp_path / "c"), "--truth", "E9=1"]) == 2
    assert "E9" in capsys.readouterr().err


def test_repeated_truth_options_add_up_instead_of_replacing_each_other():
    """``--truth A=1 --truth B=2`` gives both (argparse's default would keep the last)."""
    from bayesupdate.cli.app import build_parser

    truth = ["--truth", "E_a=0.9", "--truth", "E_b=1.1", "E_c=1.2"]
    for command in (["export-case", "planar-truss", "out", *truth],
                    ["simulate", "case.toml", *truth, "--replicates", "1", "--out", "o"]):
        assert build_parser().parse_args(command).truth == ["E_a=0.9", "E_b=1.1", "E_c=1.2"]
