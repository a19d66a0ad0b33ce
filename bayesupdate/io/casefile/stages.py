"""The ``[[stage]]`` tables of a case file: staged updates (the paper's Sec. V.B).

Each stage names its free parameters, its test modes and its reduction
(``guyan``, ``craig-bampton`` or ``none``) with its extra kept DOFs; its
solver keys override ``[solver]``.  The stages run in
:func:`bayesupdate.workflows.staged.run_stages`.
"""

from __future__ import annotations

from ...estimate.stages import REDUCTIONS, SOLVER_KEYS, STAGE_KEYS, BadCase, SolverOptions, Stage
from ...fem.dofs import DOF_LABELS, ModelError, label_index
from ...fem.parametric import ParametricModel
from .checks import as_int, as_list, as_str, check_keys, solver_options

__all__ = ["case_stages"]


def _extra_dofs(value: object, model: ParametricModel, where: str) -> tuple[int, ...]:
    out: list[int] = []
    for item in as_list(value, f"{where} extra_dofs"):
        if isinstance(item, str):
            try:
                label = DOF_LABELS[label_index(item)]
            except ModelError as err:
                raise BadCase(f"{where} extra_dofs: {err}") from None
            hits = [k for k, (_, lab) in enumerate(model.dofs.free) if lab == label]
            if not hits:
                raise BadCase(f"{where} extra_dofs: the model has no {label} DOF")
            out.extend(hits)
        elif (isinstance(item, list) and len(item) == 2 and isinstance(item[0], int)
              and isinstance(item[1], str)):
            try:
                out.append(model.dofs.index(item[0], item[1]))
            except ModelError as err:
                raise BadCase(f"{where} extra_dofs {item!r}: {err}") from None
        else:
            raise BadCase(f"{where} extra_dofs entry {item!r} must be a label (every node) or "
                       "[node, label]")
    return tuple(dict.fromkeys(out))


def case_stages(doc: dict, model: ParametricModel, mode_numbers: tuple[int, ...],
                solver: SolverOptions) -> tuple[Stage, ...]:
    """The case's stages, checked; without ``[[stage]]`` the one stage ``"all"``.

    Parameters
    ----------
    doc : dict
        The case file.
    model : ParametricModel
        The case's model (its parameter names and DOFs).
    mode_numbers : tuple of int
        The selected test modes (1-based numbers of the test file).
    solver : SolverOptions
        The case's ``[solver]``, which a stage's own solver keys override.
    """
    if "stage" not in doc:
        return (Stage("all", tuple(model.names), mode_numbers, solver=solver),)
    raw = doc["stage"]
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise BadCase("'stage' must be an array of tables ([[stage]])")
    out = []
    for i, e in enumerate(raw, start=1):
        where = f"[[stage]] {i}"
        check_keys(e, STAGE_KEYS, where)
        name = as_str(e["name"], f"{where} name") if "name" in e else f"stage {i}"
        if "parameters" not in e:
            raise BadCase(f"{where}: missing key 'parameters'")
        params = as_list(e["parameters"], f"{where} parameters")
        for p in params:
            if not isinstance(p, str) or p not in model.names:
                raise BadCase(f"{where} parameters: {p!r} is not a parameter of the case (it has "
                           f"{', '.join(model.names)})")
        if len(set(params)) != len(params):
            raise BadCase(f"{where} parameters: a parameter is listed twice")
        modes = tuple(mode_numbers)
        if "modes" in e:
            modes = tuple(as_list(e["modes"], f"{where} modes"))
            for k in modes:
                as_int(k, f"{where} modes entry")
                if k not in mode_numbers:
                    raise BadCase(f"{where} modes: mode {k} is not among the selected test modes "
                               f"{list(mode_numbers)}")
            if len(set(modes)) != len(modes):
                raise BadCase(f"{where} modes: a mode is listed twice")
        reduction = as_str(e.get("reduction", "none"), f"{where} reduction")
        if reduction not in REDUCTIONS:
            raise BadCase(f"{where} reduction = {reduction!r} (use one of {', '.join(REDUCTIONS)})")
        n_modes = 0
        if reduction == "craig-bampton":
            if "n_modes" not in e:
                raise BadCase(f"{where}: reduction 'craig-bampton' needs n_modes (fixed-interface "
                           "modes kept)")
            n_modes = as_int(e["n_modes"], f"{where} n_modes")
        elif "n_modes" in e:
            raise BadCase(f"{where}: n_modes applies to reduction 'craig-bampton' only")
        extra: tuple[int, ...] = ()
        if "extra_dofs" in e:
            if reduction == "none":
                raise BadCase(f"{where}: extra_dofs needs a reduction ('guyan' or 'craig-bampton')")
            extra = _extra_dofs(e["extra_dofs"], model, where)
        stage_solver = solver_options({k: e[k] for k in SOLVER_KEYS if k in e}, where, solver)
        ordered = tuple(n for n in model.names if n in params)
        out.append(Stage(name, ordered, tuple(int(k) for k in modes), reduction, n_modes, extra,
                         stage_solver))
    return tuple(out)

