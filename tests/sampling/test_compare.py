"""Laplace-versus-MCMC metrics (bayesupdate.sampling.compare) and the pair plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayesupdate.report.plots_mcmc import pair_plot
from bayesupdate.sampling.compare import (
    compare,
    compare_laplace_mcmc,
    format_comparison_table,
    format_with_error,
    gaussian_kl,
    gaussian_w2,
)
from bayesupdate.sampling.sample import sample
from tests.sampling.test_sample import TOY_COV, TOY_MEAN, Gauss


@pytest.mark.parametrize("x, err, text", [
    (1.23456, 0.0123, "1.235 ± 0.012"),  # two significant digits of the error
    (123.456, 4.5, "123.5 ± 4.5"),
    (123.456, 45.0, "123 ± 45"),  # no negative decimals
    (0.5, 0.0, "0.5"),  # no error: the value alone
    (0.123456789, float("nan"), "0.12346"),
])
def test_format_with_error_rounds_to_the_error(x, err, text):
    assert format_with_error(x, err) == text


def test_gaussian_kl_closed_forms(rng):
    # 1-D: ln(σ1/σ0) + (σ0² + (μ0 − μ1)²) / (2σ1²) − ½
    assert gaussian_kl(0.0, 1.0, 1.0, 4.0) == pytest.approx(np.log(2) + 2 / 8 - 0.5, rel=1e-14)
    A = rng.standard_normal((3, 3))
    S = A @ A.T + 3 * np.eye(3)
    m = rng.standard_normal(3)
    assert gaussian_kl(m, S, m, S) == pytest.approx(0.0, abs=1e-13)
    # independent components: the KL is the sum of the 1-D ones
    d0, d1 = np.array([1.0, 2.0, 0.5]), np.array([1.5, 1.0, 0.7])
    m0, m1 = np.zeros(3), np.array([0.1, -0.2, 0.3])
    total = sum(gaussian_kl(m0[j], d0[j], m1[j], d1[j]) for j in range(3))
    assert gaussian_kl(m0, np.diag(d0), m1, np.diag(d1)) == pytest.approx(total, rel=1e-13)
    # Monte Carlo: E_0[log p0 − log p1]
    S1 = S + np.diag([1.0, 0.5, 2.0])
    x = rng.multivariate_normal(m, S, size=200000)

    def logpdf(x, mu, C):
        L = np.linalg.cholesky(C)
        z = np.linalg.solve(L, (x - mu).T)
        return -0.5 * np.sum(z**2, axis=0) - np.sum(np.log(np.diag(L)))

    mc = np.mean(logpdf(x, m, S) - logpdf(x, m + 0.3, S1))
    assert gaussian_kl(m, S, m + 0.3, S1) == pytest.approx(mc, rel=0.02)


def test_gaussian_w2_closed_forms(rng):
    # 1-D: W2² = (μ0 − μ1)² + (σ0 − σ1)²
    assert gaussian_w2(1.0, 4.0, 0.0, 1.0) == pytest.approx(np.sqrt(1 + 1), rel=1e-14)
    # commuting covariances: ‖Δμ‖² + ‖S0^½ − S1^½‖_F²
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    a, b = np.array([1.0, 2.0, 3.0]), np.array([0.5, 2.5, 1.0])
    S0, S1 = Q @ np.diag(a) @ Q.T, Q @ np.diag(b) @ Q.T
    dm = np.array([0.1, 0.2, -0.3])
    expect = np.sqrt(dm @ dm + np.sum((np.sqrt(a) - np.sqrt(b)) ** 2))
    assert gaussian_w2(dm, S0, np.zeros(3), S1) == pytest.approx(expect, rel=1e-10)
    # symmetric, zero on identical distributions
    A = rng.standard_normal((3, 3))
    S = A @ A.T + np.eye(3)
    assert gaussian_w2(dm, S, np.zeros(3), S1) == pytest.approx(
        gaussian_w2(np.zeros(3), S1, dm, S), rel=1e-10)
    assert gaussian_w2(dm, S, dm, S) == pytest.approx(0.0, abs=1e-7)


def test_comparison_of_exact_draws_and_its_dict(rng):
    mu = np.array([1.0, 2.0])
    C = np.array([[0.04, 0.012], [0.012, 0.09]])
    n = 40000
    X = rng.multivariate_normal(mu, C, size=n)
    cmp = compare_laplace_mcmc(X, mu, C, names=["a", "b"], rhat=np.ones(2), ess=np.full(2, n),
                               tau=np.ones(2), converged=True)
    for j, pc in enumerate(cmp.parameters):
        assert abs(pc.mcmc_mean - mu[j]) < 3 * pc.se_mean
        assert abs(pc.mcmc_std - np.sqrt(C[j, j])) < 3 * pc.se_std
        assert pc.std_ratio == pytest.approx(pc.mcmc_std / pc.laplace_std)
        assert pc.mcmc_q025 == pytest.approx(mu[j] - 1.96 * np.sqrt(C[j, j]), abs=0.02)
        assert pc.mcmc_q975 == pytest.approx(mu[j] + 1.96 * np.sqrt(C[j, j]), abs=0.02)
    # sampling noise only: E[2n KL] ≈ k(k+3)/2 = 5 for k = 2
    assert 0 < cmp.kl < 25 / (2 * n)
    assert cmp.w2 < 0.01
    d = cmp.as_dict()
    json.dumps(d)
    assert d["converged"] is True and d["tau"] == [1.0, 1.0]
    keys = {"name", "laplace_mean", "laplace_std", "mcmc_mean", "mcmc_std", "mcmc_q025",
            "mcmc_q975", "rhat", "ess", "std_ratio", "kl", "w2"}
    assert keys <= set(d["parameters"][0])
    assert {"kl", "kl_reverse", "w2"} <= set(d)
    text = format_comparison_table(cmp, title="toy")
    assert text.startswith("toy\n") and text.endswith("\n")
    assert "KL(MCMC || Laplace)" in text and "\na " in text


def test_comparison_sees_a_wrong_laplace_width(rng):
    mu = np.array([0.0, 0.0])
    C = np.eye(2)
    X = rng.multivariate_normal(mu, 4 * C, size=20000)
    cmp = compare_laplace_mcmc(X, mu, C)
    assert [pc.name for pc in cmp.parameters] == ["p0", "p1"]
    for pc in cmp.parameters:
        assert pc.std_ratio == pytest.approx(2.0, rel=0.03)
        # 1-D KL(N(0, 4) ‖ N(0, 1)) = ½ (4 − 1 − ln 4)
        assert pc.kl == pytest.approx(0.5 * (3 - np.log(4)), rel=0.05)
    assert cmp.kl == pytest.approx(3 - np.log(4), rel=0.05)
    assert cmp.w2 == pytest.approx(np.sqrt(2.0), rel=0.03)
    assert np.isnan(cmp.parameters[0].se_mean)
    assert cmp.as_dict()["parameters"][0]["rhat"] is None
    with pytest.raises(ValueError, match="laplace"):
        compare_laplace_mcmc(X, mu, np.eye(3))


def test_compare_sample_result_and_pair_plot(tmp_path, rng):
    g = Gauss(TOY_MEAN, TOY_COV)
    res = sample(g, start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=16, steps=2000,
                 seed=int(rng.integers(2**31)), vectorize=True, progress=False)
    cmp = compare(res, TOY_MEAN, TOY_COV)
    assert cmp.converged == res.converged
    np.testing.assert_array_equal(cmp.tau, res.tau)
    for j, pc in enumerate(cmp.parameters):
        assert pc.name == f"theta{j}" and pc.ess == res.ess[j] and pc.rhat == res.rhat[j]
        assert abs(pc.mcmc_mean - TOY_MEAN[j]) < 3 * pc.se_mean
    out = pair_plot(res.samples(), res.names, TOY_MEAN, TOY_COV, tmp_path / "pair.png",
                    title="toy")
    data = (tmp_path / "pair.png").read_bytes()
    assert out.endswith("pair.png") and data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(ValueError, match="pair_plot"):
        pair_plot(res.samples(), ["only-one"], TOY_MEAN, TOY_COV, tmp_path / "x.png")
