"""Lognormal priors: the modal-data estimators work in ln p (DESIGN §4e)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.estimate.eigensens import update_eigensensitivity
from bayesupdate.estimate.update import update
from bayesupdate.fem.dofs import ModelError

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


def test_the_residual_estimators_refuse_a_lognormal_prior_in_one_line():
    model, test, _, _ = _linear([1.1, 0.9], kinds=("lognormal", "normal"))
    with pytest.raises(ModelError, match="lognormal prior on a needs a modal-data") as info:
        update(model, test, method="gauss-newton")
    assert "\n" not in str(info.value)
