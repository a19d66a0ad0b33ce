"""The matrix case format: matrices exported from any FE code, plus test data.

::

    CASE/
      K.mtx, M.mtx        Matrix Market; the nominal matrices, at p = initial
      parameters.csv      header: name,initial,prior_cov  (prior_cov: prior
                          coefficient of variation as a fraction, e.g. 0.03;
                          empty = no prior on it)
      dK_<name>.mtx       dK/dp for that parameter (file absent = zero)
      dM_<name>.mtx       dM/dp for that parameter (file absent = zero)
      test.json           {"dofs": [...], "frequencies_hz": [...],
                           "shapes": [[...] per mode], "sigma_omega": optional,
                           "expected_mac": optional, "truth": optional}

K(p) = K + Σ_j (p_j − initial_j) dK_j, and likewise M.  A case written by
``bayesupdate export-case --truth name=value`` records the true parameters in
``test.json`` under ``"truth"`` (the Monte Carlo command reads it there).
"""

from __future__ import annotations

import csv
import inspect
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp

from ..errors import InputError
from ..fem.parametric import Parameter, ParametricModel
from ..measured.modes import TestModes
from .jsonio import read_test_json, write_test_json

__all__ = ["MatrixCase", "read_matrix_case", "write_matrix_case", "check_matrix",
           "check_truth_names"]


@dataclass(frozen=True)
class MatrixCase:
    """A model and its test data, as read from a case directory."""

    model: ParametricModel
    test: TestModes
    path: Path | None = None

    @property
    def truth(self) -> dict[str, float] | None:
        """True parameter values if the case records them (synthetic data)."""
        return self.test.meta.get("truth")


def check_matrix(a, name: str, *, n: int | None = None, definite: str | None = None) -> None:
    """Validate a square, finite, symmetric matrix; raise :class:`InputError`.

    Parameters
    ----------
    a : sparse or ndarray
    name : str
        Used in the message (for example the file name).
    n : int, optional
        Required size.
    definite : {"positive", "semi", None}
        Check positive (semi-)definiteness (dense eigenvalues up to 3000 DOFs;
        above that only the diagonal is checked).
    """
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise InputError(f"{name}: matrix is {a.shape[0]}x{a.shape[1]}, not square")
    if n is not None and a.shape[0] != n:
        raise InputError(f"{name}: matrix is {a.shape[0]}x{a.shape[1]}, expected {n}x{n}")
    data = a.data if sp.issparse(a) else np.asarray(a)
    if not np.all(np.isfinite(data)):
        raise InputError(f"{name}: matrix contains NaN or inf")
    top = float(np.abs(data).max()) if data.size else 0.0
    asym = float(abs(a - a.T).max()) if a.shape[0] else 0.0
    if asym > 1e-8 * max(top, 1e-300):
        raise InputError(f"{name}: matrix is not symmetric (max |A - A^T| = {asym:.3g})")
    if definite is None or a.shape[0] == 0:
        return
    diag = a.diagonal()
    if a.shape[0] <= 3000:
        ev = np.linalg.eigvalsh(a.toarray() if sp.issparse(a) else a)
        low = -1e-9 * max(abs(ev).max(), 1e-300) if definite == "semi" else 0.0
        if ev.min() < low or (definite == "positive" and ev.min() <= 1e-12 * ev.max()):
            kind = "positive semidefinite" if definite == "semi" else "positive definite"
            raise InputError(f"{name}: matrix is not {kind} (smallest eigenvalue {ev.min():.3g})")
    elif np.any(diag < 0) or (definite == "positive" and np.any(diag <= 0)):
        raise InputError(f"{name}: matrix has a non-positive diagonal entry")


def check_truth_names(test: TestModes, names, where: str | os.PathLike) -> None:
    """Refuse test data whose recorded ``truth`` names a parameter the case does not have.

    Parameters
    ----------
    test : TestModes
        Test data; its ``meta["truth"]`` (from test.json) is checked, when present.
    names : iterable of str
        The parameters the truth may name.
    where : str or path-like
        The file named in the message.

    Raises
    ------
    InputError
        One line naming the unknown parameters and the known ones.
    """
    known = list(dict.fromkeys(names))
    unknown = [n for n in (test.meta.get("truth") or {}) if n not in known]
    if unknown:
        raise InputError(f"{where}: truth names unknown parameter(s) {unknown}; the model "
                         f"has {known}")


def _mmread(path: Path):
    """``scipy.io.mmread`` as a COO array (or an ndarray for a dense file), without warning.

    scipy 1.18 warns that its default return type changes from a sparse matrix to a
    sparse array in 1.20 unless ``spmatrix`` is given; older scipy has no such keyword.
    """
    if "spmatrix" in inspect.signature(scipy.io.mmread).parameters:
        return scipy.io.mmread(str(path), spmatrix=False)
    return scipy.io.mmread(str(path))


def _read_mtx(path: Path):
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        a = _mmread(path)
    except Exception as exc:  # scipy raises several types for malformed files
        raise InputError(f"{path}: not a readable Matrix Market file ({exc})") from None
    return sp.csr_matrix(a, dtype=float)


def _read_parameters(path: Path) -> list[Parameter]:
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header = [h.strip() for h in (reader.fieldnames or [])]
        if header[:3] != ["name", "initial", "prior_cov"]:
            raise InputError(f"{path}: header must be 'name,initial,prior_cov', got {header}")
        out = []
        for line, row in enumerate(reader, start=2):
            name = (row.get("name") or "").strip()
            if not name:
                raise InputError(f"{path}:{line}: empty parameter name")
            try:
                initial = float(row["initial"])
                cov_txt = (row.get("prior_cov") or "").strip()
                prior_cov = float(cov_txt) if cov_txt else None
            except ValueError:
                raise InputError(f"{path}:{line}: initial and prior_cov must be numbers") from None
            if not math.isfinite(initial) or initial == 0:
                raise InputError(f"{path}:{line}: initial value of {name!r} must be finite, "
                                 "non-zero")
            if prior_cov is not None and not (math.isfinite(prior_cov) and prior_cov > 0):
                raise InputError(f"{path}:{line}: prior_cov of {name!r} must be positive")
            out.append(Parameter(name, initial, prior_cov, positive=initial > 0))
    names = [q.name for q in out]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"{path}: duplicate parameter names {sorted(dup)}")
    return out


def read_matrix_case(path: str | os.PathLike) -> MatrixCase:
    """Read and validate a matrix case directory.

    Raises
    ------
    InputError
        One line naming the file and the problem.
    """
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"{root}: case directory not found")
    K = _read_mtx(root / "K.mtx")
    check_matrix(K, str(root / "K.mtx"), definite="semi")
    M = _read_mtx(root / "M.mtx")
    check_matrix(M, str(root / "M.mtx"), n=K.shape[0], definite="positive")
    params = _read_parameters(root / "parameters.csv")
    dK, dM = {}, {}
    for q in params:
        for prefix, store in (("dK", dK), ("dM", dM)):
            f = root / f"{prefix}_{q.name}.mtx"
            if f.exists():
                mat = _read_mtx(f)
                check_matrix(mat, str(f), n=K.shape[0])
                store[q.name] = mat
        if q.name not in dK and q.name not in dM:
            raise InputError(f"{root}: parameter {q.name!r} has neither dK_{q.name}.mtx "
                             f"nor dM_{q.name}.mtx")
    known = {"K.mtx", "M.mtx", "parameters.csv", "test.json"}
    known |= {f"{pre}_{q.name}.mtx" for q in params for pre in ("dK", "dM")}
    stray = sorted(f.name for f in root.glob("d[KM]_*.mtx") if f.name not in known)
    if stray:
        raise InputError(f"{root}: {stray[0]} names no parameter in parameters.csv")
    model = ParametricModel.from_matrices(K, M, params, dK, dM, name=root.name)
    test = read_test_json(root / "test.json")
    try:
        test.check_against(model.n_dof)
    except InputError as exc:
        raise InputError(f"{root / 'test.json'}: {exc}") from None
    check_truth_names(test, model.names, root / "test.json")
    return MatrixCase(model, test, root)


def write_matrix_case(path: str | os.PathLike, model: ParametricModel, test: TestModes) -> Path:
    """Write ``model`` (affine) and ``test`` as a matrix case directory.

    The files are written through :func:`~bayesupdate.io.outputs.staged_output`:
    into a staging folder on the file system of ``path`` (inside it when it is an
    existing empty folder, such as a mount point), then moved in, so that no
    half-written case is ever left behind and no staging folder stays.

    Parameters
    ----------
    path : path-like
        The case directory: absent, or an empty directory.
    model : ParametricModel
        An affine model (its K, M at the initial values and dK/dp, dM/dp are written).
    test : TestModes
        The test data, written as ``test.json``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        A model that is not affine, a ``path`` that is a file or a non-empty folder,
        or a disk that is read-only or full (one line naming ``path``; nothing left).
    """
    from .outputs import staged_output

    if not model.is_affine:
        raise InputError("only a model affine in its parameters can be written as a matrix case")
    root = Path(path)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: exists and is a file, not a case directory")
    if root.is_dir() and any(root.iterdir()):
        raise InputError(f"{root}: output directory exists and is not empty")
    with staged_output(root) as tmp:
        _write_case_files(tmp, model, test)
    return root


def _write_case_files(folder: Path, model: ParametricModel, test: TestModes) -> None:
    """The files of a matrix case (the module docstring's list) in ``folder``."""
    p0 = model.initial
    K, M = model.stiffness(p0), model.mass(p0)
    scipy.io.mmwrite(str(folder / "K.mtx"), sp.coo_matrix(K), symmetry="symmetric")
    scipy.io.mmwrite(str(folder / "M.mtx"), sp.coo_matrix(M), symmetry="symmetric")
    for j, (dk, dm) in enumerate(zip(model.stiffness_derivatives(p0), model.mass_derivatives(p0))):
        name = model.names[j]
        for prefix, mat in (("dK", dk), ("dM", dm)):
            if mat.nnz:
                scipy.io.mmwrite(str(folder / f"{prefix}_{name}.mtx"), sp.coo_matrix(mat),
                                 symmetry="symmetric")
    with open(folder / "parameters.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["name", "initial", "prior_cov"])
        for q in model.parameters:
            w.writerow([q.name, repr(float(q.initial)),
                        "" if q.prior_cov is None else repr(float(q.prior_cov))])
    write_test_json(folder / "test.json", test)
