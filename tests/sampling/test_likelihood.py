"""Log-posterior densities (bayesupdate.sampling.likelihood) against hand computations."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy import integrate

from bayesupdate.estimate.update import update
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured.covariance import frequency_covariance
from bayesupdate.measured.modes import TestModes
from bayesupdate.sampling.likelihood import LogPosterior, Prior

# ----------------------------------------------------------------- models
SPRINGS = np.array([1000.0, 800.0, 600.0, 400.0])  # N/m, ground-1, 1-2, 2-3, 3-4
MASSES = np.array([1.0, 1.5, 1.0, 0.8])  # kg
P_TRUE = np.array([1.05, 0.93])


def chain_stiffness(k: np.ndarray) -> np.ndarray:
    """Stiffness of a fixed-free spring chain: spring e joins mass e-1 (ground for e=0) to e."""
    n = k.size
    K = np.zeros((n, n))
    K[0, 0] += k[0]
    for e in range(1, n):
        K[np.ix_([e - 1, e], [e - 1, e])] += k[e] * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return K


def chain_model(prior_cov: float = 0.005) -> ParametricModel:
    """4-DOF spring–mass chain, K = p_a K_a + p_b K_b linear in p, M fixed (diagonal).

    p_a scales the two lower springs, p_b the two upper ones.
    """
    Ka = chain_stiffness(SPRINGS * np.array([1.0, 1.0, 0.0, 0.0]))
    Kb = chain_stiffness(SPRINGS * np.array([0.0, 0.0, 1.0, 1.0]))
    params = [Parameter("k_a", 1.0, prior_cov), Parameter("k_b", 1.0, prior_cov)]
    return ParametricModel.from_matrices(Ka + Kb, np.diag(MASSES), params,
                                         dK={"k_a": Ka, "k_b": Kb})


def chain_test(rng, *, dofs=None, sigma_rel: float = 0.01, expected_mac=None,
               shape_noise: float = 0.0) -> TestModes:
    """Test modes of the chain at P_TRUE: frequency noise N(0, σ_ω²), exact shapes (default)."""
    pm = chain_model()
    lam, phi = sla.eigh(pm.stiffness(P_TRUE, dense=True), pm.mass(dense=True))
    omega = np.sqrt(lam)
    sigma = sigma_rel * omega.min()
    noisy = omega + sigma * rng.standard_normal(omega.size)
    dofs = np.arange(pm.n_dof) if dofs is None else np.asarray(dofs)
    shapes = phi[dofs] + shape_noise * rng.standard_normal((dofs.size, omega.size))
    return TestModes(noisy / (2 * np.pi), shapes, dofs, sigma_omega=sigma,
                     expected_mac=expected_mac)


def closed_form_posterior(pm: ParametricModel, test: TestModes):
    """Exact Gaussian posterior of the residual density when R is linear in p and Q fixed.

    R̂_i(p) = Q_i^{-1/2} (K(p) − λ_i M) φ̃_i = â_i + B̂_i p with φ̃_i the unit-norm
    test shape (all DOFs measured) and Q_i = diag(q_λ,i (M φ̃_i)²) (Eq. 34 with
    no shape noise, W = I), floored at 1e-6 max as the kernel does.
    Precision H = Σ B̂ᵀB̂ + Q_p⁻¹; mean H⁻¹ (Q_p⁻¹ p₀ − Σ B̂ᵀâ).
    """
    prec = pm.prior.precision_p
    Ka = pm.stiffness_derivatives(dense=True)
    K0 = pm.stiffness(np.zeros(2), dense=True)
    M = pm.mass(dense=True)
    ql = frequency_covariance(test.omega, test.sigma_omega)
    H = np.diag(prec)
    g = prec * pm.initial
    for i, lam in enumerate(test.eigenvalues):
        phi = test.shapes[:, i] / np.linalg.norm(test.shapes[:, i])
        q = ql[i] * (M @ phi) ** 2
        q = np.maximum(q, 1e-6 * q.max())
        a = (K0 - lam * M) @ phi / np.sqrt(q)
        B = np.column_stack([Kj @ phi for Kj in Ka]) / np.sqrt(q)[:, None]
        H += B.T @ B
        g -= B.T @ a
    return np.linalg.solve(H, g), np.linalg.inv(H), H


# ------------------------------------------------------------------ tests
def test_residual_logpost_is_hand_computed_minus_half_J(rng):
    pm, test = chain_model(), chain_test(rng)
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"), "residual")
    p = np.array([1.02, 0.97])
    M = pm.mass(dense=True)
    K = pm.stiffness(p, dense=True)
    ql = frequency_covariance(test.omega, test.sigma_omega)
    misfit = logdet = 0.0
    for i, lam in enumerate(test.eigenvalues):
        phi = test.shapes[:, i] / np.linalg.norm(test.shapes[:, i])
        q = ql[i] * (M @ phi) ** 2
        q = np.maximum(q, 1e-6 * q.max())
        r = (K - lam * M) @ phi
        misfit += np.sum(r**2 / q)
        logdet += np.sum(np.log(q))
    prior = np.sum((p - 1.0) ** 2) / 0.005**2
    J = misfit + prior
    assert lp(p) == pytest.approx(-0.5 * J - 0.5 * logdet, rel=1e-12)
    no_det = LogPosterior(lp.problem, "residual", logdet_q=False)
    assert no_det(p) == pytest.approx(-0.5 * J, rel=1e-12)
    t = lp.terms(p)
    assert t["misfit"] == pytest.approx(misfit, rel=1e-12)
    assert t["prior"] == pytest.approx(prior, rel=1e-12)


def test_q_held_at_map_drops_the_constant_logdet(rng):
    pm, test = chain_model(), chain_test(rng)
    prob = ResidualProblem(pm, test, weighting="identity")
    est = update(pm, test, method="gauss-newton", weighting="identity").estimate
    lp_map = LogPosterior(prob, "residual", q="map", q_at=est)
    lp_eq = LogPosterior(prob, "residual", q="eq34", logdet_q=False)
    # here Q_i depends on M and the data only, so both are the same function of p
    for p in (est, np.array([1.01, 0.95]), np.array([0.9, 1.1])):
        assert lp_map(p) == pytest.approx(lp_eq(p), rel=1e-12)
    with pytest.raises(ValueError, match="q_at"):
        LogPosterior(prob, "residual", q="map")
    with pytest.raises(ValueError, match="constant"):
        LogPosterior(prob, "residual", q="map", q_at=est, logdet_q=True)
    with pytest.raises(ValueError, match="unknown"):
        LogPosterior(prob, "nonsense")


def test_exact_case_is_the_closed_form_gaussian(rng):
    """K linear in p, all DOFs measured, frequency noise only: log π is exactly quadratic."""
    pm, test = chain_model(), chain_test(rng)
    mu, C, H = closed_form_posterior(pm, test)
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"), "residual")
    P = mu + rng.standard_normal((20, 2)) * 5 * np.sqrt(np.diag(C))
    d = P - mu
    exact = -0.5 * np.einsum("ni,ij,nj->n", d, H, d)
    got = lp.batch(P) - lp(mu)
    np.testing.assert_allclose(got, exact, rtol=1e-9, atol=1e-9)
    res = update(pm, test, method="gauss-newton", weighting="identity")
    np.testing.assert_allclose(res.estimate, mu, rtol=1e-9)
    np.testing.assert_allclose(res.covariance, C, rtol=1e-8)  # Eq. 36 is exact here
    np.testing.assert_allclose(res.covariance_gn, C, rtol=1e-8)


def test_support_and_batch(rng):
    pm, test = chain_model(), chain_test(rng)
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity"))
    assert lp(np.array([0.0, 1.0])) == -np.inf
    assert lp(np.array([1.0, -0.2])) == -np.inf
    assert lp(np.array([np.nan, 1.0])) == -np.inf
    out = lp.batch(np.array([[1.0, 1.0], [-1.0, 1.0], [1.01, 0.99]]))
    assert out.shape == (3,)
    assert np.isfinite(out[0]) and out[1] == -np.inf and np.isfinite(out[2])
    assert out[0] == pytest.approx(lp(np.array([1.0, 1.0])), rel=1e-14)
    with pytest.raises(ValueError, match="shape"):
        lp(np.ones(3))
    # a parameter declared not positive may go below zero
    free = pm.with_parameters([Parameter("k_a", 1.0, 0.005, positive=False),
                               Parameter("k_b", 1.0, 0.005)])
    lp_free = LogPosterior(ResidualProblem(free, test, weighting="identity"))
    assert np.isfinite(lp_free(np.array([-0.1, 1.0])))


def test_marginal_adds_logdet_and_matches_numerical_integration(rng):
    """φ_o of one unmeasured DOF integrated numerically equals the closed-form marginal."""
    pm = chain_model()
    test = chain_test(rng, dofs=[0, 1, 3]).select([0, 1])
    prob = ResidualProblem(pm, test, weighting="identity", backend="dense")
    lp_r = LogPosterior(prob, "residual")
    lp_m = LogPosterior(prob, "residual-marginal")
    ps = [np.array([1.0, 1.0]), np.array([1.03, 0.95])]
    for p in ps:
        ev = prob.evaluate(p, jacobian=False, logdet=True)
        assert lp_m(p) - lp_r(p) == pytest.approx(
            -0.5 * sum(m.logdet_N for m in ev.modes), rel=1e-10)

    def log_integral(p):
        ev = prob.evaluate(p, jacobian=False)
        K, M = pm.stiffness(p, dense=True), pm.mass(dense=True)
        total = 0.0
        for mode in ev.modes:
            q, lam = mode.q, mode.eigenvalue
            Zh = (K - lam * M) / np.sqrt(q)[:, None]
            phi_m = mode.phi[[0, 1, 3]]
            zo, fixed = Zh[:, 2], Zh[:, [0, 1, 3]] @ phi_m
            x0 = mode.phi[2]
            rmin = fixed + zo * x0
            width = 1.0 / np.linalg.norm(zo)

            def f(x, zo=zo, fixed=fixed, rmin=rmin):
                r = fixed + zo * x
                return np.exp(-0.5 * (r @ r - rmin @ rmin))

            val, _ = integrate.quad(f, x0 - 12 * width, x0 + 12 * width, epsabs=0, epsrel=1e-11)
            total += np.log(val) - 0.5 * rmin @ rmin - 0.5 * np.sum(np.log(q))
        return total - 0.5 * lp_m.prior.penalty(p)

    # equal up to the constant (2π)^{n_o/2} per mode: compare differences
    assert lp_m(ps[1]) - lp_m(ps[0]) == pytest.approx(log_integral(ps[1]) - log_integral(ps[0]),
                                                      rel=1e-8, abs=1e-8)


def test_marginal_logdet_agrees_between_backends(rng):
    pm = chain_model()
    test = chain_test(rng, dofs=[0, 1, 3])
    p = np.array([1.02, 0.96])
    vals = [LogPosterior(ResidualProblem(pm, test, weighting="identity", backend=b),
                         "residual-marginal")(p) for b in ("dense", "sparse")]
    assert vals[0] == pytest.approx(vals[1], rel=1e-9)


def test_modal_likelihood_hand_computed(rng):
    pm = chain_model()
    test = chain_test(rng, expected_mac=0.995, shape_noise=0.01)
    lp = LogPosterior(ResidualProblem(pm, test), "modal")
    assert lp.n_model_modes == 4
    p = np.array([1.03, 0.9])
    lam, phi = sla.eigh(pm.stiffness(p, dense=True), pm.mass(dense=True))
    # well separated modes: pairing is the identity
    ql = frequency_covariance(test.omega, test.sigma_omega)
    freq = np.sum((test.eigenvalues - lam) ** 2 / ql)
    shapes = test.shapes / np.linalg.norm(test.shapes, axis=0)
    s2 = (1 - 0.995) / (test.n_meas - 1)
    shape = 0.0
    for i in range(4):
        alpha = phi[:, i] @ shapes[:, i] / (phi[:, i] @ phi[:, i])
        shape += np.sum((shapes[:, i] - alpha * phi[:, i]) ** 2) / s2
    prior = np.sum((p - 1.0) ** 2) / 0.005**2
    assert lp(p) == pytest.approx(-0.5 * (freq + shape + prior), rel=1e-9)
    t = lp.terms(p)
    assert t["frequency"] == pytest.approx(freq, rel=1e-9)
    assert t["shape"] == pytest.approx(shape, rel=1e-9)


def test_modal_options(rng):
    pm = chain_model()
    test = chain_test(rng)  # sigma_omega only: frequency term alone
    lp = LogPosterior(ResidualProblem(pm, test), "modal")
    assert lp.terms(P_TRUE)["shape"] == 0.0
    assert lp.describe()["shape_term"] == "off"
    perfect = test.with_noise(None, None)
    with pytest.raises(ValueError, match="sigma_omega"):
        LogPosterior(ResidualProblem(pm, perfect), "modal")
    with pytest.raises(ValueError, match="expected_mac"):
        LogPosterior(ResidualProblem(pm, test.with_noise(0.1, 1.0)), "modal")
    with pytest.raises(ValueError, match="fewer"):
        LogPosterior(ResidualProblem(pm, test), "modal", n_model_modes=2)


def test_modal_equals_zero_misfit_at_truth_for_exact_data():
    pm = chain_model()
    lam, phi = sla.eigh(pm.stiffness(P_TRUE, dense=True), pm.mass(dense=True))
    test = TestModes(np.sqrt(lam) / (2 * np.pi), -3.0 * phi, np.arange(4), sigma_omega=0.05,
                     expected_mac=0.99)
    lp = LogPosterior(ResidualProblem(pm, test), "modal")
    t = lp.terms(P_TRUE)
    assert t["frequency"] < 1e-12 * np.sum(lam**2)
    assert t["shape"] == pytest.approx(0.0, abs=1e-9)


def test_failed_kernel_gives_minus_inf_and_is_counted():
    """An unmeasured DOF with no stiffness and no mass: the projection is singular."""
    K = chain_stiffness(SPRINGS[:3])
    Kf, Mf = np.zeros((4, 4)), np.zeros((4, 4))
    Kf[:3, :3], Mf[:3, :3] = K, np.diag(MASSES[:3])
    pm = ParametricModel.from_matrices(Kf, Mf, [Parameter("k", 1.0, 0.1)], dK={"k": Kf})
    lam, phi = sla.eigh(K, np.diag(MASSES[:3]))
    test = TestModes(np.sqrt(lam[:2]) / (2 * np.pi), phi[:, :2], [0, 1, 2])
    lp = LogPosterior(ResidualProblem(pm, test, weighting="identity", backend="dense"))
    assert lp(np.array([1.0])) == -np.inf
    assert lp.n_failed == 1
    assert "singular" in lp.last_error


def test_prior_from_model_and_describe(rng):
    pm = chain_model(prior_cov=0.1)
    pr = Prior.from_model(pm)
    np.testing.assert_allclose(pr.precision, [100.0, 100.0])
    assert pr.penalty(np.array([1.1, 1.0])) == pytest.approx(1.0)
    lp = LogPosterior.build(pm, chain_test(rng), "residual", weighting="identity")
    d = lp.describe()
    assert d["kind"] == "residual" and "no Jacobian" in d["parameterization"]
    u = lp.unconstrained().describe()
    assert "log p for k_a, k_b" in u["parameterization"] and u["kind"] == "residual"
    assert d["q"] == "eq34" and d["logdet_q"] == "True"


@pytest.mark.parametrize("name", ["planar-truss", "ladder-frame"])
def test_modal_dense_path_equals_solve_modes(name, rng):
    # the one-call LAPACK path (rigid modes counted once: 3 on the free planar truss, 6 on
    # the free-free ladder frame) against the general eigen-solver, around the truth
    from bayesupdate.fem.examples import example, measured_dofs
    from bayesupdate.measured import simulate

    pm = example(name).assemble()
    dofs = pm.dofs.indices(measured_dofs(name))
    truth = np.exp(0.1 * rng.standard_normal(pm.n_params))
    test = simulate(pm, dofs, 5, truth=truth, sigma_omega=0.3, expected_mac=0.999,
                    rng=rng)[0]
    problem = ResidualProblem(pm, test)
    fast = LogPosterior(problem, "modal")
    general = LogPosterior(problem, "modal", dense_threshold=0)
    assert fast.density.dense and not general.density.dense
    assert fast.density.n_rigid == (6 if name == "ladder-frame" else 3)
    for _ in range(4):
        p = truth * np.exp(0.05 * rng.standard_normal(pm.n_params))
        a, b = fast.terms(p), general.terms(p)
        for key in ("frequency", "shape"):
            assert a[key] == pytest.approx(b[key], rel=1e-8, abs=1e-9), key


def _grillage_case(tmp_path):
    from bayesupdate.io.casefile import load_case_any
    from tests.grillage import write_case

    spec = load_case_any(write_case(tmp_path))
    return spec.model, spec.test, 6


def _stick_case(tmp_path):
    from bayesupdate.io.nastran import read_bdf_model
    from bayesupdate.measured import simulate
    from tests.io.test_nastran_reference import deck, stick_bulk

    specs = [("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]
    pm = read_bdf_model(deck(tmp_path, stick_bulk(12), "stick.bdf"),
                        parameters=specs).assemble()
    meas = pm.dofs.indices([(g, lab) for g in range(2, 14) for lab in ("uy", "uz")])
    test = simulate(pm, meas, 4, truth={"EI1": 0.8, "EI2": 1.15}, sigma_omega=0.05,
                    expected_mac=0.999, rng=3)[0]
    return pm, test, 0


@pytest.mark.parametrize("case", [_grillage_case, _stick_case], ids=["lumped", "offsets"])
def test_modal_dense_path_condenses_massless_coordinates(case, tmp_path, rng):
    """Massless coordinates of M condensed out: the general eigen-solver's answer.

    ``lumped``: a CBAR grillage under lumped mass (every rotation a zero row of
    M, six rigid-body modes).  ``offsets``: the massless stick of
    tests/io/test_nastran_reference.py (CONM2s at offsets without inertia: a
    positive diagonal, yet M singular on 36 directions).
    """
    model, test, n_rigid = case(tmp_path)
    problem = ResidualProblem(model, test)
    fast = LogPosterior(problem, "modal")
    general = LogPosterior(problem, "modal", dense_threshold=0)
    assert fast.density.dense and not general.density.dense
    assert fast.density.n_rigid == n_rigid and fast.density.n_massless > 0
    for _ in range(4):
        p = model.initial * np.exp(0.05 * rng.standard_normal(model.n_params))
        K, M = model.stiffness(p, dense=True), model.mass(p, dense=True)
        lam_a, phi_a = fast.density._dense_modes(K, M)  # not None: no fallback here
        lam_b, phi_b = general.density.model_modes(p)
        np.testing.assert_allclose(lam_a, lam_b, rtol=1e-9)
        # each shape an eigenvector on every DOF (the condensed ones too), M-orthonormal;
        # not compared vector by vector: the grillage's lambda_8 is one of a repeated pair
        res = K @ phi_a - M @ phi_a * lam_a
        assert np.linalg.norm(res, axis=0).max() <= 1e-9 * np.linalg.norm(K, 2) * np.abs(
            phi_a).max()
        np.testing.assert_allclose(phi_a.T @ M @ phi_a, np.eye(lam_a.size), atol=1e-10)
        a, b = fast.terms(p), general.terms(p)
        for key in ("frequency", "shape"):
            assert a[key] == pytest.approx(b[key], rel=1e-8, abs=1e-9), key
