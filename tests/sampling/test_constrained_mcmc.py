"""The constrained estimator's Laplace approximation against MCMC of the modal density.

The constrained (default) estimator minimizes the modal-data objective of the
``modal`` density (DESIGN §4c: the A1/A2-whitened misfit with the shape scale
profiled equals (N_m − 1)(1 − MAC)/(1 − E[MAC])), so its MAP is that density's
mode and its Laplace covariance (Σ CᵀC + Q_p⁻¹)⁻¹ the Gauss–Newton curvature
there.  On a posterior that is nearly Gaussian — the planar truss with the
Appendix noise: posterior COV 0.13–0.14 %, over which the eigenvalues and
shapes are linear in p to a part in 10³ — the posterior mean is the mode and
the std the Laplace std, up to terms far below the Monte Carlo error.  The
MCMC mean and std must then agree with the MAP and the Laplace std within
4 Monte Carlo standard errors (σ/√ESS for the mean, σ/√(2 ESS) for the std,
ESS the bulk effective sample size of arviz).

The reduced version runs by default (ESS ≥ 400, a few seconds: errors of
5 % of σ on the mean, 3.5 % on the std); ``-m slow`` runs a long chain on two
data sets (ESS ≥ 5000: 1.4 % and 1 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import simulate
from bayesupdate.sampling.likelihood import LogPosterior
from bayesupdate.sampling.sample import sample


def _truss_case(seed: int):
    """The planar truss (E1, E2 at 0.6, 1.4; 7 sensors, 5 modes) with the Appendix noise."""
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(model, dofs, 5, truth={"E1": 0.6, "E2": 1.4}, replicates=1,
                    rng=np.random.default_rng(seed), sigma_omega=0.3376,
                    expected_mac=0.999)[0]
    return model, test


def _compare(seed: int, chain_seed: int, min_ess: float, steps: int, max_steps: int):
    model, test = _truss_case(seed)
    res = update_constrained(model, test, tol=1e-12, sigma_tol=0.0)
    assert res.converged
    lp = LogPosterior(ResidualProblem(model, test), "modal")
    r = sample(lp, start_mean=res.estimate, start_cov=res.covariance, walkers=12, steps=steps,
               max_steps=max_steps, seed=chain_seed, progress=False, max_rhat=1.01,
               min_ess=min_ess)
    assert r.converged, r.reason
    s = r.samples()
    mean, std = s.mean(axis=0), s.std(axis=0, ddof=1)
    z_mean = (mean - res.estimate) / (std / np.sqrt(r.ess))
    z_std = (std - res.std) / (std / np.sqrt(2.0 * r.ess))
    # 4 MC errors, not 3: four z at 3 fail one correct chain in 90, and a new BLAS or
    # processor gives a new chain
    assert np.all(np.abs(z_mean) < 4.0), (z_mean, mean, res.estimate)
    assert np.all(np.abs(z_std) < 4.0), (z_std, std, res.std)
    return z_mean, z_std


def test_constrained_laplace_matches_modal_mcmc_reduced(rng):
    _compare(1, int(rng.integers(2**31)), min_ess=400, steps=400, max_steps=3000)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_constrained_laplace_matches_modal_mcmc_long(rng, seed):
    _compare(seed, int(rng.integers(2**31)), min_ess=5000, steps=3000, max_steps=30000)
