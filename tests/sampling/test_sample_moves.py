"""The Laplace-informed scheme of bayesupdate.sampling.sample against closed forms.

References: the conjugate linear-Gaussian posterior (exact mean and
covariance), a Gamma density on a positive parameter (exact CDF: checks the
log-Jacobian of the log p coordinates), a correlated Gaussian for the corrected
snooker move, and a quadratic log density for the mode/Hessian refinement.
Monte Carlo tolerances are 3–4 standard errors from the chains' own ESS; the
KS tests use draws thinned at 4 τ (nearly independent).  Reduced sizes run by
default, the full ones under ``-m slow``.
"""

from __future__ import annotations

import math

import emcee
import numpy as np
import pytest
from scipy import stats

from bayesupdate.sampling.likelihood import LogTransform, Unconstrained
from bayesupdate.sampling.sample import GaussianMove, SnookerMove, laplace_at_mode, sample
from tests.sampling.test_sample import Gauss, LinearGaussianLogPost


def linear_gaussian(rng, d: int):
    """y = A θ + e, e ~ N(0, σ²I), θ ~ N(0, 4 I): exact posterior mean and covariance."""
    A = rng.standard_normal((3 * d, d))
    sigma = 0.5
    y = A @ rng.standard_normal(d) + sigma * rng.standard_normal(3 * d)
    m0, S0 = np.zeros(d), 4.0 * np.eye(d)
    cov = np.linalg.inv(A.T @ A / sigma**2 + np.linalg.inv(S0))
    mean = cov @ (A.T @ y / sigma**2)
    lp = LinearGaussianLogPost(A, y, sigma, m0, S0)
    lp.names = [f"theta{j}" for j in range(d)]
    return mean, cov, lp


def check_against(res, mean, cov, *, n_se=3.5):
    """Means and stds within n_se Monte Carlo errors; KS of marginals and of the Mahalanobis²."""
    assert res.converged, res.reason
    s = res.samples()
    sd_true = np.sqrt(np.diag(cov))
    m, sd = s.mean(axis=0), s.std(axis=0, ddof=1)
    assert np.all(np.abs(m - mean) < n_se * sd / np.sqrt(res.ess)), (m - mean) / sd_true
    assert np.all(np.abs(sd - sd_true) < n_se * sd / np.sqrt(2 * res.ess)), sd / sd_true
    thin = math.ceil(4 * np.max(res.tau))
    x = res.samples(thin=thin)
    # KS at p > 1e-3, not 0.01: with three tests at 0.01 one correct chain in 30 fails, and a
    # new BLAS or processor gives a new chain (1 in 300 now; the moment checks are unchanged)
    for j in range(mean.size):
        assert stats.kstest(x[:, j], stats.norm(mean[j], sd_true[j]).cdf).pvalue > 1e-3
    d = x - mean
    m2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
    assert stats.kstest(m2, stats.chi2(mean.size).cdf).pvalue > 1e-3


@pytest.mark.parametrize("d,steps", [(2, 3000)])
def test_laplace_scheme_matches_the_linear_gaussian_posterior(rng, d, steps):
    mean, cov, lp = linear_gaussian(rng, d)
    res = sample(lp, start_mean=mean, start_cov=cov, walkers=16, steps=steps,
                 seed=int(rng.integers(2**31)), vectorize=True, progress=False,
                 max_steps=4 * steps)
    assert res.scheme["moves"] == "laplace" and res.scheme["transform"] == "p (no transform)"
    check_against(res, mean, cov)


@pytest.mark.slow
@pytest.mark.parametrize("d", [2, 6])
def test_laplace_scheme_linear_gaussian_long(rng, d):
    """Long chains, a wrong start covariance (2x too wide) and the R-hat/ESS targets."""
    mean, cov, lp = linear_gaussian(rng, d)
    res = sample(lp, start_mean=mean, start_cov=4 * cov, walkers=max(4 * d, 16), steps=5000,
                 seed=int(rng.integers(2**31)), vectorize=True, progress=False,
                 max_steps=100000, max_rhat=1.01, min_ess=4000)
    assert np.max(res.rhat) <= 1.01 and np.min(res.ess) >= 4000
    check_against(res, mean, cov)


class GammaDensity:
    """log density of independent Gamma(k_j, θ_j) on p > 0 (no Jacobian: a density of p)."""

    positive = True

    def __init__(self, k, theta):
        self.k, self.theta = np.asarray(k, float), np.asarray(theta, float)
        self.names = [f"g{j}" for j in range(self.k.size)]

    def __call__(self, p):
        p = np.asarray(p, float)
        if np.any(p <= 0):
            return -np.inf
        return float(np.sum((self.k - 1) * np.log(p) - p / self.theta))


@pytest.mark.parametrize("steps", [3000])
def test_log_coordinates_carry_the_jacobian(rng, steps):
    """A skewed Gamma density of p sampled in log p: the Gamma CDF (KS) and its moments.

    Without the log-Jacobian Σ z_j the draws would follow Gamma(k − 1, θ), whose
    mean is lower by θ (four standard deviations of the Gamma(2, 1) mean here).
    """
    g = GammaDensity([2.0, 5.0], [1.0, 0.2])
    mean = g.k * g.theta
    cov = np.diag(g.k * g.theta**2)
    res = sample(g, start_mean=mean, start_cov=cov, walkers=12, steps=steps,
                 seed=int(rng.integers(2**31)), progress=False, max_steps=4 * steps)
    assert res.converged and res.scheme["positive"] == [True, True]
    assert "log p" in res.scheme["transform"]
    s = res.samples()
    assert np.all(s > 0)
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(s.mean(axis=0) - mean) < 3.5 * sd / np.sqrt(res.ess))
    x = res.samples(thin=math.ceil(4 * np.max(res.tau)))
    for j in range(2):
        cdf = stats.gamma(g.k[j], scale=g.theta[j]).cdf
        assert stats.kstest(x[:, j], cdf).pvalue > 1e-3  # see check_against
    # the log-density stored is the density of p (the Jacobian is removed again)
    lp0 = np.array([g(p) for p in res.chain[-1]])
    np.testing.assert_allclose(res.log_prob[-1], lp0, rtol=1e-12, atol=1e-12)


def test_unconstrained_density_is_log_p_plus_jacobian():
    g = GammaDensity([2.0, 5.0], [1.0, 0.2])
    tf = LogTransform([True, False])
    u = Unconstrained(g, tf)
    z = np.array([np.log(1.3), 0.7])
    assert u(z) == pytest.approx(g(np.array([1.3, 0.7])) + np.log(1.3), rel=1e-14)
    np.testing.assert_allclose(tf.to_p(tf.to_z([[1.3, -0.2]])), [[1.3, -0.2]])
    assert np.isnan(tf.to_z([-1.0, 0.0])[0])
    mz, cz = tf.gaussian_to_z([2.0, 1.0], np.array([[0.04, 0.01], [0.01, 0.09]]))
    np.testing.assert_allclose(cz, [[0.01, 0.005], [0.005, 0.09]])
    with pytest.raises(ValueError, match="outside the support"):
        tf.gaussian_to_z([-2.0, 1.0], np.eye(2))


@pytest.mark.parametrize("n", [6000])
def test_snooker_move_samples_the_target(rng, n):
    """The corrected snooker move alone on a correlated 3-D Gaussian: variances and mean."""
    d = 3
    A = rng.standard_normal((d, d))
    cov = A @ A.T + 0.2 * np.eye(d)
    g = Gauss(np.zeros(d), cov)
    s = emcee.EnsembleSampler(16, d, g.batch, moves=[(SnookerMove(), 1.0)], vectorize=True)
    state = emcee.State(rng.multivariate_normal(np.zeros(d), cov, 16),
                        random_state=np.random.RandomState(7).get_state())  # noqa: NPY002
    s.run_mcmc(state, n, progress=False)
    tau = np.max(s.get_autocorr_time(tol=0))
    x = s.get_chain(discard=int(5 * tau))
    ess = x.shape[0] * x.shape[1] / tau
    var = x.reshape(-1, d).var(axis=0)
    # s.e. of a variance estimate: var sqrt(2 / ESS); emcee 3.1.6's own move is ~60 % low
    assert np.all(np.abs(var / np.diag(cov) - 1) < 4 * np.sqrt(2 / ess)), var / np.diag(cov)


def test_laplace_at_mode_recovers_a_gaussian(rng):
    mean = np.array([0.4, -1.0, 2.0])
    A = rng.standard_normal((3, 3))
    cov = A @ A.T + 0.1 * np.eye(3)
    g = Gauss(mean, cov)
    mode, got, info = laplace_at_mode(g, mean + 3 * np.sqrt(np.diag(cov)), 9 * np.eye(3))
    np.testing.assert_allclose(mode, mean, atol=1e-3 * np.sqrt(np.diag(cov)).min())
    np.testing.assert_allclose(got, cov, rtol=1e-5, atol=1e-8)
    assert info["hessian"] == "finite differences" and info["evaluations"] > 0


def test_resume_uses_the_recorded_proposal(tmp_path, rng):
    """A resumed run keeps the moves recorded in the chain file, whatever start_cov it gets."""
    g = Gauss([1.0, 2.0], [[0.04, 0.01], [0.01, 0.09]])
    kw = dict(start_mean=g.mean, walkers=8, seed=5, progress=False)
    ref = sample(g, start_cov=g.cov, steps=120, **kw)
    path = tmp_path / "c.h5"
    sample(g, start_cov=g.cov, steps=50, backend_path=path, **kw)
    res = sample(g, start_cov=10 * g.cov, steps=120, backend_path=path, resume=True, **kw)
    np.testing.assert_array_equal(res.chain, ref.chain)
    with pytest.raises(ValueError, match="moves='laplace'"):
        sample(g, start_cov=g.cov, steps=130, backend_path=path, resume=True,
               moves="stretch", **kw)


def test_gaussian_move_draws_a_displacement_per_walker():
    """emcee 3.1.6's GaussianMove adds one displacement to all walkers; ours one each."""
    x0 = np.zeros((50, 2))
    rs = np.random.RandomState(3)  # noqa: NPY002 (emcee's generator type)
    q, factor = GaussianMove(np.array([[1.0, 0.3], [0.3, 2.0]])).get_proposal(x0, rs)
    assert np.all(factor == 0.0) and len(np.unique(q[:, 0])) == 50
    c = np.cov(q.T)
    np.testing.assert_allclose(c, [[1.0, 0.3], [0.3, 2.0]], atol=0.8)
    theirs, _ = emcee.moves.GaussianMove(np.array([[1.0, 0.3], [0.3, 2.0]])).get_proposal(x0, rs)
    assert len(np.unique(theirs[:, 0])) == 1  # the defect this move avoids
