"""The ``sample`` command's checkpoint in OUT: the chain file, the manifest, the resume checks.

``OUT/chain.h5`` is the emcee HDF5 backend, written step by step; ``OUT/run.json``
(written once, atomically, before the first step) records the run's settings and
the point where Q_i is held.  A ``--resume`` must repeat them
(:func:`check_resume`).  The rules: :mod:`bayesupdate.cli.sample`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["CHAIN", "MANIFEST", "chain_steps", "check_resume", "density_digest",
           "holds_steps", "read_manifest", "recorded_q_at", "write_json_atomic"]

#: The emcee backend inside OUT (written incrementally).
CHAIN = "chain.h5"
#: The run's settings inside OUT (written before the first step).
MANIFEST = "run.json"
#: The group of the chain in the emcee HDF5 backend (emcee's default name).
_CHAIN_GROUP = "mcmc"
#: Settings that a resumed run must repeat.
_RESUME_KEYS = ("likelihood", "q", "logdet_q", "walkers", "seed", "parameter_names", "weighting",
                "moves")
#: Largest estimate change, in Laplace standard deviations, accepted on resume.
_RESUME_ESTIMATE_TOL = 1e-3


def chain_steps(path: Path) -> int:
    """Steps stored in an emcee HDF5 backend (0 for one initialized without a step).

    Raises
    ------
    InputError
        ``path`` is no readable chain: not HDF5 (garbage bytes, an empty file), cut
        short, another HDF5 file, or a chain whose last step cannot be read back.
    """
    import emcee
    import h5py

    from ..errors import one_line

    try:
        with h5py.File(path, "r") as f:
            if _CHAIN_GROUP not in f:
                raise KeyError(f"no emcee chain {_CHAIN_GROUP!r} in it")
        backend = emcee.backends.HDFBackend(os.fspath(path), read_only=True)
        n = int(backend.iteration)
        if n:
            backend.get_last_sample()  # the rows and random state a resume starts from
        return n
    except (OSError, KeyError, ValueError, TypeError, IndexError) as err:
        raise InputError(f"{path} is not a readable chain file ({one_line(err)}); start again "
                         "with --force, or choose another --out") from None


def holds_steps(path: Path) -> bool:
    """Whether ``path`` is a readable chain with at least one step (worth resuming)."""
    try:
        return path.exists() and chain_steps(path) > 0
    except InputError:
        return False


def read_manifest(out: Path) -> dict:
    """The settings recorded in ``OUT/run.json`` (an InputError when missing or unreadable)."""
    path = out / MANIFEST
    if not path.is_file():
        raise InputError(f"{path}: missing; {out} holds no run of 'bayesupdate sample' "
                         "to resume")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: unreadable ({err})") from None


def density_digest(model, test) -> str:
    """SHA-256 of what defines the posterior sampled: K, M, the prior and the test data.

    Recorded in the manifest, so that ``--resume`` refuses a case whose model or test
    data have changed (it would append another posterior's steps to the chain).
    """
    import hashlib

    h = hashlib.sha256()
    for mat in (model.stiffness(), model.mass()):
        mat = mat.tocsr()
        for arr in (mat.indptr, mat.indices, mat.data):
            h.update(np.ascontiguousarray(arr).tobytes())
    prior = model.prior
    h.update(repr((prior.names, prior.kinds, prior.initial.tolist(),
                   np.nan_to_num(prior.prior_cov, nan=-1.0).tolist())).encode())
    for arr in (test.frequencies_hz, test.shapes, test.dofs):
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    h.update(repr((test.sigma_omega, test.expected_mac)).encode())
    return h.hexdigest()


def check_resume(manifest: dict, settings: dict, out: Path) -> None:
    """Refuse (InputError) a ``--resume`` whose density or settings are not the recorded run's."""
    recorded = manifest.get("density_digest")
    if recorded is not None and recorded != settings["density_digest"]:
        raise InputError(f"--resume: the case's model, prior or test data differ from those "
                         f"of the interrupted run ({out / MANIFEST}): the chain would join "
                         "two posteriors; use --force to start again, or another --out")
    for key in _RESUME_KEYS:
        if manifest.get(key, "stretch" if key == "moves" else None) != settings[key]:
            option = {"likelihood": "--likelihood", "q": "--q", "logdet_q": "--logdet-q",
                      "walkers": "--walkers", "seed": "--seed", "moves": "--moves",
                      "weighting": "--weighting"}.get(key, f"the case's {key}")
            raise InputError(f"--resume: {option} = {settings[key]!r} differs from the "
                             f"interrupted run's {manifest.get(key)!r} ({out / MANIFEST})")


def recorded_q_at(manifest: dict, mean: np.ndarray, cov: np.ndarray, out: Path) -> np.ndarray:
    """The recorded point where Q_i is held, if the update still gives it (else an InputError).

    Parameters
    ----------
    manifest : dict
        The interrupted run's ``run.json``.
    mean : ndarray, shape (n_p,)
        The update's estimate now.
    cov : ndarray, shape (n_p, n_p)
        Its Laplace covariance: the estimate may move by at most 1e-3 of its sd.
    out : Path
        OUT, for the message.
    """
    q_at = np.asarray(manifest.get("q_at"), dtype=float)
    sd = np.sqrt(np.diag(cov))
    if q_at.shape != mean.shape or np.any(np.abs(mean - q_at) > _RESUME_ESTIMATE_TOL * sd):
        raise InputError(f"--resume: the case's update no longer gives the estimate "
                         f"recorded in {out / MANIFEST}; the chain samples another "
                         "density (has the case changed?)")
    return q_at


def write_json_atomic(path: Path, doc: dict) -> None:
    """Write ``doc`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    os.replace(tmp, path)
