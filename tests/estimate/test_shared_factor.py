"""One sparse factor shared by the latent modes (modalfit.shared, issue 32).

References: with the whole eigenbasis the deflated preconditioner is the exact
inverse of the bordered matrix (the spectral formula in the module docstring);
the estimate does not depend on how the linear systems are solved, so the shared
factor must give the one-LU-per-mode estimate to the solves' tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

import bayesupdate.modalfit.latent as latent
from bayesupdate.estimate.update import update
from bayesupdate.fem.examples import frame_tower, measured_dofs
from bayesupdate.measured import simulate
from bayesupdate.modal.factor import splu_symmetric
from bayesupdate.modalfit.bordered import bordered
from bayesupdate.modalfit.krylov import gmres_columns
from bayesupdate.modalfit.shared import SharedFactor


def _pencil():
    model = frame_tower(8).assemble()  # fixed base, 576 DOFs
    K, M = model.stiffness(), model.mass()
    lam, X = sla.eigh(K.toarray(), M.toarray())
    return K, M, lam, X


def test_with_the_whole_eigenbasis_the_preconditioner_is_the_inverse():
    K, M, lam, X = _pencil()
    shared = SharedFactor([0], 0.5 * lam[0])
    shared.set_factor(splu_symmetric(K - shared.sigma * M), np.ones(1))
    shared.set_basis(K, M, X, np.ones(1))
    rng = np.random.default_rng(3)
    for i in (0, 2, lam.size - 1):
        Mchi = np.asarray(M @ X[:, i]).ravel()
        A = bordered(K, M, lam[i], Mchi)
        v = rng.standard_normal(A.shape[0])
        exact = spla.spsolve(A.tocsc(), v)
        block = shared.block(K, M, lam[i:i + 1], X[:, i:i + 1], Mchi[:, None])
        approx = block.precondition(v[:, None], np.array([0]))[:, 0]
        scale = (abs(A) @ np.abs(exact)).max()  # of the rounding in A x
        np.testing.assert_allclose(block.apply(exact[:, None], np.array([0]))[:, 0],
                                   A @ exact, rtol=0, atol=1e-13 * scale)
        assert np.linalg.norm(approx - exact) <= 1e-8 * np.linalg.norm(exact)


def test_a_partial_basis_leaves_gmres_few_iterations():
    """Five of the frame's modes deflated, the factor at a shift below the band."""
    K, M, lam, X = _pencil()
    shared = SharedFactor([0], 0.5 * lam[0])
    shared.set_factor(splu_symmetric(K - shared.sigma * M), np.ones(1))
    shared.set_basis(K, M, X[:, :5], np.ones(1))
    modes = np.array([0, 4])
    Mchi = np.asarray(M @ X[:, modes])
    block = shared.block(K, M, lam[modes], X[:, modes], Mchi)
    B = np.column_stack([np.append(np.linspace(1.0, 2.0, K.shape[0]), 0.5)] * 3)
    mode_of = np.array([1, 0, 1])
    found = gmres_columns(lambda Z, c: block.apply(Z, mode_of[c]),
                          lambda V, c: block.precondition(V, mode_of[c]), B, np.zeros_like(B),
                          1e-8, K.shape[0] + 1)
    assert found is not None
    X_, iterations = found
    for j, m in enumerate(mode_of):  # each column solves with its own mode's matrix
        A = bordered(K, M, lam[modes[m]], Mchi[:, m])
        assert np.linalg.norm(A @ X_[:, j] - B[:, j]) <= 1e-8 * np.linalg.norm(B[:, j])
    # GMRES ends in at most as many iterations as distinct eigenvalues of the
    # preconditioned operator: one per mode outside the basis, and the border
    assert iterations <= K.shape[0] - 5 + 2


@pytest.mark.parametrize("noise", [False, True])
def test_the_shared_factor_gives_the_estimate_of_one_lu_per_mode(monkeypatch, noise):
    """A 12-storey frame tower (864 DOFs, 9 parameters), forced onto the shared factor."""
    model = frame_tower(12).assemble()
    dofs = model.dofs.indices(measured_dofs("frame-tower", levels=12))
    kw = {"sigma_omega": 0.02, "expected_mac": 0.999} if noise else {}
    truth = dict(zip(model.names, 1.0 + 0.15 * np.resize([1.0, -1.0, 0.5], model.n_params)))
    test = simulate(model, dofs, 10, truth=truth, replicates=1, rng=np.random.default_rng(4),
                    **kw)[0]
    monkeypatch.setattr(latent, "SHARED_MIN_DOF", 10**9)
    own = update(model, test, tol=1e-10)
    monkeypatch.setattr(latent, "SHARED_MIN_DOF", 0)
    shared = update(model, test, tol=1e-10)
    assert own.converged and shared.converged
    np.testing.assert_allclose(shared.estimate, own.estimate, rtol=1e-7)
    np.testing.assert_allclose(shared.covariance, own.covariance, rtol=1e-5,
                               atol=1e-9 * np.abs(own.covariance).max())
    assert shared.diagnostics.factorizations < own.diagnostics.factorizations
