"""A reduced robustness suite (benchmarks/robustness.py runs the full one).

Seeded random problems, truth within ±50 % of nominal, random sensors,
Appendix noise: no crash, no NaN, every run says why it stopped, and the
Gauss–Newton estimator converges on every one of these problems, to the
minimum that the same objective has near the truth.
"""

from __future__ import annotations

from tests._scripts import load_script


def test_reduced_robustness_suite():
    mod = load_script("benchmarks/robustness.py", "robustness")
    doc = mod.main(n_truss=5, n_shear=5, n_ladder=0, seed=3, workers=1)
    for row in doc["summary"]:
        assert row["crashes"] == 0, row
        assert row["non_finite"] == 0, row
        assert row["said_why"], row
    assert doc["gauss_newton_rate"] == 1.0
    # on these small models Gauss-Newton also ends at the minimum near the truth
    # (the same objective minimized from the truth, within a unit of chi-square)
    for row in doc["summary"]:
        if row["method"] == "gauss-newton":
            assert row["truth_basin"] == row["runs"], row
