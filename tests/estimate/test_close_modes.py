"""Close and repeated modes fitted as one subspace (bayesupdate/modalfit/clusters.py).

The model: the braced square-plan lattice tower of ``studies/close_modes.py`` at 10
storeys (960 DOFs), exactly square (its x/y bending pairs repeated to rounding: the
eigen-solver's, the latent modes' and the test's pair shapes are unrelated bases of
each pair's plane), 6 E parameters, 96 sensors, Appendix noise.  With 7 test modes the
7th is one member of a pair whose twin is not measured.  References: finite
differences (the Jacobian), the eigen-solution density (the same posterior by another
route: eigensensitivity and the sampler's modal density), and the χ² distribution of
the misfit at the estimate (p ≥ 0.01 for a correct data model on this seed; the fit of
each test mode to a mode of its own, on the same data, is rejected).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.estimate.constrained import latent_modes
from bayesupdate.estimate.update import update
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.modalfit.clusters import (
    chosen_ritz,
    cluster_residuals,
    find_clusters,
)
from bayesupdate.modalfit.latent import LatentProblem
from bayesupdate.sampling.modal_density import ModalDensity

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "studies"))
import close_modes  # noqa: E402
from consistency_at_scale import replicate  # noqa: E402

LEVELS = 10


@pytest.fixture(scope="module")
def case():
    pm = close_modes.lattice_tower(LEVELS, skew=0.0).assemble()
    dofs = pm.dofs.indices(close_modes.sensors(LEVELS))
    truth, test = replicate(pm, dofs, 7, seed=3)
    return pm, truth, test


def test_clusters_join_close_tests_and_twins_only():
    lam_t = np.array([100.0, 100.05, 300.0, 500.0, 900.0])
    s = np.full(5, 0.01)
    clusters, extra = find_clusters(lam_t, s, lam_partner=lam_t.copy(),
                                    lam_free=np.array([500.0 * (1 + 1e-5), 700.0]))
    assert [c.tests.tolist() for c in clusters] == [[0, 1], [3]]
    assert clusters[1].slots.tolist() == [3, 5]  # test 3 with the first free mode as twin
    assert extra.tolist() == [0]
    # the noise criterion: 3 combined sigma
    clusters, _ = find_clusters(np.array([100.0, 100.4]), np.array([0.1, 0.1]))
    assert len(clusters) == 1
    clusters, _ = find_clusters(np.array([100.0, 102.0]), np.array([0.1, 0.1]))
    assert clusters == []


def test_cluster_misfit_is_invariant_to_the_basis_and_reduces_to_one_mode():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((12, 2))
    t = np.linalg.qr(a + 0.1 * rng.standard_normal((12, 2)))[0]
    mu, lam_t = np.array([10.0, 10.5]), np.array([10.2, 10.3])
    s_l, s_p = np.array([0.1, 0.1]), np.array([0.05, 0.05])
    r1 = cluster_residuals(mu, a, lam_t, t, s_l, s_p)
    rot = np.array([[0.6, -0.8], [0.8, 0.6]])
    r2 = cluster_residuals(mu, a @ rot, lam_t, t, s_l, s_p)
    np.testing.assert_allclose(r1[1], r2[1], atol=1e-12)
    np.testing.assert_allclose(r1[3], r2[3], atol=1e-12)
    # k = 1: the single-mode residual alpha a - t
    one = cluster_residuals(mu[:1], a[:, :1], lam_t[:1], t[:, :1], s_l[:1], s_p[:1])
    alpha = a[:, 0] @ t[:, 0] / (a[:, 0] @ a[:, 0])
    np.testing.assert_allclose(one[1][:, 0], (alpha * a[:, 0] - t[:, 0]) / s_p[0], atol=1e-12)
    # more Ritz values than tests: the order-preserving nearest choice
    assert chosen_ritz(np.array([1.0, 5.0, 9.0]), np.array([4.8]), np.array([1.0])).tolist() == [1]


def test_cluster_jacobian_matches_central_differences(case):
    pm, _, test = case
    problem = LatentProblem(pm, test)
    p = pm.initial * np.array([1.1, 0.9, 1.05, 1.2, 0.95, 1.0])
    fit = problem.start_fit(p)
    assert len(problem.clusters) == 3 and problem.n_slots == test.n_modes + 1  # the twin
    problem.jacobian(fit, 1e-12)
    h = 1e-6
    for j in range(pm.n_params):
        e = np.zeros(pm.n_params)
        e[j] = h
        fd = (problem.fit(p + e, fit).residual - problem.fit(p - e, fit).residual) / (2 * h)
        scale = np.abs(fit.jac[:, j]).max()
        assert np.abs(fd - fit.jac[:, j]).max() < 1e-5 * scale, j


def test_repeated_pairs_fit_where_one_mode_each_does_not(case):
    pm, truth, test = case
    clustered = update(pm, test, search="off")
    assert clustered.converged
    assert clustered.diagnostics.clusters == [["2", "1"], ["4", "5"], ["7"]]
    assert clustered.goodness_of_fit.p_value >= 0.01
    # a member of a 2-mode subspace has its shape fitted by 2 coefficients, not 1
    dof = {row["mode"]: row["dof"] for row in clustered.mode_fit}
    assert dof == {"1": 95, "2": 95, "3": 96, "4": 95, "5": 95, "6": 96, "7": 95}
    z = (clustered.estimate - truth) / np.sqrt(np.diag(clustered.covariance))
    assert np.all(np.abs(z) < 4.0), z
    single = update(pm, test, search="off", close_modes=False)
    assert single.goodness_of_fit.p_value < 1e-6  # the old fit, rejected on the same data
    # the same posterior by eigen-solutions (pairing by frequency and MAC, Nelson for
    # the lone modes, the cluster-bordered solves for the pairs)
    peer = update(pm, test, method="eigensensitivity", search="off")
    np.testing.assert_allclose(peer.estimate, clustered.estimate, rtol=1e-6)
    assert abs(peer.misfit - clustered.misfit) < 1e-6 * clustered.misfit


def test_sampler_density_is_the_estimators_misfit(case):
    pm, truth, test = case
    density = ModalDensity(ResidualProblem(pm, test))
    assert [c.tests.tolist() for c in density.clusters] == [[1, 0], [3, 4], [6]]
    for p in (truth, truth * 1.01, pm.initial):
        terms = density.terms(p)
        latent = latent_modes(pm, test, p).misfit
        assert abs(terms["frequency"] + terms["shape"] - latent) < 1e-7 * latent


def test_a_start_that_clusters_again_leaves_lone_modes_single_mode_solvers(case):
    # the Ritz start may cluster other modes than the eigen-solution start after it: a
    # mode clustered first and alone after must get back a solver of the single-mode
    # pattern (its old factor, of n_dof + k, broke the twin search on the LADDER)
    pm, _, test = case
    problem = LatentProblem(pm, test)
    problem.set_clusters(np.full(test.n_modes, test.eigenvalues[0]), np.array([]))
    assert [c.tests.size for c in problem.clusters] == [test.n_modes]  # all partners alike
    problem.set_clusters(test.eigenvalues, np.array([]))   # partners as the tests: pairs
    lone = [i for i in range(test.n_modes) if not problem._in_cluster[i]]
    assert lone and all(problem.solvers[i].ordering is problem._ordering for i in lone)
