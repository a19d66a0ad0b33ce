"""The modal fit's eigen-solution asks for spare modes and stops asking (modal_fit.py).

A model with massless DOFs (lumped CBAR rotations) has fewer modes than DOFs;
asking for more raises :class:`FewerModesError`, and the fit asks for fewer.
Before, a request that fell short of the pairing window was doubled again,
fell back one by one, and doubled again, for ever (grillage support-spring
trial 12 of studies/discovery_rates.py ran past 13 CPU-minutes).  Any other
:class:`ModalError` (an indefinite K at a trial value) is the model's, and is
raised, not hidden by asking for fewer modes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import bayesupdate.discovery.modal_fit as modal_fit
from bayesupdate.discovery.evidence import ModalData, ModalProblem
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate
from bayesupdate.modal.eigen import FewerModesError, ModalError, solve_modes


@pytest.fixture(scope="module")
def problem_parts():
    model = example("ladder-frame").assemble()
    dofs = model.dofs.indices(measured_dofs("ladder-frame"))
    test = simulate(model, dofs, 6, sigma_omega=0.3, expected_mac=0.999,
                    rng=np.random.default_rng(3))[0]
    return model, test


def _sparse_problem(problem_parts) -> ModalProblem:
    model, test = problem_parts
    prob = ModalProblem(model, ModalData(test))
    prob.dense = False  # the path of models above DENSE_LIMIT DOFs
    return prob


def test_the_mode_count_search_ends_when_the_model_has_fewer_modes(problem_parts, monkeypatch):
    prob = _sparse_problem(problem_parts)
    calls = []

    def few_modes(K, M, k):
        calls.append(k)
        if len(calls) > 100:
            raise AssertionError(f"the mode-count search does not end: {calls[:30]} ...")
        if k > 15:
            raise FewerModesError(f"the model has only 15 flexible modes, {k} requested")
        sol = solve_modes(K, M, k)
        # every mode below the pairing window: the fit would like more
        return dataclasses.replace(sol, eigenvalues=sol.eigenvalues * 1e-9)

    monkeypatch.setattr(modal_fit, "solve_modes", few_modes)
    fit = prob.fit(prob.model.initial)
    assert fit.p.shape == prob.model.initial.shape
    assert max(calls) <= 2 * 15 and calls[-1] <= 15
    # the count is remembered: the next fit never asks for more than the 15 there are
    calls.clear()
    prob.fit(prob.model.initial)
    assert calls[0] == prob.n_solve and max(calls) == 15 and len(calls) == 2


def test_an_indefinite_stiffness_is_raised_not_hidden_by_fewer_modes(problem_parts, monkeypatch):
    prob = _sparse_problem(problem_parts)

    def indefinite(K, M, k):
        if k > 6:  # the dense path that sees the negative eigenvalue
            raise ModalError("K is not positive semi-definite: eigenvalue -4.8e+21 < 0")
        return solve_modes(K, M, k)

    monkeypatch.setattr(modal_fit, "solve_modes", indefinite)
    with pytest.raises(ModalError, match="not positive semi-definite"):
        prob.fit(prob.model.initial)


def test_fewer_modes_is_a_modal_error():
    K = np.diag([1.0, 2.0, 3.0])
    M = np.diag([1.0, 1.0, 0.0])
    with pytest.raises(FewerModesError, match="only 2 flexible modes"):
        solve_modes(K, M, 3)
    with pytest.raises(FewerModesError, match="exceeds the number of DOFs"):
        solve_modes(K, M, 4)
    assert issubclass(FewerModesError, ModalError)
