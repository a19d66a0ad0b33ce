"""Prior-data conflict (bayesupdate.estimate.conflict) against the linear Gaussian closed form."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.estimate.conflict import prior_conflict
from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.measured import TestModes
from bayesupdate.measured.covariance import frequency_covariance

K = np.array([4.0e4, 9.0e4])


def _linear(ratios, cov=0.1, kinds=("normal", "normal"), p0=(1.0, 1.0)):
    # K = diag(p_j k_j), M = I: eigenvalues p_j k_j linear in p, shapes fixed unit vectors;
    # with A1 eigenvalue variances the data-only estimate is lambda_E / k with variance
    # s2 / k^2, exactly (tests/estimate/test_constrained.py has the posterior's closed form)
    params = [Parameter(n, v, cov, prior=kd) for n, v, kd in zip("ab", p0, kinds)]
    dK = {"a": sp.diags([K[0], 0.0]), "b": sp.diags([0.0, K[1]])}
    base = sp.diags(K * np.asarray(p0))
    model = ParametricModel.from_matrices(base, sp.identity(2), params, dK=dK)
    lam_e = np.asarray(ratios) * K
    test = TestModes(np.sqrt(lam_e) / (2 * np.pi), np.eye(2), np.arange(2), sigma_omega=1.5,
                     expected_mac=0.99)
    return model, test, lam_e, frequency_covariance(test.omega, 1.5)


def test_z_is_the_closed_form_of_the_linear_gaussian_case():
    # z_j = (p_d - p0) / sqrt(sigma_p^2 + var_d): the prior predictive of the data-only
    # estimate (Box 1980); first order is exact here
    model, test, lam_e, s2 = _linear([1.07, 0.96])
    res = update_constrained(model, test, tol=1e-14, sigma_tol=0.0)
    z = (lam_e / K - 1.0) / np.sqrt(0.1**2 + s2 / K**2)
    np.testing.assert_allclose(res.prior_conflict.z, z, rtol=1e-8)
    np.testing.assert_allclose(res.prior_conflict.data_estimate, lam_e / K, rtol=1e-8)
    assert res.prior_conflict.conflicts == []
    assert res.as_dict()["prior_conflict"] == []


def test_a_prior_far_from_the_data_is_named():
    # the data say 1.5 (5 prior sigma out), the prior 1: a conflict on 'a' only
    model, test, lam_e, s2 = _linear([1.5, 1.02])
    res = update_constrained(model, test, tol=1e-14, sigma_tol=0.0)
    rows = res.as_dict()["prior_conflict"]
    assert [r["parameter"] for r in rows] == ["a"]
    assert rows[0]["z"] == pytest.approx((0.5) / np.sqrt(0.01 + s2[0] / K[0] ** 2), rel=1e-8)
    assert rows[0]["data_estimate"] == pytest.approx(1.5, rel=1e-8)
    assert "prior-data conflict: a (z = +" in res.prior_conflict.warning()


def test_z_follows_the_standard_normal_when_prior_and_data_agree():
    # Monte Carlo: p ~ prior, data ~ N(H p, I): z ~ N(0, 1) per parameter and D^2 ~ chi2(2).
    # 4000 draws: the sample mean is within 4 / sqrt(4000) = 0.063 of 0 and the variance
    # within 4 sqrt(2 / 4000) = 0.089 of 1 (4 sigma of their sampling errors)
    rng = np.random.default_rng(5)
    H = np.array([[50.0, 20.0], [20.0, 30.0]])        # data information
    P = np.array([4.0, 1.0])                          # prior precision
    L = np.linalg.cholesky(np.linalg.inv(H))
    zs, d2 = [], []
    for _ in range(4000):
        t = rng.normal(size=2) / np.sqrt(P)
        t_d = t + L @ rng.normal(size=2)
        t_map = np.linalg.solve(H + np.diag(P), H @ t_d)
        c = prior_conflict(["a", "b"], ["p", "p"], t_map, np.zeros(2), P, H)
        zs.append(c.z)
        d2.append(c.d2)
    zs = np.array(zs)
    assert np.all(np.abs(zs.mean(axis=0)) < 0.063)
    assert np.all(np.abs(zs.var(axis=0) - 1.0) < 0.089)
    assert abs(np.mean(d2) - 2.0) < 4 * 2.0 / np.sqrt(4000)


def test_an_uninformed_parameter_is_listed_apart_not_as_a_conflict():
    H = np.array([[1e4, 0.0], [0.0, 0.0]])
    c = prior_conflict(["a", "b"], ["p", "p"], np.array([0.1, 0.5]), np.zeros(2),
                       np.array([1.0, 1.0]), H)
    assert c.uninformed == ["b"] and np.isnan(c.z[1]) and c.conflicts == []
