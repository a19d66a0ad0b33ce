"""Smoke test of studies/hidden_effect.py: a tiny run returns the documented numbers.

Two hidden masses (sized to move a frequency by 1–3 %, 8–23 σ_ω of the first
mode) and one data set with nothing hidden; the full study (50 trials per kind)
is run by ``python studies/hidden_effect.py``.
"""

from __future__ import annotations

import math

import pytest

from tests._scripts import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("studies/hidden_effect.py", "hidden_effect")


def test_small_run(study):
    out = study.main(trials=1, kinds=("added_mass",), null_trials=1, seed=3, n_refine=3,
                     max_iter=10)
    assert set(out) == {"kinds", "null", "settings", "elapsed_s"}
    s = out["kinds"]["added_mass"]
    for key in ("trials", "right_rate", "right_strict_rate", "direction_rate", "ratio_ge5_rate",
                "success_rate", "ratio_median", "coverage95_rate", "size_range",
                "effect_range_pct", "accepted", "misses"):
        assert key in s
    assert s["trials"] == 1
    assert s["right_rate"] == 1.0 and s["ratio_median"] >= 5.0
    assert 1.0 <= s["effect_range_pct"][0] <= s["effect_range_pct"][1] <= 3.0 + 1e-6
    n = out["null"]
    assert n["trials"] == 1 and n["nothing_missing"] == 1 and n["false_alarm_rate"] == 0.0
    assert 0.0 <= n["pvalues_step0"][0] <= 1.0
    assert out["settings"]["sigma_omega"] == pytest.approx(math.sqrt(0.1140))
    assert "right" in study.format_table(out)


def test_unknown_kind_is_refused(study):
    with pytest.raises(ValueError, match="unknown hidden kind"):
        study.main(trials=1, kinds=("gremlin",), null_trials=0)
