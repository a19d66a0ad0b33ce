"""The registry of estimators (:mod:`bayesupdate.estimate.registry`) and the set-up they share.

References: the registry's own contract (names, refusals, the fit's arguments) and the
estimators called directly against the same estimators through ``update``.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.estimate import registry
from bayesupdate.estimate.constrained import update_constrained
from bayesupdate.estimate.options import MAX_ITER, UpdateOptions
from bayesupdate.estimate.registry import Estimator, help_text, names, register
from bayesupdate.estimate.setup import FitSetup
from bayesupdate.estimate.update import METHODS, update
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.measured import simulate


@pytest.fixture(scope="module")
def truss():
    model = example("planar-truss").assemble()
    dofs = model.dofs.indices(measured_dofs("planar-truss"))
    test = simulate(model, dofs, 5, truth=np.array([0.8, 1.2]), rng=np.random.default_rng(3),
                    sigma_omega=0.02, expected_mac=0.995)[0]
    return model, test


def test_the_registry_lists_every_method_the_default_first():
    assert names() == METHODS
    assert names()[0] == registry.DEFAULT == UpdateOptions().method == "constrained"
    assert set(names()) == {"constrained", "basic", "consistent", "gauss-newton",
                            "eigensensitivity"}
    text = help_text()
    assert all(f"{n}:" in text or f"{n} (default):" in text for n in names())


def test_an_unknown_method_is_one_line_naming_the_choices():
    with pytest.raises(ValueError, match="unknown method 'nope'; use one of constrained, "):
        UpdateOptions(method="nope")


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="registered already"):
        register(Estimator("basic", "again", False, (), "x:y"))


def test_a_registered_estimator_runs_through_update_with_the_shared_set_up(truss, monkeypatch):
    model, test = truss
    seen = {}

    def fit(setup, options, problem):
        seen.update(setup=setup, options=options, problem=problem)
        return "a result"

    monkeypatch.setitem(registry.ESTIMATORS, "toy", Estimator(
        "toy", "a test double", False, (), f"{__name__}:_toy_fit"))
    monkeypatch.setitem(globals(), "_toy_fit", fit)
    out = update(model, test, method="toy", fixed=[model.names[0]], tol=1e-6)
    assert out == "a result"
    setup = seen["setup"]
    assert isinstance(setup, FitSetup) and setup.model.names == model.names[1:]
    np.testing.assert_array_equal(setup.start, setup.model.initial)
    assert seen["options"].tol == 1e-6 and seen["options"].max_iter == MAX_ITER
    settings = setup.settings(10, 1e-3)
    np.testing.assert_array_equal(settings.precision, setup.model.prior.precision)
    assert settings.max_iter == 10 and settings.log is None


def test_an_estimator_called_directly_is_the_same_as_through_update(truss):
    model, test = truss
    direct = update_constrained(model, test, tol=1e-12, sigma_tol=0.0)
    routed = update(model, test, method="constrained", search="off", tol=1e-12, sigma_tol=0.0)
    np.testing.assert_allclose(direct.estimate, routed.estimate, rtol=1e-12)
    np.testing.assert_allclose(direct.covariance, routed.covariance, rtol=1e-10)
    assert direct.iterations == routed.iterations
