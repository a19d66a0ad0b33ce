"""The posterior predictive check per test mode (bayesupdate.estimate.results.mode_fit)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesupdate.estimate.judge import fit_test_lines
from bayesupdate.estimate.stages import Stage
from bayesupdate.estimate.update import update

from .test_prior_conflict import K, _linear


def test_each_mode_gets_its_own_chi2_and_the_misfit_one_is_named():
    # 'a' held at half its data value: mode 1's eigenvalue is off by many sigma, mode 2 fits;
    # in this linear case mode i's chi2 is exactly ((lambda_i - lambda_E,i) / s_i)^2 plus a
    # shape term that is 0 (unit shapes, fixed)
    model, test, lam_e, s2 = _linear([1.07, 0.96])
    res = update(model, test, fixed={"a": 0.5})
    rows = res.as_dict()["fit_by_mode"]
    assert [r["mode"] for r in rows] == list(test.labels)
    chi2_1 = (0.5 * K[0] - lam_e[0]) ** 2 / s2[0]
    assert rows[0]["chi2"] == pytest.approx(chi2_1, rel=1e-8)
    assert rows[0]["p_value"] == pytest.approx(stats.chi2.sf(chi2_1, 2), rel=1e-6, abs=1e-300)
    assert rows[0]["worst"] and not rows[1]["worst"]
    # mode 2: b's MAP under its prior N(1, 0.1^2) (the closed form of the linear case)
    b = (1 / 0.01 + K[1] * lam_e[1] / s2[1]) / (1 / 0.01 + K[1] ** 2 / s2[1])
    assert rows[1]["chi2"] == pytest.approx((b * K[1] - lam_e[1]) ** 2 / s2[1], rel=1e-6)
    line = fit_test_lines([(Stage("all", ("b",), (1, 2)), res)])[0]
    assert line.startswith("warning:") and "worst modes: 1 (chi2" in line
    assert "frequency)" in line
    assert np.isclose(sum(r["chi2"] for r in rows), res.goodness_of_fit.chi2)
