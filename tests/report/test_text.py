"""bayesupdate.report.text: a fixed-width table from its columns."""

from __future__ import annotations

import math

from bayesupdate.report.text import Column, text_table


def test_headings_take_the_values_width_and_alignment():
    columns = (Column("name", "name", "<6"), Column("x", "x", ">8.3f"), Column("y", "y", "8.1e"),
               Column("ok", lambda r: "yes" if r["ok"] else "no", gap=1))
    rows = [{"name": "a", "x": 1.5, "y": 2e-3, "ok": True},
            {"name": "bb", "x": None, "ok": False},        # None and a missing key: nan
            {"name": "ccc", "x": math.nan, "y": -1.0, "ok": True}]
    assert text_table(columns, rows) == [
        "name         x       y ok",
        "-------------------------",
        "a        1.500 2.0e-03 yes",
        "bb         nan     nan no",
        "ccc        nan-1.0e+00 yes",     # a value wider than its column pushes the rest
    ]
