"""The one optimizer of every estimator (:mod:`bayesupdate.estimate.optimizer`).

References: closed forms of linear and separable least squares (the minimum of
‖A p − b‖² + p'ᵀ diag(w) p' is the normal-equations solution), and the options
of :func:`bayesupdate.estimate.update.update` as keywords or as a dataclass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from bayesupdate.estimate.optimizer import (
    Curvature,
    LoopSettings,
    Objective,
    levenberg_marquardt,
)
from bayesupdate.estimate.update import UpdateOptions, update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate


@dataclass
class Fit:
    p: np.ndarray
    residual: np.ndarray
    misfit: float
    jac: np.ndarray | None = None


def _problem(A, b, jac_error=None):
    """r(p) = A p − b, its Jacobian A (or a wrong one, A + jac_error)."""
    def at(p, base=None):
        r = A @ p - b
        return Fit(p, r, float(r @ r))

    def jacobian(f):
        f.jac = A if jac_error is None else A + jac_error

    return at, jacobian


def test_linear_least_squares_reaches_the_normal_equations_solution():
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(8, 3)), rng.normal(size=8)
    w, p0 = np.array([0.5, 1.0, 2.0]), np.array([1.0, 2.0, 3.0])
    at, jacobian = _problem(A, b)
    fit = at(p0.copy())
    jacobian(fit)
    opt = levenberg_marquardt(fit, Objective(at, jacobian), LoopSettings(
        precision=w, p0=p0, positive=np.zeros(3, bool), max_iter=50, tol=1e-12))
    exact = np.linalg.solve(A.T @ A + np.diag(w), A.T @ b + w * p0)
    assert opt.converged
    np.testing.assert_allclose(opt.p, exact, rtol=1e-10)


def test_a_stall_is_not_called_convergence():
    """A wrong Jacobian: its gradient says J can fall, but no step along it lowers J.

    The loops before this one called that "converged" (a step of 1e-17 under heavy
    damping, or no acceptable step with a tiny last trial); the one loop says it stopped.
    """
    A = np.eye(2)
    b = np.array([1.0, 1.0])
    at, jacobian = _problem(A, b, jac_error=np.array([[0.0, 0.0], [0.0, -2.0]]))
    fit = at(np.array([1.0, 3.0]))  # at the minimum in p1; the wrong Jacobian flips p2's slope
    jacobian(fit)
    opt = levenberg_marquardt(fit, Objective(at, jacobian), LoopSettings(
        precision=np.zeros(2), p0=np.zeros(2), positive=np.zeros(2, bool), max_iter=20,
        tol=1e-8))
    assert not opt.converged
    assert opt.reason.startswith("stopped: no damped step decreases J")


def test_a_step_that_leaves_j_unchanged_is_not_accepted():
    """Sufficient decrease: a flat J (r independent of p) gives no accepted step."""
    def at(p, base=None):
        return Fit(p, np.ones(2), 2.0)

    def jacobian(f):
        f.jac = np.array([[1.0], [0.0]])  # claims a slope that J does not have

    fit = at(np.array([1.0]))
    jacobian(fit)
    opt = levenberg_marquardt(fit, Objective(at, jacobian), LoopSettings(
        precision=np.zeros(1), p0=np.zeros(1), positive=np.zeros(1, bool), max_iter=5,
        tol=1e-8))
    assert not opt.converged and opt.iterations == 1
    assert opt.history[-1].step == 0.0


def test_undamped_steps_with_a_given_curvature_are_newton_steps():
    """damped=False takes Δp = −H⁻¹g: one step to the minimum of a quadratic."""
    A, b = np.array([[2.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), np.array([1.0, 2.0, 0.5])
    at, jacobian = _problem(A, b)

    def curvature(f):
        return Curvature(A.T @ f.residual, A.T @ A, "exact", 0.5)

    fit = at(np.zeros(2))
    opt = levenberg_marquardt(fit, Objective(at, lambda f: None, curvature=curvature),
                              LoopSettings(precision=np.zeros(2), p0=np.zeros(2),
                                           positive=np.zeros(2, bool), max_iter=5, tol=1e-12,
                                           damped=False))
    np.testing.assert_allclose(opt.history[0].p, np.linalg.lstsq(A, b, rcond=None)[0],
                               rtol=1e-12)
    assert opt.history[0].beta == 0.5 and opt.history[0].damping is None
    assert opt.history[0].note == "exact" and opt.converged


@pytest.fixture(scope="module")
def truss_case():
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(model, dofs, 5, truth=np.array([0.6, 1.4]), rng=np.random.default_rng(0))[0]
    return model, test


def test_options_as_a_dataclass_or_as_keywords_give_the_same_result(truss_case):
    model, test = truss_case
    opts = UpdateOptions(method="gauss-newton", weighting="identity", tol=1e-10)
    a = update(model, test, opts)
    b = update(model, test, method="gauss-newton", weighting="identity", tol=1e-10)
    np.testing.assert_array_equal(a.estimate, b.estimate)
    assert a.iterations == b.iterations and a.weighting == b.weighting == "identity"
    c = update(model, test, opts, weighting="flexibility")  # a keyword changes one field
    assert c.weighting == "flexibility"


def test_unknown_options_are_refused():
    with pytest.raises(TypeError, match="unexpected keyword arguments \\['weightng'\\]"):
        UpdateOptions().with_changes({"weightng": "identity"})
    with pytest.raises(ValueError, match="unknown method 'newton'"):
        UpdateOptions(method="newton")
