"""What update's terminal summary and report say about trust (issue 31, item 4).

The hand-written cantilever, its test data made 2x stiffer than the model can be:
a tip-mass multiplier alone cannot fit them, so the data drive it to its positivity
floor and the chi-square test rejects the fit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.estimate.bounds import at_bound
from bayesupdate.fem.parametric import Parameter
from tests.cli.test_own_model import PARAMS, simulate_bare

MASS = ('[[parameter]]\nname = "Mtip"\ncard = "CONM2"\nid = 30\nfield = "M"\n'
        "prior_cov = 3.0\n")


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    root = tmp_path_factory.mktemp("stiff")
    simulate_bare(root, ("EI1=2.0", "EI2=2.0"))
    (root / "mass.toml").write_text(f'model = "beam.bdf"\ntest = "sim/test_000.json"\n\n{MASS}')
    return root


def test_at_bound_is_a_positive_parameter_at_its_floor():
    params = [Parameter("a"), Parameter("b", initial=2.0), Parameter("c", positive=False)]
    flagged = at_bound(params, np.array([1e-9, 3e-6, -1e-12]))
    assert [b["name"] for b in flagged] == ["a"]  # b: 1.5e-6 of its initial; c: no floor
    assert flagged[0]["bound"] == 0.0 and flagged[0]["kind"] == "positivity floor"
    assert at_bound(params, np.array([0.5, 1.0, 0.0])) == []


def test_a_parameter_driven_to_its_floor_is_flagged_and_the_next_step_named(stiff, capsys):
    out = stiff / "u"
    main(["update", str(stiff / "mass.toml"), "--out", str(out), "--no-compare"])
    captured = capsys.readouterr()
    doc = json.loads((out / "result.json").read_text())
    assert [b["name"] for b in doc["at_bound"]] == ["Mtip"]
    assert doc["at_bound"][0]["estimate"] < 1e-6
    summary = captured.out[captured.out.index("95 % intervals"):]
    assert "Mtip" in summary and "AT BOUND" in summary and "positivity floor" in summary
    assert "chi-square of the modal data" in summary and "(rejected)" in summary
    assert f"bayesupdate discover {stiff / 'mass.toml'} --out DIR" in summary
    assert "warning: Mtip is at its positivity floor" in captured.err
    # the test data were simulated with EI1, EI2 as parameters: that truth is not this case's
    assert "its truth names EI1, EI2, not parameters of this case" in captured.err
    report = (out / "report.md").read_text()
    assert "Mtip is at its positivity floor" in report  # under the report's Warnings
    assert "next step: the model cannot fit its test data" in report


def test_a_fit_that_passes_names_no_next_step_and_no_bound(stiff, capsys):
    (stiff / "ok.toml").write_text(f'model = "beam.bdf"\ntest = "sim/test_000.json"\n\n{PARAMS}')
    assert main(["update", str(stiff / "ok.toml"), "--out", str(stiff / "ok"), "--no-compare",
                 "--no-report"]) == 0
    out = capsys.readouterr().out
    doc = json.loads((stiff / "ok" / "result.json").read_text())
    assert doc["at_bound"] == [] and doc["goodness_of_fit"]["p_value"] > 0.01
    assert "chi-square of the modal data" in out and "p = " in out
    assert "next step" not in out and "AT BOUND" not in out


def test_the_report_speaks_the_cases_units_and_never_the_ladders(stiff):
    body = 'model = "beam.bdf"\ntest = "sim/test_000.json"\n'
    (stiff / "units.toml").write_text(
        body + '\n[units]\nforce = "N"\nlength = "mm"\nmass = "t"\n\n' + PARAMS)
    assert main(["update", str(stiff / "units.toml"), "--out", str(stiff / "r1"),
                 "--no-compare", "--quiet"]) == 0
    md = (stiff / "r1" / "report.md").read_text()
    assert "mm⁴" in md and "in the case's units (force N, length mm, mass t)" in md
    assert "LADDER" not in md and "](figures/mode_shapes.png)" in md
    (stiff / "plain.toml").write_text(body + "\n" + PARAMS)
    assert main(["update", str(stiff / "plain.toml"), "--out", str(stiff / "r2"),
                 "--no-compare", "--quiet"]) == 0
    md = (stiff / "r2" / "report.md").read_text()
    assert "L⁴" in md and "mm" not in md and "LADDER" not in md
    assert "N, mm, t" not in md


def test_units_must_be_labels(stiff, capsys):
    (stiff / "bad.toml").write_text(f'model = "beam.bdf"\ntest = "sim/test_000.json"\n'
                                    f'\n[units]\nlength = 3\n\n{PARAMS}')
    assert main(["update", str(stiff / "bad.toml"), "--out", str(stiff / "b")]) == 2
    err = capsys.readouterr().err
    assert "[units] length = 3" in err and "\n" not in err.strip()
