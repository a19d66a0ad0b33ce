"""The matrix-case ``test.json`` format: read and write :class:`TestModes`.

A JSON object with the keys

``sensors`` or ``dofs`` (one of them, required)
    The measured DOFs: ``sensors`` as ``[grid, direction]`` pairs (``[12, "uy"]``;
    directions ux, uy, uz, rx, ry, rz), mapped to the model by its grid ids, so the
    file survives a renumbering of the model; or ``dofs``, the 0-based global model
    DOF index of every measured DOF in the model's own order (free DOFs by grid id,
    then ux, uy, uz, rx, ry, rz), distinct integers.
``frequencies_hz`` (required)
    One positive, finite frequency per mode, Hz.
``shapes`` (required)
    One list of one number per measured DOF for every mode (a list of modes; note that
    :attr:`TestModes.shapes` is the transpose, ``(n_meas, n_modes)``).
``sigma_omega`` (optional)
    Frequency standard deviation, rad/s (Eq. A1).
``expected_mac`` (optional)
    Expected MAC of the shapes, in (0, 1] (Eq. A2).
``truth`` (optional)
    ``{parameter name: value}`` the data were made at (synthetic data); kept in
    ``meta["truth"]``.
``labels`` (optional)
    One name per mode.
``frequencies_hz_estimator2`` (optional)
    A second estimator's frequencies, Hz (Appendix); kept in
    ``meta["frequencies_hz_estimator2"]``.

Any other key is refused.  Every problem is raised as one
:class:`~bayesupdate.measured.modes.TestDataError` that names the file and the
problem.  Writing is atomic: the JSON goes to a temporary file in the target
directory, which then replaces the target with :func:`os.replace`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..measured.modes import TestDataError, TestModes, warn_frequency_order

__all__ = ["read_test_json", "sensor_dofs", "write_test_json"]

REQUIRED_KEYS = ("frequencies_hz", "shapes")
#: One of these names the measured DOFs: 0-based model indices, or (grid, direction) pairs.
DOF_KEYS = ("dofs", "sensors")
OPTIONAL_KEYS = ("sigma_omega", "expected_mac", "truth", "labels", "frequencies_hz_estimator2")
#: Permissions of a newly created file (an existing file keeps its own).
_NEW_FILE_MODE = 0o644


class _Problem(Exception):
    """A problem found in a file's content (wrapped with the file name)."""


def _pairs(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _Problem(f"key {key!r} appears twice in one object")
        out[key] = value
    return out


def _check_number(x: object, where: str) -> float:
    """``x`` as a finite float, or a _Problem naming ``where``."""
    if not isinstance(x, int | float) or isinstance(x, bool):
        raise _Problem(f"{where} = {x!r} is not a number")
    if not math.isfinite(x):
        raise _Problem(f"{where} is {x} (NaN and Infinity are not allowed)")
    return float(x)


def _number_list(data: dict, key: str) -> list[float]:
    value = data[key]
    if not isinstance(value, list) or not value:
        raise _Problem(f"{key!r} must be a non-empty list of numbers")
    return [_check_number(x, f"{key}[{i}]") for i, x in enumerate(value)]


def _frequencies(data: dict, key: str) -> list[float]:
    f = _number_list(data, key)
    for i, x in enumerate(f):
        if not x > 0:
            raise _Problem(f"{key}[{i}] = {x!r} is not positive")
    return f


def _scalar(data: dict, key: str) -> float:
    return _check_number(data[key], repr(key))


def sensor_dofs(sensors: object, dofmap, key: str = "sensors") -> list[int]:
    """Model DOF indices of ``[[grid, direction], ...]`` (``dofmap``: the model's DofMap).

    Raises
    ------
    TestDataError
        One line naming the entry that is not a pair or not a free DOF of the model.
    """
    try:
        return _sensor_dofs(sensors, dofmap, key)
    except _Problem as err:
        raise TestDataError(str(err)) from None


def _sensor_dofs(sensors: object, dofmap, key: str = "sensors") -> list[int]:
    from ..fem.dofs import DOF_LABELS

    if not isinstance(sensors, list) or not sensors:
        raise _Problem(f"'{key}' must be a non-empty list of [grid, direction] pairs")
    pairs = []
    for i, item in enumerate(sensors):
        if (not isinstance(item, list) or len(item) != 2 or not isinstance(item[0], int)
                or isinstance(item[0], bool) or item[1] not in DOF_LABELS):
            raise _Problem(f"{key}[{i}] = {item!r} is not a [grid, direction] pair "
                           f"(direction one of {', '.join(DOF_LABELS)})")
        pairs.append((item[0], item[1]))
    if dofmap is None:
        raise _Problem("names its sensors by grid and direction: read it with its model "
                       "(a case file), which maps them to model DOFs")
    index = {dof: k for k, dof in enumerate(dofmap.free)}
    out = []
    for i, pair in enumerate(pairs):
        if pair not in index:
            raise _Problem(f"{key}[{i}] = [{pair[0]}, {pair[1]!r}] is not a free DOF of the "
                           "model (no such grid, or constrained there)")
        if index[pair] in out:
            raise _Problem(f"{key}[{i}] = [{pair[0]}, {pair[1]!r}] is listed twice")
        out.append(index[pair])
    return out


def _parse(data: object, dofmap=None) -> TestModes:
    if not isinstance(data, dict):
        raise _Problem(f"the top level must be a JSON object, got {type(data).__name__}")
    for key in REQUIRED_KEYS:
        if key not in data:
            raise _Problem(f"missing required key {key!r}")
    given = [k for k in DOF_KEYS if k in data]
    if len(given) != 1:
        raise _Problem("give the measured DOFs as 'sensors' ([grid, direction] pairs) or "
                       "'dofs' (0-based model indices), exactly one of them")
    allowed = REQUIRED_KEYS + DOF_KEYS + OPTIONAL_KEYS
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise _Problem(f"unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")

    dofs = data["dofs"] if "dofs" in data else _sensor_dofs(data["sensors"], dofmap)
    if not isinstance(dofs, list) or not dofs:
        raise _Problem("'dofs' must be a non-empty list of integers")
    seen: dict[int, int] = {}
    for i, d in enumerate(dofs):
        if not isinstance(d, int) or isinstance(d, bool):
            raise _Problem(f"dofs[{i}] = {d!r} is not an integer")
        if d < 0:
            raise _Problem(f"dofs[{i}] = {d} is negative (indices are 0-based)")
        if d in seen:
            raise _Problem(f"duplicate DOF {d} (dofs[{seen[d]}] and dofs[{i}])")
        seen[d] = i

    freqs = _frequencies(data, "frequencies_hz")
    shapes = data["shapes"]
    if not isinstance(shapes, list):
        raise _Problem("'shapes' must be a list of modes, each a list of numbers")
    if len(shapes) != len(freqs):
        raise _Problem(
            f"'shapes' has {len(shapes)} modes but 'frequencies_hz' has {len(freqs)}"
        )
    for i, mode in enumerate(shapes):
        if not isinstance(mode, list):
            raise _Problem(f"shapes[{i}] must be a list of {len(dofs)} numbers")
        if len(mode) != len(dofs):
            raise _Problem(
                f"shapes[{i}] has {len(mode)} values but 'dofs' lists {len(dofs)} DOFs"
            )
        for j, x in enumerate(mode):
            _check_number(x, f"shapes[{i}][{j}]")
        if all(x == 0 for x in mode):
            raise _Problem(f"shapes[{i}] is all zeros")
    for i in range(len(freqs)):
        for j in range(i):
            if freqs[i] == freqs[j] and shapes[i] == shapes[j]:
                raise _Problem(
                    f"duplicate mode: modes {j} and {i} have the same frequency and shape"
                )

    sigma = expected = None
    if "sigma_omega" in data:
        sigma = _scalar(data, "sigma_omega")
        if sigma < 0:
            raise _Problem(f"'sigma_omega' = {sigma!r} is negative")
    if "expected_mac" in data:
        expected = _scalar(data, "expected_mac")
        if not 0 < expected <= 1:
            raise _Problem(f"'expected_mac' = {expected!r} must lie in (0, 1]")

    meta: dict = {}
    if "truth" in data:
        truth = data["truth"]
        if not isinstance(truth, dict):
            raise _Problem("'truth' must be an object {parameter name: value}")
        meta["truth"] = {
            name: _check_number(v, f"truth[{name!r}]") for name, v in truth.items()
        }
    labels: tuple[str, ...] = ()
    if "labels" in data:
        lab = data["labels"]
        if not isinstance(lab, list) or not all(isinstance(x, str) for x in lab):
            raise _Problem("'labels' must be a list of strings")
        if len(lab) != len(freqs):
            raise _Problem(f"'labels' has {len(lab)} entries but there are {len(freqs)} modes")
        if len(set(lab)) != len(lab):
            raise _Problem("'labels' contains the same label twice")
        labels = tuple(lab)
    if "frequencies_hz_estimator2" in data:
        f2 = _frequencies(data, "frequencies_hz_estimator2")
        if len(f2) != len(freqs):
            raise _Problem(
                f"'frequencies_hz_estimator2' has {len(f2)} entries but there are "
                f"{len(freqs)} modes"
            )
        meta["frequencies_hz_estimator2"] = np.array(f2)

    return TestModes(
        frequencies_hz=np.array(freqs),
        shapes=np.array(shapes, dtype=float).T,
        dofs=np.array(dofs, dtype=int),
        sigma_omega=sigma,
        expected_mac=expected,
        labels=labels,
        meta=meta,
    )


def read_test_json(path: str | os.PathLike, dofmap=None) -> TestModes:
    """Read a matrix-case ``test.json`` file (format in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file.
    dofmap : DofMap, optional
        The model's DOFs: needed for a file that names its sensors by grid and
        direction (``"sensors": [[12, "uy"], ...]``), which it maps to model indices.

    Returns
    -------
    TestModes
        ``shapes`` transposed to ``(n_meas, n_modes)``; ``truth`` and
        ``frequencies_hz_estimator2`` in ``meta``.

    Raises
    ------
    TestDataError
        One message naming the file and the problem: missing or unreadable file,
        invalid JSON, NaN/Infinity, missing or unknown key, wrong lengths,
        non-positive frequency, duplicate DOF or duplicate mode.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TestDataError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise TestDataError(f"{path}: cannot read the file ({err})") from None
    try:
        data = json.loads(text, object_pairs_hook=_pairs)
        test = _parse(data, dofmap)
    except json.JSONDecodeError as err:
        raise TestDataError(
            f"{path}: invalid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from None
    except _Problem as err:
        raise TestDataError(f"{path}: {err}") from None
    except TestDataError as err:
        msg = str(err).removeprefix("test data: ")
        raise TestDataError(f"{path}: {msg}") from None
    warn_frequency_order(test, str(path))
    return test


def _to_json_dict(test: TestModes, dofmap=None) -> dict:
    where = ({"sensors": [[int(dofmap.free[d][0]), dofmap.free[d][1]] for d in test.dofs]}
             if dofmap is not None else {"dofs": [int(d) for d in test.dofs]})
    data: dict = {
        **where,
        "frequencies_hz": [float(f) for f in test.frequencies_hz],
        "shapes": [[float(x) for x in col] for col in test.shapes.T],
    }
    if test.sigma_omega is not None:
        data["sigma_omega"] = float(test.sigma_omega)
    if test.expected_mac is not None:
        data["expected_mac"] = float(test.expected_mac)
    if "truth" in test.meta:
        truth = test.meta["truth"]
        data["truth"] = {str(k): float(v) for k, v in truth.items()}
        bad = [k for k, v in data["truth"].items() if not math.isfinite(v)]
        if bad:
            raise TestDataError(f"truth[{bad[0]!r}] is not finite; JSON cannot hold it")
    default_labels = tuple(str(i + 1) for i in range(test.n_modes))
    if tuple(test.labels) != default_labels:
        data["labels"] = list(test.labels)
    if "frequencies_hz_estimator2" in test.meta:
        f2 = np.asarray(test.meta["frequencies_hz_estimator2"], dtype=float)
        if f2.shape != (test.n_modes,) or not np.all(np.isfinite(f2)) or np.any(f2 <= 0):
            raise TestDataError(
                "meta['frequencies_hz_estimator2'] must hold one finite positive frequency "
                "per mode"
            )
        data["frequencies_hz_estimator2"] = [float(x) for x in f2]
    return data


def write_test_json(path: str | os.PathLike, test: TestModes, dofmap=None) -> None:
    """Write :class:`TestModes` as a matrix-case ``test.json`` file, atomically.

    Floats are written with ``repr`` precision, so reading the file back gives
    the same numbers bit for bit.  Default labels ("1", "2", ...) are not
    written.  Of ``meta`` only ``"truth"`` and ``"frequencies_hz_estimator2"``
    are kept; the rest (for example the true shapes of a synthetic set) is not
    part of the format.  The JSON is built first, written to a temporary file in
    the same directory and moved over ``path`` with :func:`os.replace`, so an
    error never leaves a partial or corrupted file.  An existing file keeps its
    permissions; a new one gets ``rw-r--r--``.

    Parameters
    ----------
    path : str or path-like
        The target file (its directory must exist).
    test : TestModes
        The data.

    Raises
    ------
    TestDataError
        If the data cannot be written (naming the file and the problem).
    """
    path = Path(path)
    try:
        text = json.dumps(_to_json_dict(test, dofmap), indent=1, allow_nan=False) + "\n"
    except TestDataError as err:
        raise TestDataError(f"{path}: {err}") from None
    directory = path.parent
    if not directory.is_dir():
        raise TestDataError(f"{path}: directory {directory} does not exist")
    try:
        mode = path.stat().st_mode & 0o777 if path.exists() else _NEW_FILE_MODE
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as err:
        raise TestDataError(f"{path}: cannot write the file ({err})") from err
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(err, OSError):
            raise TestDataError(f"{path}: cannot write the file ({err})") from err
        raise
