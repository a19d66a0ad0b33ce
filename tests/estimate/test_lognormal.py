"""Lognormal priors: every estimator works in ln p (DESIGN §4e)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.estimate.eigensens import update_eigensensitivity
from bayesupdate.estimate.update import update

from .test_prior_conflict import K, _linear


@pytest.mark.parametrize("run", [update_constrained, update_eigensensitivity])
def test_map_is_the_one_dimensional_optimum_in_ln_p(run):
    # separable: J_j(u) = (lambda_E - e^u k)^2 / s2 + (u - u0)^2 / s^2, minimized by a
    # bounded scalar search; the Laplace (Gauss-Newton) sigma in u is
    # (k^2 e^(2u) / s2 + 1 / s^2)^(-1/2) and its interval maps back as exp(u +- 1.96 sigma)
    cov = 0.3
    model, test, lam_e, s2 = _linear([1.6, 0.7], cov=cov, kinds=("lognormal", "lognormal"))
    s = np.sqrt(np.log1p(cov**2))
    res = run(model, test, tol=1e-14)
    assert res.converged
    for j in range(2):
        u = minimize_scalar(lambda u, j=j: (lam_e[j] - np.exp(u) * K[j]) ** 2 / s2[j]
                            + (u / s) ** 2, bounds=(-2, 2), method="bounded",
                            options={"xatol": 1e-13}).x
        assert res.estimate[j] == pytest.approx(np.exp(u), rel=1e-9)
        sd_u = (K[j] ** 2 * np.exp(2 * u) / s2[j] + 1 / s**2) ** -0.5
        assert np.sqrt(res.covariance_t[j, j]) == pytest.approx(sd_u, rel=1e-8)
        assert res.std[j] == pytest.approx(np.exp(u) * sd_u, rel=1e-8)   # delta method
        low, high = res.interval()
        assert low[j] == pytest.approx(np.exp(u - 1.959963984540054 * sd_u), rel=1e-8)
        assert high[j] == pytest.approx(np.exp(u + 1.959963984540054 * sd_u), rel=1e-8)
    row = res.as_dict()["parameters"][0]
    assert row["prior"] == "lognormal" and row["gaussian_in"] == "ln p"


def test_a_normal_prior_gives_the_same_answer_as_before():
    # the same case with normal priors: the closed form of the linear Gaussian posterior
    model, test, lam_e, s2 = _linear([1.07, 0.96])
    res = update_constrained(model, test, tol=1e-14, sigma_tol=0.0)
    post_prec = 1 / 0.01 + K**2 / s2
    np.testing.assert_allclose(res.estimate, (1 / 0.01 + K * lam_e / s2) / post_prec,
                               rtol=1e-12)
    assert res.as_dict()["parameters"][0]["gaussian_in"] == "p"


def test_the_residual_estimator_finds_the_minimum_of_j_in_ln_p():
    """The paper's Gauss–Newton estimator with lognormal priors: J(t) = ‖r(p(t))‖² + ‖t − t₀‖²_Q_t,
    t = ln p, minimized by a general-purpose optimizer (Nelder–Mead then BFGS, scipy) on
    the same kernel with Q_i held at the estimate's; the Laplace covariance in t is the
    inverse of ½ ∂²J/∂t², by central differences of J."""
    from scipy.optimize import minimize

    from bayesupdate.fem.examples import example, measured_dofs
    from bayesupdate.fem.parametric import Parameter
    from bayesupdate.kernel.residual import ResidualProblem
    from bayesupdate.measured import simulate

    base = example("planar-truss").assemble()
    model = base.with_parameters([Parameter(q.name, q.initial, 0.3, prior="lognormal")
                                  for q in base.parameters])
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(model, dofs, 5, truth={"E1": 0.8, "E2": 1.3}, sigma_omega=0.3376,
                    expected_mac=0.999, rng=np.random.default_rng(4))[0]
    res = update(model, test, method="gauss-newton")
    assert res.converged, res.reason
    problem = ResidualProblem(model, test, weighting=res.weighting)
    q = [m.q for m in problem.evaluate(res.estimate).modes]
    prior = model.prior

    def J(t):
        p = prior.to_p(t)
        return (problem.evaluate(p, jacobian=False, q_fixed=q).misfit
                + float(np.sum(prior.precision * (t - prior.center) ** 2)))

    t_hat = prior.to_t(res.estimate)
    ref = minimize(J, t_hat + 0.05, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    ref = minimize(J, ref.x, method="BFGS", options={"gtol": 1e-9})
    np.testing.assert_allclose(t_hat, ref.x, atol=2e-5)
    h = 1e-4
    H = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            H[i, j] = (J(t_hat + ei + ej) - J(t_hat + ei - ej) - J(t_hat - ei + ej)
                       + J(t_hat - ei - ej)) / (4 * h * h) / 2
    np.testing.assert_allclose(res.covariance_t, np.linalg.inv(H), rtol=2e-3)
    assert res.as_dict()["parameters"][0]["gaussian_in"] == "ln p"
