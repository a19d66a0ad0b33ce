"""Smoke test of studies/residual_at_scale.py on the smallest tower (576 DOFs).

Started at the truth, a consistent estimator stays within a few posterior
standard deviations of it: here Gauss–Newton with W = K⁺, the
eigensensitivity peer and the constrained estimator must end within |z| < 4
(σ from the Gauss–Newton form of Eq. 36) and all must converge.  W = I (force
residual) is run and reported, not checked: its minimum moves to a softer
structure under mode-shape noise (DESIGN.md §2, "known pitfall").
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

STUDY = Path(__file__).resolve().parents[1] / "studies" / "residual_at_scale.py"


def test_small_tower_estimators_stay_at_the_truth():
    spec = importlib.util.spec_from_file_location("residual_at_scale", STUDY)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = {r["estimator"]: r for r in mod.main(levels=(8,), seeds=(0,), max_iter=15)}
    assert set(rows) == set(mod.ESTIMATORS)
    for label in ("gauss-newton W=K+", "eigensensitivity", "constrained"):
        r = rows[label]
        assert r["converged"], label
        assert r["max_abs_z"] < 4.0, (label, r["max_abs_z"])
        assert r["objective"] <= r["objective_at_truth"] + 1e-6 * r["objective_at_truth"]
    assert np.isfinite(rows["gauss-newton W=I"]["objective"])
