"""The Prior on a model (bayesupdate.fem.prior): kinds, spaces, starts, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from bayesupdate.fem.dofs import ModelError
from bayesupdate.fem.parametric import Parameter
from bayesupdate.fem.prior import Prior


def _prior(kind="lognormal", initial=2.0, cov=0.5):
    return Prior.from_parameters([Parameter("k", initial, cov, prior=kind),
                                  Parameter("e", 1.0, 0.1)])


def test_lognormal_has_its_median_at_the_initial_value_and_the_same_cov():
    # ln p ~ N(ln p0, s^2), s^2 = ln(1 + COV^2): the lognormal's mean is p0 exp(s^2/2) and
    # its COV sqrt(exp(s^2) - 1) = COV exactly (the standard lognormal moments)
    pr = _prior()
    s = pr.std[0]
    assert s == pytest.approx(np.sqrt(np.log1p(0.25)), rel=1e-15)
    assert np.sqrt(np.expm1(s**2)) == pytest.approx(0.5, rel=1e-12)
    assert pr.center[0] == pytest.approx(np.log(2.0)) and pr.center[1] == 1.0
    assert pr.std[1] == pytest.approx(0.1) and list(pr.log) == [True, False]


def test_penalty_is_gaussian_in_t_and_the_density_adds_the_jacobian():
    pr = _prior()
    p = np.array([3.0, 1.2])
    s = pr.std[0]
    expect = (np.log(1.5) / s) ** 2 + (0.2 / 0.1) ** 2
    assert pr.penalty(p) == pytest.approx(expect, rel=1e-12)
    # -2 log of the lognormal density in p: ((ln p - ln p0)/s)^2 + 2 ln p + const
    assert pr.density_penalty(p) == pytest.approx(expect + 2 * np.log(3.0), rel=1e-12)
    assert pr.penalty(np.array([-1.0, 1.0])) == np.inf


def test_interval_maps_back_exactly_and_is_asymmetric():
    pr = _prior()
    low, high = pr.interval(np.array([2.0, 1.0]), np.array([0.5, 0.1]))
    assert low[0] == pytest.approx(2.0 * np.exp(-1.959963984540054 * 0.5))
    assert high[0] == pytest.approx(2.0 * np.exp(1.959963984540054 * 0.5))
    assert high[0] - 2.0 > 2.0 - low[0]
    assert (low[1] + high[1]) / 2 == pytest.approx(1.0)


def test_starts_cover_the_central_95_percent_in_t():
    pr = _prior()
    s = pr.starts(64, seed=1, positive=np.array([True, True]))
    t = np.log(s[:, 0])
    half = 1.959963984540054 * pr.std[0]
    assert np.all(np.abs(t - np.log(2.0)) <= half + 1e-12)
    assert np.all(np.abs(s[:, 1] - 1.0) <= 1.959963984540054 * 0.1 + 1e-12)
    # a scrambled Sobol design fills the range: both halves of each axis are used
    assert (t < np.log(2.0)).sum() == 32 and (s[:, 1] < 1.0).sum() == 32


def test_normal_starts_of_a_positive_parameter_stay_positive():
    pr = Prior.from_parameters([Parameter("k", 1.0, 1.0)])
    s = pr.starts(32, positive=np.array([True]))
    assert s.min() >= 0.05


@pytest.mark.parametrize("kind, initial, cov, words", [
    ("lognormal", 0.0, 0.5, "positive initial value"),
    ("lognormal", -2.0, 0.5, "positive initial value"),
    ("lognormal", 1.0, None, "needs prior_cov"),
    ("normal", 1.0, 0.0, "must be positive"),
    ("normal", 1.0, -0.2, "must be positive"),
])
def test_bad_priors_are_refused_in_one_line(kind, initial, cov, words):
    with pytest.raises(ValueError, match=words) as info:
        _prior(kind, initial, cov)
    assert "\n" not in str(info.value) and "'k'" in str(info.value)


def test_an_unknown_prior_name_is_refused():
    with pytest.raises(ModelError, match="unknown prior 'gamma'.*normal, lognormal"):
        Parameter("k", 1.0, 0.5, prior="gamma")
