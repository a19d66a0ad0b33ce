"""The residual kernel against its defining equations and finite differences.

References: Eq. 12 (projection normal equations), Eq. 16 (B), Eq. 26 (c),
Eq. 28 (Ḡ is the Newton Hessian of the misfit when Q_i is held fixed and K, M
are affine in p), DESIGN.md §2 (variable-projection Jacobian B̂ − Ẑ_o d).
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import TestModes
from tests.kernel_models import exact_modes, small_truss

MEAS = [2, 5, 9, 12, 15, 17]  # global DOF indices of the 20-DOF truss


def _problem(weighting="identity", backend="dense", noisy=True, free=True, meas=MEAS):
    # M^½ on a large (sparse) model needs a lumped mass: use one throughout for that weighting
    pm = small_truss(free=free, lumped=weighting == "mass-flexibility").assemble()
    test = exact_modes(pm, np.array([0.8, 1.25]), 4, np.array(meas))
    if noisy:
        test = TestModes(test.frequencies_hz * [1.01, 0.99, 1.0, 1.02],
                         test.shapes + 0.01, test.dofs, sigma_omega=0.3, expected_mac=0.99)
    return pm, ResidualProblem(pm, test, weighting=weighting, backend=backend)


@pytest.mark.parametrize("weighting", ["identity", "flexibility", "mass-flexibility"])
@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_projection_is_orthogonal(weighting, backend):
    """Z_oᵀ Wᵀ Q⁻¹ R̄ = 0 at the projection (Eq. 24's premise)."""
    pm, prob = _problem(weighting, backend)
    ev = prob.evaluate(np.array([1.1, 0.9]), jacobian=False)
    w = prob.weight(ev.p)
    K, M = pm.stiffness(ev.p, dense=True), pm.mass(ev.p, dense=True)
    for mode in ev.modes:
        Z = K - mode.eigenvalue * M
        grad = Z[:, prob.o].T @ w.apply_T(mode.residual / mode.q)
        scale = np.abs(Z[:, prob.o]).max() * np.abs(w.apply_T(mode.residual / mode.q)).max()
        assert np.abs(grad).max() < 1e-9 * scale


@pytest.mark.parametrize("weighting", ["identity", "flexibility"])
def test_dense_and_sparse_backends_agree(weighting):
    _, dense = _problem(weighting, "dense")
    _, sparse = _problem(weighting, "sparse")
    p = np.array([1.2, 0.7])
    a, b = dense.evaluate(p), sparse.evaluate(p)
    for ma, mb in zip(a.modes, b.modes):
        np.testing.assert_allclose(ma.q, mb.q, rtol=1e-7)
        np.testing.assert_allclose(ma.r, mb.r, rtol=1e-6, atol=1e-9 * np.abs(ma.r).max())
        np.testing.assert_allclose(ma.jac, mb.jac, rtol=1e-6, atol=1e-9 * np.abs(ma.jac).max())
        np.testing.assert_allclose(ma.c, mb.c, rtol=1e-6, atol=1e-9 * np.abs(ma.c).max())


def _fd(fun, p, h=1e-6):
    cols = []
    for j in range(p.size):
        e = np.zeros_like(p)
        e[j] = h * max(1.0, abs(p[j]))
        cols.append((fun(p + e) - fun(p - e)) / (2 * e[j]))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("weighting", ["identity", "flexibility"])
@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_jacobians_match_finite_differences(weighting, backend):
    pm, prob = _problem(weighting, backend)
    p = np.array([1.15, 0.85])
    base = prob.evaluate(p)
    q = [m.q for m in base.modes]
    w = prob.weight(p)
    for i, mode in enumerate(base.modes):
        phi = mode.phi

        def r_fixed_phi(pp, i=i, phi=phi):  # R̂ at fixed φ: derivative is B̂ (Eq. 16)
            Z = pm.stiffness(pp, dense=True) - base.modes[i].eigenvalue * pm.mass(pp, dense=True)
            return w.apply(Z @ phi) / np.sqrt(q[i])

        def r_projected(pp, i=i):  # projected R̂ with Q fixed: derivative is the Jacobian
            return prob.evaluate(pp, jacobian=False, q_fixed=q).modes[i].r

        def c_fun(pp, i=i, phi=phi):  # Ẑ_oᵀ R̂ at fixed φ: derivative is c (Eq. 26)
            Z = pm.stiffness(pp, dense=True) - base.modes[i].eigenvalue * pm.mass(pp, dense=True)
            A = w.apply(Z) / np.sqrt(q[i])[:, None]
            return A[:, prob.o].T @ (A @ phi)

        for got, fun in ((mode.B, r_fixed_phi), (mode.jac, r_projected), (mode.c, c_fun)):
            ref = _fd(fun, p)
            assert np.abs(got - ref).max() < 1e-6 * np.abs(ref).max()


def test_beta_one_curvature_is_the_newton_hessian():
    """Ḡ(β = 1) = ½ ∂²(Σ R̂ᵀR̂)/∂p² with Q_i fixed (Eq. 28; K affine in p)."""
    _, prob = _problem("flexibility", "dense")
    p = np.array([1.1, 0.9])
    base = prob.evaluate(p)
    q = [m.q for m in base.modes]

    def half_grad(pp):
        ev = prob.evaluate(pp, q_fixed=q)
        return ev.gradient

    ref = _fd(half_grad, p, h=1e-5)
    ref = 0.5 * (ref + ref.T)
    got = base.hessian("consistent", 1.0)
    assert np.abs(got - ref).max() < 1e-5 * np.abs(ref).max()
    # and it differs from the Gauss-Newton and basic curvatures away from zero residual
    assert np.abs(base.hessian("gauss-newton") - got).max() > 1e-3 * np.abs(ref).max()


def test_gradient_matches_misfit_derivative():
    _, prob = _problem("identity", "dense")
    p = np.array([0.95, 1.1])
    base = prob.evaluate(p)
    q = [m.q for m in base.modes]
    ref = _fd(lambda pp: np.array(prob.evaluate(pp, jacobian=False, q_fixed=q).misfit), p)
    np.testing.assert_allclose(base.gradient, 0.5 * ref, rtol=1e-6)


def test_perfect_data_has_zero_residual_at_truth():
    pm = small_truss().assemble()
    truth = np.array([0.8, 1.25])
    test = exact_modes(pm, truth, 4, np.array(MEAS))
    for weighting in ("identity", "flexibility"):
        ev = ResidualProblem(pm, test, weighting=weighting).evaluate(truth, jacobian=False)
        assert ev.misfit < 1e-18 * ResidualProblem(pm, test, weighting=weighting).evaluate(
            np.array([1.0, 1.0]), jacobian=False).misfit + 1e-20


def test_shape_scale_and_sign_do_not_matter():
    pm, prob = _problem("identity", "dense")
    t = prob.test
    flipped = TestModes(t.frequencies_hz, t.shapes * np.array([-3.0, 0.2, 5.0, -1.0]), t.dofs,
                        sigma_omega=t.sigma_omega, expected_mac=t.expected_mac)
    a = prob.evaluate(np.array([1.1, 0.9]), jacobian=False).misfit
    b = ResidualProblem(pm, flipped).evaluate(np.array([1.1, 0.9]), jacobian=False).misfit
    assert a == pytest.approx(b, rel=1e-8)  # rounding through the Cholesky solves


def test_all_dofs_measured_needs_no_projection():
    pm = small_truss(free=False).assemble()
    dofs = np.arange(pm.n_dof)
    test = exact_modes(pm, np.array([0.9, 1.1]), 3, dofs, skip_rigid=False)
    ev = ResidualProblem(pm, test).evaluate(np.array([0.9, 1.1]))
    assert ev.misfit < 1e-16
    assert ev.modes[0].c.shape == (0, 2)


@pytest.mark.parametrize("backend", ["dense", "sparse"])
@pytest.mark.parametrize("weighting", ["identity", "flexibility"])
def test_logdet_of_projection_normal_matrix(backend, weighting):
    pm, prob = _problem(weighting, backend, free=False, meas=[2, 5, 9, 12, 14])
    p = np.array([1.05, 0.95])
    ev = prob.evaluate(p, jacobian=False, logdet=True)
    K, M = pm.stiffness(p, dense=True), pm.mass(p, dense=True)
    W = np.eye(pm.n_dof) if weighting == "identity" else np.linalg.inv(pm.stiffness(dense=True))
    for mode in ev.modes:
        A = W @ (K - mode.eigenvalue * M) / np.sqrt(mode.q)[:, None]
        Ao = A[:, prob.o]
        ref = np.linalg.slogdet(Ao.T @ Ao)[1]
        assert mode.logdet_N == pytest.approx(ref, rel=1e-8, abs=1e-8)


@pytest.mark.parametrize("weighting", ["identity", "flexibility"])
def test_sparse_backend_is_accurate_near_resonance(weighting):
    """Sparse and dense kernels agree on an ill-conditioned frame (mm and rad units).

    At a noisy test eigenvalue Z = K − λM of the frame tower is nearly singular
    (cond ≈ 1e11), so a null-space basis Z⁻¹E_m taken column by column loses
    about 5 digits (before the basis change T of ``_ModeFactor`` the misfit
    differed by 2e-4 relative and jittered by 0.5 under 1e-8 steps).  The dense
    normal-equation kernel is the reference; the misfit must be smooth too.
    """
    from bayesupdate.fem.examples import example, measured_dofs
    from bayesupdate.measured import draw_noisy_modes
    from bayesupdate.modal import solve_modes

    pm = example("frame-tower", levels=8).assemble()
    dofs = pm.dofs.indices(measured_dofs("frame-tower", levels=8))
    truth = np.array([1.05, 0.91, 0.82, 0.81, 1.13, 1.17, 1.04, 1.09, 1.02])
    sol = solve_modes(pm.stiffness(truth), pm.mass(truth), 8)
    sigma = 0.002 * 2 * np.pi * sol.frequencies_hz[0]
    ((f, shapes),) = draw_noisy_modes(sol.frequencies_hz, sol.shapes[dofs], sigma_omega=sigma,
                                      expected_mac=0.999, rng=3)
    test = TestModes(f, shapes, dofs, sigma_omega=sigma, expected_mac=0.999)
    dense = ResidualProblem(pm, test, weighting=weighting, backend="dense", dense_max=10**4)
    sparse = ResidualProblem(pm, test, weighting=weighting, backend="sparse")
    a, b = dense.evaluate(truth), sparse.evaluate(truth)
    assert abs(a.misfit - b.misfit) < 1e-8 * a.misfit
    np.testing.assert_allclose(b.gradient, a.gradient, rtol=1e-4,
                               atol=1e-6 * np.abs(a.gradient).max())
    q = [m.q for m in b.modes]
    e = np.zeros(truth.size)
    e[0] = 1e-7
    up = sparse.evaluate(truth + e, jacobian=False, q_fixed=q).misfit
    down = sparse.evaluate(truth - e, jacobian=False, q_fixed=q).misfit
    ref = dense.evaluate(truth + e, jacobian=False, q_fixed=q).misfit - \
        dense.evaluate(truth - e, jacobian=False, q_fixed=q).misfit
    assert abs((up - down) - ref) < 1e-3 * abs(ref) + 1e-9 * a.misfit
