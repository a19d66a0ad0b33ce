"""Reading and validating TOML case files (format: :mod:`bayesupdate.io.casefile`)."""

from __future__ import annotations

import math
import os
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...errors import one_line as _one_line
from ...estimate.stages import (
    BDF_PARAMETER_KEYS,
    BDF_SUFFIXES,
    EXAMPLE_PARAMETER_KEYS,
    MATRIX_PARAMETER_KEYS,
    PER_MODE_META,
    REDUCTIONS,
    SOLVER_KEYS,
    STAGE_KEYS,
    TOP_KEYS,
    UFF_KEYS,
    UFF_SUFFIXES,
    UNIT_KEYS,
    BadCase,
    CaseFileError,
    CaseSpec,
    SolverOptions,
    Stage,
)
from ...fem.dofs import DOF_LABELS, ModelError, label_index
from ...fem.parametric import Parameter, ParametricModel
from ...fem.prior import PRIOR_KINDS, check_prior
from ...measured.modes import TestModes

__all__ = ["load_case_any", "read_case_file"]


# ------------------------------------------------------------ value checks
def _check_keys(table: dict, allowed: Sequence[str], where: str) -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise BadCase(f"unknown {where} key {unknown[0]!r} (allowed: {', '.join(allowed)})")


def _table(value: object, where: str) -> dict:
    if not isinstance(value, dict):
        raise BadCase(f"{where} must be a table, got {value!r}")
    return value


def _str(value: object, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise BadCase(f"{where} = {value!r} must be a non-empty string")
    return value.strip()


def _int(value: object, where: str, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise BadCase(f"{where} = {value!r} must be an integer >= {low}")
    return int(value)


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BadCase(f"{where} = {value!r} must be a finite number")
    return float(value)


def _positive(value: object, where: str) -> float:
    x = _number(value, where)
    if x <= 0:
        raise BadCase(f"{where} = {value!r} must be positive")
    return x


def _list(value: object, where: str) -> list:
    if not isinstance(value, list) or not value:
        raise BadCase(f"{where} must be a non-empty list, got {value!r}")
    return value


def _solver(table: dict, where: str, base: SolverOptions) -> SolverOptions:
    from ...estimate.update import METHODS
    from ...kernel.weighting import WEIGHTINGS

    out = {}
    if "method" in table:
        out["method"] = _str(table["method"], f"{where} method")
        if out["method"] not in METHODS:
            raise BadCase(f"{where} method = {out['method']!r} (use one of {', '.join(METHODS)})")
    if "weighting" in table:
        out["weighting"] = _str(table["weighting"], f"{where} weighting")
        if out["weighting"] not in WEIGHTINGS:
            raise BadCase(f"{where} weighting = {out['weighting']!r} "
                       f"(use one of {', '.join(WEIGHTINGS)})")
    if "beta" in table:
        out["beta"] = _number(table["beta"], f"{where} beta")
        if not 0 <= out["beta"] <= 1:
            raise BadCase(f"{where} beta = {table['beta']!r} must lie in [0, 1] (Eq. 35)")
    if "max_iter" in table:
        out["max_iter"] = _int(table["max_iter"], f"{where} max_iter")
    if "tol" in table:
        out["tol"] = _positive(table["tol"], f"{where} tol")
    return replace(base, **out)


# ------------------------------------------------------------------- models
def _entries(doc: dict, allowed: Sequence[str]) -> list[tuple[str, dict, str]] | None:
    if "parameter" not in doc:
        return None
    raw = doc["parameter"]
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise BadCase("'parameter' must be an array of tables ([[parameter]])")
    out = []
    names: set[str] = set()
    for i, e in enumerate(raw, start=1):
        where = f"[[parameter]] {i}"
        _check_keys(e, allowed, where)
        if "name" not in e:
            raise BadCase(f"{where}: missing key 'name'")
        name = _str(e["name"], f"{where} name")
        if name in names:
            raise BadCase(f"{where}: parameter name {name!r} is used twice")
        names.add(name)
        where = f"{where} ({name!r})"
        for key in ("prior_cov", "initial"):
            if key in e:
                (_positive if key == "prior_cov" else _number)(e[key], f"{where} {key}")
        if "initial" in e and e["initial"] == 0:
            raise BadCase(f"{where} initial = 0; a multiplier must be non-zero")
        if "description" in e and not isinstance(e["description"], str):
            raise BadCase(f"{where} description must be a string")
        if "prior" in e and e["prior"] not in PRIOR_KINDS:
            raise BadCase(f"{where} prior = {e['prior']!r}: use one of {', '.join(PRIOR_KINDS)}")
        out.append((name, e, where))
    return out


def _example_model(doc: dict) -> tuple[ParametricModel, str, list[str]]:
    """The example's model with the case's parameters, its source, the example's own names."""
    from ...fem.examples import EXAMPLES, example

    name = _str(doc["example"], "example")
    if name not in EXAMPLES:
        raise BadCase(f"example = {name!r} is not a built-in example (use one of "
                   f"{', '.join(EXAMPLES)})")
    options = _table(doc.get("example_options", {}), "[example_options]")
    try:
        model = example(name, **options)
    except TypeError as err:
        raise BadCase(f"[example_options] do not fit example {name!r} ({err})") from None
    entries = _entries(doc, EXAMPLE_PARAMETER_KEYS)
    original = {q.name: q for q in model.parameters}
    if entries is None:
        return model.assemble(), f"example {name}", list(original)
    model.parameters = []
    used: set[str] = set()
    for pname, e, where in entries:
        try:
            if "property" in e:
                if "parameter" in e:
                    raise BadCase(f"{where}: give 'parameter' (an existing one) or 'property' "
                               "(a new one), not both")
                prop = _str(e["property"], f"{where} property")
                elements = e.get("elements", [])
                if not isinstance(elements, list) or not all(
                        isinstance(x, int) and not isinstance(x, bool) for x in elements):
                    raise BadCase(f"{where} elements must be a list of element ids")
                group = _str(e["group"], f"{where} group") if "group" in e else ""
                if bool(elements) == bool(group):
                    raise BadCase(f"{where}: a new parameter needs 'group' or 'elements' (one "
                               "of them)")
                model.add_parameter(pname, prop, elements=elements, group=group,
                                    initial=float(e.get("initial", 1.0)),
                                    prior_cov=e.get("prior_cov"),
                                    description=e.get("description", ""))
            else:
                for key in ("group", "elements"):
                    if key in e:
                        raise BadCase(f"{where}: {key!r} needs 'property' (a new parameter)")
                src = _str(e.get("parameter", pname), f"{where} parameter")
                if src not in original:
                    raise BadCase(f"{where}: {src!r} is not a parameter of example {name!r} "
                               f"(it has {', '.join(original)}); give 'property' and 'group' "
                               "for a new one")
                if src in used:
                    raise BadCase(f"{where}: example parameter {src!r} is selected twice")
                used.add(src)
                q = original[src]
                model.add_parameter(pname, q.prop, elements=q.elements, group=q.group,
                                    initial=float(e.get("initial", q.initial)),
                                    prior_cov=e.get("prior_cov", q.prior_cov),
                                    description=e.get("description", q.description))
        except ModelError as err:
            raise BadCase(f"{where}: {err}") from None
    held = [q for n, q in original.items() if n not in used and q.initial != 1.0]
    for q in held:
        try:
            model.add_parameter(q.name, q.prop, elements=q.elements, group=q.group,
                                initial=q.initial)
        except ModelError as err:
            raise BadCase(f"[[parameter]]: example parameter {q.name!r} (held at its initial "
                       f"value {q.initial}) conflicts: {err}") from None
    try:
        pm = model.assemble()
    except ModelError as err:
        raise BadCase(f"[[parameter]]: {err}") from None
    if held:
        pm = pm.fixed({q.name: q.initial for q in held})
    return pm, f"example {name}", list(original)


def _select_parameters(pm: ParametricModel, entries) -> ParametricModel:
    """Select, rename and re-prior the parameters of an existing ParametricModel."""
    if entries is None:
        return pm
    chosen: dict[str, Parameter] = {}
    for pname, e, where in entries:
        src = _str(e.get("parameter", pname), f"{where} parameter")
        if src not in pm.names:
            raise BadCase(f"{where}: {src!r} names no parameter of the matrix case (it has "
                       f"{', '.join(pm.names)})")
        if src in chosen:
            raise BadCase(f"{where}: parameter {src!r} is selected twice")
        q = pm.parameters[pm.names.index(src)]
        chosen[src] = Parameter(pname, float(e.get("initial", q.initial)),
                                e.get("prior_cov", q.prior_cov),
                                e.get("description", q.description), q.positive)
    held = {q.name: q.initial for q in pm.parameters if q.name not in chosen}
    sub = pm.fixed(held) if held else pm
    return sub.with_parameters([chosen[q.name] for q in sub.parameters])


def _bdf_model(path: Path, doc: dict) -> ParametricModel:
    entries = _entries(doc, BDF_PARAMETER_KEYS)
    if entries is None:
        raise BadCase(f"model = {doc['model']!r}: a bulk data model needs [[parameter]] entries "
                   "(name, card, id, field)")
    specs = []
    for _name, e, where in entries:
        for key in ("card", "id", "field"):
            if key not in e:
                raise BadCase(f"{where}: missing key {key!r} (bulk data parameters need name, "
                           "card, id, field)")
        _str(e["card"], f"{where} card")
        _int(e["id"], f"{where} id")
        if not (isinstance(e["field"], str) and e["field"].strip()) and not (
                isinstance(e["field"], int) and not isinstance(e["field"], bool)):
            raise BadCase(f"{where} field = {e['field']!r} must be a field name or number")
        specs.append(dict(e))
    from ..nastran import read_bdf_model  # lazily, as every reader
    from ..nastran.read import check_has_mass

    out = read_bdf_model(path, parameters=specs)
    model = out.assemble() if hasattr(out, "assemble") else out
    check_has_mass(model, path)
    return model


def _resolve(base: Path, value: object, key: str) -> Path:
    text = _str(value, key)
    p = Path(text).expanduser()
    return p if p.is_absolute() else base / p


# --------------------------------------------------------------------- test
def _uff_maps(doc: dict) -> dict:
    """``sign_map`` / ``direction_map`` of ``[uff]`` as :func:`read_uff_modes` takes them."""
    table = _table(doc.get("uff", {}), "[uff]")
    _check_keys(table, UFF_KEYS, "[uff]")
    out: dict = {}
    for key, what in (("sign_map", "sign"), ("direction_map", "to")):
        if key not in table:
            continue
        entries = {}
        for item in _list(table[key], f"[uff] {key}"):
            if isinstance(item, list) and len(item) == 3 and isinstance(item[0], int):
                entries[(item[0], item[1])] = item[2]
            elif isinstance(item, list) and len(item) == 2 and isinstance(item[0], str):
                entries[item[0]] = item[1]
            else:
                raise BadCase(f"[uff] {key} entry {item!r} must be [node, direction, {what}] or "
                           f"[direction, {what}]")
        out[key] = entries
    return out


def _wanted_modes(doc: dict) -> list[int] | None:
    if "modes" not in doc:
        return None
    modes = _list(doc["modes"], "modes")
    for k in modes:
        _int(k, "modes entry")
    if len(set(modes)) != len(modes):
        raise BadCase("modes: a mode is listed twice")
    return [int(k) for k in modes]


def _read_test(path: Path, model: ParametricModel, doc: dict) -> TestModes:
    """The test file's modes, all of them (the selection is applied by _select_modes)."""
    if not path.exists():
        raise BadCase(f"test = {doc['test']!r}: file not found ({path})")
    suffix = path.suffix.lower()
    if "uff" in doc and suffix not in UFF_SUFFIXES:
        raise BadCase("[uff] applies to UFF test files (.uff, .unv) only")
    if suffix == ".json":
        from ..jsonio import read_test_json

        test = read_test_json(path, model.dofs)
    elif suffix in UFF_SUFFIXES:
        from ..uff import read_uff_modes

        test = read_uff_modes(path, model.dofs, **_uff_maps(doc))
    else:
        raise BadCase(f"test = {doc['test']!r}: expected a .json, .uff or .unv file")
    try:
        test.check_against(model.n_dof)
    except InputError as err:
        raise BadCase(f"test = {doc['test']!r}: {str(err).removeprefix('test data: ')}") from None
    return test


def _select_modes(doc: dict, test: TestModes) -> tuple[TestModes, tuple[int, ...]]:
    """The selected modes and their 1-based numbers in the test file.

    Per-mode lists in ``meta`` (the UFF reader's ``uff_sets``, ``complexity``,
    ...) are subset with the modes, so that they stay aligned with the columns.
    """
    modes = _wanted_modes(doc)
    if modes is None:
        return test, tuple(range(1, test.n_modes + 1))
    for k in modes:
        if k > test.n_modes:
            raise BadCase(f"modes: mode {k} is out of range (the test has {test.n_modes} modes, "
                       "numbered from 1)")
    idx = [k - 1 for k in modes]
    meta = dict(test.meta)
    for key, value in test.meta.items():
        if key in PER_MODE_META and isinstance(value, list | np.ndarray) and \
                len(value) == test.n_modes:
            meta[key] = [value[i] for i in idx] if isinstance(value, list) else value[idx]
    return replace(test.select(idx), meta=meta), tuple(modes)


# ------------------------------------------------------------------- stages
def _extra_dofs(value: object, model: ParametricModel, where: str) -> tuple[int, ...]:
    out: list[int] = []
    for item in _list(value, f"{where} extra_dofs"):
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


def _stages(doc: dict, model: ParametricModel, mode_numbers: tuple[int, ...],
            solver: SolverOptions) -> tuple[Stage, ...]:
    if "stage" not in doc:
        return (Stage("all", tuple(model.names), mode_numbers, solver=solver),)
    raw = doc["stage"]
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise BadCase("'stage' must be an array of tables ([[stage]])")
    out = []
    for i, e in enumerate(raw, start=1):
        where = f"[[stage]] {i}"
        _check_keys(e, STAGE_KEYS, where)
        name = _str(e["name"], f"{where} name") if "name" in e else f"stage {i}"
        if "parameters" not in e:
            raise BadCase(f"{where}: missing key 'parameters'")
        params = _list(e["parameters"], f"{where} parameters")
        for p in params:
            if not isinstance(p, str) or p not in model.names:
                raise BadCase(f"{where} parameters: {p!r} is not a parameter of the case (it has "
                           f"{', '.join(model.names)})")
        if len(set(params)) != len(params):
            raise BadCase(f"{where} parameters: a parameter is listed twice")
        modes = tuple(mode_numbers)
        if "modes" in e:
            modes = tuple(_list(e["modes"], f"{where} modes"))
            for k in modes:
                _int(k, f"{where} modes entry")
                if k not in mode_numbers:
                    raise BadCase(f"{where} modes: mode {k} is not among the selected test modes "
                               f"{list(mode_numbers)}")
            if len(set(modes)) != len(modes):
                raise BadCase(f"{where} modes: a mode is listed twice")
        reduction = _str(e.get("reduction", "none"), f"{where} reduction")
        if reduction not in REDUCTIONS:
            raise BadCase(f"{where} reduction = {reduction!r} (use one of {', '.join(REDUCTIONS)})")
        n_modes = 0
        if reduction == "craig-bampton":
            if "n_modes" not in e:
                raise BadCase(f"{where}: reduction 'craig-bampton' needs n_modes (fixed-interface "
                           "modes kept)")
            n_modes = _int(e["n_modes"], f"{where} n_modes")
        elif "n_modes" in e:
            raise BadCase(f"{where}: n_modes applies to reduction 'craig-bampton' only")
        extra: tuple[int, ...] = ()
        if "extra_dofs" in e:
            if reduction == "none":
                raise BadCase(f"{where}: extra_dofs needs a reduction ('guyan' or 'craig-bampton')")
            extra = _extra_dofs(e["extra_dofs"], model, where)
        stage_solver = _solver({k: e[k] for k in SOLVER_KEYS if k in e}, where, solver)
        ordered = tuple(n for n in model.names if n in params)
        out.append(Stage(name, ordered, tuple(int(k) for k in modes), reduction, n_modes, extra,
                         stage_solver))
    return tuple(out)


# --------------------------------------------------------------------- read
#: The test source of a case that gives sensors and no test data.
BARE_TEST = "none: the model's own modes at the sensors (bayesupdate simulate makes test data)"


def _truth_of_this_case(test: TestModes, names, where: str) -> TestModes:
    """``test`` with its recorded truth cut to ``names``; one stderr note of what was dropped."""
    truth = test.meta.get("truth") or {}
    other = [n for n in truth if n not in names]
    if not other:
        return test
    print(f"note: {where}: its truth names {', '.join(other)}, not parameters of this case "
          "(simulated with another choice of parameters): not used", file=sys.stderr)
    kept = {n: v for n, v in truth.items() if n in names}
    return replace(test, meta={**test.meta, "truth": kept or None})


def _bare_test(model: ParametricModel, doc: dict) -> TestModes:
    """The model's modes at its initial values, at the case's ``sensors``: no test data yet.

    ``sensors = [[grid, "uy"], ...]`` and ``n_modes``; the result, marked
    ``meta["bare"]``, gives ``simulate`` the sensors and mode count, and is refused
    by the commands that need measured data.
    """
    from ...modal.eigen import ModalError, solve_modes
    from ..jsonio import sensor_dofs

    if "n_modes" not in doc:
        raise BadCase("'sensors' needs 'n_modes', the number of modes to simulate")
    n_modes = _int(doc["n_modes"], "n_modes")
    try:
        dofs = sensor_dofs(doc["sensors"], model.dofs, "sensors")
    except InputError as err:
        raise BadCase(str(err)) from None
    try:
        sol = solve_modes(model.stiffness(), model.mass(), n_modes)
    except ModalError as err:
        raise BadCase(f"sensors: the model's modes cannot be solved ({err})") from None
    if sol.eigenvalues.size < n_modes:
        raise BadCase(f"n_modes = {n_modes}: the model has {sol.eigenvalues.size} flexible "
                      "modes")
    return TestModes(sol.frequencies_hz[:n_modes], sol.shapes[dofs, :n_modes], np.array(dofs),
                     meta={"bare": True})


def _prior_kinds(model: ParametricModel, doc: dict) -> ParametricModel:
    """The model with each ``[[parameter]]``'s ``prior`` kind (default ``normal``), checked."""
    kinds = {e["name"]: e["prior"] for e in doc.get("parameter", []) if "prior" in e}
    if not kinds:
        return model
    params = [replace(q, prior=kinds.get(q.name, q.prior)) for q in model.parameters]
    for q in params:
        try:
            check_prior(q.name, q.prior, float(q.initial), q.prior_cov)
        except ValueError as err:
            raise BadCase(f"[[parameter]] {err}") from None
    return model.with_parameters(params)


def _build(path: Path, doc: dict) -> CaseSpec:
    _check_keys(doc, TOP_KEYS, "top-level")
    base = path.parent
    sources = [k for k in ("model", "example", "matrices") if k in doc]
    if len(sources) != 1:
        raise BadCase("give exactly one of 'model', 'example', 'matrices' "
                   f"(found {', '.join(sources) if sources else 'none'})")
    if "example_options" in doc and sources[0] != "example":
        raise BadCase("[example_options] applies to 'example' only")
    solver = _solver(_check_solver(doc), "[solver]", SolverOptions())
    _wanted_modes(doc)
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise BadCase("description must be a string")

    default_test = None
    kind = sources[0]
    source_names: list[str] = []  # the source's own parameters, held ones included
    if kind == "example":
        model, model_source, source_names = _example_model(doc)
    elif kind == "matrices":
        from ..matrixcase import read_matrix_case

        root = _resolve(base, doc["matrices"], "matrices")
        if not root.is_dir():
            raise BadCase(f"matrices = {doc['matrices']!r}: no such directory ({root})")
        case = read_matrix_case(root)
        model = _select_parameters(case.model, _entries(doc, MATRIX_PARAMETER_KEYS))
        default_test, model_source = case.test, str(root)
        source_names = list(case.model.names)
    else:
        file = _resolve(base, doc["model"], "model")
        if file.suffix.lower() not in BDF_SUFFIXES:
            raise BadCase(f"model = {doc['model']!r}: expected a NASTRAN bulk data file "
                       f"({', '.join(BDF_SUFFIXES)}); use example = or matrices = otherwise")
        if not file.is_file():
            raise BadCase(f"model = {doc['model']!r}: file not found ({file})")
        model, model_source = _bdf_model(file, doc), str(file)

    model = _prior_kinds(model, doc)
    if "test" in doc:
        test_path = _resolve(base, doc["test"], "test")
        test, test_source = _read_test(test_path, model, doc), str(test_path)
        from ..matrixcase import check_truth_names

        if "model" in doc:
            # a deck's parameters are the case file's own choice: test data simulated with
            # another choice keep the truth of the parameters this case has, and say so
            test = _truth_of_this_case(test, model.names, f"test = {doc['test']!r}")
        else:
            # a truth the test file records may name the case's parameters or the source's
            check_truth_names(test, [*model.names, *source_names], f"test = {doc['test']!r}")
    elif default_test is not None:
        if "uff" in doc:
            raise BadCase("[uff] applies to UFF test files only")
        test, test_source = default_test, f"{model_source}/test.json"
    elif "sensors" in doc:
        test, test_source = _bare_test(model, doc), BARE_TEST
    else:
        raise BadCase("missing key 'test' (a test.json or UFF file), or 'sensors' and "
                      "'n_modes' for a case without test data (bayesupdate simulate makes some)")
    if "sensors" in doc and test_source != BARE_TEST:
        raise BadCase("'sensors' describes a case without test data; the test file names "
                      "its own measured DOFs")
    test, mode_numbers = _select_modes(doc, test)
    sigma = test.sigma_omega
    mac = test.expected_mac
    if "sigma_omega" in doc:
        sigma = _number(doc["sigma_omega"], "sigma_omega")
        if sigma < 0:
            raise BadCase(f"sigma_omega = {doc['sigma_omega']!r} must be non-negative (rad/s)")
        # 0 in a case file removes the test file's frequency noise model (one rule for
        # every command: no sigma_omega); a test file itself cannot say 0
        sigma = sigma or None
    if "expected_mac" in doc:
        mac = _number(doc["expected_mac"], "expected_mac")
        if not 0 < mac <= 1:
            raise BadCase(f"expected_mac = {doc['expected_mac']!r} must lie in (0, 1]")
    test = test.with_noise(sigma, mac)
    if "sigma_omega" not in doc and "expected_mac" not in doc:
        test = _noise_rule(test)  # the case file's own keys are a choice: kept

    truth = test.meta.get("truth")
    if "truth" in doc:
        table = _table(doc["truth"], "[truth]")
        for name, value in table.items():
            if name not in model.names:
                raise BadCase(f"[truth] {name!r} is not a parameter of the case (it has "
                           f"{', '.join(model.names)})")
            _number(value, f"[truth] {name}")
        truth = {k: float(v) for k, v in table.items()}
    stages = _stages(doc, model, mode_numbers, solver)
    length = None
    if "rotation_length" in doc:
        length = _positive(doc["rotation_length"], "rotation_length")
        model, test = _sensor_units(model, test, length)
    return CaseSpec(path, model, test, mode_numbers, solver, stages, truth, "toml",
                    model_source, test_source, description, length, _units(doc))


def _units(doc: dict) -> dict[str, str] | None:
    """``[units]``: the model's force, length and mass units (labels), or None."""
    if "units" not in doc:
        return None
    table = _table(doc["units"], "[units]")
    _check_keys(table, UNIT_KEYS, "[units]")
    for key, value in table.items():
        if not isinstance(value, str) or not value.strip():
            raise BadCase(f"[units] {key} = {value!r}: expected a unit label such as \"mm\"")
    return {k: str(v).strip() for k, v in table.items()}


def _noise_rule(test: TestModes) -> TestModes:
    """Test data without a noise model get the Appendix's, and the note that says so.

    :func:`bayesupdate.measured.noise_rule.default_noise`; every command reads its test
    data through here (or, for ``discover --test``, through the same function) and
    states the note once (:func:`~bayesupdate.measured.noise_rule.state_noise`).
    """
    from ...measured.noise_rule import default_noise

    return default_noise(test)[0]


def _sensor_units(model: ParametricModel, test: TestModes, length: float):
    """Model and test with every rotation θ written as ℓ θ (:mod:`bayesupdate.measured.units`).

    The same eigenvalues and parameters; shapes in the units in which the
    isotropic noise of Eq. A2 is the physical one when rotations come from
    translational sensors a lever arm ℓ apart.
    """
    from ...measured.units import rotation_scale, scale_rotations

    s = rotation_scale(model.dofs, length)
    test = replace(test, shapes=test.shapes * s[test.dofs][:, None],
                   meta={**test.meta, "rotation_length": float(length)})
    return scale_rotations(model, length), test


def _check_solver(doc: dict) -> dict:
    table = _table(doc.get("solver", {}), "[solver]")
    _check_keys(table, SOLVER_KEYS, "[solver]")
    return table


def read_case_file(path: str | os.PathLike, sensors: list | None = None,
                   n_modes: int | None = None) -> CaseSpec:
    """Read and validate a TOML case file (format in :mod:`bayesupdate.io.casefile`).

    Parameters
    ----------
    path : str or path-like
        The ``.toml`` file; relative paths in it are relative to its directory.
    sensors : list of [grid, direction], optional
        Read the case as a bare one at these sensors (``simulate --sensors``):
        its own ``test``, ``sensors`` and mode selection are set aside.
    n_modes : int, optional
        The modes of that bare case (default the case file's ``n_modes``).

    Returns
    -------
    CaseSpec

    Raises
    ------
    CaseFileError
        One line naming the case file and the bad key or value, or (prefixed
        with the case file) the problem in the model or test file it names.
    """
    path = Path(path)
    if not path.is_file():
        raise CaseFileError(f"{path}: case file not found")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise CaseFileError(f"{path}: invalid TOML: {_one_line(err)}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise CaseFileError(f"{path}: cannot read the file ({_one_line(err)})") from None
    if sensors is not None:
        doc = {k: v for k, v in doc.items() if k not in ("test", "modes", "uff")}
        doc["sensors"] = sensors
        if n_modes is not None:
            doc["n_modes"] = int(n_modes)
        elif "n_modes" not in doc:
            raise CaseFileError(f"{path}: --sensors needs --modes N (or n_modes in the case)")
    try:
        return _build(path, doc)
    except BadCase as err:
        raise CaseFileError(f"{path}: {_one_line(err)}") from None
    except InputError as err:
        raise CaseFileError(f"{path}: {_one_line(err)}") from None


def load_case_any(spec: str | os.PathLike) -> CaseSpec:
    """A case from a TOML case file (``.toml``) or a matrix case directory.

    A matrix case gives a :class:`CaseSpec` with ``kind = "matrix"``, default
    :class:`SolverOptions` and the single stage ``"all"``.

    Raises
    ------
    InputError
        One line naming the problem (a :class:`CaseFileError` for case files).
    """
    path = Path(spec)
    if path.is_dir():
        from ..matrixcase import read_matrix_case

        case = read_matrix_case(path)
        case = replace(case, test=_noise_rule(case.test))
        numbers = tuple(range(1, case.test.n_modes + 1))
        solver = SolverOptions()
        return CaseSpec(path, case.model, case.test, numbers, solver,
                        (Stage("all", tuple(case.model.names), numbers, solver=solver),),
                        case.truth, "matrix", str(path), str(path / "test.json"))
    if path.suffix.lower() == ".toml":
        return read_case_file(path)
    if not path.exists():
        raise InputError(f"{path}: case not found")
    raise InputError(f"{path}: not a case this version reads (a .toml case file or a matrix "
                     "case directory)")


def bulk_parameter_specs(spec) -> tuple[Path, list[dict]] | None:
    """The NASTRAN deck of a case and its ``[[parameter]]`` card fields, to write it updated.

    Parameters
    ----------
    spec : CaseSpec

    Returns
    -------
    (Path, list of dict) or None
        The deck and one ``{"name", "card", "id", "field"}`` per parameter; ``None`` for a
        case whose model is not a bulk data file.
    """
    if spec.kind != "toml" or Path(spec.model_source).suffix.lower() not in BDF_SUFFIXES:
        return None
    doc = tomllib.loads(Path(spec.path).read_text(encoding="utf-8"))
    entries = doc.get("parameter") or []
    if not entries:
        return None
    return Path(spec.model_source), [{k: e[k] for k in ("name", "card", "id", "field")}
                                     for e in entries]


def require_test_data(spec, command: str) -> None:
    """Refuse, in one line, a case that gives sensors but no test data (:data:`BARE_TEST`)."""
    if spec.test.meta.get("bare"):
        raise InputError(f"{spec.path}: the case gives sensors but no test data; "
                         f"`bayesupdate simulate {spec.path} --out DIR` makes synthetic test "
                         f"data at them, then set test = \"DIR/test_000.json\" for {command}")
