"""Inputs that every estimator refuses in one line (issue 30, item 5)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bayesupdate.estimate.update import update
from bayesupdate.fem.dofs import ModelError
from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.measured import TestModes
from bayesupdate.measured.modes import TestDataError


def test_sigma_omega_zero_is_refused_by_the_test_data_themselves():
    # sample treated 0 as "no noise model" and update crashed on it: one rule, at the data
    with pytest.raises(TestDataError, match="sigma_omega = 0.0 must be finite and positive"):
        TestModes(np.array([1.0]), np.ones((2, 1)), np.arange(2), sigma_omega=0.0,
                  expected_mac=0.999)


@pytest.mark.parametrize("method", ["constrained", "gauss-newton", "eigensensitivity"])
def test_more_flat_parameters_than_data_is_refused(method):
    # three parameters without a prior, one frequency (shapes unweighted): improper
    params = [Parameter(n, 1.0, None) for n in "abc"]
    k = np.array([4.0e4, 9.0e4, 1.6e5])
    dK = {n: sp.diags(np.where(np.arange(3) == j, k, 0.0)) for j, n in enumerate("abc")}
    model = ParametricModel.from_matrices(sp.diags(k), sp.identity(3), params, dK=dK)
    test = TestModes(np.array([32.0]), np.array([[1.0]]), np.array([0]), sigma_omega=1.0)
    with pytest.raises(ModelError, match=r"3 parameters without a prior \(a, b, c\) but only "
                                         r"1 data .*give prior_cov to at least 2") as info:
        update(model, test, method=method)
    assert "\n" not in str(info.value)
