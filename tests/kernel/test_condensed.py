"""The condensed projection (bayesupdate.kernel.condensed) against the dense normal-equation path.

Reference: the dense path of ``ResidualProblem`` (``backend="dense"``), which
solves Eq. 12 through N = Ẑ_oᵀẐ_o; the condensed path solves the same least
squares through the Schur complement of Z_oo and a saddle system of the
measured size (module docstring of bayesupdate.kernel.condensed).  Both are exact
algorithms, so they must agree to rounding: misfit, Eq. 34 variances Q_i,
expanded shapes and log det N to ~1e-10 relative on the three built-in
examples, four weightings, perfect and noisy data.  Where the dense path itself
is off by more (the normal equations square cond(Ẑ_o): W = I on the truss,
2e-10), a QR least-squares computation of the same predictor–corrector
decides, and the condensed path must match it to 1e-10.

The whitened residual R̂ is compared norm-wise against the size of the terms
that cancel in it, ‖Q^{-½} W Z_m φ_m‖ (a residual is only determined to
ε·cond·‖data‖ by any method: on the ladder frame with W = I the two paths and a
QR least-squares reference differ by 1e-7 relative to ‖R̂‖ itself).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.kernel.condensed import CondensedStack
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.measured import TestModes, simulate
from bayesupdate.sampling.likelihood import LogPosterior

SIGMA_OMEGA = float(np.sqrt(0.1140))  # rad/s (Appendix)
N_MODES = {"planar-truss": 5, "ladder-frame": 14, "shear-building": 2}
WEIGHTINGS = ("identity", "flexibility", "flexibility-updated", "mass-flexibility")
_CACHE: dict = {}


def _case(name: str, noisy: bool):
    """Model, test data at a known truth and an evaluation point (cached per module)."""
    key = (name, noisy)
    if key not in _CACHE:
        pm = example(name).assemble()
        dofs = pm.dofs.indices(measured_dofs(name))
        truth = pm.initial * (1.0 + 0.1 * np.sin(np.arange(pm.n_params) + 1.0))
        test = simulate(pm, dofs, N_MODES[name], truth=truth,
                        sigma_omega=SIGMA_OMEGA if noisy else None,
                        expected_mac=0.999 if noisy else None, rng=2024)[0]
        _CACHE[key] = (pm, test, truth * 1.03)
    return _CACHE[key]


def _pair(name, noisy, weighting):
    pm, test, p = _case(name, noisy)
    dense = ResidualProblem(pm, test, weighting=weighting, backend="dense")
    cond = ResidualProblem(pm, test, weighting=weighting, backend="condensed")
    return pm, dense, cond, p


def _reference(prob, p):
    """Σ_i R̂ᵀR̂, the Eq. 34 Q_i and φ_i by QR least squares on the whitened operator.

    The arbiter when the two fast paths differ by more than 1e-10: the normal
    equations of the dense path lose accuracy as cond(Ẑ_o)² (W = I on the truss).
    """
    w = prob.weight(p)
    K, M = prob.model.stiffness(p, dense=True), prob.model.mass(p, dense=True)
    W = np.eye(prob.model.n_dof) if w.is_identity else w.dense
    m, o = prob.m, prob.o
    total, qs, phis = 0.0, [], []
    for i, lam in enumerate(prob.lam):
        WZ, WM = W @ (K - lam * M), W @ M
        phim = prob.phi_m[:, i]

        def proj(q, F, WZ=WZ):
            A = WZ / np.sqrt(q)[:, None]
            Qo, Ro = sla.qr(A[:, o], mode="economic", check_finite=False)
            x = sla.solve_triangular(Ro, -(Qo.T @ (A[:, m] @ F)), check_finite=False)
            return x, WZ[:, m] @ F + WZ[:, o] @ x

        def floor(q):
            return np.maximum(q, prob.q_floor * q.max())

        if prob.test.perfect:
            q = np.ones(prob.model.n_dof)
        else:
            s2, ql = prob.s2_phi[i], prob.q_lambda[i]
            q0 = floor(s2 * np.sum(WZ[:, m] ** 2, 1) + ql * (WM[:, m] @ phim) ** 2)
            _, WZP = proj(q0, np.eye(m.size))
            x, _ = proj(q0, phim)
            phi = np.zeros(prob.model.n_dof)
            phi[m], phi[o] = phim, x
            q = floor(s2 * np.sum(WZP**2, 1) + ql * (WM @ phi) ** 2)
        x, y = proj(q, phim)
        total += float(np.sum(y**2 / q))
        qs.append(q)
        phis.append(np.zeros(prob.model.n_dof))
        phis[-1][m], phis[-1][o] = phim, x
    return total, qs, phis


def _data_scale(prob, p, mode):
    """‖Q^{-½} W Z_m φ_m‖: the size of the terms that cancel in R̂."""
    w = prob.weight(p)
    K, M = prob.model.stiffness(p, dense=True), prob.model.mass(p, dense=True)
    WZm = w.apply((K - mode.eigenvalue * M)[:, prob.m])
    return float(np.linalg.norm(WZm @ mode.phi[prob.m] / np.sqrt(mode.q)))


@pytest.mark.parametrize("noisy", [True, False])
@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("name", ["planar-truss", "ladder-frame", "shear-building"])
def test_condensed_equals_dense(name, weighting, noisy):
    _, dense, cond, p = _pair(name, noisy, weighting)
    a = dense.evaluate(p, jacobian=False, logdet=True)
    b = cond.evaluate(p, jacobian=False, logdet=True)
    ref, q_ref, phi_ref = _reference(dense, p)
    scale = [_data_scale(dense, p, m) for m in a.modes]
    # J = Σ‖R̂‖²: 1e-10 relative, or 2‖R̂‖·1e-10·‖data‖ for a nearly perfect fit
    tol_J = 1e-10 * ref + 2e-10 * sum(np.sqrt(m.misfit) * sc for m, sc in zip(a.modes, scale))
    assert abs(b.misfit - ref) <= tol_J
    # agreement with the dense path, up to that path's own error against the reference
    assert abs(b.misfit - a.misfit) <= tol_J + abs(a.misfit - ref)
    for ma, mb, qr, phr, sc in zip(a.modes, b.modes, q_ref, phi_ref, scale):
        np.testing.assert_allclose(mb.q, qr, rtol=1e-9)
        assert np.all(np.abs(mb.q - ma.q) <= 1e-9 * qr + np.abs(ma.q - qr))
        tol = 1e-10 * np.abs(phr).max()
        np.testing.assert_allclose(mb.phi, phr, rtol=0, atol=tol)
        assert np.all(np.abs(mb.phi - ma.phi) <= tol + np.abs(ma.phi - phr))
        # rounding: the worst case (ladder-frame, mass-flexibility, exact data) measured
        # 0.95e-10, 0.99e-10 and 1.15e-10 x sc with numpy 2.4, 1.26 and 2.5; 1e-9 leaves
        # room for other BLAS builds
        assert np.linalg.norm(mb.r - ma.r) <= 1e-9 * sc
        assert mb.logdet_N == pytest.approx(ma.logdet_N, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("weighting", ["identity", "flexibility"])
def test_q_fixed_and_map_density_agree(weighting):
    pm, dense, cond, p = _pair("ladder-frame", True, weighting)
    q = [m.q for m in dense.evaluate(p, jacobian=False).modes]
    a = dense.evaluate(p * 0.98, jacobian=False, q_fixed=q)
    b = cond.evaluate(p * 0.98, jacobian=False, q_fixed=q)
    assert b.misfit == pytest.approx(a.misfit, rel=1e-10)
    for kind, opts in (("residual", {}), ("residual", {"q": "map", "q_at": p}),
                       ("residual-marginal", {})):
        la, lb = LogPosterior(dense, kind, **opts), LogPosterior(cond, kind, **opts)
        for pp in (p, p * 1.01):
            assert lb(pp) == pytest.approx(la(pp), rel=1e-10)


def test_auto_backend_picks_condensed_only_for_blocky_unmeasured_sets():
    pm, test, p = _case("ladder-frame", True)
    ladder = ResidualProblem(pm, test, weighting="flexibility")
    assert ladder._condensed(p, ladder.weight(p)) is not None       # 44 blocks, largest 12
    pm, test, p = _case("planar-truss", True)
    truss = ResidualProblem(pm, test, weighting="flexibility")
    assert truss._condensed(p, truss.weight(p)) is None              # one 37-DOF block
    forced = ResidualProblem(pm, test, weighting="flexibility", backend="condensed")
    assert forced._condensed(p, forced.weight(p)) is not None
    dense = ResidualProblem(pm, test, weighting="flexibility", backend="dense")
    assert dense._condensed(p, dense.weight(p)) is None


def test_jacobian_keeps_the_dense_projector():
    """jacobian=True is served by the normal-equation path: identical numbers."""
    _, dense, cond, p = _pair("planar-truss", True, "flexibility")
    a, b = dense.evaluate(p), cond.evaluate(p)
    np.testing.assert_array_equal(b.gradient, a.gradient)
    for ma, mb in zip(a.modes, b.modes):
        np.testing.assert_array_equal(mb.jac, ma.jac)


def test_refinement_is_what_makes_flexibility_accurate():
    """Without the refinement step the ladder's K⁺ misfit is off by ~1e-8 (cond(T) ~ 1e9)."""
    _, dense, cond, p = _pair("ladder-frame", True, "flexibility")
    q = [m.q for m in dense.evaluate(p, jacobian=False).modes]
    ref = dense.evaluate(p, jacobian=False, q_fixed=q).misfit
    f = cond._condensed(p, cond.weight(p))
    stack = CondensedStack(f, np.array(q))
    assert stack.refine
    phi = cond.phi_m.T[:, :, None]
    _, u = stack.project(phi, need_x=False)
    refined = float(np.sum(u[:, :, 0] ** 2 / stack.q))
    stack = CondensedStack(f, np.array(q))
    stack.refine = False
    _, u = stack.project(phi, need_x=False)
    plain = float(np.sum(u[:, :, 0] ** 2 / stack.q))
    assert abs(refined - ref) < 1e-10 * ref
    assert abs(plain - ref) > 100 * abs(refined - ref)


def test_singular_unmeasured_block_falls_back_to_dense():
    """A test eigenvalue equal to one of the structure clamped at the sensors."""
    pm = example("shear-building").assemble()
    dofs = pm.dofs.indices(measured_dofs("shear-building"))       # floors 1, 3, 5
    o = np.setdiff1d(np.arange(pm.n_dof), dofs)
    K, M = pm.stiffness(dense=True), pm.mass(dense=True)
    lam_clamped = K[o[0], o[0]] / M[o[0], o[0]]                      # Z_oo[0, 0] = 0 there
    lam = np.array([0.5 * lam_clamped, lam_clamped])
    rng = np.random.default_rng(7)
    test = TestModes(np.sqrt(lam) / (2 * np.pi), rng.standard_normal((dofs.size, 2)), dofs,
                     sigma_omega=0.3, expected_mac=0.99)
    dense = ResidualProblem(pm, test, weighting="identity", backend="dense")
    cond = ResidualProblem(pm, test, weighting="identity", backend="condensed")
    assert not cond._condensed(pm.initial, cond.weight(pm.initial)).ok
    a = dense.evaluate(jacobian=False, logdet=True)
    b = cond.evaluate(jacobian=False, logdet=True)
    assert b.misfit == pytest.approx(a.misfit, rel=1e-12)
    assert [m.logdet_N for m in b.modes] == pytest.approx([m.logdet_N for m in a.modes])


def test_all_measured_needs_no_condensed_projection():
    pm = example("shear-building").assemble()
    dofs = np.arange(pm.n_dof)
    test = simulate(pm, dofs, 2, sigma_omega=SIGMA_OMEGA, expected_mac=0.999, rng=1)[0]
    cond = ResidualProblem(pm, test, weighting="flexibility", backend="condensed")
    assert cond._condensed(pm.initial, cond.weight(pm.initial)) is None
    dense = ResidualProblem(pm, test, weighting="flexibility", backend="dense")
    assert cond.evaluate(jacobian=False).misfit == pytest.approx(
        dense.evaluate(jacobian=False).misfit, rel=1e-12)


def test_unknown_backend_is_refused():
    pm, test, _ = _case("shear-building", False)
    with pytest.raises(ValueError, match="backend"):
        ResidualProblem(pm, test, backend="schur")
