"""The ``result.json`` document of an update (``bayesupdate update`` and the demo).

Fields are described in ``docs/results.md``; the updated model's frequencies are
solved here, once, so that the document is complete when it is written.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..estimate.results import UpdateResult
    from ..estimate.stages import CaseSpec, Stage
    from ..modal.correlation import CorrelationRow

__all__ = ["update_document"]


def update_document(
    spec: CaseSpec,
    results: Sequence[tuple[Stage, UpdateResult]],
    estimate: np.ndarray,
    before: Sequence[CorrelationRow],
    after: Sequence[CorrelationRow],
) -> dict:
    """The ``result.json`` document of an update (one stage or several).

    Every parameter of the case is listed; its std and updated COV come from
    the last stage that freed it (Eq. 36 at that stage's estimate).

    Parameters
    ----------
    spec : CaseSpec
    results : sequence of (Stage, UpdateResult)
        From :func:`bayesupdate.workflows.staged.run_stages`.
    estimate : ndarray, shape (n_p,)
        Every parameter after the stages.
    before, after : sequence of CorrelationRow
        Tables 4 and 6 (at the initial values and at ``estimate``).

    Returns
    -------
    dict
        JSON-ready.
    """
    last = results[-1][1]
    doc = last.as_dict()
    rows = {}
    for _, res in results:
        for j, name in enumerate(res.names):
            rows[name] = res.as_dict()["parameters"][j]
    params = []
    for j, name in enumerate(spec.model.names):
        q = spec.model.parameters[j]
        row = dict(rows.get(name, {"name": name, "std": None, "std_gauss_newton": None,
                                   "cov_pct_updated": None}))
        row["initial"] = float(q.initial)
        row["estimate"] = float(estimate[j])
        row["cov_pct_initial"] = None if q.prior_cov is None else 100.0 * float(q.prior_cov)
        row["updated"] = name in rows
        params.append(row)
    doc["parameters"] = params
    doc["converged"] = all(r.converged for _, r in results)
    doc["iterations"] = int(sum(r.iterations for _, r in results))
    doc["estimate"] = dict(zip(spec.model.names, [float(v) for v in estimate]))
    if len(results) > 1:
        doc["stages"] = [{"name": st.name, "parameters": list(st.parameters),
                          "modes": list(st.modes), "reduction": st.reduction, **r.as_dict()}
                         for st, r in results]
    from ..estimate.bounds import at_bound

    doc["at_bound"] = at_bound(spec.model.parameters, estimate)
    test = spec.test
    doc["noise"] = {"sigma_omega": test.sigma_omega, "expected_mac": test.expected_mac,
                    "source": ("Appendix default (the test data give none)"
                               if test.meta.get("noise_note") else "the test data or case file")}
    doc["updated_frequencies_hz"] = _updated_frequencies(spec, estimate, after)
    doc["correlation_initial"] = _rows(before)
    doc["correlation"] = _rows(after)
    if spec.truth:
        doc["truth"] = spec.truth
    return doc


def _updated_frequencies(spec: CaseSpec, estimate: np.ndarray,
                         after: Sequence[CorrelationRow]) -> list[float]:
    """The updated model's first flexible frequencies, Hz (as many as the paired modes reach)."""
    from ..modal.eigen import solve_modes

    n = max([spec.test.n_modes] + [int(r.model_mode) for r in after])
    p = spec.model.check_p(estimate)
    sol = solve_modes(spec.model.stiffness(p), spec.model.mass(p), n)
    return [float(f) for f in sol.frequencies_hz[:n]]


def _rows(rows):
    from ..modal.tables import rows_as_dicts

    return rows_as_dicts(rows)
