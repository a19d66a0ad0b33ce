"""The constrained (latent test mode) estimator, the default of update() (DESIGN §4c)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.estimate.constrained import ConstrainedError, latent_modes, update_constrained
from bayesupdate.estimate.eigensens import update_eigensensitivity
from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.measured import TestModes, simulate
from bayesupdate.measured.covariance import frequency_covariance
from bayesupdate.modal import solve_modes

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "studies"))
from consistency_at_scale import Structure, run_structure  # noqa: E402


def _truss(noise=True, seed=1):
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    kw = {"sigma_omega": 0.3376, "expected_mac": 0.999} if noise else {}
    test = simulate(model, dofs, 5, truth={"E1": 0.6, "E2": 1.4}, replicates=1,
                    rng=np.random.default_rng(seed), **kw)[0]
    return model, test


def test_default_method_is_constrained():
    model, test = _truss()
    res = update(model, test)
    assert res.method == "constrained" and res.converged
    assert res.goodness_of_fit is not None


def test_perfect_data_recover_the_truth():
    # noise-free data: the latent modes are the truth model's modes, J = 0 there
    model, test = _truss(noise=False)
    res = update_constrained(model, test)
    np.testing.assert_allclose(res.estimate, [0.6, 1.4], rtol=1e-9)
    assert res.misfit < 1e-18


@pytest.mark.parametrize("seed", [1, 2])
def test_same_optimum_as_the_eigensensitivity_peer(seed):
    # both minimize the same modal-data objective (eigen-solutions and MAC pairing there,
    # latent modes and continuation here): the estimates agree to a tiny fraction of sigma
    model, test = _truss(seed=seed)
    a = update_constrained(model, test, tol=1e-12, sigma_tol=0.0)
    b = update_eigensensitivity(model, test, tol=1e-12)
    assert a.converged and b.converged
    np.testing.assert_array_less(np.abs(a.estimate - b.estimate) / b.std, 1e-6)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6)
    assert a.objective == pytest.approx(b.objective, rel=1e-10)


def test_same_optimum_on_a_sparse_sensor_tower():
    # 576 DOFs, 96 sensors, 12 modes: the latent modes track without an eigen-solver
    pm = example("frame-tower", levels=8).assemble()
    dofs = pm.dofs.indices(measured_dofs("frame-tower", levels=8))
    rng = np.random.default_rng(3)
    truth = 1.0 + 0.2 * rng.uniform(-1, 1, pm.n_params)
    f1 = solve_modes(pm.stiffness(truth), pm.mass(truth), 1).frequencies_hz[0]
    test = simulate(pm, dofs, 12, truth=truth, sigma_omega=0.002 * 2 * np.pi * f1,
                    expected_mac=0.999, rng=rng)[0]
    a = update_constrained(pm, test)
    b = update_eigensensitivity(pm, test)
    assert a.converged and a.diagnostics.start.startswith("Ritz vectors")
    np.testing.assert_array_less(np.abs(a.estimate - b.estimate) / b.std, 1e-3)
    assert np.max(np.abs(a.estimate - truth) / a.std) < 4.0


def test_linear_gaussian_case_matches_the_closed_form():
    # K = diag(p_j k_j), M = I: the eigenvalues p_j k_j are linear in p and the shapes
    # (unit vectors) do not depend on p, so with Gaussian eigenvalue errors (A1 variances,
    # fixed by the data) and a Gaussian prior the posterior is exactly Gaussian:
    # mean (Q_p^-1 + A^T S^-1 A)^-1 (Q_p^-1 p0 + A^T S^-1 lambda_E), A = diag(k).
    k = np.array([4.0e4, 9.0e4])
    p0 = np.array([1.0, 1.0])
    cov = 0.1
    params = [Parameter("a", 1.0, cov), Parameter("b", 1.0, cov)]
    dK = {"a": sp.diags([k[0], 0.0]), "b": sp.diags([0.0, k[1]])}
    model = ParametricModel.from_matrices(sp.diags(k), sp.identity(2), params, dK=dK)
    lam_e = np.array([1.07, 0.96]) * k
    f = np.sqrt(lam_e) / (2 * np.pi)
    test = TestModes(f, np.eye(2), np.arange(2), sigma_omega=1.5, expected_mac=0.99)
    s2 = frequency_covariance(test.omega, 1.5)
    prec_p = 1.0 / (cov * p0) ** 2
    post_prec = prec_p + k**2 / s2
    mean = (prec_p * p0 + k * lam_e / s2) / post_prec
    res = update_constrained(model, test, tol=1e-14, sigma_tol=0.0)
    np.testing.assert_allclose(res.estimate, mean, rtol=1e-12)
    np.testing.assert_allclose(np.diag(res.covariance), 1.0 / post_prec, rtol=1e-10)


def test_incomplete_noise_model_is_refused_in_one_line():
    # E[MAC] without sigma_omega (sigma_omega alone is frequency-only data, accepted)
    model, test = _truss()
    with pytest.raises(ConstrainedError, match="expected_mac") as info:
        update(model, test.with_noise(None, 0.999))
    assert "gauss-newton" in str(info.value) and "\n" not in str(info.value)


def test_goodness_of_fit_rejects_a_model_that_cannot_fit():
    model, test = _truss()
    ok = update(model, test)
    assert ok.goodness_of_fit.p_value > 1e-3
    assert ok.goodness_of_fit.dof == pytest.approx(5 * 7 - 2, abs=0.01)
    wrong = update(model, test, fixed={"E1": 0.3})  # truth 0.6, held at half of it
    assert wrong.goodness_of_fit.p_value < 1e-6


def test_latent_modes_at_the_truth_are_the_model_modes():
    model, test = _truss(noise=False)
    fit = latent_modes(model, test, np.array([0.6, 1.4]))
    sol = solve_modes(model.stiffness([0.6, 1.4]), model.mass([0.6, 1.4]), 5)
    np.testing.assert_allclose(fit.eigenvalues, sol.eigenvalues, rtol=1e-10)
    M = model.mass([0.6, 1.4])
    mac = np.sum(fit.shapes * (M @ sol.shapes), axis=0) ** 2  # both mass-normalized
    np.testing.assert_allclose(mac, 1.0, atol=1e-10)


def _check_consistency(rec: dict, label: str) -> None:
    e = rec["estimators"][label]
    assert e["converged"] == e["replicates"]
    # bias: every parameter's mean z within 3 Monte Carlo standard errors of 0, and its
    # mean error in rms σ̂ within 3 of its own standard error
    assert e["max_abs_mean_z"] < 3.0 * e["bias_se"]
    assert np.all(np.abs(e["bias_sigma"]) < 3.0 * np.array(e["bias_sigma_se"]))
    # pooled 95 % coverage within 3 standard errors of 0.95
    assert abs(e["coverage95"] - 0.95) < 3.0 * e["coverage_se"]


def test_consistent_with_few_sensors_reduced():
    # 96-DOF space truss, 12 sensors (DESIGN §4c); the paper's residual estimator is
    # biased by tens of sigma on these same data (studies/consistency_at_scale.py)
    rec = run_structure(Structure("space-truss", 8, 6), {"constrained (default)": 12})
    _check_consistency(rec, "constrained (default)")


@pytest.mark.slow
@pytest.mark.parametrize("structure", [Structure("space-truss", 32, 6),
                                       Structure("frame-tower", 14, 12)])
def test_consistent_with_few_sensors(structure):
    rec = run_structure(structure, {"constrained (default)": 30})
    _check_consistency(rec, "constrained (default)")
