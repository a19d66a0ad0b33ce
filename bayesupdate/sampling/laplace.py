"""The Laplace approximation N(p̂, Q̂_p) of an update result: where sampling starts."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["laplace_approximation"]


def laplace_approximation(result) -> tuple[np.ndarray, np.ndarray, str, str]:
    """The Laplace approximation N(p̂, Q̂_p) of an update result.

    Parameters
    ----------
    result : UpdateResult

    Returns
    -------
    mean : ndarray, shape (n_p,)
        The estimate p̂.
    cov : ndarray, shape (n_p, n_p)
        Eq. 36 (``result.covariance``), or the Gauss–Newton covariance where
        Eq. 36 is NaN (its curvature not positive definite at p̂).
    form : {"eq36", "gauss-newton"}
    note : str
        Empty, or why the Gauss–Newton form was used.

    Raises
    ------
    InputError
        If neither covariance is finite.
    """
    mean = np.asarray(result.estimate, dtype=float)
    cov = np.asarray(result.covariance, dtype=float)
    if np.all(np.isfinite(cov)):
        return mean, cov, "eq36", ""
    gn = np.asarray(result.covariance_gn, dtype=float)
    if not np.all(np.isfinite(gn)):
        raise InputError("the update gives no finite posterior covariance (Eq. 36 or "
                         "Gauss-Newton) to start the walkers from: a parameter is not "
                         "identified by the data and has no prior")
    why = f" ({result.covariance_note})" if getattr(result, "covariance_note", "") else ""
    return mean, gn, "gauss-newton", ("the Eq. 36 covariance is not positive definite at the "
                                      f"estimate{why}; the Laplace approximation uses the "
                                      "Gauss-Newton covariance instead")
