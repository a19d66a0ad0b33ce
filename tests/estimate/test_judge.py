"""The paper's estimator judged beside the default (bayesupdate.estimate.judge)."""

from __future__ import annotations

import numpy as np

from bayesupdate.estimate.judge import FLAG_SIGMA, compare_estimators


def test_distance_flags_and_truth_misses():
    names = ["a", "b", "c"]
    default = ("constrained", np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.1, 0.1]))
    paper = ("gauss-newton", np.array([1.05, 2.5, np.nan]), np.array([0.2, 0.05, 0.1]))
    c = compare_estimators(names, default, paper, {"a": 1.0, "b": 2.3})
    assert c.names == ["a", "b"]  # c was not updated by the paper's estimator
    np.testing.assert_allclose(c.distance_sigma, [0.5, 5.0])
    assert c.disagree == ["b"] and FLAG_SIGMA == 2.0
    # default: b = 2.0 +- 0.196 misses 2.3; paper: b = 2.5 +- 0.098 misses 2.3
    assert c.misses(0) == ["b"] and c.misses(1) == ["b"]
    md = c.markdown()
    assert "⚠" in md.splitlines()[3] and "⚠" not in md.splitlines()[2]
    assert md.count("✗") == 3  # two misses in the table plus the legend
    doc = c.as_dict()
    assert doc["disagree"] == ["b"] and doc["parameters"][1]["truth"] == 2.3
    assert len(c.warnings()) == 3


def test_a_wide_paper_interval_is_no_disagreement():
    """The L-pipe deck (tests by hand, 2026-12-24): both right, the paper's sigma 21x wider.

    E: constrained 0.97010 +- 0.00031, Gauss-Newton 0.97614 +- 0.00657, truth 0.97.
    19 default sigma apart, but 0.92 sigma of their difference, sqrt(sd_p^2 - sd_d^2):
    not flagged.  A biased paper's estimate with a tight sigma still is.
    """
    c = compare_estimators(["E", "K"], ("constrained", [0.97010, 1.0], [0.00031, 0.01]),
                           ("gauss-newton", [0.97614, 1.1], [0.00657, 0.012]), {"E": 0.97})
    np.testing.assert_allclose(c.distance_sigma[0], (0.97614 - 0.97010) / 0.00031)
    np.testing.assert_allclose(c.difference_sigma,
                               [0.00604 / np.sqrt(0.00657**2 - 0.00031**2), 0.1 / 0.01])
    assert c.disagree == ["K"] and c.misses(0) == [] and c.misses(1) == []
    assert "| +0.92 |" in c.markdown()


def test_no_truth_no_misses():
    c = compare_estimators(["a"], ("x", [1.0], [0.1]), ("y", [1.1], [0.1]))
    assert c.truth is None and c.misses(0) == [] and c.disagree == []
    assert "Truth" not in c.markdown()
