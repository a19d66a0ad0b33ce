"""Simulation-based calibration of the default estimator's Laplace (studies/sbc.py).

Talts et al. (2018): with truths drawn from the prior, the rank statistic u of each
truth under its posterior is uniform when the posterior is calibrated.  A chi-square
test of the u histogram against the uniform counts (binomial per bin) at p > 0.001: a
calibrated posterior fails it once in 1000 runs per parameter, a biased or
over-confident one (the paper's estimator with few sensors, a prior applied in the
wrong space) fails it outright.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "studies"))
import sbc  # noqa: E402


def test_uniformity_rejects_an_overconfident_posterior():
    # the test itself can fail: u from intervals half as wide as they should be
    rng = np.random.default_rng(0)
    from scipy import stats

    z = rng.standard_normal((400, 2)) * 2.0
    _, p = sbc.uniformity(stats.norm.cdf(z), 10)
    assert np.all(p < 1e-6)
    _, p = sbc.uniformity(stats.norm.cdf(rng.standard_normal((400, 2))), 10)
    assert np.all(p > 1e-3)


def test_lognormal_laplace_is_calibrated_reduced():
    u = sbc.ranks(60, "lognormal", seed=1)
    _, p = sbc.uniformity(u, 5)
    assert np.all(p > 1e-3), p


@pytest.mark.slow
@pytest.mark.parametrize("prior", ["normal", "lognormal"])
def test_laplace_is_calibrated(prior):
    u = sbc.ranks(400, prior, seed=2)
    _, p = sbc.uniformity(u, 10)
    assert np.all(p > 1e-3), p
    # and the mean rank is 1/2 within 4 of its errors, 4 sqrt(1/12/400) = 0.058
    assert np.all(np.abs(u.mean(axis=0) - 0.5) < 0.058), u.mean(axis=0)


def _mcmc_uniform(n: int, draws: int, bins: int, seed: int) -> None:
    u = sbc.mcmc_ranks(n, "lognormal", seed=seed, draws=draws)
    assert np.all((u > 0.0) & (u < 1.0))
    _, p = sbc.uniformity(u, bins)
    assert np.all(p > 1e-3), (p, u)


def test_sample_is_calibrated_reduced():
    # 6 replicates, ranks among 9 draws in 5 bins: gross miscalibration only (a chain of
    # another density, or stuck at its start, puts the truth in the end bins)
    _mcmc_uniform(6, draws=9, bins=5, seed=2)


@pytest.mark.slow
def test_sample_is_calibrated():
    _mcmc_uniform(100, draws=99, bins=10, seed=3)
