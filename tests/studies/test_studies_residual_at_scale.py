"""Smoke test of studies/residual_at_scale.py on the smallest tower (576 DOFs).

Started at the truth, a consistent estimator stays within a few posterior
standard deviations of it: here Gauss–Newton with W = K⁺, the
eigensensitivity peer and the constrained estimator must end within |z| < 4
(σ from the Gauss–Newton form of Eq. 36) and all must converge.  W = I (force
residual) is run and reported, not checked: its minimum moves to a softer
structure under mode-shape noise (DESIGN.md §2, "known pitfall").
"""

from __future__ import annotations

import numpy as np

from tests._scripts import load_script


def test_small_tower_estimators_stay_at_the_truth():
    mod = load_script("studies/residual_at_scale.py", "residual_at_scale")
    rows = {r["estimator"]: r for r in mod.main(levels=(8,), seeds=(0,), max_iter=15)}
    assert set(rows) == set(mod.ESTIMATORS)
    for label in ("gauss-newton W=K+", "eigensensitivity", "constrained"):
        r = rows[label]
        assert r["converged"], label
        assert r["max_abs_z"] < 4.0, (label, r["max_abs_z"])
        assert r["objective"] <= r["objective_at_truth"] + 1e-6 * r["objective_at_truth"]
    assert np.isfinite(rows["gauss-newton W=I"]["objective"])
