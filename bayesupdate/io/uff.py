"""Universal File Format (UFF/UNV) modal data: read and write :class:`TestModes`.

The files are parsed and written by ``pyuff``; this module checks what pyuff
leaves unchecked and maps test nodes and directions to model DOFs.

Data sets read
--------------
``55`` (data at nodes, the modal model)
    One data set per mode.  Normal modes (analysis type 2) give the frequency
    (Hz) of record 8 and real shapes; complex modes (analysis types 3 and 7)
    give f = |λ|/2π from the complex eigenvalue λ (rad/s, the I-DEAS
    convention) and complex shapes, see *Complex modes*.  Values per node are
    ``r1 r2 r3`` (translations x, y, z → ``ux uy uz``) and, for 6-value data
    (data characteristic 3), ``r4 r5 r6`` (rotations → ``rx ry rz``).  Data
    sets 55 of other analysis types (static, transient, frequency response)
    are not modes and are skipped (listed in ``meta["skipped_sets"]``).
``2414`` (analysis data at nodes, as NX/Simcenter write normal modes)
    Read as data set 55 is: analysis type 2 (normal mode, frequency from record
    12 field 2, mode number record 10 field 6) or 3 and 7 (complex, eigenvalue
    from record 13), data characteristic 2 or 3 (3 or 6 values per node), data
    at nodes only (other locations are skipped and listed).
``15`` and ``2411`` (nodes)
    Node coordinates, kept in ``meta["nodes"]`` as ``{node: ndarray (3,)}``.
    A measured node whose displacement coordinate system (``disp_cs``) is a
    rectangular system of a data set 18 (origin, +x point, +xz point, defined
    in the global system) has its values rotated to global axes (listed in
    ``meta["rotated_to_global"]``); any other local system (data set 2420,
    cylindrical, undefined) is refused in one line, never read as global.
``58`` (functions at nodal DOFs, e.g. FRFs)
    Kept as the pyuff dictionaries in ``meta["frf"]`` (with ``read_frf``).

Other data set types are skipped.  Free text between data sets is skipped, as
pyuff skips it (its first lines are kept in ``meta["text_between"]``).

Which DOFs were measured
------------------------
Dataset 55 cannot mark a value as "not measured": it lists every direction
of a node, and its Note 15 asks for unused values to be written as 0 (Note 9
also lets an all-zero node record be left out).  A ``(node, direction)``
whose value is exactly zero in *every* mode of the file is therefore taken as
not measured and dropped; in particular a direction that is zero at all nodes
(rotations a test did not measure, ``uz`` of a planar test) is dropped.  A
value that is zero in some modes only is kept.  The dropped pairs are listed
in ``meta["dropped"]``.

Complex modes
-------------
A complex shape ψ is rotated to its dominant phase and its real part kept:
φ = Re(ψ e^{−iθ}) with θ = ½ arg(Σ_k ψ_k²), the θ that maximizes ‖Re(ψ e^{−iθ})‖
(the best real approximation of ψ in the least-squares sense, up to scale).
The residual complexity ‖Im(ψ e^{−iθ})‖ / ‖ψ‖ of each mode is kept in
``meta["complexity"]`` (0 for a real, i.e. mono-phase, mode).

Mapping to the model
--------------------
A test ``(node, direction)`` becomes the model DOF ``(node, label)`` through
``dofmap.index``; ``direction_map`` renames the direction first (test
coordinate systems that differ from the model's) and ``sign_map`` flips signs.
A test DOF that the model lacks (constrained, dependent on a rigid link, or
not in the model) is refused, naming the file, the test node and direction,
and why.

Precision
---------
Dataset 55 stores every value, and the frequency, in the Fortran format
E13.5: six significant digits, so a value written and read back differs from
the original by at most 5·10⁻⁶ of its magnitude (zeros stay exact).  Node
coordinates go to dataset 2411, written with 17 significant digits (exact
round trip of doubles).  For test data this loss is far below the noise the
Appendix assumes (σ_ω/ω ≈ 7·10⁻⁴ at the LADDER's first mode).

Every problem is one :class:`~bayesupdate.measured.modes.TestDataError` line
that names the file and the problem; pyuff's own exceptions never escape.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..fem.dofs import DOF_LABELS, DofMap, ModelError, label_index
from ..measured.modes import TestDataError, TestModes, warn_frequency_order
from .uff_sets import R_KEYS, as_dataset55, cartesian_systems, displacement_systems, to_global
from .uff_sets import PyuffRecorder as _Recorder
from .uff_sets import UffProblem as _Problem
from .uff_sets import load_pyuff as _pyuff
from .uff_sets import uff_method_name as _method
from .uff_write import UFF_SIGNIFICANT_DIGITS, write_uff_modes

__all__ = ["read_uff_modes", "write_uff_modes", "UFF_SIGNIFICANT_DIGITS"]

#: Analysis types of dataset 55 that hold modes.
_MODAL_TYPES = (2, 3, 7)
_R_KEYS = R_KEYS  # the pyuff data set 55 response keys


# ----------------------------------------------------------------- file checks
def _delimiters(data: bytes) -> list[int]:
    """Offsets of the ``    -1`` data-set delimiters, by pyuff's own rule."""
    out, ind, n = [], -1, len(data)
    while True:
        ind = data.find(b"    -1", ind + 1)
        if ind == -1:
            return out
        end = ind + 6
        if end == n or (end < n and data[end] in (10, 13)) or (
                ind + 80 < n and data[end:ind + 80] == b" " * 74):
            out.append(ind)


def _line(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def _check_layout(data: bytes) -> list[int]:
    """Empty, not a UFF, truncated: what pyuff would silently accept.

    Free text between data sets (Simufact writes some) is skipped by pyuff and
    here too; the lines where it starts are returned (``meta["text_between"]``).
    """
    if not data.strip():
        raise _Problem("empty file")
    tags = _delimiters(data)
    if not tags:
        raise _Problem("not a universal file (no '    -1' data-set delimiter line)")
    head = data[:tags[0]]
    if head.strip():
        raise _Problem(f"text before the first data set (line {_line(data, 0)}); "
                       "not a universal file")
    if len(tags) % 2:
        raise _Problem(f"truncated file: the data set starting at line {_line(data, tags[-1])} "
                       "has no closing '    -1' line")
    tail = data[tags[-1] + 6:]
    if tail.strip():
        raise _Problem(f"unexpected text after the last data set (line {_line(data, tags[-1])}); "
                       "truncated or corrupted file")
    return [_line(data, a) + 1 for a, b in zip(tags[1:-1:2], tags[2::2])
            if data[a + 6:b].strip()]


# ------------------------------------------------------------------ reading
def _finite(x: object) -> bool:
    try:
        return bool(np.all(np.isfinite(np.asarray(x, dtype=complex))))
    except (TypeError, ValueError):
        return False


def _nodes_of(d: dict, where: str) -> dict[int, np.ndarray]:
    try:
        nums = np.asarray(d["node_nums"], dtype=float)
        xyz = np.column_stack([np.asarray(d[k], dtype=float) for k in ("x", "y", "z")])
    except (KeyError, ValueError) as err:
        raise _Problem(f"{where} is malformed ({err})") from None
    if xyz.shape[0] != nums.size:
        raise _Problem(f"{where} is malformed: {nums.size} node labels but {xyz.shape[0]} "
                       "coordinate records (truncated?)")
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(nums))
            and np.all(nums == np.round(nums))):
        raise _Problem(f"{where} has a non-finite coordinate or a non-integer node label")
    return {int(n): xyz[i].copy() for i, n in enumerate(nums)}


def _mode_of(d: dict, where: str) -> dict:
    """Frequency and ``{(node, direction): value}`` of one modal data set 55."""
    analysis = d.get("analysis_type")
    ndv = d.get("n_data_per_node")
    if ndv not in (3, 6):
        raise _Problem(f"{where}: {ndv} values per node; a mode shape needs 3 (translations) "
                       "or 6 (translations and rotations)")
    if d.get("data_ch") not in (0, 2, 3):
        raise _Problem(f"{where}: data characteristic {d.get('data_ch')} is not a 3- or 6-DOF "
                       "displacement vector")
    nodes = np.asarray(d.get("node_nums", []))
    keys = _R_KEYS[:ndv]
    if any(k not in d for k in keys):
        raise _Problem(f"{where} is malformed: no response values")
    values = [np.asarray(d[k]) for k in keys]
    if any(v.shape != nodes.shape for v in values):
        raise _Problem(f"{where} is malformed: {nodes.size} nodes but "
                       f"{min(v.size for v in values)} complete value records (truncated?)")
    if analysis == 2:
        freq = float(d.get("freq", math.nan))
        complex_ = False
    else:
        eig = complex(d.get("eig", complex(math.nan, math.nan)))
        freq = abs(eig) / (2.0 * math.pi)
        complex_ = True
    mode_n = int(d.get("mode_n", 0))
    label = f"{where} (mode {mode_n})"
    if not math.isfinite(freq):
        raise _Problem(f"{label}: frequency is {freq} (NaN or infinite)")
    if freq < 0:
        raise _Problem(f"{label}: negative frequency {freq!r} Hz")
    if freq == 0:
        raise _Problem(f"{label}: frequency is 0 Hz; a rigid-body mode cannot be used")
    if not all(_finite(v) for v in values):
        raise _Problem(f"{label}: a shape value is NaN or infinite")
    shape: dict[tuple[int, int], complex] = {}
    for i, n in enumerate(nodes.tolist()):
        if int(n) != n:
            raise _Problem(f"{label}: node label {n} is not an integer")
        for j in range(ndv):
            key = (int(n), j)
            if key in shape:
                raise _Problem(f"{label}: node {int(n)} is listed twice")
            shape[key] = complex(values[j][i])
    return {"freq": freq, "shape": shape, "complex": complex_, "mode_n": mode_n,
            "load_case": int(d.get("load_case", 0)),
            "damping": float(d.get("modal_damp_vis", 0.0)) if analysis == 2 else None,
            "modal_mass": float(d.get("modal_m", 0.0)) if analysis == 2 else None}


def _parse(path: Path, rec: _Recorder, read_frf: bool) -> dict:
    data = path.read_bytes()
    text_between = _check_layout(data)
    pyuff = _pyuff()
    try:
        uff = rec(pyuff.UFF, str(path))
        types = [int(t) for t in rec(getattr(uff, _method(pyuff, "get_dataset_types")))]
    except Exception as err:  # pyuff raises bare Exception on unreadable files
        raise _Problem(f"pyuff cannot scan the file ({err})") from None
    starts = _delimiters(data)[::2]
    modes: list[dict] = []
    nodes: dict[int, np.ndarray] = {}
    frf: list[dict] = []
    skipped: list[str] = []
    systems: dict[int, int] = {}
    defined: dict[int, np.ndarray | str] = {}
    n55 = 0
    read = getattr(uff, _method(pyuff, "read_datasets"))
    for i, kind in enumerate(types):
        line = _line(data, starts[i]) if i < len(starts) else "?"
        where = f"data set {i + 1} (type {kind}, line {line})"
        wanted = kind in (15, 18, 55, 2411, 2414) or (kind == 58 and read_frf)
        if not wanted:
            skipped.append(f"{i + 1}:{kind}")
            continue
        try:
            d = rec(read, i)
        except Exception:  # pyuff: "Error when reading data-set(s)."
            raise _Problem(f"{where} is malformed (pyuff cannot parse it)") from None
        if not isinstance(d, dict):
            raise _Problem(f"{where} is malformed (pyuff cannot parse it)")
        if kind in (15, 2411):
            nodes.update(_nodes_of(d, where))
            systems.update(displacement_systems(d))
        elif kind == 18:
            defined.update(cartesian_systems(d, where))
        elif kind == 58:
            frf.append(d)
        else:
            n55 += 1
            if kind == 2414 and d.get("dataset_location") != 1:
                skipped.append(f"{i + 1}:2414(location {d.get('dataset_location')})")
                continue
            if d.get("analysis_type") not in _MODAL_TYPES:
                skipped.append(f"{i + 1}:{kind}(analysis type {d.get('analysis_type')})")
                continue
            m = _mode_of(as_dataset55(d, where) if kind == 2414 else d, where)
            m["set"] = i + 1
            modes.append(m)
    if not modes:
        if n55:
            raise _Problem(f"no mode shapes: {n55} data sets 55 or 2414 but none holds a mode "
                           "(analysis type 2, 3 or 7)")
        raise _Problem("no mode shapes: the file has no data set 55 or 2414")
    rotated = to_global(modes, systems, defined)
    return {"rotated": rotated, "modes": modes, "nodes": nodes, "frf": frf, "skipped": skipped,
            "text_between": text_between}


def _dominant_phase(psi: np.ndarray) -> tuple[np.ndarray, float]:
    """Real part of ψ rotated to its dominant phase, and the residual complexity."""
    theta = 0.5 * np.angle(np.sum(psi * psi))
    rot = psi * np.exp(-1j * theta)
    norm = float(np.linalg.norm(psi))
    return rot.real.copy(), float(np.linalg.norm(rot.imag) / norm) if norm else 0.0


def _key(node_label: object, where: str) -> tuple[int | None, str]:
    """``(node, label)`` or a bare ``label`` (every node) as ``(node | None, label)``."""
    try:
        if isinstance(node_label, str):
            return None, DOF_LABELS[label_index(node_label)]
        node, label = node_label  # type: ignore[misc]
        return int(node), DOF_LABELS[label_index(label)]
    except (TypeError, ValueError, ModelError) as err:
        raise _Problem(f"{where}: key {node_label!r} is not (node, direction) or a "
                       f"direction ({err})") from None


def _lookup(table: dict, node: int, label: str, default):
    return table.get((node, label), table.get((None, label), default))


def _maps(sign_map, direction_map) -> tuple[dict, dict]:
    signs: dict = {}
    for k, v in (sign_map or {}).items():
        if v not in (1, -1) or isinstance(v, bool):
            raise _Problem(f"sign_map[{k!r}] = {v!r}; a sign is +1 or -1")
        signs[_key(k, "sign_map")] = int(v)
    dirs: dict = {}
    for k, v in (direction_map or {}).items():
        text = str(v).strip()
        sign = -1 if text.startswith("-") else 1
        try:
            label = DOF_LABELS[label_index(text.lstrip("+-"))]
        except ModelError as err:
            raise _Problem(f"direction_map[{k!r}] = {v!r}: {err}") from None
        dirs[_key(k, "direction_map")] = (label, sign)
    return signs, dirs


def read_uff_modes(
    path: str | os.PathLike,
    dofmap: DofMap,
    *,
    modes: Sequence[int] | None = None,
    sign_map: Mapping | None = None,
    direction_map: Mapping | None = None,
    read_frf: bool = True,
) -> TestModes:
    """Read the modal model of a universal file as :class:`TestModes`.

    Parameters
    ----------
    path : str or path-like
        The ``.uff`` / ``.unv`` file.
    dofmap : DofMap
        The model's DOF map; test ``(node, direction)`` pairs become global
        DOF indices through :meth:`DofMap.index`.
    modes : sequence of int, optional
        1-based positions of the wanted modes among the file's modal data sets
        55, in file order (default: all).  Labels keep these numbers.
    sign_map : mapping, optional
        ``{(node, direction): -1}`` (or ``{direction: -1}`` for every node):
        sign flips of test directions, keyed by the *test* node and direction.
    direction_map : mapping, optional
        ``{(node, direction): model_direction}`` (or ``{direction: ...}`` for
        every node), e.g. ``{"uy": "uz", (12, "ux"): "-uy"}``: the model label
        of a test direction, a leading ``-`` reversing its sign.  Keys are test
        directions; unmapped ones keep their label.
    read_frf : bool
        Keep the data sets 58 in ``meta["frf"]`` (False skips them unread).

    Returns
    -------
    TestModes
        ``frequencies_hz`` (n_modes,), ``shapes`` (n_meas, n_modes) in model
        directions and signs, ``dofs`` (n_meas,) global indices, ``labels``
        the 1-based positions, and ``meta`` with ``source``, ``dof_pairs``
        (model ``(node, label)`` per row), ``test_dofs`` (test ``(node,
        direction)`` per row), ``dropped``, ``nodes``, ``uff_sets``,
        ``mode_numbers``, ``load_cases``, ``complex``, ``complexity``,
        ``damping``, ``modal_mass``, ``skipped_sets``, ``frf`` (if any) and
        ``uff_warnings`` (if pyuff warned).

    Raises
    ------
    TestDataError
        One line naming the file and the problem: missing, empty, truncated or
        malformed file, no data set 55, NaN/negative/zero frequency, NaN
        shape values, a node listed twice, a duplicate mode, a mode out of
        range, or a test DOF the model lacks (constrained, dependent or absent).
    """
    path = Path(path)
    rec = _Recorder()
    try:
        if not path.is_file():
            raise _Problem("file not found" if not path.exists() else "not a file")
        content = _parse(path, rec, read_frf)
        test = _assemble(content, dofmap, modes, sign_map, direction_map)
    except _Problem as err:
        raise TestDataError(f"{path}: {err}") from None
    except OSError as err:
        raise TestDataError(f"{path}: cannot read the file ({err.strerror or err})") from None
    except TestDataError as err:
        msg = str(err).removeprefix("test data: ")
        raise TestDataError(f"{path}: {msg}") from None
    test.meta["source"] = str(path)
    # the file's own order (a selection ``modes`` in another order is the caller's choice)
    in_file = sorted(range(test.n_modes), key=lambda k: int(test.labels[k]))
    warn_frequency_order(test.select(in_file), str(path))
    if rec.messages:
        test.meta["uff_warnings"] = rec.messages
    return test


def _assemble(content: dict, dofmap: DofMap, modes, sign_map, direction_map) -> TestModes:
    """The test modes of a parsed file at the model DOFs (the module docstring's rules)."""
    all_modes = content["modes"]
    _check_duplicates(all_modes)
    pairs, values, dropped = _measured_pairs(all_modes)
    picked = _picked_modes(modes, len(all_modes))
    rows, test_dofs, model_pairs, row_sign = _model_rows(pairs, dofmap, sign_map, direction_map)
    values = values * np.array(row_sign, dtype=float)[:, None]
    freqs, shapes, complexity = _real_shapes(all_modes, picked, values)
    meta = {
        "dof_pairs": model_pairs,
        "test_dofs": test_dofs,
        "dropped": dropped,
        "nodes": content["nodes"],
        "uff_sets": [all_modes[i]["set"] for i in picked],
        "mode_numbers": [all_modes[i]["mode_n"] for i in picked],
        "load_cases": [all_modes[i]["load_case"] for i in picked],
        "complex": [all_modes[i]["complex"] for i in picked],
        "complexity": complexity,
        "damping": [all_modes[i]["damping"] for i in picked],
        "modal_mass": [all_modes[i]["modal_mass"] for i in picked],
        "skipped_sets": content["skipped"],
    }
    if content.get("text_between"):
        meta["text_between"] = content["text_between"]
    if content.get("rotated"):
        meta["rotated_to_global"] = content["rotated"]
    if content["frf"]:
        meta["frf"] = content["frf"]
    test = TestModes(
        frequencies_hz=np.array(freqs),
        shapes=np.column_stack(shapes),
        dofs=np.array(rows, dtype=int),
        labels=tuple(str(i + 1) for i in picked),
        meta=meta,
    )
    return test


def _check_duplicates(all_modes: list[dict]) -> None:
    """Refuse the same mode number twice in a load case, or the same mode twice."""
    seen: dict[tuple[int, int], int] = {}
    for m in all_modes:
        if m["mode_n"] > 0:
            key = (m["load_case"], m["mode_n"])
            if key in seen:
                raise _Problem(f"duplicate mode: mode number {m['mode_n']} of load case "
                               f"{m['load_case']} appears twice (data sets {seen[key]} and "
                               f"{m['set']})")
            seen[key] = m["set"]
    for a in range(len(all_modes)):
        for b in range(a):
            ma, mb = all_modes[a], all_modes[b]
            if ma["freq"] == mb["freq"] and ma["shape"] == mb["shape"]:
                raise _Problem(f"duplicate mode: data sets {mb['set']} and {ma['set']} have the "
                               "same frequency and shape")


def _measured_pairs(all_modes: list[dict]
                    ) -> tuple[list[tuple[int, int]], np.ndarray, list[tuple[int, str]]]:
    """Measured (node, direction) pairs in order of first appearance; all-zero pairs dropped.

    Returns
    -------
    pairs : list of (int, int)
        (node, direction index into ``DOF_LABELS``) of the measured values.
    values : ndarray, shape (len(pairs), n_modes_in_file), complex
        Their values, one column per modal data set.
    dropped : list of (int, str)
        The (node, direction) pairs that are zero in every mode.
    """
    order: dict[tuple[int, int], None] = {}
    for m in all_modes:
        for key in m["shape"]:
            order.setdefault(key, None)
    pairs = list(order)
    values = np.array([[m["shape"].get(k, 0.0) for m in all_modes] for k in pairs],
                      dtype=complex).reshape(len(pairs), len(all_modes))
    measured = np.any(values != 0, axis=1)
    dropped = [(n, DOF_LABELS[j]) for (n, j), keep in zip(pairs, measured) if not keep]
    pairs = [p for p, keep in zip(pairs, measured) if keep]
    values = values[measured]
    if not pairs:
        raise _Problem("every mode shape value is zero (nothing was measured)")
    return pairs, values, dropped


def _picked_modes(modes, n_all: int) -> list[int]:
    """0-based indices of the selected modes (``modes``: 1-based positions, None for all)."""
    if modes is None:
        return list(range(n_all))
    picked: list[int] = []
    for k in modes:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= n_all:
            raise _Problem(f"mode {k!r} is out of range: the file has {n_all} modes "
                           "(numbered from 1)")
        if k - 1 in picked:
            raise _Problem(f"mode {k} is selected twice")
        picked.append(int(k) - 1)
    if not picked:
        raise _Problem("no mode selected")
    return picked


def _model_rows(pairs: list[tuple[int, int]], dofmap: DofMap, sign_map, direction_map
                ) -> tuple[list[int], list[tuple[int, str]], list[tuple[int, str]], list[float]]:
    """Map test (node, direction) pairs to model DOFs through ``direction_map``/``sign_map``.

    Returns
    -------
    rows : list of int
        The model DOF of each pair (index into the free DOFs).
    test_dofs, model_pairs : list of (int, str)
        The (node, label) of each pair in the test file and in the model.
    row_sign : list of int
        The sign (±1) each pair's values are multiplied by.
    """
    signs, dirs = _maps(sign_map, direction_map)
    rows, test_dofs, model_pairs, row_sign = [], [], [], []
    bad: list[str] = []
    taken: dict[tuple[int, str], tuple[int, str]] = {}
    for node, j in pairs:
        test_label = DOF_LABELS[j]
        label, s_dir = _lookup(dirs, node, test_label, (test_label, 1))
        sign = _lookup(signs, node, test_label, 1) * s_dir
        where = f"test node {node} direction {test_label}"
        if label != test_label:
            where += f" (model direction {label})"
        try:
            k = dofmap.index(node, label)
        except ModelError as err:
            if not any(n == node for n, _ in dofmap.free) and not any(
                    n == node for n, _ in (*dofmap.constrained, *dofmap.dependent)):
                bad.append(f"{where}: node {node} is not in the model")
            else:
                bad.append(f"{where}: {err}")
            continue
        if (node, label) in taken:
            other = taken[(node, label)]
            raise _Problem(f"{where} and test direction {other[1]} of node {other[0]} both map "
                           f"to model DOF {label} of node {node}")
        taken[(node, label)] = (node, test_label)
        rows.append(k)
        test_dofs.append((node, test_label))
        model_pairs.append((node, label))
        row_sign.append(sign)
    if bad:
        more = f" (and {len(bad) - 1} more test DOFs the model lacks)" if len(bad) > 1 else ""
        raise _Problem(bad[0] + more)
    return rows, test_dofs, model_pairs, row_sign


def _real_shapes(all_modes: list[dict], picked: list[int], values: np.ndarray
                 ) -> tuple[list[float], list[np.ndarray], list[float]]:
    """Frequencies (Hz), real shapes (n_measured,) and complexity of the picked modes.

    A complex shape is rotated to its dominant phase (:func:`_dominant_phase`).
    """
    freqs, shapes, complexity = [], [], []
    for i in picked:
        m = all_modes[i]
        col = values[:, i]
        if m["complex"]:
            real, c = _dominant_phase(col)
        else:
            real, c = col.real.copy(), 0.0
        if not np.any(real != 0):
            raise _Problem(f"data set {m['set']} (mode {m['mode_n']}): the mode shape is all "
                           "zeros at the measured DOFs")
        freqs.append(m["freq"])
        shapes.append(real)
        complexity.append(c)
    return freqs, shapes, complexity
