"""Smoke test of studies/laplace_vs_mcmc.py: the truss at one tenth of the Appendix noise.

One level, 8 walkers x 300 steps per likelihood, in this process.  Checked
values: the noise levels, the study's set-up, the Laplace approximation being
the update's, and the residual (q = MAP) std ratio being near 1 at this low
noise (reason in the test).
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate.update import update
from bayesupdate.measured import appendix_noise, simulate
from tests._scripts import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("studies/laplace_vs_mcmc.py", "laplace_vs_mcmc")


def test_small_truss_run(study, tmp_path):
    doc = study.main(noise_factors=(0.1,), models=("planar-truss",), walkers=8, steps=300,
                     seed=0, plot=True, out=tmp_path)
    for suffix in ("json", "txt", "png"):
        assert (tmp_path / f"laplace_vs_mcmc.{suffix}").is_file()
    entry = doc["models"]["planar-truss"]
    assert entry["parameters"] == ["E1", "E2"] and entry["truth"] == [0.6, 1.4]
    level = entry["levels"]["0.1"]
    assert set(level["likelihoods"]) == {"residual", "modal", "constrained"}
    assert len(doc["table"]) == 6

    # the Laplace approximation is the update on the study's synthetic test
    cfg = study.setup("planar-truss")
    sigma, emac = appendix_noise(0.1)
    test = simulate(cfg["model"], cfg["dofs"], 5, truth=cfg["truth"], sigma_omega=sigma,
                    expected_mac=emac, rng=np.random.default_rng(0))[0]
    res = update(cfg["model"], test, method="gauss-newton", weighting="flexibility")
    np.testing.assert_allclose(level["update"]["estimate"], res.estimate, rtol=1e-10)
    np.testing.assert_allclose(level["laplace_std"], res.std, rtol=1e-10)

    # At 1/10 of the Appendix variances the residual density (Q_i held at the MAP) is close
    # to its Laplace approximation: the linearization error scales with the noise.  Its
    # MCMC std must then match Eq. 36 to within the Monte Carlo error of this short run
    # (ESS of order 50-100, relative error of a std about 1/sqrt(2 ESS) < 0.1): 0.3 is
    # three such errors or more.
    # The default estimator's Laplace approximation is of the modal density itself, which
    # at this noise is nearly Gaussian: the modal chain's std and mean match it to the same
    # Monte Carlo error.
    for row in doc["table"]:
        if row["likelihood"] in ("residual", "constrained"):
            assert abs(row["std_ratio"] - 1.0) < 0.3, row
            assert abs(row["mean_shift"]) < 0.5, row
        assert np.isfinite(row["kl"]) and row["kl"] >= 0.0
