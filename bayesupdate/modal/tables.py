"""Test–analysis tables in the paper's form (Tables 4, 5 and 6).

:func:`correlate` solves the model's modes at given parameters and pairs
them with the test modes by MAC (Tables 4 and 6); :func:`parameter_table`
formats estimates with their prior and posterior COV (Table 5).
"""

from __future__ import annotations

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from .correlation import CorrelationRow, correlation_table, format_correlation_table
from .eigen import solve_modes

__all__ = ["correlate", "parameter_table", "format_correlation_table", "rows_as_dicts"]


def correlate(
    model: ParametricModel, p: np.ndarray | None, test: TestModes, *, n_extra: int = 4
) -> list[CorrelationRow]:
    """Pair the model's modes at ``p`` with the test modes (Table 4/6 rows).

    Parameters
    ----------
    model : ParametricModel
    p : ndarray, shape (n_p,), or None for the initial values
    test : TestModes
    n_extra : int
        Model modes computed beyond the number of test modes, so that a test
        mode can pair with a model mode of a different order.

    Returns
    -------
    list of CorrelationRow
    """
    p = model.check_p(p)
    sol = solve_modes(model.stiffness(p), model.mass(p), test.n_modes + n_extra)
    return correlation_table(test.frequencies_hz, test.shapes, sol.frequencies_hz,
                             sol.shapes[test.dofs])


def rows_as_dicts(rows: list[CorrelationRow]) -> list[dict]:
    """Correlation rows as JSON-ready dicts."""
    return [{"test_mode": r.test_mode, "test_hz": float(r.test_hz), "model_mode": r.model_mode,
             "model_hz": float(r.model_hz), "diff_pct": float(r.diff_pct), "mac": float(r.mac)}
            for r in rows]


def parameter_table(result, title: str = "Parameter update results") -> str:
    """Table 5 form: final value relative to initial, COV % initial and updated.

    Parameters
    ----------
    result : UpdateResult
    title : str

    Returns
    -------
    str
    """
    lines = [title, f"{'Parameter':<14}{'Initial':>12}{'Final':>12}{'Final/Init':>12}"
             f"{'COV% init':>11}{'COV% upd':>11}"]
    for j, name in enumerate(result.names):
        init, est = result.initial[j], result.estimate[j]
        ci, cu = result.cov_pct_initial[j], result.cov_pct_updated[j]
        ci_txt = f"{ci:11.4g}" if np.isfinite(ci) else f"{'none':>11}"
        cu_txt = f"{cu:11.4g}" if np.isfinite(cu) else f"{'n/a':>11}"
        lines.append(f"{name:<14}{init:12.5g}{est:12.5g}{est / init:12.5f}{ci_txt}{cu_txt}")
    return "\n".join(lines)
