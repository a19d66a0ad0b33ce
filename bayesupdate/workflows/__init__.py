"""Workflows: a case's staged run computed once, and what is read from it.

The floor above the estimators (:mod:`bayesupdate.estimate`) and the tools beside
them (:mod:`bayesupdate.io`, :mod:`bayesupdate.discovery`, ...), below the report
and the command line: ``io`` only reads and writes files, ``report`` only formats
results, ``cli`` only parses arguments and calls these.

* :mod:`~bayesupdate.workflows.staged` — the stages of a case in order
  (:func:`run_stages`, :func:`staged_estimate`);
* :mod:`~bayesupdate.workflows.judge` — the other family of estimators beside
  the first (:func:`judge_case`);
* :mod:`~bayesupdate.workflows.result_document` — the ``result.json`` document;
* :mod:`~bayesupdate.workflows.update` — the update (:func:`run_update`, an
  :class:`UpdateRun` that ``bayesupdate update``, the demo and the report share);
* :mod:`~bayesupdate.workflows.report_data` — what the report shows besides the
  run (:func:`report_data`).
"""

from .judge import judge_case
from .report_data import ReportData, report_data, report_data_of
from .result_document import update_document
from .staged import run_stages, staged_estimate
from .update import UpdateRun, check_case, run_update

__all__ = [
    "ReportData", "UpdateRun", "check_case", "judge_case", "report_data", "report_data_of",
    "run_stages", "run_update", "staged_estimate", "update_document",
]
