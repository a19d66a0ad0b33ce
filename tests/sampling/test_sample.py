"""The emcee layer (bayesupdate.sampling.sample): exactness, KS, resume after a kill, NetCDF."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bayesupdate.estimate.update import update
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.sampling.likelihood import LogPosterior
from bayesupdate.sampling.sample import sample, to_inference_data
from tests.sampling.test_likelihood import chain_model, chain_test, closed_form_posterior

REPO = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------ toy densities
class Gauss:
    """A Gaussian log density N(mean, cov) in p (vectorized ``batch``), optional support p > 0."""

    def __init__(self, mean, cov, positive: bool = False):
        self.mean = np.asarray(mean, dtype=float)
        self.cov = np.asarray(cov, dtype=float)
        self.prec = np.linalg.inv(self.cov)
        self.positive = positive
        self.names = [f"theta{j}" for j in range(self.mean.size)]

    def batch(self, P):
        P = np.atleast_2d(P)
        d = P - self.mean
        out = -0.5 * np.einsum("ni,ij,nj->n", d, self.prec, d)
        if self.positive:
            out[np.any(P <= 0, axis=1)] = -np.inf
        return out

    def __call__(self, p):
        return float(self.batch(np.asarray(p)[None, :])[0])


class StallingGauss(Gauss):
    """The same density; evaluation ``stall_at`` announces itself and hangs (to be killed)."""

    def __init__(self, mean, cov, stall_at: int):
        super().__init__(mean, cov)
        self.stall_at = stall_at
        self.count = 0

    def __call__(self, p):
        self.count += 1
        if self.count == self.stall_at:
            print("stalled", flush=True)
            time.sleep(600)
        return super().__call__(p)


TOY_MEAN = np.array([1.0, 2.0])
TOY_COV = np.array([[0.04, 0.01], [0.01, 0.09]])


def linear_gaussian_posterior(rng):
    """Conjugate y = A θ + e, e ~ N(0, σ²I), θ ~ N(m₀, S₀): the exact Gaussian posterior."""
    A = rng.standard_normal((12, 2))
    theta = np.array([0.7, -1.3])
    sigma = 0.5
    y = A @ theta + sigma * rng.standard_normal(12)
    m0, S0 = np.zeros(2), np.diag([4.0, 4.0])
    prec = A.T @ A / sigma**2 + np.linalg.inv(S0)
    cov = np.linalg.inv(prec)
    mean = cov @ (A.T @ y / sigma**2 + np.linalg.solve(S0, m0))
    return mean, cov, A, y, sigma, m0, S0


class LinearGaussianLogPost:
    """log N(y | Aθ, σ²I) + log N(θ | m₀, S₀), written from the model, not from the posterior."""

    def __init__(self, A, y, sigma, m0, S0):
        self.A, self.y, self.sigma, self.m0 = A, y, sigma, m0
        self.S0inv = np.linalg.inv(S0)
        self.names = ["theta0", "theta1"]

    def batch(self, P):
        P = np.atleast_2d(P)
        r = self.y[None, :] - P @ self.A.T
        d = P - self.m0
        return (-0.5 * np.sum(r**2, axis=1) / self.sigma**2
                - 0.5 * np.einsum("ni,ij,nj->n", d, self.S0inv, d))

    def __call__(self, p):
        return float(self.batch(np.asarray(p)[None, :])[0])


# -------------------------------------------------------- exactness (4.x)
def _check_exact(res, mu, C):
    s = res.samples()
    m, sd = s.mean(axis=0), s.std(axis=0, ddof=1)
    se_mean = sd / np.sqrt(res.ess)
    se_std = sd / np.sqrt(2 * res.ess)
    sd_true = np.sqrt(np.diag(C))
    z_mean = (m - mu) / se_mean
    z_std = (sd - sd_true) / se_std
    # 4, not 3, MC errors: four z at 3 fail one correct chain in 90 (and the ESS in the
    # error is itself an estimate); any machine's chain is a new draw
    assert np.all(np.abs(z_mean) < 4), (z_mean, m, mu)
    assert np.all(np.abs(z_std) < 4), (z_std, sd, sd_true)
    assert np.all(res.rhat < 1.01), res.rhat
    assert res.converged, res.reason
    return z_mean, z_std


def test_mcmc_matches_closed_form_and_eq36_in_the_exact_case(rng):
    """K linear in p, all DOFs measured, frequency noise only: the residual posterior is
    exactly Gaussian; MCMC mean/std agree with it (and Eq. 36) within 4 MC standard errors."""
    pm, test = chain_model(), chain_test(rng)
    mu, C, _ = closed_form_posterior(pm, test)
    est = update(pm, test, method="gauss-newton", weighting="identity")
    np.testing.assert_allclose(est.covariance, C, rtol=1e-8)
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"), "residual")
    # 8 walkers x 12000 steps: per-walker chains long enough (~350 tau) for R-hat < 1.01
    res = sample(lp, start_mean=est.estimate, start_cov=est.covariance, walkers=8, steps=12000,
                 seed=int(rng.integers(2**31)), progress=False)
    _check_exact(res, mu, C)


@pytest.mark.slow
@pytest.mark.parametrize("kind,q", [("residual", "eq34"), ("residual", "map"),
                                    ("residual-marginal", "eq34")])
def test_mcmc_exact_case_long(rng, kind, q):
    pm, test = chain_model(), chain_test(rng)
    mu, C, _ = closed_form_posterior(pm, test)
    est = update(pm, test, method="gauss-newton", weighting="identity")
    opts = {"q_at": est.estimate} if q == "map" else {}
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"), kind, q=q, **opts)
    res = sample(lp, start_mean=est.estimate, start_cov=est.covariance, walkers=16, steps=12000,
                 seed=int(rng.integers(2**31)), progress=False, pool=2)
    _check_exact(res, mu, C)


# ---------------------------------------------------------------- plumbing
def test_conjugate_linear_gaussian_ks(rng):
    mean, cov, *model = linear_gaussian_posterior(rng)
    lp = LinearGaussianLogPost(*model)
    res = sample(lp, start_mean=mean + 0.3, start_cov=4 * cov, walkers=16, steps=6000,
                 seed=int(rng.integers(2**31)), vectorize=True, progress=False)
    assert res.converged
    # KS assumes independent draws: thin at 4 tau (at 1 tau the Metropolis chains of the
    # default scheme keep enough correlation to give p ~ 1e-4 on correct samples; measured)
    thin = math.ceil(4 * np.max(res.tau))
    s = res.samples(thin=thin)
    sd = np.sqrt(np.diag(cov))
    # KS at p > 1e-3, not 0.01: with three tests at 0.01 one correct chain in 30 fails, and a
    # new BLAS or processor gives a new chain (1 in 300 now; the moment checks are unchanged)
    for j in range(2):
        assert stats.kstest(s[:, j], stats.norm(mean[j], sd[j]).cdf).pvalue > 1e-3
    d = s - mean
    m2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
    assert stats.kstest(m2, stats.chi2(2).cdf).pvalue > 1e-3


def test_serial_vectorized_and_pool_give_the_same_chain(rng):
    g = Gauss(TOY_MEAN, TOY_COV)
    kw = dict(start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=8, steps=60,
              seed=int(rng.integers(2**31)), progress=False)
    a = sample(g, **kw)
    b = sample(g, vectorize=True, **kw)
    c = sample(g, pool=2, **kw)
    np.testing.assert_array_equal(a.chain, b.chain)
    np.testing.assert_array_equal(a.chain, c.chain)
    assert a.chain.shape == (60, 8, 2)
    assert a.names == ["theta0", "theta1"]


def test_start_draws_are_redrawn_into_the_support(rng):
    g = Gauss([0.3, 0.3], np.eye(2), positive=True)
    res = sample(g, start_mean=[0.3, 0.3], start_cov=0.25 * np.eye(2), walkers=16, steps=5,
                 seed=int(rng.integers(2**31)), progress=False)
    assert np.all(res.chain > 0)
    with pytest.raises(ValueError, match="outside the support"):
        sample(g, start_mean=[-5.0, -5.0], start_cov=1e-4 * np.eye(2), walkers=8, steps=5,
               seed=1, progress=False)
    with pytest.raises(ValueError, match="positive definite"):
        sample(g, start_mean=[1.0, 1.0], start_cov=-np.eye(2), walkers=8, steps=5, seed=1,
               progress=False)
    with pytest.raises(ValueError, match="walkers"):
        sample(g, start_mean=[1.0, 1.0], start_cov=np.eye(2), walkers=3, steps=5, seed=1,
               progress=False)


def test_convergence_flag_and_max_steps(rng):
    g = Gauss(TOY_MEAN, TOY_COV)
    kw = dict(start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=16, seed=int(rng.integers(2**31)),
              vectorize=True, progress=False)
    short = sample(g, steps=200, **kw)
    assert not short.converged and "requested 200 steps" in short.reason
    assert short.needed_steps > 200
    capped = sample(g, steps=100, max_steps=150, **kw)  # 50 tau is about 340 steps here
    assert not capped.converged and capped.n_steps == 150 and "max_steps" in capped.reason
    grown = sample(g, steps=200, max_steps=20000, **kw)
    assert grown.converged and grown.n_steps >= 50 * np.max(grown.tau)
    assert grown.n_steps < 20000
    assert "converged" in grown.reason
    assert grown.burn_in == math.ceil(2 * np.max(grown.tau))


# ------------------------------------------------------------------ resume
def test_resume_continues_to_the_total_and_keeps_the_written_steps(tmp_path, rng):
    g = Gauss(TOY_MEAN, TOY_COV)
    seed = int(rng.integers(2**31))
    kw = dict(start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=8, seed=seed, progress=False)
    ref = sample(g, steps=300, **kw)
    path = tmp_path / "chain.h5"
    first = sample(g, steps=120, backend_path=path, **kw)
    assert first.n_steps == 120
    with pytest.raises(FileExistsError, match="resume=True"):
        sample(g, steps=300, backend_path=path, **kw)
    with pytest.raises(ValueError, match="holds"):
        sample(g, steps=300, backend_path=path, resume=True,
               **{**kw, "walkers": 10})
    second = sample(g, steps=300, backend_path=path, resume=True, **kw)
    assert second.n_steps == 300 and second.resumed_from == 120
    np.testing.assert_array_equal(second.chain[:120], first.chain)
    np.testing.assert_array_equal(second.chain, ref.chain)  # as if never interrupted
    again = sample(g, steps=300, backend_path=path, resume=True, **kw)
    np.testing.assert_array_equal(again.chain, ref.chain)  # nothing more to do


_CHILD = """
import sys
import numpy as np
from bayesupdate.sampling.sample import sample
from tests.sampling.test_sample import StallingGauss, TOY_MEAN, TOY_COV
path, stall_at, seed, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
sample(StallingGauss(TOY_MEAN, TOY_COV, stall_at), start_mean=TOY_MEAN, start_cov=TOY_COV,
       walkers=8, steps=steps, seed=seed, backend_path=path, progress=False)
"""


def _child(tmp_path: Path, args: list[str]) -> subprocess.Popen:
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, str(script), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)


def test_run_killed_with_sigkill_resumes_without_loss(tmp_path, rng):
    walkers, n_done, steps = 8, 37, 150
    seed = int(rng.integers(2**31))
    path = tmp_path / "killed.h5"
    # initial ensemble (8 evaluations) + 37 full steps + half of the next one
    stall_at = walkers + n_done * walkers + walkers // 2 + 1
    proc = _child(tmp_path, [str(path), str(stall_at), str(seed), str(steps)])
    try:
        line = proc.stdout.readline()
        assert line.strip() == "stalled", proc.stderr.read()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    import emcee

    saved = emcee.backends.HDFBackend(str(path), read_only=True)
    assert saved.iteration == n_done
    written = saved.get_chain()
    g = Gauss(TOY_MEAN, TOY_COV)
    kw = dict(start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=walkers, seed=seed, progress=False)
    resumed = sample(g, steps=steps, backend_path=path, resume=True, **kw)
    assert resumed.n_steps == steps and resumed.resumed_from == n_done
    np.testing.assert_array_equal(resumed.chain[:n_done], written)
    np.testing.assert_array_equal(resumed.chain, sample(g, steps=steps, **kw).chain)


_CHILD_LP = """
import sys
import numpy as np
from bayesupdate.sampling.likelihood import LogPosterior
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.sampling.sample import sample
from tests.sampling.test_likelihood import chain_model, chain_test
path, seed, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
pm, test = chain_model(), chain_test(np.random.default_rng(7))
lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"))
print("started", flush=True)
sample(lp, start_mean=np.ones(2), start_cov=1e-5 * np.eye(2), walkers=8, steps=steps,
       seed=seed, backend_path=path, resume=True, progress=False)
"""


@pytest.mark.slow
def test_run_killed_at_random_times_resumes_without_loss(tmp_path, rng):
    """SIGKILL at random moments of a real run (the kill may land inside an HDF5 write)."""
    import emcee

    seed, steps = int(rng.integers(2**31)), 3000
    path = tmp_path / "random-kill.h5"
    script = tmp_path / "child_lp.py"
    script.write_text(_CHILD_LP)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    written = None
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, str(script), str(path), str(seed), str(steps)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=REPO, env=env)
        assert proc.stdout.readline().strip() == "started"
        time.sleep(float(rng.uniform(0.5, 1.5)))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()
        if not path.exists():
            continue
        chain = emcee.backends.HDFBackend(str(path), read_only=True).get_chain()
        if written is not None:
            np.testing.assert_array_equal(chain[:len(written)], written)
        written = chain
    pm, test = chain_model(), chain_test(np.random.default_rng(7))
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"))
    kw = dict(start_mean=np.ones(2), start_cov=1e-5 * np.eye(2), walkers=8, steps=steps,
              seed=seed, progress=False)
    final = sample(lp, backend_path=path, resume=True, **kw)
    assert written is not None and len(written) > 0
    assert final.n_steps == steps
    # the file holds the sampler's coordinates (log p for these positive parameters),
    # final.chain is in p: the written steps are compared where they are stored
    resumed = emcee.backends.HDFBackend(str(path), read_only=True).get_chain()
    np.testing.assert_array_equal(resumed[:len(written)], written)
    np.testing.assert_array_equal(final.chain, sample(lp, **kw).chain)


# ----------------------------------------------------------------- arviz
def test_inference_data_netcdf_round_trip_keeps_laplace(tmp_path, rng):
    from bayesupdate.sampling.arviz_compat import (
        group,
        group_names,
        read_netcdf,
        split_rhat,
        write_netcdf,
    )

    pm, test = chain_model(), chain_test(rng)
    est = update(pm, test, method="gauss-newton", weighting="identity")
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"))
    res = sample(lp, start_mean=est.estimate, start_cov=est.covariance, walkers=6, steps=40,
                 seed=int(rng.integers(2**31)), progress=False)
    idata = to_inference_data(res, lp, est.estimate, est.covariance, test)
    path = tmp_path / "posterior.nc"
    write_netcdf(idata, path)
    back = read_netcdf(path)
    assert {"posterior", "sample_stats", "observed_data", "laplace"} <= set(group_names(back))
    laplace, posterior = group(back, "laplace"), group(back, "posterior")
    observed = group(back, "observed_data")
    np.testing.assert_array_equal(laplace["mean"].values, est.estimate)
    np.testing.assert_array_equal(laplace["cov"].values, est.covariance)
    np.testing.assert_array_equal(laplace["std"].values, np.sqrt(np.diag(est.covariance)))
    assert list(laplace["parameter"].values) == ["k_a", "k_b"]
    post = res.samples(flat=False)
    for j, name in enumerate(["k_a", "k_b"]):
        np.testing.assert_array_equal(posterior[name].values, post[:, :, j].T)
    assert posterior["k_a"].dims == ("chain", "draw")
    np.testing.assert_array_equal(group(back, "sample_stats")["lp"].values,
                                  res.log_prob[res.burn_in:].T)
    np.testing.assert_array_equal(observed["frequencies_hz"].values, test.frequencies_hz)
    np.testing.assert_array_equal(observed["shapes"].values, test.shapes)
    assert observed["shapes"].dims == ("measured_dof", "test_mode")
    assert observed.attrs["sigma_omega"] == test.sigma_omega
    assert posterior.attrs["logpost_kind"] == "residual"
    assert posterior.attrs["burn_in"] == res.burn_in
    np.testing.assert_array_equal(posterior.attrs["tau"], res.tau)
    assert split_rhat(posterior["k_a"].values) == pytest.approx(res.rhat[0], rel=1e-12)


def test_progress_bar_is_quiet_when_redirected():
    """Redirected to a file (not a terminal), the bar is not redrawn at every step."""
    import contextlib
    import io

    def logpost(p):
        return -0.5 * float(p @ p)

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        sample(logpost, start_mean=np.zeros(2), start_cov=np.eye(2), walkers=8, steps=300,
               seed=0, progress=True, names=["a", "b"])
    assert buf.getvalue().count("\r") <= 3  # the first and last draws (tqdm redraws per step)


def test_each_extension_reports_tau_ess_and_rhat():
    """An unconverged chain that is extended says how far it is, at every extension."""
    import contextlib
    import io

    g = Gauss(TOY_MEAN, TOY_COV)
    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        res = sample(g, start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=16, steps=100,
                     max_steps=20000, seed=3, vectorize=True, progress=True)
    lines = [line for line in buf.getvalue().splitlines() if line.startswith("sample: ")]
    assert res.converged and lines  # 100 steps are short of 50 tau: extended at least once
    first = lines[0]
    assert first.startswith("sample: 100 steps") and "max tau" in first and "min ESS" in first
    assert "max R-hat" in first and "extending to" in first
    quiet = io.StringIO()
    with contextlib.redirect_stderr(quiet):
        sample(g, start_mean=TOY_MEAN, start_cov=TOY_COV, walkers=16, steps=100,
               max_steps=20000, seed=3, vectorize=True, progress=False)
    assert "sample: " not in quiet.getvalue()
