"""What the update report shows that the run does not hold: solved here, once, for the view.

:func:`report_data` takes a staged run (:class:`~bayesupdate.workflows.update.UpdateRun`
or its parts) and computes the report's figures' data — the MAC matrices of the
test modes against the model's modes before and after (the model solved at both
points), the residual indicator of Eq. 7 on the full model's DOFs at the final
estimate (:func:`final_localization`), the updated model's modes paired with the
test modes for the mode-shape figure — and, for a NASTRAN case, the bulk data
value of every parameter (read from the deck).  :mod:`bayesupdate.report.document`
formats a :class:`ReportData`; it solves nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..discovery.localize import Localization
    from ..estimate.results import UpdateResult
    from ..estimate.stages import CaseSpec, Stage
    from ..modal.correlation import CorrelationRow
    from .update import UpdateRun

__all__ = ["MAC_EXTRA_MODES", "MODE_SHAPE_PANELS", "FIELD_UNITS", "ModeShapes", "ReportData",
           "final_localization", "physical_values", "report_data", "report_data_of"]

#: Model modes beyond the test's in the MAC matrices.
MAC_EXTRA_MODES = 4
#: Paired test modes drawn in the mode-shape figure (the first ones).
MODE_SHAPE_PANELS = 12
#: Dimensions of the bulk data parameter fields, in the model's units of force F,
#: length L and mass M (a BDF carries no unit system; a case's ``[units]`` names them).
FIELD_UNITS = {"A": "L²", "I1": "L⁴", "I2": "L⁴", "J": "L⁴", "NSM": "M/L", "E": "F/L²",
               "G": "F/L²", "RHO": "M/L³", "K1": "F/L", "K2": "F/L", "K3": "F/L",
               "K4": "F·L/rad", "K5": "F·L/rad", "K6": "F·L/rad", "K": "F/L", "M": "M",
               "I11": "M·L²", "I22": "M·L²", "I33": "M·L²"}


@dataclass(frozen=True)
class ModeShapes:
    """The updated model's modes paired with test modes (the mode-shape figure).

    Attributes
    ----------
    rows : list of CorrelationRow
        The paired rows of Table 6 drawn (at most :data:`MODE_SHAPE_PANELS`).
    test : ndarray, shape (n_meas, n_panels)
        The test shapes of those rows at the sensor DOFs.
    model : ndarray, shape (n_dof, n_panels)
        Their model modes over every model DOF (the solver's scale and sign).
    """

    rows: list[CorrelationRow]
    test: np.ndarray
    model: np.ndarray


@dataclass(frozen=True)
class ReportData:
    """A staged run and what its report shows besides (:func:`report_data`).

    Attributes
    ----------
    spec : CaseSpec
    results : list of (Stage, UpdateResult)
    estimate : ndarray, shape (n_p,)
        Every parameter after the stages (checked against the model).
    before, after : list of CorrelationRow
        Tables 4 and 6.
    mac_initial, mac_final : ndarray, shape (n_test_modes, n_test_modes + MAC_EXTRA_MODES)
        MAC of every test mode against the model's first modes, at the initial
        values and at ``estimate``.
    localization : Localization or None
        The residual indicator (Eq. 7) at ``estimate`` on the full model's DOFs;
        None when the model has no node coordinates (no geometry figure).
    shapes : ModeShapes or None
        None when no test mode is paired.
    physical : dict of str to (float, str)
        ``{parameter: (bulk data value at p = 1, dimension)}`` for a NASTRAN case, else {}.
    """

    spec: CaseSpec
    results: list[tuple[Stage, UpdateResult]]
    estimate: np.ndarray
    before: list[CorrelationRow]
    after: list[CorrelationRow]
    mac_initial: np.ndarray
    mac_final: np.ndarray
    localization: Localization | None = None
    shapes: ModeShapes | None = None
    physical: dict[str, tuple[float, str]] = field(default_factory=dict)


def report_data(
    spec: CaseSpec,
    results: Sequence[tuple[Stage, UpdateResult]],
    estimate: np.ndarray,
    before: Sequence[CorrelationRow],
    after: Sequence[CorrelationRow],
) -> ReportData:
    """Solve what the update report shows besides the run.

    Parameters
    ----------
    spec : CaseSpec
    results : sequence of (Stage, UpdateResult)
        From :func:`bayesupdate.workflows.staged.run_stages`.
    estimate : ndarray, shape (n_p,)
        Every parameter after the stages
        (:func:`~bayesupdate.workflows.staged.staged_estimate`).
    before, after : sequence of CorrelationRow
        :func:`bayesupdate.modal.tables.correlate` at the initial values and at ``estimate``.

    Returns
    -------
    ReportData
    """
    estimate = spec.model.check_p(estimate)
    results, after = list(results), list(after)
    geo = spec.model.geometry
    drawn = geo is not None and hasattr(geo, "nodes") and hasattr(geo, "elements")
    return ReportData(spec, results, estimate, list(before), after,
                      _mac_matrix(spec, None), _mac_matrix(spec, estimate),
                      final_localization(spec, results, estimate) if drawn else None,
                      _mode_shapes(spec, estimate, after), physical_values(spec))


def report_data_of(run: UpdateRun) -> ReportData:
    """:func:`report_data` of an :class:`~bayesupdate.workflows.update.UpdateRun`.

    Parameters
    ----------
    run : UpdateRun

    Returns
    -------
    ReportData
    """
    return report_data(run.spec, run.results, run.estimate, run.before, run.after)


def _mac_matrix(spec: CaseSpec, p: np.ndarray | None) -> np.ndarray:
    """MAC of the test modes against the model's first modes at ``p``, (n_test, n_test + 4)."""
    from ..modal.correlation import mac
    from ..modal.eigen import solve_modes

    test = spec.test
    p = spec.model.check_p(p)
    sol = solve_modes(spec.model.stiffness(p), spec.model.mass(p),
                      test.n_modes + MAC_EXTRA_MODES)
    return mac(test.shapes, sol.shapes[test.dofs])


def final_localization(spec: CaseSpec, results: Sequence[tuple[Stage, UpdateResult]],
                       estimate: np.ndarray) -> Localization:
    """Localization (Eq. 7) on the full model's DOFs at the final estimate.

    The last stage's kernel evaluation is reused when that stage updated the
    full model; after a reduced stage (or an estimator without one) the residual
    is evaluated on the full model at ``estimate``.

    Parameters
    ----------
    spec : CaseSpec
    results : sequence of (Stage, UpdateResult)
    estimate : ndarray, shape (n_p,)

    Returns
    -------
    Localization
    """
    from ..discovery.localize import localize
    from ..kernel.residual import ResidualProblem

    stage, res = results[-1]
    ev = res.evaluation if stage.reduction == "none" else None
    if ev is None:
        test = spec.test.select([spec.mode_numbers.index(m) for m in stage.modes])
        # the modal-data estimators have no W: localize with the case's (Eq. 7 on W Z φ)
        weighting = res.weighting if res.weighting != "n/a" else stage.solver.weighting
        problem = ResidualProblem(spec.model, test, weighting=weighting)
        ev = problem.evaluate(spec.model.check_p(estimate), jacobian=False)
    return localize(spec.model, ev)


def _mode_shapes(spec: CaseSpec, estimate: np.ndarray,
                 after: Sequence[CorrelationRow]) -> ModeShapes | None:
    """The first :data:`MODE_SHAPE_PANELS` paired test modes and their model modes."""
    from ..modal.eigen import solve_modes

    rows = [r for r in after if r.model_mode > 0][:MODE_SHAPE_PANELS]
    if not rows:
        return None
    p = spec.model.check_p(estimate)
    sol = solve_modes(spec.model.stiffness(p), spec.model.mass(p),
                      max(r.model_mode for r in rows))
    test = spec.test.shapes[:, [r.test_mode - 1 for r in rows]]
    return ModeShapes(rows, test, sol.shapes[:, [r.model_mode - 1 for r in rows]])


def physical_values(spec: CaseSpec) -> dict[str, tuple[float, str]]:
    """{parameter: (bulk data value at p = 1, dimension)} for a NASTRAN case, else {}.

    The parameters of a BDF case multiply a field (``K5 of PBUSH 2``): the
    physical value of an estimate p is p times the field in the deck.  A
    parameter the deck does not give is left out (the column is an addition,
    never a failure).

    Parameters
    ----------
    spec : CaseSpec

    Returns
    -------
    dict of str to (float, str)
        The dimension in F, L, M (:data:`FIELD_UNITS`).
    """
    source = str(getattr(spec, "model_source", "") or "")
    if not source.lower().endswith((".bdf", ".dat", ".nas", ".blk")):
        return {}
    try:
        from ..io.nastran.read import FIELDS, BulkParameter, card_object, load_bdf

        bdf = load_bdf(source)[0]
        out = {}
        for q in spec.model.parameters:
            field_name, _, rest = str(q.description).partition(" of ")
            card, _, ident = rest.partition(" ")
            bp = BulkParameter.coerce((q.name, card, int(ident), field_name))
            attr, index = FIELDS[bp.card][bp.field][1][0]
            value = getattr(card_object(bdf, bp, Path(source)), attr)
            value = value if index is None else (list(value) + [None] * 6)[index]
            out[q.name] = (float(np.ravel(np.asarray(value, dtype=float))[0]),
                           FIELD_UNITS.get(bp.field, ""))
        return out
    except Exception:  # noqa: BLE001 - the physical column is an addition, never a failure
        return {}
