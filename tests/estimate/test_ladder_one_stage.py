"""The shipped LADDER data in one stage, all seven Table 3 parameters (issue 28, Must show).

From the nominal start with the paper's normal prior N(1, 1^2) on the four joint
springs, the constrained estimator converged at chi-square 98,834 on 1,146 degrees
of freedom (p = 0): a local optimum, reported as converged, and the prior's conflict
with K_thy = 104 (about 100 prior sigma out) went unnamed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.io.casefile import read_case_file
from bayesupdate.workflows.staged import run_stages

DATA = Path(__file__).resolve().parents[2] / "bayesupdate" / "data"
TRUTH = {"K_uy": 0.425, "K_thx": 0.258, "K_thy": 104.0, "K_thz": 1.46, "I1": 0.9415,
         "I2": 0.9178, "J": 1.0091}
SPRINGS = ("K_uy", "K_thx", "K_thy", "K_thz")


def _one_stage(tmp_path: Path, lognormal: bool):
    for name in ("ladder.bdf", "ladder_test.uff"):
        shutil.copy(DATA / name, tmp_path / name)
    text = (DATA / "ladder.toml").read_text()
    text = text[:text.index("[[stage]]")]
    text = text.replace('method = "gauss-newton"', 'method = "constrained"')
    text = text.replace('weighting = "flexibility"\n', "")
    text = text.replace("modes = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]",
                        "modes = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]")
    if lognormal:
        text = text.replace("prior_cov = 1.0\n", 'prior_cov = 1.0\nprior = "lognormal"\n')
    path = tmp_path / "one.toml"
    path.write_text(text)
    spec = read_case_file(path)
    assert len(spec.stages) == 1 and set(spec.stages[0].parameters) == set(TRUTH)
    (_, res), = run_stages(spec)
    return res


def test_lognormal_springs_fit_from_the_nominal_start_and_name_the_conflict(tmp_path):
    res = _one_stage(tmp_path, lognormal=True)
    assert res.converged and res.goodness_of_fit.p_value >= 0.01
    # within 3 posterior sigma of the truth, in the space each Gaussian is in
    t_hat = res.prior.to_t(res.estimate)
    t_true = res.prior.to_t(np.array([TRUTH[n] for n in res.names]))
    z = (t_hat - t_true) / np.sqrt(np.diag(res.covariance_t))
    assert np.all(np.abs(z) < 3.0), dict(zip(res.names, z))
    rows = res.as_dict()["prior_conflict"]
    assert "K_thy" in [r["parameter"] for r in rows]
    assert [row["gaussian_in"] for row in res.as_dict()["parameters"]] == \
        ["ln p"] * 4 + ["p"] * 3


@pytest.mark.slow
def test_normal_prior_search_leaves_the_local_optimum_and_names_k_thy(tmp_path):
    res = _one_stage(tmp_path, lognormal=False)
    assert "K_thy" in [r["parameter"] for r in res.as_dict()["prior_conflict"]]
    basins = res.basins
    assert basins is not None and len(basins) >= 2
    # the nominal start's optimum (chi-square ~ 98,834) is one basin, not the answer
    assert res.objective == min(b["objective"] for b in basins)
    assert res.goodness_of_fit.chi2 < 0.05 * max(b["chi2"] for b in basins)
    assert "global search" in res.reason
