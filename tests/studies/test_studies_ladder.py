"""Smoke test of studies/ladder.py: the Tables 4-6 analog on the synthetic LADDER.

Alvin (1997) Sec. V.B: the staged update brought the largest frequency error
from 43 % to below 4 %, the COVs far below the prior ones, and improved the
withheld modes 13 and 14.  Our synthetic ladder starts at 14.7 %; the test
checks the issue's targets (above 10 % before, below 2 % after over modes
1-12), falling COVs, better withheld modes, and the parameters that the data
identify within 3 % of the truth.
"""

from __future__ import annotations

import pytest

from tests._scripts import load_script


@pytest.fixture(scope="module")
def doc():
    return load_script("studies/ladder.py", "ladder_study").main()


def test_frequency_error_falls_below_two_percent(doc):
    assert doc["max_error_pct"]["before"] > 10.0
    assert doc["max_error_pct"]["after"] < 2.0
    assert all(st["converged"] for st in doc["stages"])


def test_withheld_modes_improve(doc):
    for mode in (13, 14):
        w = doc["withheld"][mode]
        assert w["after"] < w["before"]
        assert w["mac_after"] >= w["mac_before"]


def test_cov_falls_and_identified_parameters_match_the_truth(doc):
    freed = {n: p for n, p in doc["parameters"].items() if p["freed"]}
    assert set(freed) == {"K_thx", "K_thy", "K_thz", "I1", "I2", "J"}
    for p in freed.values():
        assert p["cov_updated_pct"] < p["cov_initial_pct"]
    for name in ("K_thx", "K_thz", "I1", "I2"):
        p = freed[name]
        assert p["estimate_ratio"] == pytest.approx(p["truth_ratio"], rel=0.03), name


def test_screen_explains_why_k_uy_is_held(doc):
    info = doc["information"]
    assert doc["parameters"]["K_uy"]["estimate_ratio"] == 1.0
    assert max(info["K_ux"], info["K_uy"], info["K_uz"]) < 10.0
    assert min(info[n] for n in ("K_thx", "K_thy", "K_thz", "I1", "I2", "J")) > 100.0
