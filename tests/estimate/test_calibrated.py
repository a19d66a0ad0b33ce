"""The calibrated (sandwich) covariance of bayesupdate.estimate.calibrated.

References: Alvin (1997) Eqs. 34, 36 and A1–A2; the sandwich is the delta
method through the stationarity condition g(p̂, y) = 0 (implicit function
theorem).  Finite-difference checks have stated tolerances from the step h; the
Monte Carlo checks compare variances with their sampling error (for N
independent estimates the sample variance has relative standard error
sqrt(2/(N − 1))).
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate.calibrated import (
    data_variances,
    residual_covariance_check,
    sandwich_covariance,
    sandwich_parts,
)
from bayesupdate.estimate.update import update
from bayesupdate.experiments.montecarlo import replicate_seeds
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import simulate

TRUTH = np.array([0.6, 1.4])
SIGMA_OMEGA = 0.3376  # rad/s, sqrt(0.1140) (Appendix)
EMAC = 0.999


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    return pm, pm.dofs.indices(measured_dofs("planar-truss"))


@pytest.fixture(scope="module")
def one(truss):
    pm, dofs = truss
    test = simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                    rng=np.random.default_rng(7))[0]
    res = update(pm, test, method="gauss-newton", tol=1e-12)
    assert res.converged, res.reason
    return pm, test, res


def _estimates(pm, dofs, n, seed, **cal):
    """N replicate estimates with their Eq. 36 and calibrated covariances."""
    est, lap, sand = [], [], []
    base = None
    for s in replicate_seeds(seed, n):
        test = simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                        rng=np.random.default_rng(s))[0]
        base = base or ResidualProblem(pm, test, weighting="flexibility")
        prob = base.with_test(test)
        res = update(pm, test, method="gauss-newton", problem=prob, keep_evaluation=False)
        assert res.converged, res.reason
        est.append(res.estimate)
        lap.append(np.diag(res.covariance))
        sand.append(np.diag(sandwich_covariance(pm, test, res.estimate, problem=prob, **cal)))
    return np.array(est), np.array(lap), np.array(sand)


def test_data_variances_follow_a1_a2(one):
    _, test, _ = one
    var_omega, var_phi = data_variances(test)
    np.testing.assert_allclose(var_omega, SIGMA_OMEGA**2)
    # A2 at the delivered (randomly scaled) shape: (1 - E[MAC]) |phi|^2 / (N_m - 1)
    expected = (1 - EMAC) * np.sum(test.shapes**2, axis=0) / (test.n_meas - 1)
    np.testing.assert_allclose(var_phi, expected, rtol=1e-14)


@pytest.mark.parametrize("weighting", ["flexibility", "flexibility-updated", "identity"])
def test_rebound_problem_evaluates_like_a_fresh_one(truss, weighting):
    """Sharing W's caches with new data changes no number beyond rounding.

    (With ``flexibility-updated`` the shared rigid-body basis was computed at
    another p: the same subspace in another basis, so W agrees to rounding,
    about 1e-11 of the largest residual component here.)
    """
    pm, dofs = truss
    a, b = (simulate(pm, dofs, 5, truth=TRUTH, sigma_omega=SIGMA_OMEGA, expected_mac=EMAC,
                     rng=np.random.default_rng(s))[0] for s in (1, 2))
    base = ResidualProblem(pm, a, weighting=weighting)
    base.evaluate(TRUTH)
    p = np.array([0.7, 1.2])
    got = base.with_test(b).evaluate(p)
    ref = ResidualProblem(pm, b, weighting=weighting).evaluate(p)
    for x, y in zip(got.modes, ref.modes):
        np.testing.assert_allclose(x.r, y.r, rtol=0, atol=1e-9 * np.abs(y.r).max())
        np.testing.assert_allclose(x.q, y.q, rtol=1e-9)
    np.testing.assert_allclose(got.gradient, ref.gradient, rtol=1e-8)


def test_batched_modes_equal_item_by_item(one):
    """The kernel treats modes independently, so perturbing all modes at once is exact."""
    pm, test, res = one
    a = sandwich_parts(pm, test, res.estimate, batch_modes=True)
    b = sandwich_parts(pm, test, res.estimate, batch_modes=False)
    np.testing.assert_allclose(a.data_jacobian, b.data_jacobian, rtol=1e-9, atol=1e-12 * np.abs(
        b.data_jacobian).max())
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9)


def test_finite_difference_step_is_converged(one):
    """Central differences: error O(h^2); h = 1e-2 and 1e-3 sigma agree to 1e-5."""
    pm, test, res = one
    a = sandwich_covariance(pm, test, res.estimate, h=1e-2)
    b = sandwich_covariance(pm, test, res.estimate, h=1e-3)
    np.testing.assert_allclose(a, b, rtol=1e-5)


def test_forward_differences_agree_with_central(one):
    """One-sided steps: relative truncation error ~ h sigma_phi/|phi_entry|.

    With A2, sigma_phi/|phi| = sqrt((1 - E[MAC])/(N_m - 1)) = 0.013 for the truss,
    so h = 1e-2 gives ~1.3e-4; the check allows 5 times that.
    """
    pm, test, res = one
    a = sandwich_covariance(pm, test, res.estimate, scheme="central")
    b = sandwich_covariance(pm, test, res.estimate, scheme="forward")
    bound = 1e-2 * np.sqrt((1 - EMAC) / (test.n_meas - 1))
    np.testing.assert_allclose(b, a, rtol=5 * bound)


def test_newton_curvature_is_the_derivative_of_g_with_q_held(one):
    """Ḡ(β = 1) + Q_p⁻¹ equals the finite-difference ∂g/∂p at fixed Q_i (affine model)."""
    pm, test, res = one
    a = sandwich_parts(pm, test, res.estimate, hold_q=True, curvature="newton")
    b = sandwich_parts(pm, test, res.estimate, hold_q=True, curvature="fd")
    np.testing.assert_allclose(b.curvature, a.curvature, rtol=1e-6)


def test_holding_q_is_a_second_order_change(one):
    """Recomputing Q_i from the perturbed data changes the covariance only at O(noise)."""
    pm, test, res = one
    held = sandwich_covariance(pm, test, res.estimate, hold_q=True)
    full = sandwich_covariance(pm, test, res.estimate, hold_q=False, curvature="fd")
    np.testing.assert_allclose(np.sqrt(np.diag(full)), np.sqrt(np.diag(held)), rtol=0.02)


def test_perfect_data_give_zero_covariance(truss):
    pm, dofs = truss
    test = simulate(pm, dofs, 5, truth=TRUTH, rng=np.random.default_rng(1))[0]
    res = update(pm, test, method="gauss-newton")
    np.testing.assert_array_equal(sandwich_covariance(pm, test, res.estimate), 0.0)


def test_prior_term_adds_the_prior_precision(one):
    pm, test, res = one
    from bayesupdate.fem.parametric import Parameter

    pri = pm.with_parameters([Parameter("E1", 1.0, 0.5), Parameter("E2", 1.0, 0.5)])
    parts = sandwich_parts(pri, test, res.estimate)
    with_prior = sandwich_covariance(pri, test, res.estimate, prior_term=True)
    A = np.linalg.inv(parts.curvature)
    expected = parts.covariance + A @ np.diag(1.0 / 0.5**2 * np.ones(2)) @ A.T
    np.testing.assert_allclose(with_prior, expected, rtol=1e-10)


def test_residual_covariance_is_rank_deficient_and_not_diagonal(one):
    """Why Eq. 36 is too narrow: C_i = Cov(R̂_i) has rank ≤ N_m + 1 of n_dof, not I."""
    pm, test, res = one
    chk = residual_covariance_check(sandwich_parts(pm, test, res.estimate), test)
    assert all(r <= test.n_meas + 1 for r in chk["rank"])
    assert all(t > 1.0 for t in chk["top_eigenvalues"][0][:1])
    # the correlations, not the variances, make the true spread larger than Eq. 36's
    assert max(chk["laplace_meat_ratio"]) > 1.2
    assert max(chk["diag_only_ratio"]) < 1.0


def test_sandwich_matches_the_empirical_covariance(truss):
    """60 replicates: empirical var / mean sandwich var within 3 standard errors of 1.

    The mean sandwich variance has a small spread itself (its per-replicate
    CV is a few %), so the sampling error of the ratio is dominated by the
    sample variance: relative s.e. sqrt(2/59) = 0.184.
    """
    pm, dofs = truss
    n = 60
    est, lap, sand = _estimates(pm, dofs, n, seed=2024)
    ratio = est.var(axis=0, ddof=1) / sand.mean(axis=0)
    se = np.sqrt(2.0 / (n - 1))
    assert np.all(np.abs(ratio - 1.0) < 3 * se), ratio
    # Eq. 36 underestimates the spread of E1 (expected variance ratio about 3)
    ratio_lap = est.var(axis=0, ddof=1) / lap.mean(axis=0)
    assert ratio_lap[0] > 1 + 3 * se, ratio_lap


@pytest.mark.slow
def test_sandwich_matches_the_empirical_covariance_large(truss):
    """400 replicates: relative s.e. of the variance ratio sqrt(2/399) = 0.071."""
    pm, dofs = truss
    n = 400
    est, lap, sand = _estimates(pm, dofs, n, seed=99)
    se = np.sqrt(2.0 / (n - 1))
    ratio = est.var(axis=0, ddof=1) / sand.mean(axis=0)
    assert np.all(np.abs(ratio - 1.0) < 3 * se), ratio
    ratio_lap = est.var(axis=0, ddof=1) / lap.mean(axis=0)
    assert np.all(ratio_lap > 1 + 3 * se), ratio_lap
