"""Estimates at a bound: a positive parameter the data drove to its floor.

The optimizer keeps a positive parameter positive by shortening the step
(:func:`bayesupdate.estimate.optimizer.keep_positive`: at most to 10 % of its value
per step), so a parameter the data would push below zero creeps to the floor 0 and
stops there, "converged", at some 1e-8 of its initial value.  Its Laplace COV and
interval then describe a point on the boundary, not a posterior: such estimates are
flagged, in ``result.json`` (``at_bound``), the terminal summary and the report.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["AT_BOUND_RTOL", "at_bound"]

#: An estimate within this fraction of its initial value of the floor 0 is at the bound.
AT_BOUND_RTOL = 1e-6


def at_bound(parameters: Sequence, estimate: np.ndarray, *,
             rtol: float = AT_BOUND_RTOL) -> list[dict]:
    """The positive parameters whose estimate lies at the positivity floor.

    Parameters
    ----------
    parameters : sequence of Parameter
        The model's parameters (``name``, ``initial``, ``positive``).
    estimate : ndarray, shape (n_p,)
        The estimate, in the parameters' own units.
    rtol : float
        Relative distance to the floor: ``|estimate| <= rtol * |initial|``.

    Returns
    -------
    list of dict
        One ``{"name", "estimate", "initial", "bound", "kind"}`` per parameter at its
        bound (``bound`` 0.0, ``kind`` ``"positivity floor"``), in model order.
    """
    out = []
    for q, p in zip(parameters, np.asarray(estimate, dtype=float)):
        scale = abs(float(q.initial)) or 1.0
        if getattr(q, "positive", False) and abs(float(p)) <= rtol * scale:
            out.append({"name": q.name, "estimate": float(p), "initial": float(q.initial),
                        "bound": 0.0, "kind": "positivity floor"})
    return out
