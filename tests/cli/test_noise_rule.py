"""One rule for test data without a noise model, for every command (issue 31, item 3).

Test data read from files with neither ``sigma_omega`` nor ``expected_mac`` get the
Appendix's noise, stated in one stderr line; a TestModes built in Python keeps its
own (perfect data stay available through the API), and a case file's
``sigma_omega = 0`` asks for them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import bayesupdate as bu
from bayesupdate.cli import main
from bayesupdate.io.casefile import load_case_any
from bayesupdate.io.jsonio import read_test_json
from bayesupdate.measured.modes import TestModes
from bayesupdate.measured.noise_rule import (
    APPENDIX_EXPECTED_MAC,
    APPENDIX_SIGMA_OMEGA,
    default_noise,
)
from tests.cli.test_own_model import PARAMS, SENSORS, TRUTH, simulate_bare

NOTE = "test data give no noise model: using sigma_omega=0.3376 rad/s, expected_mac=0.999"


@pytest.fixture(scope="module")
def bare_data(tmp_path_factory):
    """The cantilever's test data at the truth, with the noise fields taken out."""
    root = tmp_path_factory.mktemp("noise")
    simulate_bare(root)
    doc = json.loads((root / "sim" / "test_000.json").read_text())
    assert doc.pop("sigma_omega") and doc.pop("expected_mac")
    (root / "test.json").write_text(json.dumps(doc))
    (root / "case.toml").write_text(f'model = "beam.bdf"\ntest = "test.json"\n\n{PARAMS}')
    return root


def test_the_rule_fills_only_data_without_any_noise_model():
    shapes = np.array([[1.0, 0.2], [0.5, -1.0]])
    perfect = TestModes([3.0, 7.0], shapes, [0, 1])
    filled, note = default_noise(perfect)
    assert (filled.sigma_omega, filled.expected_mac) == (APPENDIX_SIGMA_OMEGA,
                                                         APPENDIX_EXPECTED_MAC)
    assert APPENDIX_SIGMA_OMEGA == pytest.approx(np.sqrt(0.1140), rel=1e-15)
    assert note.startswith(NOTE) and "\n" not in note and "Appendix" in note
    assert filled.meta["noise_note"] == note and perfect.perfect  # the input untouched
    for given in (perfect.with_noise(0.2, None), perfect.with_noise(None, 0.99),
                  perfect.with_noise(0.2, 0.99)):
        same, none = default_noise(given)
        assert same is given and none is None


def test_the_case_reader_applies_it_and_the_file_reader_and_api_do_not(bare_data):
    model = load_case_any(bare_data / "case.toml").model
    assert read_test_json(bare_data / "test.json", model.dofs).perfect  # the reader: as is
    spec = load_case_any(bare_data / "case.toml")
    assert spec.test.sigma_omega == APPENDIX_SIGMA_OMEGA
    assert spec.test.expected_mac == APPENDIX_EXPECTED_MAC
    # the API keeps perfect data with relative weights when asked for them by hand
    by_hand = spec.test.with_noise(None, None)
    assert bu.update(spec.model, by_hand).goodness_of_fit is None
    # a case file's own sigma_omega = 0 is a choice: perfect data, no rule
    (bare_data / "perfect.toml").write_text(
        f'model = "beam.bdf"\ntest = "test.json"\nsigma_omega = 0\n\n{PARAMS}')
    explicit = load_case_any(bare_data / "perfect.toml").test
    assert explicit.perfect and "noise_note" not in explicit.meta


def test_update_and_discover_use_the_same_weights_said_in_one_line(bare_data, capsys):
    capsys.readouterr()
    assert main(["update", str(bare_data / "case.toml"), "--out", str(bare_data / "u"),
                 "--no-report", "--no-compare", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.count(NOTE) == 1 and len(err.strip().splitlines()) == 1, err
    doc = json.loads((bare_data / "u" / "result.json").read_text())
    assert doc["noise"]["source"].startswith("Appendix default")
    assert main(["discover", str(bare_data / "beam.bdf"), "--test",
                 str(bare_data / "test.json"), "--out", str(bare_data / "d"), "--kinds",
                 "added_mass", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.count(NOTE) == 1, err
    found = json.loads((bare_data / "d" / "discovery.json").read_text())["noise"]
    assert found == {"sigma_omega": doc["noise"]["sigma_omega"],
                     "expected_mac": doc["noise"]["expected_mac"]}
    # a useful answer: the estimates move to the truth, within their intervals
    for row in doc["parameters"]:
        lo, hi = row["interval_95"]
        assert lo <= TRUTH[row["name"]] <= hi, row
        assert abs(row["estimate"] - 1.0) > 0.5 * abs(TRUTH[row["name"]] - 1.0), row


def test_simulate_of_a_bare_case_follows_the_same_rule(bare_data, capsys):
    (bare_data / "bare_quiet.toml").write_text(
        f'model = "beam.bdf"\nsensors = {json.dumps(SENSORS)}\nn_modes = 4\n\n{PARAMS}')
    capsys.readouterr()
    assert main(["simulate", str(bare_data / "bare_quiet.toml"), "--replicates", "1",
                 "--out", str(bare_data / "s2"), "--quiet"]) == 0
    assert capsys.readouterr().err.count(NOTE) == 1
    written = json.loads((bare_data / "s2" / "test_000.json").read_text())
    assert written["sigma_omega"] == pytest.approx(APPENDIX_SIGMA_OMEGA)
    assert written["expected_mac"] == pytest.approx(APPENDIX_EXPECTED_MAC)
