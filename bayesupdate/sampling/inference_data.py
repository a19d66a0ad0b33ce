"""A :class:`~bayesupdate.sampling.sample.SampleResult` as arviz's posterior container.

The posterior draws after the burn-in, their log density, the test data and the
Laplace approximation N(p̂, Q̂_p) (Eq. 36) beside them, in one object (an
``arviz.InferenceData`` under arviz 0.2x, an ``xarray.DataTree`` under 1.x) that
:func:`~bayesupdate.sampling.arviz_compat.write_netcdf` /
:func:`~bayesupdate.sampling.arviz_compat.read_netcdf` keep.  arviz and xarray are
imported when used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import arviz_compat
from .moves import LAPLACE_WEIGHTS

if TYPE_CHECKING:
    from .sample import SampleResult

__all__ = ["to_inference_data"]


def to_inference_data(result: SampleResult, logpost, laplace_mean, laplace_cov, test):
    """The samples as arviz's container, with the Laplace approximation beside them.

    Groups
    ------
    posterior
        One variable per parameter, dims (chain = walker, draw), the steps after
        the burn-in; attrs hold the run (steps, burn-in, τ, convergence, the
        log-posterior description of ``logpost.describe()``).
    sample_stats
        ``lp``: log π of every posterior draw.
    observed_data
        ``frequencies_hz`` (test_mode), ``shapes`` (measured_dof, test_mode),
        ``dofs`` (measured_dof) of ``test``; its noise model in attrs.
    laplace
        ``mean`` (parameter), ``cov`` (parameter, parameter_b) and ``std``
        (parameter): the Laplace approximation N(p̂, Q̂_p) (Eq. 36).  A group of
        its own, which the netCDF file keeps.

    Parameters
    ----------
    result : SampleResult
    logpost : LogPosterior or None
        Described in the posterior attrs when it has ``describe()``.
    laplace_mean : ndarray, shape (n_p,)
    laplace_cov : ndarray, shape (n_p, n_p)
    test : TestModes or None

    Returns
    -------
    arviz.InferenceData or xarray.DataTree
        Whichever the installed arviz builds (0.2x or 1.x); read its groups with
        :func:`~bayesupdate.sampling.arviz_compat.group`.
    """
    import xarray as xr

    names = list(result.names)
    post = result.samples(flat=False)  # (draw, walker, n_p)
    posterior = {n: post[:, :, j].T for j, n in enumerate(names)}
    lp = result.log_prob[result.burn_in:].T
    observed = None
    dims = None
    if test is not None:
        observed = {"frequencies_hz": np.asarray(test.frequencies_hz, dtype=float),
                    "shapes": np.asarray(test.shapes, dtype=float),
                    "dofs": np.asarray(test.dofs, dtype=np.int64)}
        dims = {"frequencies_hz": ["test_mode"], "shapes": ["measured_dof", "test_mode"],
                "dofs": ["measured_dof"]}
    attrs = {
        "n_steps": int(result.n_steps), "burn_in": int(result.burn_in),
        "tau": np.asarray(result.tau, dtype=float), "tau_factor": float(result.tau_factor),
        "converged": int(result.converged), "reason": result.reason,
        "acceptance_fraction": np.asarray(result.acceptance_fraction, dtype=float),
        "sampler": _sampler_text(result.scheme),
        "cpu_time_s": float(result.cpu_time),
    }
    if logpost is not None and hasattr(logpost, "describe"):
        attrs.update({f"logpost_{k}": v for k, v in logpost.describe().items()})
    mean = np.asarray(laplace_mean, dtype=float)
    cov = np.asarray(laplace_cov, dtype=float)
    if mean.shape != (len(names),) or cov.shape != (len(names),) * 2:
        raise ValueError("laplace_mean must be (n_p,) and laplace_cov (n_p, n_p)")
    laplace = xr.Dataset(
        {"mean": ("parameter", mean), "cov": (("parameter", "parameter_b"), cov),
         "std": ("parameter", np.sqrt(np.diag(cov)))},
        coords={"parameter": names, "parameter_b": names},
        attrs={"description": "Laplace approximation N(p_hat, Q_p_hat), Eq. 36"},
    )
    group_attrs = {"posterior": attrs}
    if test is not None:
        noise = {}
        if test.sigma_omega is not None:
            noise["sigma_omega"] = float(test.sigma_omega)
        if test.expected_mac is not None:
            noise["expected_mac"] = float(test.expected_mac)
        group_attrs["observed_data"] = noise
    return arviz_compat.build_posterior(
        {"posterior": posterior, "sample_stats": {"lp": lp}, "observed_data": observed},
        dims=dims, attrs=group_attrs, extra={"laplace": laplace})


def _sampler_text(scheme: dict) -> str:
    """One line naming the moves and the sampled coordinates of a run."""
    moves = scheme.get("moves", "stretch")
    if moves == "laplace":
        w = scheme.get("weights") or LAPLACE_WEIGHTS
        text = (f"emcee.EnsembleSampler: GaussianMove (2.38^2/d x Laplace covariance) {w[0]:g}, "
                f"DEMove {w[1]:g}, DESnookerMove {w[2]:g}")
    elif moves == "stretch":
        text = "emcee.EnsembleSampler (stretch move)"
    else:
        text = "emcee.EnsembleSampler (custom moves)"
    return f"{text}; sampled in {scheme.get('transform', 'p')}; chains are walkers"
