"""The inverse-eigensensitivity peer estimator.

References: Fox & Kapoor, AIAA J. 6(12) 1968 (∂λ = φᵀ(∂K − λ∂M)φ); Nelson,
AIAA J. 14(9) 1976 (eigenvector derivative), both checked against central
finite differences of a dense eigen-solution (relative tolerance 1e-6 for a
step of 1e-6: the truncation error is O(h²) and the rounding error O(ε/h)).
Recovery tests use exact (perfect) data, for which the truth is the minimum
(J = 0) and Gauss–Newton converges quadratically.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from bayesupdate.estimate.eigensens import EigensensitivityError, update_eigensensitivity
from bayesupdate.estimate.update import update
from bayesupdate.fem import Beam3D, Model
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.measured import TestModes, frequency_covariance, simulate
from bayesupdate.modal import solve_modes
from bayesupdate.modalfit.derivatives import eigenvalue_derivatives, nelson_derivatives
from bayesupdate.modalfit.eigenfit import EigenProblem
from tests.kernel_models import exact_modes, small_truss


# ------------------------------------------------------------------- models
def _spring(n: int, i: int, j: int) -> sp.csr_matrix:
    """Unit spring between DOFs i and j (i < 0: to ground)."""
    K = sp.lil_matrix((n, n))
    if i < 0:
        K[j, j] = 1.0
    else:
        K[i, i], K[j, j], K[i, j], K[j, i] = 1.0, 1.0, -1.0, -1.0
    return K.tocsr()


def chain(free: bool = False, mass_parameter: bool = False) -> ParametricModel:
    """8-DOF spring–mass chain, 3 stiffness parameters on spring groups.

    Grounded at DOF 0 unless ``free`` (then one rigid-body mode).  With
    ``mass_parameter`` a fourth parameter scales the masses of DOFs 4–7.
    """
    n = 8
    springs = [_spring(n, i - 1, i) for i in range(1 if free else 0, n)]
    groups = [springs[:3], springs[3:5], springs[5:]]
    params = [Parameter(f"k{g}") for g in range(3)]
    dK = {f"k{g}": 1.0e3 * (1.0 + 0.5 * g) * sum(grp) for g, grp in enumerate(groups)}
    masses = np.linspace(1.0, 2.0, n)
    dM = {}
    if mass_parameter:
        params.append(Parameter("m_tip"))
        dM["m_tip"] = sp.diags(np.where(np.arange(n) >= 4, masses, 0.0))
    K = sum(dK.values())
    return ParametricModel.from_matrices(K, sp.diags(masses), params, dK=dK, dM=dM)


def cantilever(I2: float = 1.1, n_el: int = 6) -> ParametricModel:
    """Clamped Beam3D cantilever along x; parameters on I1 (bending in x–y) and I2 (x–z).

    Bending in the two planes is uncoupled, so the first y- and z-bending
    modes cross when I1/I2 passes 1 (a true crossing, the MACs stay 0/1).
    """
    m = Model("cantilever")
    props = {"E": 2.0e5, "A": 100.0, "I1": 1.0e4, "I2": 1.0e4 * I2, "J": 1.5e4, "rho": 7.85e-9}
    for i in range(n_el + 1):
        m.add_node(i + 1, 100.0 * i, 0.0, 0.0)
    for i in range(n_el):
        m.add(Beam3D(i + 1, (i + 1, i + 2), dict(props), group="beam", v=(0.0, 1.0, 0.0)))
    m.fix(1)
    m.add_parameter("I1", "I1", group="beam")
    m.add_parameter("I2", "I2", group="beam")
    return m.assemble()


def modes_at(pm: ParametricModel, p, n_modes: int, dofs, scale=None) -> TestModes:
    """Exact modes of the model at ``p`` (perfect data), shapes rescaled per mode."""
    sol = solve_modes(pm.stiffness(p), pm.mass(p), n_modes)
    shapes = sol.shapes[dofs]
    if scale is not None:
        shapes = shapes * np.asarray(scale)
    return TestModes(sol.frequencies_hz, shapes, np.asarray(dofs))


def _dense_modes(pm, p):
    lam, phi = sla.eigh(pm.stiffness(p, dense=True), pm.mass(p, dense=True))
    return lam, phi


# ------------------------------------------------------- sensitivities vs FD
@pytest.mark.parametrize("free,mass_parameter", [(False, False), (False, True), (True, False)])
def test_fox_kapoor_and_nelson_match_central_differences(free, mass_parameter):
    pm = chain(free=free, mass_parameter=mass_parameter)
    p = np.array([1.1, 0.9, 1.2, 0.8][:pm.n_params])
    lam, phi = _dense_modes(pm, p)
    n_rigid = 1 if free else 0
    assert np.all(lam[n_rigid:] > 1e-6 * lam[-1])
    K, M = pm.stiffness(p), pm.mass(p)
    dK, dM = pm.stiffness_derivatives(p), pm.mass_derivatives(p)
    h = 1e-6
    for mode in range(n_rigid, pm.n_dof):
        dlam, dphi = nelson_derivatives(K, M, lam[mode], phi[:, mode], dK, dM)
        np.testing.assert_allclose(dlam, eigenvalue_derivatives(phi[:, mode], lam[mode], dK, dM),
                                   rtol=1e-12, atol=1e-12 * lam[mode])
        for j in range(pm.n_params):
            e = np.zeros_like(p)
            e[j] = h
            lp, vp = _dense_modes(pm, p + e)
            lm, vm = _dense_modes(pm, p - e)
            vp_, vm_ = vp[:, mode], vm[:, mode]
            vp_ *= np.sign(vp_ @ (M @ phi[:, mode]))  # same sign as φ (mass-normalized by eigh)
            vm_ *= np.sign(vm_ @ (M @ phi[:, mode]))
            fd_lam = (lp[mode] - lm[mode]) / (2 * h)
            fd_phi = (vp_ - vm_) / (2 * h)
            assert abs(dlam[j] - fd_lam) <= 1e-6 * lam[mode]
            assert np.abs(dphi[:, j] - fd_phi).max() <= 1e-6 * np.abs(phi[:, mode]).max()
        # the derivative keeps the mass normalization: 2 φᵀM∂φ + φᵀ∂Mφ = 0
        for j in range(pm.n_params):
            dmj = np.asarray(dM[j] @ phi[:, mode]).ravel()
            assert abs(2 * phi[:, mode] @ (M @ dphi[:, j]) + phi[:, mode] @ dmj) < 1e-10


def test_nelson_in_a_nested_dissection_order_equals_colamd():
    """The shell-like path (an ordering given) solves the same equations as COLAMD's."""
    from bayesupdate.modal.factor import nested_dissection

    pm = chain(free=False, mass_parameter=True)
    p = np.linspace(0.9, 1.1, pm.n_params)
    lam, phi = _dense_modes(pm, p)
    K, M = pm.stiffness(p), pm.mass(p)
    dK, dM = pm.stiffness_derivatives(p), pm.mass_derivatives(p)
    q = nested_dissection(K + M)
    for mode in (0, 3, pm.n_dof - 1):
        ref = nelson_derivatives(K, M, lam[mode], phi[:, mode], dK, dM)
        nd = nelson_derivatives(K, M, lam[mode], phi[:, mode], dK, dM, ordering=q)
        np.testing.assert_allclose(nd[0], ref[0], rtol=1e-10, atol=1e-12 * lam[mode])
        np.testing.assert_allclose(nd[1], ref[1], rtol=0, atol=1e-8 * np.abs(ref[1]).max())


def test_residual_jacobian_with_msf_matches_central_differences():
    """∂r/∂p of the weighted residual (eigenvalue and MSF-scaled shape) against FD."""
    pm = chain(mass_parameter=True)
    dofs = np.array([1, 3, 4, 6, 7])
    truth = np.array([0.9, 1.15, 1.05, 0.95])
    test = modes_at(pm, truth, 4, dofs, scale=[2.0, -0.5, 3.0, 1.0])
    prob = EigenProblem(pm, test, n_extra_modes=2)
    p = np.array([1.1, 0.9, 1.2, 1.05])
    fit = prob.fit(p)
    prob.jacobian(fit)
    h = 1e-6
    fd = np.column_stack([(prob.fit(p + h * e).residual - prob.fit(p - h * e).residual) / (2 * h)
                          for e in np.eye(p.size)])
    np.testing.assert_allclose(fit.jac, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    assert np.all(fit.pairing == np.arange(4))
    # the MSF derivative matters: holding α fixed (∂(αφ_a) ≈ α ∂φ_a) misses the FD by far
    K, M = pm.stiffness(p), pm.mass(p)
    dK, dM = pm.stiffness_derivatives(p), pm.mass_derivatives(p)
    n_m = dofs.size
    for i in range(4):
        _, dphi = nelson_derivatives(K, M, fit.eigenvalues[i], fit.shapes[:, i], dK, dM)
        frozen = fit.msf[i] * dphi[dofs] / prob.s_phi[i]
        rows = fd[i * (1 + n_m) + 1:(i + 1) * (1 + n_m)]
        assert np.abs(frozen - rows).max() > 1e-2 * np.abs(rows).max()


# --------------------------------------------------------------- estimator
def test_perfect_data_recovery_from_30_percent_off_chain():
    pm = chain(mass_parameter=True)
    truth = np.array([0.8, 1.2, 1.1, 0.9])
    dofs = np.array([1, 3, 5, 7])
    test = modes_at(pm, truth, 4, dofs, scale=[3.0, -1.0, 0.2, 1.0])
    res = update_eigensensitivity(pm, test, start=truth * np.array([1.3, 0.7, 1.3, 0.7]))
    assert res.converged, res.reason
    np.testing.assert_allclose(res.estimate, truth, rtol=1e-6)
    assert res.method == "eigensensitivity" and res.weighting == "n/a"
    assert res.evaluation is None and res.residual_norms.shape == (4,)
    assert res.residual_norms.max() < 1e-8
    json.dumps(res.as_dict())  # interchangeable with update(): same summary


def test_perfect_data_recovery_free_truss_and_agreement_with_residual_method():
    """Free–free truss (3 rigid modes): both estimators reach the truth on perfect data."""
    pm = small_truss(free=True).assemble()
    meas = np.array([2, 5, 9, 12, 15, 17])
    truth = np.array([0.8, 1.25])
    test = exact_modes(pm, truth, 4, meas)
    start = truth * np.array([1.3, 0.7])
    es = update_eigensensitivity(pm, test, start=start)
    gn = update(pm, test, method="gauss-newton", start=start)
    assert es.converged and gn.converged, (es.reason, gn.reason)
    np.testing.assert_allclose(es.estimate, truth, rtol=1e-6)
    np.testing.assert_allclose(es.estimate, gn.estimate, rtol=1e-6)


def test_tight_prior_keeps_the_prior_mean():
    base = chain()
    pm = base.with_parameters([Parameter(q.name, q.initial, 1e-9) for q in base.parameters])
    test = modes_at(base, np.array([0.8, 1.2, 1.1]), 3, np.array([1, 3, 5, 7]))
    res = update_eigensensitivity(pm, test)
    np.testing.assert_allclose(res.estimate, pm.initial, rtol=0, atol=1e-9)
    # the posterior is the prior: σ_post = σ_prior to within the data's tiny information
    np.testing.assert_allclose(res.std, res.prior_std, rtol=1e-6)


def test_fixed_parameter_is_held():
    pm = chain()
    truth = np.array([1.0, 1.2, 1.1])
    test = modes_at(pm, truth, 3, np.array([1, 3, 5, 7]))
    res = update_eigensensitivity(pm, test, fixed=["k0"])
    assert res.names == ["k1", "k2"]
    np.testing.assert_allclose(res.estimate, truth[1:], rtol=1e-6)


def test_mode_crossing_is_tracked_by_mac_pairing():
    """y- and z-bending swap order between start and truth; MAC pairing follows them."""
    pm = cantilever(I2=1.1)
    dofs = np.array([pm.dofs.index(n, lab) for n in (3, 5, 7) for lab in ("uy", "uz")])
    truth = np.array([1.25, 0.95])  # at the start (1, 1) y-bending is lower, at the truth z
    test = modes_at(pm, truth, 4, dofs)
    start_modes = solve_modes(pm.stiffness(), pm.mass(), 4).shapes[dofs]
    y, z = slice(0, None, 2), slice(1, None, 2)  # uy and uz rows
    assert np.abs(start_modes[z, 0]).max() < 1e-9 * np.abs(start_modes[y, 0]).max()  # y first
    assert np.abs(test.shapes[y, 0]).max() < 1e-9 * np.abs(test.shapes[z, 0]).max()  # z first
    res = update_eigensensitivity(pm, test)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.estimate, truth, rtol=1e-6)
    first, last = res.diagnostics.pairing_history[0], res.diagnostics.pairing_history[-1]
    np.testing.assert_array_equal(first, [1, 0, 3, 2])  # test z1 ↔ model 2, test y1 ↔ model 1
    np.testing.assert_array_equal(last, [0, 1, 2, 3])
    assert res.diagnostics.mode_switches
    assert any("pairing changed" in h.note for h in res.history)
    np.testing.assert_allclose(res.diagnostics.mac, 1.0, atol=1e-10)


def test_repeated_frequency_is_refused_clearly_when_modes_are_fitted_one_by_one():
    pm = cantilever(I2=1.0)  # square section: y- and z-bending have the same frequencies
    dofs = np.array([pm.dofs.index(n, lab) for n in (3, 5, 7) for lab in ("uy", "uz")])
    test = modes_at(cantilever(I2=1.1), np.array([1.0, 1.0]), 2, dofs)
    with pytest.raises(EigensensitivityError, match="repeated"):
        update_eigensensitivity(pm, test, close_modes=False)


@pytest.mark.parametrize("method", ["eigensensitivity", "constrained"])
def test_repeated_pair_is_fitted_as_one_subspace(method):
    """At p₀ = (1, 1) the cantilever's section is square and its bending pairs are exactly
    repeated (the partners' closeness forms the clusters: modalfit/clusters.py).  Perfect
    data of four modes (two pairs) at p = (1.15, 0.9), the first pair's shapes given in a
    basis of its plane rotated by 0.7 rad: the subspace fit, invariant to that rotation,
    gives back p from the start p₀, every subspace MAC 1.

    Fitted as two subspaces, the data cannot tell y- from z-bending: the sensors
    measure uy and uz alike, each pair's plane at the sensors and its two
    frequencies are those of p = (0.9, 1.15) as well.  Which of the two exact fits
    (J 1.3e-20 at both, measured) the iteration reaches from the symmetric start is
    decided by round-off (SuperLU's and CHOLMOD's factors reach different ones), so
    either is the answer."""
    pm = cantilever(I2=1.0)
    dofs = np.array([pm.dofs.index(n, lab) for n in (3, 5, 7) for lab in ("uy", "uz")])
    truth = np.array([1.15, 0.9])
    test = modes_at(pm, truth, 4, dofs)
    rot = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    shapes = test.shapes.copy()
    shapes[:, :2] = shapes[:, :2] @ rot  # another basis of the first pair's plane
    test = TestModes(test.frequencies_hz, shapes, test.dofs)
    res = update(pm, test, method=method, search="off")
    assert res.converged
    assert res.diagnostics.clusters == [["1", "2"], ["3", "4"]]
    mirror = truth[::-1]
    reached = truth if np.allclose(res.estimate, truth, rtol=1e-6) else mirror
    np.testing.assert_allclose(res.estimate, reached, rtol=1e-6)
    np.testing.assert_allclose(res.diagnostics.mac, 1.0, atol=1e-9)


def test_incomplete_noise_model_is_refused():
    # E[MAC] without sigma_omega: no frequency weight (sigma_omega alone is frequency-only
    # data, accepted: tests/sampling/test_two_basins.py)
    pm = chain()
    test = modes_at(pm, pm.initial, 3, np.array([1, 3, 5, 7])).with_noise(None, 0.999)
    with pytest.raises(EigensensitivityError, match="sigma_omega"):
        update_eigensensitivity(pm, test)


def test_noisy_weights_are_a1_a2_and_laplace_covariance_is_calibrated(rng):
    """Weights: r_λ = Δλ/√A1, r_φ = (α φ_a − φ̂)/σ_φ (A2).  With data from the model,

    the Laplace z-scores (est − truth)/σ over replicates have mean square ≈ 1
    (χ² with n_rep·n_p dof; the bound is 5 standard deviations of that mean).
    """
    pm = chain(mass_parameter=True)
    base = pm
    pm = base.with_parameters([Parameter(q.name, q.initial, 0.5) for q in base.parameters])
    truth = np.array([0.9, 1.15, 1.05, 0.95])
    dofs = np.array([1, 2, 3, 4, 5, 6, 7])
    reps = simulate(pm, dofs, 5, truth=truth, sigma_omega=0.05, expected_mac=0.999,
                    replicates=30, rng=rng)
    prob = EigenProblem(pm, reps[0], n_extra_modes=2)
    fit = prob.fit(truth)
    t = reps[0].shapes / np.linalg.norm(reps[0].shapes, axis=0)
    s_l = np.sqrt(frequency_covariance(reps[0].omega, 0.05))
    np.testing.assert_allclose(fit.r_lambda * s_l, fit.eigenvalues[:5] - reps[0].eigenvalues,
                               rtol=1e-9)
    s_phi = np.sqrt(0.001 * 1.0 / (dofs.size - 1))
    a = solve_modes(pm.stiffness(truth), pm.mass(truth), 5).shapes[dofs]
    alpha = np.sum(a * t, axis=0) / np.sum(a * a, axis=0)
    np.testing.assert_allclose(fit.r_phi * s_phi, a * alpha - t, rtol=1e-7, atol=1e-12)
    z2 = []
    for test in reps:
        res = update_eigensensitivity(pm, test)
        assert res.converged, res.reason
        z2.append(((res.estimate - truth) / res.std) ** 2)
    z2 = np.array(z2)
    dof = z2.size
    assert abs(z2.mean() - 1.0) < 5 * np.sqrt(2.0 / dof)
