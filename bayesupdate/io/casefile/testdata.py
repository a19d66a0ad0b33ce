"""The test data of a case: the test file, its mode selection and its noise model.

A case reads its test modes from a ``test`` file (test.json or UFF, with the
``[uff]`` maps), takes a matrix case's own ``test.json``, or, with
``sensors`` and ``n_modes`` and no test data, the model's own modes at the
sensors (:data:`BARE_TEST`).  ``modes`` selects among them; ``sigma_omega``
and ``expected_mac`` (Eqs. A1, A2) or the default noise rule give the noise
model; ``rotation_length`` writes rotations in sensor units.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...estimate.stages import PER_MODE_META, UFF_KEYS, UFF_SUFFIXES, BadCase
from ...fem.parametric import ParametricModel
from ...measured.modes import TestModes
from .checks import as_int, as_list, as_number, as_table, check_keys, resolve_path

__all__ = [
    "BARE_TEST", "case_noise", "case_test", "noise_rule", "require_test_data", "select_modes",
    "sensor_units", "wanted_modes",
]


def _uff_maps(doc: dict) -> dict:
    """``sign_map`` / ``direction_map`` of ``[uff]`` as :func:`read_uff_modes` takes them."""
    table = as_table(doc.get("uff", {}), "[uff]")
    check_keys(table, UFF_KEYS, "[uff]")
    out: dict = {}
    for key, what in (("sign_map", "sign"), ("direction_map", "to")):
        if key not in table:
            continue
        entries = {}
        for item in as_list(table[key], f"[uff] {key}"):
            if isinstance(item, list) and len(item) == 3 and isinstance(item[0], int):
                entries[(item[0], item[1])] = item[2]
            elif isinstance(item, list) and len(item) == 2 and isinstance(item[0], str):
                entries[item[0]] = item[1]
            else:
                raise BadCase(f"[uff] {key} entry {item!r} must be [node, direction, {what}] or "
                           f"[direction, {what}]")
        out[key] = entries
    return out


def wanted_modes(doc: dict) -> list[int] | None:
    """The top-level ``modes`` (1-based test mode numbers), checked; None for all."""
    if "modes" not in doc:
        return None
    modes = as_list(doc["modes"], "modes")
    for k in modes:
        as_int(k, "modes entry")
    if len(set(modes)) != len(modes):
        raise BadCase("modes: a mode is listed twice")
    return [int(k) for k in modes]


def _read_test(path: Path, model: ParametricModel, doc: dict) -> TestModes:
    """The test file's modes, all of them (the selection is applied by select_modes)."""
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


def select_modes(doc: dict, test: TestModes) -> tuple[TestModes, tuple[int, ...]]:
    """The selected modes and their 1-based numbers in the test file.

    Per-mode lists in ``meta`` (the UFF reader's ``uff_sets``, ``complexity``,
    ...) are subset with the modes, so that they stay aligned with the columns.
    """
    modes = wanted_modes(doc)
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
    from ...measured.synthetic import seen_modes
    from ...modal.eigen import FewerModesError, ModalError
    from ..jsonio import sensor_dofs

    if "n_modes" not in doc:
        raise BadCase("'sensors' needs 'n_modes', the number of modes to simulate")
    n_modes = as_int(doc["n_modes"], "n_modes")
    try:
        dofs = sensor_dofs(doc["sensors"], model.dofs, "sensors")
    except InputError as err:
        raise BadCase(str(err)) from None
    try:
        f_hz, shapes, _ = seen_modes(model.stiffness(), model.mass(), np.array(dofs), n_modes)
    except FewerModesError as err:
        raise BadCase(f"n_modes = {n_modes}: {err}") from None
    except ModalError as err:
        raise BadCase(f"sensors: the model's modes cannot be solved ({err})") from None
    except InputError as err:  # fewer modes move at the sensors than asked for
        raise BadCase(f"n_modes = {n_modes}: {err}") from None
    return TestModes(f_hz, shapes, np.array(dofs), meta={"bare": True})


def case_test(doc: dict, base: Path, model: ParametricModel, default_test: TestModes | None,
              model_source: str, source_names: list[str]) -> tuple[TestModes, str]:
    """The case's test modes, all of them, and their source (for the report).

    Parameters
    ----------
    doc : dict
        The case file.
    base : Path
        Its directory (relative paths start there).
    model : ParametricModel
        The case's model (its DOFs and parameter names).
    default_test : TestModes or None
        A matrix case's own test data.
    model_source : str
        Where the model came from.
    source_names : list of str
        The model source's own parameter names, held ones included.
    """
    if "test" in doc:
        test_path = resolve_path(base, doc["test"], "test")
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
    return test, test_source


def case_noise(doc: dict, test: TestModes) -> TestModes:
    """``test`` with the case's noise model: its ``sigma_omega``/``expected_mac``, else the rule.

    ``sigma_omega`` (rad/s, Eq. A1) and ``expected_mac`` (Eq. A2) override the
    test file's; without either, :func:`noise_rule` applies.
    """
    sigma = test.sigma_omega
    mac = test.expected_mac
    if "sigma_omega" in doc:
        sigma = as_number(doc["sigma_omega"], "sigma_omega")
        if sigma < 0:
            raise BadCase(f"sigma_omega = {doc['sigma_omega']!r} must be non-negative (rad/s)")
        # 0 in a case file removes the test file's frequency noise model (one rule for
        # every command: no sigma_omega); a test file itself cannot say 0
        sigma = sigma or None
    if "expected_mac" in doc:
        mac = as_number(doc["expected_mac"], "expected_mac")
        if not 0 < mac <= 1:
            raise BadCase(f"expected_mac = {doc['expected_mac']!r} must lie in (0, 1]")
    test = test.with_noise(sigma, mac)
    if "sigma_omega" not in doc and "expected_mac" not in doc:
        test = noise_rule(test)  # the case file's own keys are a choice: kept
    return test


def noise_rule(test: TestModes) -> TestModes:
    """Test data without a noise model get the Appendix's, and the note that says so.

    :func:`bayesupdate.measured.noise_rule.default_noise`; every command reads its test
    data through here (or, for ``discover --test``, through the same function) and
    states the note once (:func:`~bayesupdate.measured.noise_rule.state_noise`).
    """
    from ...measured.noise_rule import default_noise

    return default_noise(test)[0]


def sensor_units(model: ParametricModel, test: TestModes, length: float):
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


def require_test_data(spec, command: str) -> None:
    """Refuse, in one line, a case that gives sensors but no test data (:data:`BARE_TEST`)."""
    if spec.test.meta.get("bare"):
        raise InputError(f"{spec.path}: the case gives sensors but no test data; "
                         f"`bayesupdate simulate {spec.path} --out DIR` makes synthetic test "
                         f"data at them, then set test = \"DIR/test_000.json\" for {command}")
