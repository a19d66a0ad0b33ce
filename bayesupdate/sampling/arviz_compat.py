"""arviz 0.2x and 1.x behind one face: the posterior container, its file, R̂ and ESS.

arviz 0.2x (the newest on Python 3.11 is 0.23) builds an ``arviz.InferenceData``;
arviz 1.x (arviz-base and arviz-stats, Python ≥ 3.12) an ``xarray.DataTree``, and
its ``from_dict`` takes one nested dict instead of a keyword per group.  Both hold
each group as an ``xarray.Dataset`` and write one netCDF-4 file (h5netcdf) with a
group each, so the functions here take and return Datasets and plain arrays; no
other module of bayesupdate touches arviz.  R̂ and ESS are the same estimators in
both (rank-normalized split R̂, bulk and tail ESS of Vehtari et al. 2021) and
agree to rounding.  arviz and xarray are imported when used.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["arviz_major", "build_posterior", "group", "group_names", "read_netcdf",
           "split_rhat", "ess", "write_netcdf"]

#: the tail ESS quantiles, arviz's default (0.23 fills them in, 1.x's array path needs them)
TAIL_PROB = (0.05, 0.95)
#: the netCDF engine of both versions' files (arviz 0.2x's default; xarray's for 1.x
#: would be netCDF4 when installed)
ENGINE = "h5netcdf"


@cache
def _arviz():
    """The arviz module, imported without 0.2x's once-a-day notice of its 1.x refactor.

    The notice (a FutureWarning on import) reached users' stderr as "warning: ArviZ is
    undergoing a major refactor ..." on every ``sample``; it says nothing about their run.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"\s*ArviZ is undergoing a major refactor",
                                category=FutureWarning)
        import arviz

    return arviz


@cache
def arviz_major() -> int:
    """The major version of the installed arviz: 0 (InferenceData) or 1 (DataTree)."""
    return int(str(_arviz().__version__).split(".")[0])


@contextmanager
def _explicit_layout():
    """Silence arviz's shape guess "More chains than draws": our layout is explicit."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="More chains", category=UserWarning)
        yield


def build_posterior(
    groups: Mapping[str, Mapping[str, np.ndarray] | None],
    *,
    dims: Mapping[str, Sequence[str]] | None = None,
    attrs: Mapping[str, Mapping[str, Any]] | None = None,
    extra: Mapping[str, Any] | None = None,
):
    """An ``InferenceData`` (arviz 0.2x) or ``DataTree`` (arviz 1.x) of the given groups.

    Parameters
    ----------
    groups : mapping of group name to {variable: ndarray}
        arviz's groups: ``posterior`` and ``sample_stats`` with arrays of shape
        (chain, draw, ...), ``observed_data`` without sample dims.  A group given
        as None is left out.
    dims : mapping of variable name to its dim names (after chain and draw), optional
    attrs : mapping of group name to attributes, optional
        Added to each group's own (arviz's ``created_at`` and version).
    extra : mapping of group name to ``xarray.Dataset``, optional
        Groups of our own (outside arviz's schema), stored as they are.

    Returns
    -------
    arviz.InferenceData or xarray.DataTree
    """
    az = _arviz()

    data = {name: {k: np.asarray(v) for k, v in vars_.items()}
            for name, vars_ in groups.items() if vars_ is not None}
    dims = dict(dims) if dims else None
    with _explicit_layout():
        if arviz_major() >= 1:
            out = az.from_dict(data, dims=dims)
        else:
            out = az.from_dict(**data, dims=dims)
    if extra:
        if arviz_major() >= 1:
            import xarray as xr

            for name, ds in extra.items():
                out[name] = xr.DataTree(ds)
        else:
            out.add_groups(dict(extra))
    for name, values in (attrs or {}).items():
        _node(out, name).attrs.update(values)
    return out


def _node(container, name: str):
    """The group ``name`` as stored (a Dataset of InferenceData, a DataTree node)."""
    return container[name] if arviz_major() >= 1 else getattr(container, name)


def group(container, name: str):
    """The group ``name`` of a container as an ``xarray.Dataset``, its attrs with it."""
    node = _node(container, name)
    return node.to_dataset() if arviz_major() >= 1 else node


def group_names(container) -> list[str]:
    """The names of a container's groups (``posterior``, ``laplace``, ...)."""
    if arviz_major() >= 1:
        return list(container.children)
    return list(container.groups())


def write_netcdf(container, path: str | Path) -> None:
    """Write a container of :func:`build_posterior` to a netCDF-4 file, a group each."""
    container.to_netcdf(str(path), engine=ENGINE)


def read_netcdf(path: str | Path):
    """A container read back from :func:`write_netcdf`'s file, loaded, the file closed.

    Returns
    -------
    arviz.InferenceData or xarray.DataTree
        The type of the installed arviz, whichever version wrote the file.
    """
    az = _arviz()

    if arviz_major() >= 1:
        import xarray as xr

        tree = xr.open_datatree(str(path), engine=ENGINE)  # load_datatree is newer
        try:
            return tree.load()
        finally:
            tree.close()
    with az.rc_context({"data.load": "eager"}):
        return az.from_netcdf(str(path), engine=ENGINE)


def split_rhat(draws: np.ndarray) -> np.ndarray:
    """Rank-normalized split R̂ of draws (chain, draw, ...): NaN when too short or constant.

    Parameters
    ----------
    draws : ndarray, shape (n_chain, n_draw, ...)

    Returns
    -------
    ndarray, shape draws.shape[2:]
    """
    return _diagnostic(draws, "rhat")


def ess(draws: np.ndarray, method: str = "bulk") -> np.ndarray:
    """Bulk or tail effective sample size of draws (chain, draw, ...).

    Parameters
    ----------
    draws : ndarray, shape (n_chain, n_draw, ...)
    method : {"bulk", "tail"}
        The tail ESS is the smaller of the 5 % and 95 % quantile ESS.

    Returns
    -------
    ndarray, shape draws.shape[2:]
    """
    if method not in ("bulk", "tail"):
        raise ValueError(f"ess method {method!r}: 'bulk' or 'tail'")
    return _diagnostic(draws, method)


def _diagnostic(draws: np.ndarray, which: str) -> np.ndarray:
    """R̂ ("rhat") or ESS ("bulk", "tail") per trailing index, in the installed arviz."""
    az = _arviz()

    draws = np.asarray(draws, dtype=float)
    if draws.ndim < 2:
        raise ValueError("draws must be (chain, draw, ...)")
    with _explicit_layout(), np.errstate(invalid="ignore", divide="ignore"):
        if arviz_major() >= 1:
            axes = {"chain_axis": 0, "draw_axis": 1}
            if which == "rhat":
                out = az.rhat(draws, **axes)
            elif which == "tail":
                out = az.ess(draws, method="tail", prob=TAIL_PROB, **axes)
            else:
                out = az.ess(draws, method="bulk", **axes)
        else:
            ds = az.convert_to_dataset({"x": draws})
            if which == "rhat":
                out = az.rhat(ds)["x"].values
            else:
                out = az.ess(ds, method=which, prob=TAIL_PROB if which == "tail" else None)
                out = out["x"].values
    return np.asarray(out, dtype=float)
