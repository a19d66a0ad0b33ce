"""`bayesupdate update` judges the paper's estimator beside the default (issue 16)."""

from __future__ import annotations

import json

import numpy as np

from bayesupdate.cli import main
from tests.truss_case import export_truss_case


def _case(tmp_path, capsys):
    case = tmp_path / "case"
    export_truss_case(case, sigma_omega="0.3376", expected_mac="0.999", seed="3")
    capsys.readouterr()
    return case


def test_default_update_reports_both_estimators_and_the_fit(tmp_path, capsys):
    case = _case(tmp_path, capsys)
    out = tmp_path / "out"
    assert main(["update", str(case), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    doc = json.loads((out / "result.json").read_text())
    assert doc["method"] == "constrained"
    comp = doc["paper_comparison"]
    assert comp["default"] == "constrained" and comp["paper"] == "gauss-newton"
    rows = {r["name"]: r for r in comp["parameters"]}
    assert set(rows) == {"E1", "E2"}
    for r in rows.values():  # distance in default sigma, recomputed from the two entries
        d = (r["gauss-newton"]["estimate"] - r["constrained"]["estimate"]) / \
            r["constrained"]["std"]
        np.testing.assert_allclose(r["distance_sigma"], d, rtol=1e-12)
        # flagged on the difference's own sigma: sqrt(sd_p^2 - sd_d^2), at least sd_d
        sd, sp = r["constrained"]["std"], r["gauss-newton"]["std"]
        z = d * sd / np.sqrt(max(sp**2 - sd**2, sd**2))
        np.testing.assert_allclose(r["difference_sigma"], z, rtol=1e-12)
        assert r["disagree"] == (abs(z) > 2.0)
        assert r["truth"] in (0.6, 1.4)
    # every disagreement and every missed truth is one stderr line
    for name in comp["disagree"]:
        assert any("disagree" in line and name in line for line in err.splitlines())
    assert doc["goodness_of_fit"]["dof"] > 0 and 0 <= doc["goodness_of_fit"]["p_value"] <= 1
    report = (out / "report.md").read_text()
    assert "The paper's estimator beside the default" in report
    assert "Goodness of fit" in report


def test_no_compare_skips_the_second_run(tmp_path, capsys):
    case = _case(tmp_path, capsys)
    out = tmp_path / "out"
    assert main(["update", str(case), "--out", str(out), "--no-compare", "--no-report",
                 "--method", "gauss-newton"]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["method"] == "gauss-newton" and "paper_comparison" not in doc
