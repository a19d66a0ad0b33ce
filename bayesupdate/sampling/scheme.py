"""The scheme of a run: sampled coordinates, moves, proposal and starting walkers.

A new run makes its scheme (:func:`new_scheme`) and records it in the chain's
HDF5 file before the first step (the JSON attribute ``bayesupdate_scheme`` of
the chain's group); a resumed run reads it back (:func:`open_backend`), so that
it continues with the same moves and coordinates.  The rules are in
:mod:`bayesupdate.sampling.sample`.
"""

from __future__ import annotations

import json

import emcee
import numpy as np

from .likelihood import LogTransform
from .moves import (
    LAPLACE_WEIGHTS,
    MIXTURE_WEIGHT,
    MixtureMove,
    cholesky_factor,
    laplace_at_mode,
    laplace_moves,
)

__all__ = ["moves_of", "new_scheme", "open_backend", "resolve_transform", "start_state",
           "write_scheme"]

#: Rounds of redrawing the starting walkers that fall outside the support.
_REDRAW_ROUNDS = 100
#: Attribute of the HDF5 chain group holding the scheme (JSON).
_SCHEME_ATTR = "bayesupdate_scheme"


def resolve_transform(logpost, transform, n_p: int) -> LogTransform:
    """The sampled coordinates of ``transform`` (``"auto"``, ``"none"``, a LogTransform or mask).

    Parameters
    ----------
    logpost : callable
        The density; ``"auto"`` logs the parameters its ``positive`` mask declares.
    transform : str, LogTransform or array of bool, shape (n_p,)
    n_p : int
        Parameters.

    Returns
    -------
    LogTransform
    """
    if isinstance(transform, LogTransform):
        out = transform
    elif transform is None or (isinstance(transform, str) and transform == "auto"):
        positive = getattr(logpost, "positive", None)
        out = LogTransform(np.zeros(n_p, dtype=bool) if positive is None
                           else np.broadcast_to(np.asarray(positive, dtype=bool), (n_p,)))
    elif isinstance(transform, str) and transform == "none":
        out = LogTransform(np.zeros(n_p, dtype=bool))
    elif isinstance(transform, str):
        raise ValueError(f"unknown transform {transform!r}; use 'auto', 'none' or a "
                         "boolean mask of the log-transformed parameters")
    else:
        out = LogTransform(transform)
    if out.n_params != n_p:
        raise ValueError(f"the transform has {out.n_params} parameters, the start {n_p}")
    return out


# ------------------------------------------------------------ the chain file
def _read_scheme(backend) -> dict | None:
    with backend.open() as f:
        raw = f[backend.name].attrs.get(_SCHEME_ATTR)
    if raw is None:
        return None
    return json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))


def write_scheme(backend, scheme: dict) -> None:
    """Record ``scheme`` (JSON) in the chain group of the HDF5 ``backend``."""
    with backend.open("a") as f:
        f[backend.name].attrs[_SCHEME_ATTR] = json.dumps(scheme)


def open_backend(path: str | None, resume: bool, shape: tuple[int, int], moves_name: str,
                 tf: LogTransform):
    """The chain file at ``path``, its steps and, when it holds some, its recorded scheme.

    Parameters
    ----------
    path : str or None
        The HDF5 file (``None``: no file).
    resume : bool
        Whether a file that holds steps may be continued.
    shape : (int, int)
        (walkers, n_p) of the run.
    moves_name : str
        ``"laplace"``, ``"stretch"`` or ``"custom"``.
    tf : LogTransform
        The run's sampled coordinates.

    Returns
    -------
    backend : emcee.backends.HDFBackend or None
    done : int
        Steps already in the file.
    scheme : dict or None
        The recorded scheme (a file from before schemes were recorded: the stretch
        move in p); ``None`` when ``done`` is 0.

    Raises
    ------
    FileExistsError
        The file holds steps and ``resume`` is false.
    ValueError
        The file's shape, moves or coordinates are not the run's.
    """
    if path is None:
        return None, 0, None
    backend = emcee.backends.HDFBackend(path)
    if not (backend.initialized and backend.iteration > 0):
        return backend, 0, None
    if not resume:
        raise FileExistsError(f"{path} already holds {backend.iteration} steps; pass "
                              "resume=True to continue them or remove the file")
    if backend.shape != shape:
        raise ValueError(f"{path} holds {backend.shape} (walkers, n_p), the run asks for "
                         f"{shape}")
    scheme = _read_scheme(backend) or {
        "moves": "stretch", "positive": [False] * shape[1], "weights": [1.0],
        "start": "recorded before schemes were (stretch move in p)"}
    if scheme["moves"] != moves_name:
        raise ValueError(f"{path} was sampled with moves={scheme['moves']!r}, the run asks "
                         f"for {moves_name!r}")
    if list(map(bool, scheme["positive"])) != tf.positive.tolist():
        raise ValueError(f"{path} was sampled in other coordinates (log-transformed: "
                         f"{scheme['positive']}) than the run asks for "
                         f"({tf.positive.tolist()})")
    return backend, backend.iteration, scheme


# ------------------------------------------------------------ a new scheme
def new_scheme(density, tf: LogTransform, mean: np.ndarray, cov: np.ndarray, moves_name: str,
               refine_start: bool, basins: list | None) -> dict:
    """The scheme of a new run: moves, coordinates, proposal in z and how the start was found.

    Parameters
    ----------
    density : callable
        The density sampled, of z.
    tf : LogTransform
    mean : ndarray, shape (n_p,)
    cov : ndarray, shape (n_p, n_p)
        The start (Laplace) approximation in p, carried to z (delta method).
    moves_name : str
    refine_start : bool
        Replace it by the mode and Hessian of ``density`` (:func:`laplace_at_mode`).
    basins : list of (mean, cov, weight) or None
        Two or more: the walkers start from their mixture, carried to z.

    Returns
    -------
    dict
        ``moves``, ``positive``, ``basins``, ``weights``, ``proposal_mean``,
        ``proposal_cov`` (z) and ``start`` (text).
    """
    mean_z, cov_z = tf.gaussian_to_z(mean, cov)
    start_note = "the given (Laplace) mean and covariance"
    if refine_start:
        mean_z, cov_z, info = laplace_at_mode(density, mean_z, cov_z)
        start_note = (f"mode and Hessian of the sampled density ({info['evaluations']} "
                      f"evaluations, mode {info['shift']:.2f} start sd away; "
                      f"{info['hessian']})")
    cholesky_factor(cov_z, "start_cov")
    mixture = None
    if basins is not None and len(basins) > 1:
        mixture = []
        for b_mean, b_cov, b_w in basins:
            m_z, c_z = tf.gaussian_to_z(np.asarray(b_mean, dtype=float),
                                        np.asarray(b_cov, dtype=float))
            mixture.append([m_z.tolist(), c_z.tolist(), float(b_w)])
        start_note += f"; {len(mixture)} basins: walkers from their mixture"
    return {"moves": moves_name, "positive": tf.positive.tolist(),
            "basins": mixture,
            "weights": list(LAPLACE_WEIGHTS) if moves_name == "laplace" else
            [1.0] if moves_name == "stretch" else None,
            "proposal_mean": mean_z.tolist(), "proposal_cov": cov_z.tolist(),
            "start": start_note}


def moves_of(scheme: dict, custom):
    """emcee's ``moves`` for ``scheme`` (``custom``, the caller's list, for ``"custom"``)."""
    if scheme["moves"] == "laplace":
        moves = laplace_moves(np.array(scheme["proposal_cov"]), scheme["weights"])
    elif scheme["moves"] == "stretch":
        moves = [(emcee.moves.StretchMove(), 1.0)]
    else:
        return custom
    if scheme.get("basins"):
        means, covs, weights = zip(*scheme["basins"])
        rest = 1.0 - MIXTURE_WEIGHT
        total = sum(w for _, w in moves)
        moves = [(m, rest * w / total) for m, w in moves]
        moves.append((MixtureMove([np.array(m) for m in means], [np.array(c) for c in covs],
                                  weights), MIXTURE_WEIGHT))
    return moves if len(moves) > 1 or scheme["moves"] == "laplace" else moves[0][0]


# ------------------------------------------------------------ starting walkers
def _initial_walkers(logpost, mean, cov, walkers, rng, evaluate):
    n_p = mean.size
    L = cholesky_factor(cov, "start_cov")
    coords = mean + rng.standard_normal((walkers, n_p)) @ L.T
    lp = evaluate(coords)
    for _ in range(_REDRAW_ROUNDS):
        bad = ~np.isfinite(lp)
        if not np.any(bad):
            return coords, lp
        coords[bad] = mean + rng.standard_normal((int(bad.sum()), n_p)) @ L.T
        lp[bad] = evaluate(coords[bad])
    msg = getattr(logpost, "last_error", "")
    raise ValueError(f"{int(np.sum(~np.isfinite(lp)))} of {walkers} starting walkers are "
                     f"outside the support after {_REDRAW_ROUNDS} redraws"
                     + (f" (last failure: {msg})" if msg else ""))


def _mixture_walkers(logpost, basins, walkers, rng, evaluate):
    """Starting walkers from the basins' mixture: each basin's share by weight, at least one."""
    w = np.array([b[2] for b in basins], dtype=float)
    counts = np.maximum(1, np.floor(w / w.sum() * walkers)).astype(int)
    while counts.sum() > walkers:
        counts[np.argmax(counts)] -= 1
    counts[np.argmax(w)] += walkers - counts.sum()
    parts = [_initial_walkers(logpost, np.array(m), np.array(c), walkers, rng, evaluate)
             for (m, c, _), k in zip(basins, counts) if k > 0]
    kept = [k for k in counts if k > 0]
    coords = np.vstack([c[:k] for (c, _), k in zip(parts, kept)])
    lp = np.concatenate([v[:k] for (_, v), k in zip(parts, kept)])
    return coords, lp


def start_state(density, scheme: dict, walkers: int, seed: int | None, evaluate) -> emcee.State:
    """The first state of a new run: walkers drawn from the scheme's start, emcee's seed.

    Parameters
    ----------
    density : callable
        The density sampled (its ``last_error`` is quoted when no draw is in the support).
    scheme : dict
        From :func:`new_scheme`: ``proposal_mean``, ``proposal_cov`` (z), ``basins``.
    walkers : int
    seed : int or None
        Seed of the draws; emcee's generator is seeded from the same stream.
    evaluate : callable
        (n, n_p) → (n,) log densities (:class:`~bayesupdate.sampling.pool.Evaluator`).

    Returns
    -------
    emcee.State
        Coordinates (walkers, n_p) in z, their log densities and emcee's random state.
    """
    rng = np.random.default_rng(seed)
    if scheme.get("basins"):
        coords, lp = _mixture_walkers(density, scheme["basins"], walkers, rng, evaluate)
    else:
        coords, lp = _initial_walkers(density, np.array(scheme["proposal_mean"]),
                                      np.array(scheme["proposal_cov"]), walkers, rng, evaluate)
    emcee_seed = int(rng.integers(0, 2**32 - 1))
    rstate = np.random.RandomState(emcee_seed).get_state()  # noqa: NPY002 (emcee's API)
    return emcee.State(coords, log_prob=lp, random_state=rstate)

