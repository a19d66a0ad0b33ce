"""Write test or model modes as a Universal File (data sets 55 or 2414, 2411 nodes).

The writing half of :mod:`bayesupdate.io.uff` (whose docstring describes the data
sets and the precision, six significant digits in format E13.5); the file is
written by pyuff to a temporary file and moved over the target, so an error
never leaves a partial file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..fem.dofs import DofMap, label_index
from ..measured.modes import TestDataError, TestModes
from .uff_sets import R_KEYS as _R_KEYS
from .uff_sets import PyuffRecorder as _Recorder
from .uff_sets import UffProblem as _Problem
from .uff_sets import load_pyuff as _pyuff
from .uff_sets import uff_method_name as _method

__all__ = ["write_uff_modes", "UFF_SIGNIFICANT_DIGITS"]

#: Significant digits of a dataset 55 value (format E13.5).
UFF_SIGNIFICANT_DIGITS = 6
_NEW_FILE_MODE = 0o644


def _modes_to_write(obj, dofmap: DofMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(obj, TestModes):
        return obj.frequencies_hz, obj.shapes, obj.dofs
    try:
        f = np.atleast_1d(np.asarray(obj.frequencies_hz, dtype=float))
        s = np.asarray(obj.shapes, dtype=float)
    except (AttributeError, TypeError, ValueError):
        raise _Problem("expected TestModes or model modes with frequencies_hz and shapes "
                       f"(got {type(obj).__name__})") from None
    if s.ndim != 2 or s.shape != (dofmap.n_dof, f.size):
        raise _Problem(f"model mode shapes have shape {s.shape}, expected "
                       f"({dofmap.n_dof}, {f.size}) for this DOF map")
    return f, s, np.arange(dofmap.n_dof)


def _mode_set(pyuff, dataset: int, i: int, freq: float, nodes: list[int], r: np.ndarray) -> dict:
    """Mode ``i`` (0-based) as a data set 55 or 2414 (normal mode, real displacement)."""
    ndv = r.shape[0]
    ids = dict(id1="bayesupdate mode shapes", id2="NONE", id3="NONE", id4=f"mode {i + 1}",
               id5="NONE", model_type=1, analysis_type=2)
    if dataset == 55:
        kwargs = {k: r[j].copy() for j, k in enumerate(_R_KEYS[:ndv])}
        return pyuff.prepare_55(
            **ids, data_ch=3 if ndv == 6 else 2, spec_data_type=8, data_type=2,
            n_data_per_node=ndv, load_case=1, mode_n=i + 1, freq=float(freq), modal_m=0.0,
            modal_damp_vis=0.0, modal_damp_his=0.0, node_nums=np.array(nodes, dtype=int),
            **kwargs)
    # 2414: record 10 field 5 load set, field 6 mode number; record 12 field 2 Hz
    out = pyuff.prepare_2414(
        analysis_dataset_label=i + 1, analysis_dataset_name=f"mode {i + 1}", dataset_location=1,
        **ids, data_characteristic=3 if ndv == 6 else 2, result_type=8, data_type=2,
        number_of_data_values_for_the_data_component=ndv, node_nums=np.array(nodes, dtype=int))
    out.update(record10_field5=1, record10_field6=i + 1, record11_field1=0,
               record12_field2=float(freq), data_at_node=[r[:, k].copy() for k in
                                                          range(len(nodes))])
    return out


def _datasets(freqs, shapes, dofs, dofmap: DofMap, node_coords, pyuff,
              dataset: int = 55) -> list[dict]:
    if not (np.all(np.isfinite(freqs)) and np.all(freqs > 0)):
        raise _Problem("every frequency must be finite and positive")
    if not np.all(np.isfinite(shapes)):
        raise _Problem("mode shapes contain NaN or inf")
    if np.any(dofs >= dofmap.n_dof) or np.any(dofs < 0):
        raise _Problem(f"a DOF index is out of range for a DOF map of {dofmap.n_dof} DOFs")
    pairs = [dofmap.pair(int(k)) for k in dofs]
    neg = [p for p in pairs if p[0] < 0]
    if neg:
        raise _Problem(f"DOF {neg[0]} is a generalized coordinate of a reduced model, not a "
                       "node; UFF holds nodal DOFs only")
    nodes = list(dict.fromkeys(n for n, _ in pairs))  # first appearance: rows keep their order
    where = {n: i for i, n in enumerate(nodes)}
    ndv = 6 if any(label_index(lab) >= 3 for _, lab in pairs) else 3
    out = []
    for i in range(freqs.size):
        r = np.zeros((ndv, len(nodes)))
        for (n, lab), v in zip(pairs, shapes[:, i]):
            r[label_index(lab), where[n]] = v
        out.append(_mode_set(pyuff, dataset, i, float(freqs[i]), nodes, r))
    if node_coords is not None:
        ids = sorted(int(n) for n in node_coords)
        try:
            xyz = np.array([np.asarray(node_coords[n], dtype=float).reshape(3) for n in ids])
        except (TypeError, ValueError):
            raise _Problem("node_coords must map node ids to (x, y, z)") from None
        if xyz.size and not np.all(np.isfinite(xyz)):
            raise _Problem("node_coords has a non-finite coordinate")
        zeros = np.zeros(len(ids), dtype=int)
        out.insert(0, pyuff.prepare_2411(
            node_nums=np.array(ids, dtype=int), def_cs=zeros, disp_cs=zeros.copy(),
            color=zeros.copy(), x=xyz[:, 0].copy(), y=xyz[:, 1].copy(), z=xyz[:, 2].copy()))
    return out


def write_uff_modes(
    path: str | os.PathLike,
    test_or_modes,
    dofmap: DofMap,
    *,
    node_coords: Mapping[int, Sequence[float]] | None = None,
    dataset: int = 55,
) -> list[str]:
    """Write test or model modes as data sets 55 or 2414 (plus 2411 nodes), atomically.

    Each mode is one data set 55 (normal mode, displacement, 3 values per node
    when only translations occur, 6 otherwise); DOFs not in the set are written
    as 0, which :func:`~bayesupdate.io.uff.read_uff_modes` reads as "not measured".  Nodes are
    written in the order of their first DOF, so the rows come back in the same
    order when the DOFs of each node are listed together in ``ux .. rz`` order
    (as a DofMap numbers them), and grouped node by node otherwise.  A measured
    DOF that is exactly zero in every mode is read back as not measured.  Values and
    frequencies keep six significant digits (format E13.5, see the module
    docstring); labels, noise descriptions and ``meta`` are not written.
    The file is written to a temporary file beside ``path`` and moved over it
    with :func:`os.replace`, so an error never leaves a partial file.

    Parameters
    ----------
    path : str or path-like
        Target file (its directory must exist).
    test_or_modes : TestModes or ModalSolution
        Test modes (rows at ``test.dofs``) or model modes: any object with
        ``frequencies_hz`` (n_modes,) in Hz and ``shapes`` (n_dof, n_modes) over
        every DOF of ``dofmap``.
    dofmap : DofMap
        Gives the ``(node, label)`` of every DOF index.
    node_coords : mapping, optional
        ``{node: (x, y, z)}``, written as data set 2411 (double precision).
    dataset : {55, 2414}
        Data set of the modes: 55 (data at nodes) or 2414 (analysis data at nodes,
        as NX/Simcenter write normal modes); both keep six significant digits.

    Returns
    -------
    list of str
        Warnings pyuff issued while preparing and writing the data sets
        (none with pyuff 2.5.8 or 2.8).

    Raises
    ------
    TestDataError
        One line naming the file and the problem.
    """
    path = Path(path)
    rec = _Recorder()
    tmp = None
    try:
        if dataset not in (55, 2414):
            raise _Problem(f"dataset={dataset!r}: modes are written as data set 55 or 2414")
        freqs, shapes, dofs = _modes_to_write(test_or_modes, dofmap)
        pyuff = _pyuff()
        try:
            sets = rec(_datasets, np.asarray(freqs, float), np.asarray(shapes, float),
                       np.asarray(dofs, int), dofmap, node_coords, pyuff, dataset)
        except (TypeError, ValueError) as err:  # prepare_* argument checks
            raise _Problem(f"cannot prepare the data sets ({err})") from None
        if not path.parent.is_dir():
            raise _Problem(f"directory {path.parent} does not exist")
        mode = path.stat().st_mode & 0o777 if path.exists() else _NEW_FILE_MODE
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        try:
            writer = rec(pyuff.UFF, tmp)
            rec(getattr(writer, _method(pyuff, "write_datasets")), sets, mode="overwrite")
        except Exception as err:  # pyuff raises bare Exception
            raise _Problem(f"pyuff cannot write the data sets ({err})") from None
        os.chmod(tmp, mode)
        os.replace(tmp, path)
        tmp = None
        return rec.messages
    except _Problem as err:
        raise TestDataError(f"{path}: {err}") from None
    except OSError as err:
        raise TestDataError(f"{path}: cannot write the file ({err})") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
