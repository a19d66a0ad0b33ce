"""The second run of every update: the other family of estimators, judged beside the first.

The default estimator (``constrained``) and the paper's SB-EBE estimators answer
the same question from the same data with different biases; an update report puts
both side by side (:mod:`bayesupdate.estimate.judge` holds the comparison and its
flags).  This module runs the other family on the case's stages, from the same
starts and without a global search, and compares the two.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from ..estimate.judge import EstimatorComparison, compare_estimators, staged_values
from .staged import run_stages

if TYPE_CHECKING:
    from ..estimate.results import UpdateResult
    from ..estimate.stages import CaseSpec, Stage

__all__ = ["judge_case"]


def judge_case(
    spec: CaseSpec,
    results: Sequence[tuple[Stage, UpdateResult]],
    progress: Callable[[int, Stage, UpdateResult], None] | None = None,
) -> EstimatorComparison:
    """Run the other family of estimators on a case and compare it with ``results``.

    A run of the default (``constrained``) or of the eigensensitivity peer is
    judged against the paper's estimator (Gauss–Newton on the dynamic residual,
    the case's weighting); a run of one of the paper's estimators against the
    default.  Stages and reductions are those of the case.

    Parameters
    ----------
    spec : CaseSpec
    results : sequence of (Stage, UpdateResult)
        From :func:`bayesupdate.workflows.staged.run_stages` on ``spec``.
    progress : callable, optional
        Passed to :func:`~bayesupdate.workflows.staged.run_stages` for the second run.

    Returns
    -------
    EstimatorComparison
        Row 0 is always the default family, row 1 the paper's.
    """
    from ..estimate.update import RESIDUAL_METHODS

    method = results[-1][1].method
    names = spec.model.names
    mine = staged_values(names, results)
    if method in RESIDUAL_METHODS:
        # the other estimator from the same starts, no global search: a comparison of the
        # two estimators, not of two basins
        other = run_stages(spec.with_solver(method="constrained"), progress=progress,
                           search="off")
        return compare_estimators(names, ("constrained", *staged_values(names, other)),
                                  (method, *mine), spec.truth)
    other = run_stages(spec.with_solver(method="gauss-newton"), progress=progress, search="off")
    return compare_estimators(names, (method, *mine),
                              ("gauss-newton", *staged_values(names, other)), spec.truth)
