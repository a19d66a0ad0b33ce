"""Scoring helpers: the golden-section search of a multiplier's narrow basin.

Reference: a function of known minimum (closed form).
"""

from __future__ import annotations

import math

import pytest

from bayesupdate.discovery.scoring import _golden

GRID = (0.03, 0.1, 0.25, 0.5, 0.8, 0.95)


def _basin(v: float) -> float:
    """A misfit with a narrow basin at 0.27 (width 0.02) over a broad slope."""
    return 4e4 * (1.0 - math.exp(-((v - 0.27) / 0.02) ** 2)) + 1e3 * abs(math.log(v / 0.27))


def test_golden_section_finds_the_basin_between_the_grid_values():
    start = min((_basin(v), v) for v in GRID)
    assert start[1] == 0.25 and start[0] > 1e4  # the grid misses the basin
    j, v = _golden(_basin, start, GRID)
    assert v == pytest.approx(0.27, abs=0.005) and j < 100.0


def test_golden_section_stays_inside_the_upper_bound_and_keeps_a_better_start():
    j, v = _golden(lambda v: -v, (-0.95, 0.95), GRID, top=1.0)
    assert v <= 1.0 and j <= -0.95
    assert _golden(lambda v: 1.0, (0.0, 0.5), GRID) == (0.0, 0.5)  # nothing better
    assert _golden(lambda v: 0.0, (1.0, 0.33), GRID) == (1.0, 0.33)  # not a grid value
