"""The update workflow: a case's staged run and everything read from it, computed once.

:func:`run_update` runs the stages (:mod:`bayesupdate.workflows.staged`), takes
every parameter's estimate, correlates the model with the test before and after
(Tables 4 and 6), builds the ``result.json`` document
(:mod:`bayesupdate.workflows.result_document`), runs the other family of
estimators beside it (:mod:`bayesupdate.workflows.judge`) and reads the
goodness-of-fit and prior-data conflict checks of the final stage.  The
:class:`UpdateRun` it returns is what ``bayesupdate update``, the demo and the
report use; none of them runs a stage again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..estimate.judge import EstimatorComparison, fit_test_lines, prior_conflict_lines
from .judge import judge_case
from .result_document import update_document
from .staged import run_stages, staged_estimate

if TYPE_CHECKING:
    from ..estimate.results import UpdateResult
    from ..estimate.stages import CaseSpec, Stage
    from ..modal.correlation import CorrelationRow

__all__ = ["UpdateRun", "bound_text", "check_case", "run_update"]

#: A report section: (title, Markdown text, figures).
Section = tuple[str, str, list]


def bound_text(bound: dict) -> str:
    """One at-bound parameter (an entry of ``result.json``'s ``at_bound``), in words."""
    return (f"{bound['name']} is at its {bound['kind']} ({bound['estimate']:.3g}, initial "
            f"{bound['initial']:.4g}): the data push it past {bound['bound']:g}, so its COV and "
            "interval describe the boundary, not a posterior (hold it, give it a lognormal "
            "prior, or look for what the model lacks)")


@dataclass(frozen=True)
class UpdateRun:
    """A case's staged update, its correlation tables, comparison and checks.

    Attributes
    ----------
    spec : CaseSpec
        The case as run.
    results : list of (Stage, UpdateResult)
        One per stage (:func:`bayesupdate.workflows.staged.run_stages`).
    estimate : ndarray, shape (n_p,)
        Every parameter of ``spec.model`` after the stages.
    before, after : list of CorrelationRow
        Tables 4 and 6: the model at its initial values and at ``estimate``
        against every test mode of the case.
    seconds : float
        Wall time of the stages, s.
    document : dict
        ``result.json`` without the comparison (:meth:`result_document` adds it).
    comparison : EstimatorComparison or None
        The other family of estimators beside this one (None when not run).
    fit_lines : list of str
        One χ² goodness-of-fit line per stage (a ``warning:`` on the last when
        it rejects the fit).
    conflict_warnings : list of str
        The final stage's prior-data conflict warning (or none).
    conflict_table : str
        Its Markdown table ('' without a check).
    """

    spec: CaseSpec
    results: list[tuple[Stage, UpdateResult]]
    estimate: np.ndarray
    before: list[CorrelationRow]
    after: list[CorrelationRow]
    seconds: float
    document: dict
    comparison: EstimatorComparison | None = None
    fit_lines: list[str] = field(default_factory=list)
    conflict_warnings: list[str] = field(default_factory=list)
    conflict_table: str = ""

    @property
    def converged(self) -> bool:
        """True when every stage converged."""
        return all(r.converged for _, r in self.results)

    @property
    def notices(self) -> list[str]:
        """Every warning, one line each: estimators, fit test, prior conflict, bounds."""
        out = [] if self.comparison is None else self.comparison.warnings()
        out += [t for t in self.fit_lines if t.startswith("warning")]
        out += self.conflict_warnings
        return out + [f"warning: {bound_text(b)}" for b in self.document["at_bound"]]

    def result_document(self, **extra: object) -> dict:
        """``result.json``: :attr:`document`, then ``extra`` entries, then the comparison."""
        doc = {**self.document, **extra}
        if self.comparison is not None:
            doc["paper_comparison"] = self.comparison.as_dict()
        return doc

    def sections(self, comparison_note: str = "",
                 conflict_title: str = "Prior-data conflict") -> list[Section]:
        """The report's sections of the comparison and the checks (those that have content).

        Parameters
        ----------
        comparison_note : str
            A paragraph under the comparison's table.
        conflict_title : str
            The title of the prior-data conflict section.

        Returns
        -------
        list of (title, markdown, figures)
        """
        out: list[Section] = []
        if self.comparison is not None:
            text = self.comparison.markdown()
            out.append(("The paper's estimator beside the default",
                        f"{text}\n\n{comparison_note}" if comparison_note else text, []))
        if self.fit_lines:
            out.append(("Goodness of fit", "\n".join(f"* {t}" for t in self.fit_lines), []))
        if self.conflict_table:
            out.append((conflict_title, self.conflict_table, []))
        return out


def check_case(spec: CaseSpec, where: str) -> list[CorrelationRow]:
    """The initial model–test comparison (Table 4), once the test is known to fit the model.

    Refuses a test that does not correlate with the model before any update
    work, then states the noise rule once (a stderr note when the test got the
    Appendix noise).

    Parameters
    ----------
    spec : CaseSpec
    where : str
        The case, for the messages.

    Returns
    -------
    list of CorrelationRow
        For :func:`run_update`'s ``before``.

    Raises
    ------
    InputError
        When no test mode correlates with the model.
    """
    from ..io.loaders import check_model_test
    from ..measured.noise_rule import state_noise
    from ..modal.tables import correlate

    before = correlate(spec.model, None, spec.test)
    check_model_test(before, where)
    state_noise(spec.test, spec.test_source)
    return before


def run_update(
    spec: CaseSpec,
    *,
    before: Sequence[CorrelationRow] | None = None,
    compare: bool = True,
    progress: Callable[[int, Stage, UpdateResult], None] | None = None,
    callback: Callable[[object], None] | None = None,
    on_compare: Callable[[], None] | None = None,
) -> UpdateRun:
    """Run a case's stages once and read everything the outputs need from them.

    Parameters
    ----------
    spec : CaseSpec
    before : sequence of CorrelationRow, optional
        Table 4 when the caller has it (:func:`check_case`); computed otherwise.
    compare : bool
        Also run the other family of estimators (:func:`~bayesupdate.workflows.judge.
        judge_case`; the update's second run).
    progress : callable, optional
        Called as ``progress(number, stage, result)`` after each stage of the
        first run.
    callback : callable, optional
        Called with every iteration's record of the first run.
    on_compare : callable, optional
        Called before the second run (a progress line).

    Returns
    -------
    UpdateRun
    """
    from ..modal.tables import correlate

    before = list(before) if before is not None else correlate(spec.model, None, spec.test)
    t0 = time.perf_counter()
    results = run_stages(spec, progress=progress, callback=callback)
    seconds = time.perf_counter() - t0
    estimate = staged_estimate(spec, results)
    after = correlate(spec.model, estimate, spec.test)
    document = update_document(spec, results, estimate, before, after)
    comparison = None
    if compare:
        if on_compare is not None:
            on_compare()
        comparison = judge_case(spec, results)
    warnings, table = prior_conflict_lines(results)
    return UpdateRun(spec, results, estimate, before, after, seconds, document, comparison,
                     fit_test_lines(results), warnings, table)
