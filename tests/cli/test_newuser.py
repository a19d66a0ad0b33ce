"""A new user's first hour (issue 13): one-line errors, output rule, help, case files."""

from __future__ import annotations

import argparse
import json
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from bayesupdate import __version__
from bayesupdate.cli import build_parser, main
from tests.cantilever import bdf_text, write_case
from tests.truss_case import export_truss_case

ROOT = Path(__file__).resolve().parents[2]
OWN_COMMANDS = ("modes", "export-case", "update", "simulate", "montecarlo", "demo")


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert ": error: " in err
    return err


@pytest.mark.parametrize("option, value, word", [
    ("--expected-mac", "1.5", "(0, 1]"), ("--expected-mac", "0", "(0, 1]"),
    ("--sigma-omega", "-1", "non-negative"), ("--sigma-omega", "nan", "non-negative"),
    ("--modes", "0", "at least 1")])
def test_export_case_bad_noise_is_one_line(tmp_path, capsys, option, value, word):
    out = tmp_path / "case"
    assert main(["export-case", "planar-truss", str(out), option, value]) == 2
    assert word in _one_line_error(capsys)
    assert not out.exists()


@pytest.fixture(scope="module")
def truss_case(tmp_path_factory):
    case = tmp_path_factory.mktemp("nu") / "case"
    return export_truss_case(case)


@pytest.mark.parametrize("beta", ["0", "-0.5", "1.5", "nan"])
def test_update_beta_outside_0_1_is_one_line(truss_case, tmp_path, capsys, beta):
    assert main(["update", str(truss_case), "--out", str(tmp_path / "o"), "--method",
                 "consistent", "--beta", beta]) == 2
    assert "(0, 1]" in _one_line_error(capsys)
    assert not (tmp_path / "o").exists()


def test_update_out_naming_a_file_is_one_line(truss_case, tmp_path, capsys):
    target = tmp_path / "result.txt"
    target.write_text("keep me")
    assert main(["update", str(truss_case), "--out", str(target), "--method",
                 "gauss-newton"]) == 2
    assert "is a file" in _one_line_error(capsys)
    assert target.read_text() == "keep me"


def test_one_rule_for_output_directories(truss_case, tmp_path, capsys):
    """Refuse a non-empty --out unless --force; with --force replace and say so."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for argv in (["update", str(truss_case), "--out", str(out), "--method", "gauss-newton",
                  "--no-report"],
                 ["simulate", str(truss_case), "--replicates", "1", "--sigma-omega", "0.3",
                  "--out", str(out)],
                 ["montecarlo", str(truss_case), "--replicates", "2", "--sigma-omega", "0.3",
                  "--out", str(out)],
                 ["demo", "--out", str(out)]):
        assert main(argv) == 2, argv
        assert "--force" in _one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert main(["update", str(truss_case), "--out", str(out), "--method", "gauss-newton",
                 "--no-report", "--quiet"]) == 2
    capsys.readouterr()
    assert main(["update", str(truss_case), "--out", str(out), "--method", "gauss-newton",
                 "--no-report", "--quiet", "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "result.json").exists()
    assert main(["update", str(truss_case), "--out", str(out), "--method", "gauss-newton",
                 "--no-report", "--quiet", "--force"]) == 0
    assert "replaced 1 existing file(s)" in capsys.readouterr().err
    assert oct((out / "result.json").stat().st_mode & 0o777) == "0o644"


def test_converged_is_said_once(truss_case, tmp_path, capsys):
    assert main(["update", str(truss_case), "--out", str(tmp_path / "o"), "--method",
                 "gauss-newton", "--no-report"]) == 0
    captured = capsys.readouterr()
    last = captured.out.strip().splitlines()[-1]
    assert last.startswith("converged: ") and "converged: converged" not in last
    # progress on stderr, silenced by --quiet
    assert "DOFs" in captured.err and "iteration 1: J = " in captured.err
    assert main(["update", str(truss_case), "--out", str(tmp_path / "q"), "--method",
                 "gauss-newton", "--no-report", "--quiet"]) == 0
    quiet = capsys.readouterr()
    # the case's test.json gives no noise model: only the one line of the noise rule stays
    assert quiet.out == "" and quiet.err.count("\n") == 1
    assert "test data give no noise model" in quiet.err


def test_warnings_reach_the_user_as_one_line(tmp_path, capsys, monkeypatch):
    """A warning raised deep in a command: one clean line, no source line.

    (The PBAR K1/K2 warning this test first used is gone: shear flexibility is
    now modelled, issue 12; any library warning takes the same path.)
    """
    import bayesupdate.modal.eigen as eigen

    solve = eigen.solve_modes

    def noisy(*args, **kwargs):
        warnings.warn("a multi-line\n   library warning", RuntimeWarning, stacklevel=2)
        return solve(*args, **kwargs)

    monkeypatch.setattr(eigen, "solve_modes", noisy)
    bdf = tmp_path / "c.bdf"
    bdf.write_text(bdf_text())
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert main(["modes", str(bdf), "--n", "2"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0] == "bayesupdate modes: warning: a multi-line library warning"
    assert "warnings.warn" not in err[0] and ".py:" not in err[0]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"bayesupdate {__version__}"


def _subparsers(parser):
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


def test_every_option_and_positional_has_help():
    sub = _subparsers(build_parser())
    missing = [f"{name} {a.dest}" for name in OWN_COMMANDS for a in sub[name]._actions
               if not isinstance(a, argparse._HelpAction) and not (a.help or "").strip()]
    assert not missing


def test_modes_and_simulate_help_say_what_they_accept():
    sub = _subparsers(build_parser())
    modes = sub["modes"].format_help()
    for name in ("planar-truss", "ladder-frame", "shear-building"):
        assert name in modes
    assert ".toml" in sub["simulate"].format_help()


def test_gitignore_covers_the_demo_output():
    out = subprocess.run(["git", "check-ignore", "-q", "bayesupdate-demo/report.html"],
                         cwd=ROOT, check=False)
    if out.returncode == 128:
        pytest.skip("not a git checkout")
    assert out.returncode == 0


def test_ladder_case_file_carries_the_sensor_units():
    """`update ladder.toml` is the demo: the case file itself says rotation_length = 50."""
    from bayesupdate.cli.demo import ROTATION_LENGTH, ladder_case_path, run_ladder, sensor_units
    from bayesupdate.io.casefile import read_case_file

    spec = read_case_file(ladder_case_path())
    assert spec.rotation_length == ROTATION_LENGTH
    text = ladder_case_path().read_text().replace("rotation_length = 50.0\n", "")
    plain = ladder_case_path().with_name("_plain_test.toml")
    try:
        plain.write_text(text)
        ref = sensor_units(read_case_file(plain), ROTATION_LENGTH)
    finally:
        plain.unlink()
    np.testing.assert_array_equal(spec.test.shapes, ref.test.shapes)
    for key, mat in ref.model.stiffness_terms.items():
        assert abs(spec.model.stiffness_terms[key] - mat).max() == 0.0
    for key, mat in ref.model.mass_terms.items():
        assert abs(spec.model.mass_terms[key] - mat).max() == 0.0
    assert run_ladder.__defaults__[0] is None      # the demo applies no units of its own


def test_rotation_length_must_be_positive_in_a_case_file(tmp_path):
    from bayesupdate.io.casefile import CaseFileError, read_case_file

    case = write_case(tmp_path, extra="")
    text = case.read_text().replace('test = "test.json"', 'test = "test.json"\n'
                                    "rotation_length = -5")
    case.write_text(text)
    with pytest.raises(CaseFileError, match="rotation_length"):
        read_case_file(case)


def test_cantilever_case_in_sensor_units_keeps_frequencies(tmp_path):
    from bayesupdate.io.casefile import read_case_file
    from bayesupdate.modal.eigen import solve_modes

    case = write_case(tmp_path)
    base = read_case_file(case)
    case.write_text(case.read_text().replace('test = "test.json"',
                                             'test = "test.json"\nrotation_length = 25.0'))
    scaled = read_case_file(case)
    f0 = solve_modes(base.model.stiffness(), base.model.mass(), 4).frequencies_hz
    f1 = solve_modes(scaled.model.stiffness(), scaled.model.mass(), 4).frequencies_hz
    np.testing.assert_allclose(f1, f0, rtol=1e-10)
    doc = json.loads((tmp_path / "test.json").read_text())
    assert scaled.test.meta["rotation_length"] == 25.0 and doc["dofs"]


def test_a_test_of_another_model_is_refused_at_once(truss_case, tmp_path, capsys):
    """A truss test on the ladder frame: DOF indices in range, but nothing correlates."""
    import time

    # without its truth: a truth naming the truss's E1, E2 is refused before (issue 30;
    # tests/io/test_case_messages.py), and this test is about the correlation check
    doc = json.loads((truss_case / "test.json").read_text())
    doc.pop("truth", None)
    (tmp_path / "truss_test.json").write_text(json.dumps(doc))
    case = tmp_path / "wrong.toml"
    case.write_text(f'example = "ladder-frame"\ntest = "{tmp_path / "truss_test.json"}"\n')
    t0 = time.perf_counter()
    assert main(["update", str(case), "--out", str(tmp_path / "o"), "--method",
                 "gauss-newton"]) == 2
    assert time.perf_counter() - t0 < 30.0
    err = _one_line_error(capsys)
    assert "does not correlate" in err and "best MAC" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------- MAT1 and mass messages (issue 13, defect 6)
@pytest.mark.parametrize("mat1, words", [
    ("MAT1,1,-70000.,,0.33,2.7-9", ["MAT1 1", "E = -70000", "CBAR 1 (and 9 more)"]),
    ("MAT1,1,70000.,,-1.5,2.7-9", ["MAT1 1", "G = -70000", "NU = -1.5"]),
    ("MAT1,1,70000.,,0.33,-2.7-9", ["MAT1 1", "RHO = -2.7e-09"])])
def test_bad_mat1_is_one_line_naming_the_card(tmp_path, capsys, mat1, words):
    deck = tmp_path / "bad.bdf"
    deck.write_text(bdf_text().replace("MAT1,1,70000.,,0.33,2.7-9", mat1))
    assert main(["modes", str(deck)]) == 2
    err = _one_line_error(capsys)
    assert "G and NU blank" not in err and str(deck) in err
    for word in words:
        assert word in err, err


def test_no_mass_anywhere_names_the_file_and_the_cards(tmp_path, capsys):
    # RHO = 0 on every element and no CONM2: M = 0, no finite mode
    text = bdf_text().replace("MAT1,1,70000.,,0.33,2.7-9", "MAT1,1,70000.,,0.33,0.")
    text = text.replace("CONM2,100,11,,5.-4,0.,0.,0.\n,.05,0.,.05,0.,0.,.05\n", "")
    assert "CONM2" not in text
    deck = tmp_path / "nomass.bdf"
    deck.write_text(text)
    assert main(["modes", str(deck)]) == 2
    err = _one_line_error(capsys)
    for word in (str(deck), "no GRID has mass", "MAT1", "RHO"):
        assert word in err, err


def test_sample_and_discover_follow_the_output_rule(truss_case, tmp_path, capsys):
    """A non-empty --out is refused before any work unless --force (sample, discover)."""
    case = write_case(tmp_path / "cantilever")              # with a noise model
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for argv in (["sample", str(case), "--out", str(out), "--steps", "4"],
                 ["discover", "planar-truss", "--test", str(truss_case / "test.json"),
                  "--out", str(out)]):
        assert main(argv) == 2, argv
        assert "--force" in _one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    # --resume and --force contradict each other
    assert main(["sample", str(case), "--out", str(out), "--resume", "--force"]) == 2
    assert "give one of them" in _one_line_error(capsys)


# ------------------------- the hand-written cantilever with default options (issue 13)
def _within_3_sigma(rows, mean="estimate", std="std"):
    from tests.cantilever import TRUTH

    for row in rows:
        assert abs(row[mean] - TRUTH[row["name"]]) < 3.0 * row[std], row


def test_cantilever_case_through_update_and_discover_with_defaults(tmp_path, capsys):
    """Default `update` and `discover CASE.toml`: the simulated truth within 3σ (Eq. 36)."""
    case = write_case(tmp_path / "c")
    assert main(["update", str(case), "--out", str(tmp_path / "u"), "--quiet"]) == 0
    doc = json.loads((tmp_path / "u" / "result.json").read_text())
    assert doc["converged"]
    _within_3_sigma(doc["parameters"])
    # discover takes the case file: its parameters are updated at step 0 and nothing
    # is missing from the model that simulated the test
    assert main(["discover", str(case), "--out", str(tmp_path / "d"), "--quiet"]) == 0
    disc = json.loads((tmp_path / "d" / "discovery.json").read_text())
    _within_3_sigma(disc["parameters"])
    assert disc["verdict"]["agrees"] and not disc["found"]
    # the report names the case file and, beside it, the deck and the test it reads
    assert disc["model"].startswith(str(case)) and disc["model"].endswith(".bdf)")
    assert disc["test"] != disc["model"] and disc["test"].startswith(str(case))


def test_discover_without_test_needs_a_case_file(capsys, tmp_path):
    assert main(["discover", "planar-truss", "--out", str(tmp_path / "d")]) == 2
    assert "--test" in _one_line_error(capsys)


@pytest.mark.slow
def test_cantilever_case_through_sample_with_defaults(tmp_path, capsys):
    """Default `sample` (until converged; 25 CPU-s): posterior means within 3 sd of the truth."""
    case = write_case(tmp_path / "c")
    assert main(["sample", str(case), "--out", str(tmp_path / "s"), "--quiet"]) == 0
    comp = json.loads((tmp_path / "s" / "comparison.json").read_text())
    assert comp["converged"]
    _within_3_sigma(comp["parameters"], mean="mcmc_mean", std="mcmc_std")


def test_an_spc_set_case_control_does_not_select_is_said(tmp_path, capsys):
    # A hand-written deck whose SPC = 1 sits above CEND (executive control, where NASTRAN
    # does not read it): the clamp is not applied, and the modes are those of a free beam.
    # The user is told so in one note line, not left to wonder about 3 rigid-body modes.
    text = bdf_text().replace("CEND\nMETHOD = 1\nSPC = 1", "SPC = 1\nCEND\nMETHOD = 1")
    deck = tmp_path / "c.bdf"
    deck.write_text(text)
    assert main(["modes", str(deck), "--n", "3"]) == 0
    captured = capsys.readouterr()
    notes = [ln for ln in captured.err.splitlines() if ln.startswith("note: ")]
    assert len(notes) == 1 and "SPC sets [1] not selected by case control" in notes[0], notes
    assert "WARNING: no boundary condition" in notes[0] and "'SPC = 1'" in notes[0]
    assert "rigid-body modes" in captured.out
    deck.write_text(bdf_text())
    assert main(["modes", str(deck), "--n", "3"]) == 0
    assert "note: " not in capsys.readouterr().err
