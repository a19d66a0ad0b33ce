"""Universal file data sets beyond 55: 2414 modes, 15/2411 and 18 coordinate systems.

Helpers of :mod:`bayesupdate.io.uff` (reading) and :mod:`bayesupdate.io.uff_write`
(writing): the import of pyuff and the recorder of its warnings, a data set 2414
in the keys of a data set 55, the displacement coordinate systems of the nodes,
the rectangular systems of a data set 18 and the rotation of local shape values
to global axes.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["R_KEYS", "PyuffRecorder", "UffProblem", "as_dataset55", "cartesian_systems",
           "displacement_systems", "load_pyuff", "to_global", "uff_method_name"]

#: Response keys of pyuff's data set 55 (translations, then rotations).
R_KEYS = ("r1", "r2", "r3", "r4", "r5", "r6")


class UffProblem(Exception):
    """A problem in the file's content (wrapped with the file name)."""


def load_pyuff():
    """pyuff, imported when a UFF file is read or written (with an install hint if missing)."""
    try:
        import pyuff
    except ImportError as err:  # pragma: no cover - pyuff is a dependency
        raise ImportError("UFF files need pyuff: pip install pyuff") from err
    return pyuff


#: pyuff's current names of the ``UFF`` methods used here and their old names (pyuff
#: 2.5), which newer pyuff (2.8) keeps as aliases warning that pyuff 3.0 removes them
_OLD_UFF_NAMES = {"read_datasets": "read_sets", "write_datasets": "write_sets",
                  "get_dataset_types": "get_set_types"}


def uff_method_name(pyuff, name: str) -> str:
    """The name of the ``pyuff.UFF`` method ``name`` in the installed pyuff.

    Parameters
    ----------
    pyuff : module
    name : {"read_datasets", "write_datasets", "get_dataset_types"}
        The current name; on a pyuff that predates it, its old name is returned.
    """
    return name if hasattr(pyuff.UFF, name) else _OLD_UFF_NAMES[name]


class PyuffRecorder:
    """Record the warnings of pyuff calls instead of letting them escape.

    pyuff warns about its own internals (2.5.8: a deprecated argument name;
    newer versions also about text or NaN they alter while writing).  Under
    ``-W error`` (our test suite runs with ``filterwarnings = error``) such a
    warning raised in the middle of a parse or a write would abort it with a
    pyuff traceback and, when writing, leave the temporary file to clean up.
    Only pyuff calls are wrapped; the messages are not hidden but handed
    back: ``meta["uff_warnings"]`` when reading, the return value of
    :func:`~bayesupdate.io.uff.write_uff_modes` when writing.
    """

    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(self, func, *args, **kwargs):
        """``func(*args, **kwargs)``, its warnings appended to ``messages``."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                return func(*args, **kwargs)
            finally:
                self.messages.extend(f"{w.category.__name__}: {w.message}" for w in caught)


def displacement_systems(d: dict) -> dict[int, int]:
    """Node → displacement coordinate system of a data set 15 or 2411 (0: global)."""
    nums = np.asarray(d.get("node_nums", []), dtype=float).astype(int)
    cs = np.asarray(d.get("disp_cs", np.zeros(nums.size)), dtype=float).astype(int)
    if cs.shape != nums.shape:
        return {}
    return {int(n): int(c) for n, c in zip(nums, cs) if c != 0}


def as_dataset55(d: dict, where: str) -> dict:
    """A data set 2414 (analysis data at nodes) in the keys of a data set 55.

    Record 9 gives the analysis type (2 normal mode, 3 and 7 complex), the data
    characteristic (2: 3-DOF, 3: 6-DOF vector) and the data type (2, 4 real; 5,
    6 complex: re, im pairs); record 10 field 5 the load set, field 6 the mode
    number; record 12 the frequency (field 2, Hz), modal mass (4) and viscous
    damping (5); record 13 fields 1, 2 the complex eigenvalue (rad/s).
    """
    ndv = {2: 3, 3: 6}.get(d.get("data_characteristic"))
    if ndv is None:
        raise UffProblem(f"{where}: data characteristic {d.get('data_characteristic')} is not a "
                       "3- or 6-DOF vector")
    complex_ = d.get("data_type") in (5, 6)
    width = 2 * ndv if complex_ else ndv
    rows = d.get("data_at_node", [])
    nodes = np.asarray(d.get("node_nums", []))
    if len(rows) != nodes.size or any(np.size(r) != width for r in rows):
        raise UffProblem(f"{where} is malformed: {nodes.size} nodes but not {width} values at "
                       "each (truncated?)")
    values = np.array(rows, dtype=float).reshape(nodes.size, width)
    if complex_:
        values = values[:, 0::2] + 1j * values[:, 1::2]
    out = {"analysis_type": d.get("analysis_type"), "n_data_per_node": ndv,
           "data_ch": d.get("data_characteristic"), "node_nums": nodes,
           "freq": d.get("record12_field2", math.nan),
           "eig": complex(d.get("record13_field1", math.nan), d.get("record13_field2", 0.0)),
           "mode_n": d.get("record10_field6", 0), "load_case": d.get("record10_field5", 0),
           "modal_m": d.get("record12_field4", 0.0),
           "modal_damp_vis": d.get("record12_field5", 0.0)}
    out.update({k: values[:, j] for j, k in enumerate(R_KEYS[:ndv])})
    return out


def cartesian_systems(d: dict, where: str) -> dict[int, np.ndarray | str]:
    """The systems of a data set 18: system → R (global = R @ local), or why not usable.

    Data set 18 defines each system by its origin, a point on its +x axis and a
    point in its +xz plane, in a reference system: e_x along the first, e_z the
    part of the second orthogonal to e_x, e_y = e_z × e_x.  Only rectangular
    systems (type 0) defined in the global system (reference 0) are used.
    """
    out: dict[int, np.ndarray | str] = {}
    try:
        rows = zip(d["cs_num"], d["cs_type"], d["ref_cs_num"], d["ref_o"], d["x_point"],
                   d["xz_point"])
        for num, kind, ref, o, px, pxz in rows:
            if int(kind) != 0 or int(ref) != 0:
                out[int(num)] = (f"type {int(kind)}, reference {int(ref)} (only rectangular "
                                 "systems defined in the global one are used)")
                continue
            ex = np.asarray(px, float) - np.asarray(o, float)
            w = np.asarray(pxz, float) - np.asarray(o, float)
            ex = ex / np.linalg.norm(ex)
            ez = w - (w @ ex) * ex
            if not np.linalg.norm(ez) > 1e-9 * np.linalg.norm(w):
                raise ValueError("the +xz point lies on the x axis")
            ez = ez / np.linalg.norm(ez)
            out[int(num)] = np.column_stack([ex, np.cross(ez, ex), ez])
    except (KeyError, ValueError, TypeError) as err:
        raise UffProblem(f"{where} is malformed ({err})") from None
    return out


def to_global(modes: list[dict], systems: dict[int, int], defined: dict) -> list[int]:
    """Rotate the values of nodes with a local displacement system to global axes.

    A node's values along a rectangular data set 18 system become R @ (x, y, z)
    and R @ (rx, ry, rz); a system not defined by a data set 18 (for example by
    a data set 2420) or not rectangular is refused in one line, never read as
    global.  Returns the rotated nodes.
    """
    local = sorted({n for m in modes for (n, _) in m["shape"] if n in systems})
    for n in local:
        R = defined.get(systems[n])
        if not isinstance(R, np.ndarray):
            why = R if isinstance(R, str) else "not defined in a data set 18 of the file"
            raise UffProblem(f"test node {n} has its displacements in local coordinate system "
                           f"{systems[n]} (data set 15/2411 disp_cs), {why}: it cannot be "
                           "transformed to global axes; export the shapes in global "
                           "components")
        for m in modes:
            for block in (0, 3):
                keys = [(n, block + j) for j in range(3)]
                if any(k in m["shape"] for k in keys):
                    v = R @ np.array([m["shape"].get(k, 0.0) for k in keys], dtype=complex)
                    m["shape"].update(zip(keys, v))
    return local
