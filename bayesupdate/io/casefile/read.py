"""Reading and validating TOML case files (format: :mod:`bayesupdate.io.casefile`).

:func:`read_case_file` checks the top-level keys and puts a :class:`CaseSpec`
together from the case's model (:mod:`.models`), test data (:mod:`.testdata`)
and stages (:mod:`.stages`); :func:`load_case_any` also reads a matrix case
directory.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import replace
from pathlib import Path

from ...errors import InputError
from ...errors import one_line as _one_line
from ...estimate.stages import (
    TOP_KEYS,
    UNIT_KEYS,
    BadCase,
    CaseFileError,
    CaseSpec,
    SolverOptions,
    Stage,
)
from ...fem.parametric import ParametricModel
from ...measured.modes import TestModes
from .checks import as_number, as_positive, as_table, check_keys, solver_options, solver_table
from .models import prior_kinds, source_model
from .stages import case_stages
from .testdata import case_noise, case_test, noise_rule, select_modes, sensor_units, wanted_modes

__all__ = ["load_case_any", "read_case_file"]


def _build(path: Path, doc: dict) -> CaseSpec:
    check_keys(doc, TOP_KEYS, "top-level")
    base = path.parent
    sources = [k for k in ("model", "example", "matrices") if k in doc]
    if len(sources) != 1:
        raise BadCase("give exactly one of 'model', 'example', 'matrices' "
                   f"(found {', '.join(sources) if sources else 'none'})")
    if "example_options" in doc and sources[0] != "example":
        raise BadCase("[example_options] applies to 'example' only")
    solver = solver_options(solver_table(doc), "[solver]", SolverOptions())
    wanted_modes(doc)
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise BadCase("description must be a string")

    model, model_source, source_names, default_test = source_model(doc, base, sources[0])
    model = prior_kinds(model, doc)
    test, test_source = case_test(doc, base, model, default_test, model_source, source_names)
    test, mode_numbers = select_modes(doc, test)
    test = case_noise(doc, test)
    truth = _truth(doc, test, model)
    stages = case_stages(doc, model, mode_numbers, solver)
    length = None
    if "rotation_length" in doc:
        length = as_positive(doc["rotation_length"], "rotation_length")
        model, test = sensor_units(model, test, length)
    return CaseSpec(path, model, test, mode_numbers, solver, stages, truth, "toml",
                    model_source, test_source, description, length, _units(doc))


def _truth(doc: dict, test: TestModes, model: ParametricModel) -> dict | None:
    """``[truth]`` (checked against the case's parameters), else the test file's truth."""
    truth = test.meta.get("truth")
    if "truth" in doc:
        table = as_table(doc["truth"], "[truth]")
        for name, value in table.items():
            if name not in model.names:
                raise BadCase(f"[truth] {name!r} is not a parameter of the case (it has "
                           f"{', '.join(model.names)})")
            as_number(value, f"[truth] {name}")
        truth = {k: float(v) for k, v in table.items()}
    return truth


def _units(doc: dict) -> dict[str, str] | None:
    """``[units]``: the model's force, length and mass units (labels), or None."""
    if "units" not in doc:
        return None
    table = as_table(doc["units"], "[units]")
    check_keys(table, UNIT_KEYS, "[units]")
    for key, value in table.items():
        if not isinstance(value, str) or not value.strip():
            raise BadCase(f"[units] {key} = {value!r}: expected a unit label such as \"mm\"")
    return {k: str(v).strip() for k, v in table.items()}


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
        case = replace(case, test=noise_rule(case.test))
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


