"""Smoke test of studies/truss_convergence.py, checking the Table 2 ratios.

Alvin (1997) Table 2: basic 180, consistent (β = 0.95, W = I) 25 iterations.
Our truss differs, so the test checks the issue's ratios: Gauss–Newton within
8 iterations and at least 10x fewer than basic, consistent at least 4x fewer
than basic, and every row that converges to the truth to 1e-6.
"""

from __future__ import annotations

import pytest

from tests._scripts import load_script


@pytest.fixture(scope="module")
def rows():
    mod = load_script("studies/truss_convergence.py", "truss_convergence")
    return {r["label"]: r for r in mod.main(repeats=1)}


def test_gauss_newton_is_fast_and_exact(rows):
    basic = rows["basic SB-EBE"]
    assert basic["converged"] and basic["max_rel_error"] < 1e-6
    for label in ("gauss-newton, W=I", "gauss-newton, W=K+ held"):
        r = rows[label]
        assert r["converged"] and r["max_rel_error"] < 1e-6
        assert r["iterations"] <= 8
        assert basic["iterations"] >= 10 * r["iterations"]


def test_consistent_linearization_is_faster_than_basic(rows):
    basic, cons = rows["basic SB-EBE"], rows["consistent b=0.95, W=I"]
    assert cons["converged"] and cons["max_rel_error"] < 1e-6
    assert basic["iterations"] >= 4 * cons["iterations"]
