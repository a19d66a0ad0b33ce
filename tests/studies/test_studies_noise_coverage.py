"""Smoke test of studies/noise_coverage.py: a small run on the truss at the Appendix level.

Eight replicates, in this process.  Checked values: the run's set-up (truth,
noise), and that the mean estimate lies within 4 standard errors of the truth
(a statistical check with its error bar, N = 8).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests._scripts import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("studies/noise_coverage.py", "noise_coverage")


def test_small_run(study, tmp_path):
    doc = study.main(replicates=8, levels=(1.0,), models=("planar-truss",), out=tmp_path,
                     workers=1, explain=False, diagnostics=True)
    assert json.loads((tmp_path / "noise_coverage.json").read_text())["table"]
    run = doc["models"]["planar-truss"]["runs"]["1.0"]
    assert run["replicates"] == 8 and run["nonconverged"] == 0
    assert run["sigma_omega"] == pytest.approx(np.sqrt(0.1140))
    e1 = run["parameters"]["E1"]
    assert e1["truth"] == 0.6
    assert abs(e1["mean_estimate"] - 0.6) < 4 * e1["bias_se"]
    assert len(doc["table"]) == 2
    diag = run["diagnostics"]
    assert diag["rank_mean"] <= diag["n_meas"] + 1 < diag["n_dof"]
