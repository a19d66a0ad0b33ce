"""ParametricModel.vector: a {name: value} mapping as a parameter vector."""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.fem import ModelError
from bayesupdate.fem.parametric import Parameter, ParametricModel


def _model():
    params = [Parameter("a", 1.0, 0.1), Parameter("b", 2.0, 0.1), Parameter("c", 3.0, 0.1)]
    eye = np.eye(2)
    return ParametricModel.from_matrices(eye, eye, params, dK={"a": eye, "b": eye},
                                         dM={"c": eye})


def test_vector_fills_the_named_values_and_keeps_the_others_initial():
    pm = _model()
    np.testing.assert_array_equal(pm.vector({"b": 5.5}), [1.0, 5.5, 3.0])
    np.testing.assert_array_equal(pm.vector({"c": 0.5, "a": 4}), [4.0, 2.0, 0.5])
    np.testing.assert_array_equal(pm.vector(), pm.initial)
    p = pm.vector({})
    p[0] = 9.0                                      # a new array each call
    assert pm.initial[0] == 1.0


def test_vector_refuses_unknown_names_in_one_line():
    with pytest.raises(ModelError, match=r"^unknown parameters \['x', 'y'\]; the model has "
                                         r"\['a', 'b', 'c'\]$"):
        _model().vector({"y": 1.0, "a": 2.0, "x": 3.0})


def test_held_takes_names_or_values_and_fixed_uses_it():
    pm = _model()
    assert pm.held(["c", "a"]) == {"a": 1.0, "c": 3.0}
    assert pm.held({"b": 7.0, "c": None}) == {"b": 7.0, "c": 3.0}
    with pytest.raises(ModelError, match=r"^unknown parameters \['z'\]"):
        pm.held(["a", "z"])
    frozen = pm.fixed(["a"])
    assert frozen.names == ["b", "c"]
    # the frozen model at (b, c) is the full one at (a = 1, b, c)
    np.testing.assert_allclose(frozen.stiffness(np.array([2.0, 3.0])).toarray(),
                               pm.stiffness(np.array([1.0, 2.0, 3.0])).toarray())
