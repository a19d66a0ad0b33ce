"""Sparse factors of K − σM: the Cholesky path (CHOLMOD) against SuperLU and a direct solve.

References: a direct dense solve of the same system, and ``slogdet`` of the
dense matrix, on a frame tower and on a double-layer grid of
``benchmarks/bench_shell.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.fem.examples import frame_tower
from bayesupdate.modal import solve_modes
from bayesupdate.modal.factor import (
    cholesky_available,
    factor_definite,
    splu_symmetric,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

needs_cholmod = pytest.mark.skipif(not cholesky_available(),
                                   reason="scikit-sparse (CHOLMOD) is not installed")


def _grid():
    from bench_shell import double_layer_grid

    return double_layer_grid(8, 6).assemble()


@pytest.fixture(scope="module", params=["tower", "grid"])
def pencil(request):
    pm = frame_tower(8).assemble() if request.param == "tower" else _grid()
    K, M = pm.stiffness(), pm.mass()
    lam1 = float(solve_modes(K, M, 1).eigenvalues[0])
    return request.param, K, M, lam1


@needs_cholmod
def test_cholesky_solves_the_shifted_stiffness_to_round_off(pencil):
    _, K, M, lam1 = pencil
    A = sp.csc_matrix(K - 0.5 * lam1 * M)
    f = factor_definite(A, min_dof=0)
    assert type(f).__name__ == "_CholeskySolver"
    np.testing.assert_array_equal(np.sort(f.ordering), np.arange(A.shape[0]))
    B = np.random.default_rng(1).standard_normal((A.shape[0], 5))
    X = f.solve(B)
    ref = np.linalg.solve(A.toarray(), B)
    # normwise forward error (κ(A) is 3.6e9 on the tower: componentwise is round-off-bound)
    assert np.linalg.norm(X - ref) / np.linalg.norm(ref) < 1e-10
    np.testing.assert_allclose(f.solve(B[:, 2]), X[:, 2], rtol=1e-12)
    assert f.logabsdet() == pytest.approx(np.linalg.slogdet(A.toarray())[1], rel=1e-12)
    again = factor_definite(sp.csc_matrix(K - 0.25 * lam1 * M), ordering=f.ordering, min_dof=0)
    np.testing.assert_array_equal(again.ordering, f.ordering)


@needs_cholmod
def test_an_indefinite_matrix_falls_back_to_the_symmetric_lu(pencil):
    """σ between the first two eigenvalues: K − σM is indefinite, the LU factors it."""
    _, K, M, _ = pencil
    lam = solve_modes(K, M, 2).eigenvalues
    A = sp.csc_matrix(K - 0.5 * (lam[0] + lam[1]) * M)
    f = factor_definite(A, min_dof=0)
    assert type(f).__name__ == "_ColumnSolver"
    b = np.linspace(1.0, 2.0, A.shape[0])
    ref = np.linalg.solve(A.toarray(), b)
    assert np.linalg.norm(f.solve(b) - ref) / np.linalg.norm(ref) < 1e-10


def test_without_cholmod_the_definite_factor_is_the_symmetric_lu(pencil, monkeypatch):
    import bayesupdate.modal.factor as factor

    _, K, M, lam1 = pencil
    monkeypatch.setattr(factor, "cholesky_available", lambda: False)
    A = sp.csc_matrix(K - 0.5 * lam1 * M)
    b = np.linspace(1.0, 2.0, A.shape[0])
    f = factor.factor_definite(A, min_dof=0)
    assert type(f).__name__ == "_ColumnSolver"
    ref = splu_symmetric(A).solve(b)
    assert np.linalg.norm(f.solve(b) - ref) / np.linalg.norm(ref) < 1e-12


def test_small_matrices_keep_the_symmetric_lu(pencil):
    """Below CHOLMOD_MIN_DOF rows the factor is SuperLU's (CHOLMOD's gain is at 10^5 DOFs)."""
    from bayesupdate.modal.factor import CHOLMOD_MIN_DOF

    _, K, M, lam1 = pencil
    assert K.shape[0] < CHOLMOD_MIN_DOF
    assert type(factor_definite(sp.csc_matrix(K - 0.5 * lam1 * M))).__name__ == "_ColumnSolver"
