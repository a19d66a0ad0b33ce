"""The estimator: perfect-data recovery, Eq. 36, the prior limits, fixed parameters.

References: Table 1 and Eqs. 17–36 of Alvin (1997); DESIGN.md §2 (MAP prior).
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate.update import fix_parameters, update
from bayesupdate.fem.parametric import Parameter
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import TestModes
from tests.kernel_models import exact_modes, small_truss

MEAS = np.array([2, 5, 9, 12, 15, 17])
TRUTH = np.array([0.6, 1.4])


@pytest.fixture(scope="module")
def truss():
    pm = small_truss().assemble()
    return pm, exact_modes(pm, TRUTH, 4, MEAS)


@pytest.mark.parametrize("weighting", ["identity", "flexibility", "flexibility-updated"])
def test_gauss_newton_recovers_truth_on_perfect_data(truss, weighting):
    pm, test = truss
    res = update(pm, test, method="gauss-newton", weighting=weighting)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.estimate, TRUTH, rtol=1e-6)
    assert res.iterations <= 10


def test_basic_and_consistent_recover_truth_and_rank_as_in_table_2(truss):
    pm, test = truss
    basic = update(pm, test, method="basic", weighting="identity", max_iter=2000)
    cons = update(pm, test, method="consistent", beta=0.95, weighting="identity", max_iter=2000)
    gn = update(pm, test, method="gauss-newton", weighting="identity")
    for r in (basic, cons, gn):
        assert r.converged, r.reason
        np.testing.assert_allclose(r.estimate, TRUTH, rtol=1e-6)
    # Table 2: basic 180 : consistent 25 (ratio 7.2); here at least 4x, GN at least 10x.
    assert basic.iterations >= 4 * cons.iterations
    assert basic.iterations >= 10 * gn.iterations


def test_posterior_covariance_is_inverse_hessian_at_optimum(rng):
    """Eq. 36 = (½ ∂²J/∂p²)⁻¹ at the MAP, J with Q_i held at the MAP (Laplace)."""
    pm0 = small_truss().assemble()
    pm = pm0.with_parameters([Parameter("E_bottom", 1.0, 0.2), Parameter("E_diag", 1.0, 0.2)])
    clean = exact_modes(pm, TRUTH, 4, MEAS)
    noisy = TestModes(clean.frequencies_hz * (1 + 0.003 * rng.standard_normal(4)),
                      clean.shapes + 0.002 * rng.standard_normal(clean.shapes.shape),
                      clean.dofs, sigma_omega=0.05, expected_mac=0.999)
    res = update(pm, noisy, method="gauss-newton", weighting="flexibility", tol=1e-12)
    assert res.converged, res.reason
    prob = ResidualProblem(pm, noisy, weighting="flexibility")
    q = [m.q for m in prob.evaluate(res.estimate, jacobian=False).modes]
    prec = 1.0 / np.array([0.2, 0.2]) ** 2

    def half_J(p):
        dp = p - pm.initial
        return 0.5 * (prob.evaluate(p, jacobian=False, q_fixed=q).misfit + dp @ (prec * dp))

    h = 1e-4
    p = res.estimate
    H = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            H[i, j] = (half_J(p + ei + ej) - half_J(p + ei - ej) - half_J(p - ei + ej)
                       + half_J(p - ei - ej)) / (4 * h * h)
    np.testing.assert_allclose(res.covariance, np.linalg.inv(H), rtol=2e-3)


def test_tight_prior_keeps_parameters_at_prior_mean(truss):
    pm, test = truss
    tight = pm.with_parameters([Parameter("E_bottom", 1.0, 1e-9), Parameter("E_diag", 1.0, 1e-9)])
    res = update(tight, test, method="gauss-newton", weighting="identity")
    np.testing.assert_allclose(res.estimate, [1.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(res.std, [1e-9, 1e-9], rtol=1e-3)


def test_fixed_parameter_is_held(truss):
    pm, test = truss
    res = update(pm, test, fixed={"E_bottom": 0.6}, weighting="identity")
    assert res.names == ["E_diag"]
    np.testing.assert_allclose(res.estimate, [1.4], rtol=1e-6)


def test_non_converged_run_says_why(truss):
    pm, test = truss
    res = update(pm, test, method="basic", weighting="identity", max_iter=3)
    assert not res.converged
    assert "iteration limit" in res.reason


def test_result_dict_has_the_cli_fields(truss):
    pm, test = truss
    doc = update(pm, test).as_dict()
    for key in ("converged", "iterations", "method", "parameters", "posterior_covariance"):
        assert key in doc
    assert set(doc["parameters"][0]) >= {"name", "initial", "estimate", "std",
                                         "cov_pct_initial", "cov_pct_updated"}


def test_result_carries_tables_4_and_6_when_asked(truss):
    pm, test = truss
    res = update(pm, test, correlate=True)
    assert len(res.correlation_initial) == test.n_modes == len(res.correlation)
    assert max(abs(r.diff_pct) for r in res.correlation) < 1e-5
    assert max(abs(r.diff_pct) for r in res.correlation_initial) > 1.0
    doc = res.as_dict()
    assert doc["correlation"][0]["mac"] == pytest.approx(1.0, abs=1e-8)


def test_a_prepared_problem_with_fixed_parameters_is_refused_not_discarded(truss):
    pm, test = truss
    problem = ResidualProblem(pm, test, weighting="identity")
    with pytest.raises(ValueError, match="problem= is built on all"):
        update(pm, test, method="gauss-newton", fixed=["E_bottom"], problem=problem)
    held = fix_parameters(pm, {"E_bottom": 0.6})
    res = update(held, test, method="gauss-newton", weighting="identity",
                 problem=ResidualProblem(held, test, weighting="identity"))
    ref = update(pm, test, method="gauss-newton", weighting="identity",
                 fixed={"E_bottom": 0.6})
    np.testing.assert_allclose(res.estimate, ref.estimate, rtol=1e-12)
