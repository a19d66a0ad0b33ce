"""The staged run: the stages of a case in order, computed once (Sec. V.B).

The rules of a case's stages are those of :mod:`bayesupdate.io.casefile` (which
reads them into a :class:`~bayesupdate.estimate.stages.CaseSpec`); the run's
``(Stage, UpdateResult)`` list is what the comparison
(:mod:`bayesupdate.workflows.judge`), the update workflow
(:mod:`bayesupdate.workflows.update`), the demo and the report reuse.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InputError
from ..errors import one_line as _one_line
from ..estimate.stages import CaseFileError, CaseSpec, Stage

__all__ = ["run_stages", "staged_estimate"]


# ---------------------------------------------------------------------- run
def run_stages(
    spec: CaseSpec,
    progress: Callable[[int, Stage, object], None] | None = None,
    callback: Callable[[object], None] | None = None,
    search: str = "auto",
) -> list[tuple[Stage, object]]:
    """Run the stages of a case in order (Sec. V.B; rules in :mod:`bayesupdate.io.casefile`).

    Parameters
    ----------
    spec : CaseSpec
        The case (:func:`bayesupdate.io.casefile.read_case_file`).
    progress : callable, optional
        Called as ``progress(number, stage, result)`` (number from 1) after
        each stage.
    callback : callable, optional
        Passed to :func:`bayesupdate.estimate.update.update` (called with every
        iteration's record).
    search : {"auto", "always", "off"}
        The global search of the final stage (:mod:`bayesupdate.estimate.search`);
        the earlier ones never search (they hold parameters the data reject).

    Returns
    -------
    list of (Stage, UpdateResult)
        One per stage; a result's ``names`` are the stage's free parameters.

    Raises
    ------
    CaseFileError
        If a stage cannot be set up (e.g. a reduction with a singular K_oo),
        naming the case and the stage.
    """
    from ..estimate.update import update
    from ..kernel.reduced import reduce_for_update

    model = spec.model
    current = dict(zip(model.names, model.initial.tolist()))
    out: list[tuple[Stage, object]] = []
    for number, stage in enumerate(spec.stages, start=1):
        held = {n: current[n] for n in model.names if n not in stage.parameters}
        sub = model.fixed(held) if held else model
        start = np.array([current[n] for n in sub.names])
        test = spec.test.select([spec.mode_numbers.index(m) for m in stage.modes])
        try:
            if stage.reduction == "none":
                m, t = sub, test
            else:
                m, t = reduce_for_update(sub, test, method=stage.reduction,
                                         extra_dofs=stage.extra_dofs, n_modes=stage.n_modes,
                                         at=start)
            extra = {} if callback is None else {"callback": callback}
            # earlier stages hold parameters the data reject: no search there
            extra["search"] = search if number == len(spec.stages) else "off"
            result = update(m, t, start=start, **stage.solver.as_kwargs(), **extra)
        except InputError as err:
            raise CaseFileError(f"{spec.path}: stage {number} ({stage.name}): "
                                f"{_one_line(err)}") from None
        for name, value in zip(result.names, result.estimate.tolist()):
            current[name] = float(value)
        out.append((stage, result))
        if progress is not None:
            progress(number, stage, result)
    return out


def staged_estimate(spec: CaseSpec, results: Sequence[tuple[Stage, object]]) -> np.ndarray:
    """Every parameter of ``spec.model`` after the stages.

    A parameter keeps the estimate of the last stage that freed it, or its
    initial value if no stage did.

    Parameters
    ----------
    spec : CaseSpec
    results : sequence of (Stage, UpdateResult)
        From :func:`run_stages` on ``spec``.

    Returns
    -------
    ndarray, shape (n_p,)
        In the order of ``spec.model.names`` (the model's own units).
    """
    estimates: dict[str, float] = {}
    for _, result in results:
        estimates.update(zip(result.names, result.estimate.tolist()))
    return spec.model.vector(estimates)
