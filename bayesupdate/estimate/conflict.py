"""Prior-data conflict: do the data alone say what the prior says? (docs/DESIGN.md §4e).

At the MAP t̂ (in t: ln p where the prior is lognormal, :mod:`bayesupdate.fem.prior`)
the Laplace precision splits into a data part and a prior part,
H = H_d + Q_t⁻¹ with H_d = J_tᵀJ_t.  To first order the data alone estimate

    t̂_d = t̂ + H_d⁻¹ Q_t⁻¹ (t̂ − t₀),

with covariance H_d⁻¹, and under the prior the data-only estimate is distributed
as N(t₀, Q_t + H_d⁻¹) (the prior predictive of the linearized model; Box 1980,
Evans & Moshonov 2006).  Per parameter

    z_j = (t̂_d,j − t₀,j) / √(Q_t,jj + (H_d⁻¹)_jj),

and overall D² = (t̂_d − t₀)ᵀ (Q_t + H_d⁻¹)⁻¹ (t̂_d − t₀), χ² on the number of
parameters with a prior.  |z_j| > :data:`CONFLICT_Z` is a conflict: the prior and
the data disagree about p_j, and the estimate is a compromise neither supports.
A parameter the data barely inform (posterior variance at least
:data:`UNINFORMED` of its prior variance) cannot conflict; it is listed apart.
A singular H_d is regularized by 10⁻¹⁰ of the prior precision, so that an
uninformed direction gets a huge data variance (and a z near 0), not a failure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["CONFLICT_Z", "UNINFORMED", "PriorConflict", "prior_conflict"]

#: |z| above this is a prior-data conflict.
CONFLICT_Z = 3.0
#: Posterior variance at least this fraction of the prior's: the data do not inform it.
UNINFORMED = 0.9


@dataclass(frozen=True)
class PriorConflict:
    """The prior-data conflict check at an estimate.

    Attributes
    ----------
    names : list of str
    spaces : list of str
        ``p`` or ``ln p``: where each z is taken.
    z : ndarray, shape (n_p,)
        z_j (NaN where a parameter has no prior).
    data_estimate, data_std : ndarray, shape (n_p,)
        t̂_d and √(H_d⁻¹)_jj, in t.
    prior_center, prior_std : ndarray, shape (n_p,)
        t₀ and the prior σ in t.
    d2 : float
        The overall Mahalanobis D².
    dof : int
        Parameters with a prior.
    p_value : float
        P(χ²_dof ≥ D²).
    uninformed : list of str
        Parameters whose posterior variance is at least :data:`UNINFORMED` of the prior's.
    """

    names: list[str]
    spaces: list[str]
    z: np.ndarray
    data_estimate: np.ndarray
    data_std: np.ndarray
    prior_center: np.ndarray
    prior_std: np.ndarray
    d2: float
    dof: int
    p_value: float
    uninformed: list[str]

    @property
    def conflicts(self) -> list[int]:
        """Indices of the parameters with |z| > :data:`CONFLICT_Z`, largest |z| first."""
        bad = [j for j in range(len(self.names))
               if np.isfinite(self.z[j]) and abs(self.z[j]) > CONFLICT_Z]
        return sorted(bad, key=lambda j: -abs(self.z[j]))

    def rows(self) -> list[dict]:
        """One JSON-ready row per conflicting parameter (result.json ``prior_conflict``)."""
        return [{"parameter": self.names[j], "z": float(self.z[j]), "space": self.spaces[j],
                 "data_estimate": _back(self.data_estimate[j], self.spaces[j]),
                 "data_std": float(self.data_std[j]),
                 "prior_center": _back(self.prior_center[j], self.spaces[j]),
                 "prior_std": float(self.prior_std[j])} for j in self.conflicts]

    def as_dict(self) -> dict:
        """The whole check, JSON-ready (result.json ``prior_check``)."""
        return {"z": {n: (float(v) if np.isfinite(v) else None)
                      for n, v in zip(self.names, self.z)},
                "spaces": dict(zip(self.names, self.spaces)),
                "d2": float(self.d2), "dof": int(self.dof), "p_value": float(self.p_value),
                "threshold_z": CONFLICT_Z, "uninformed": list(self.uninformed)}

    def warning(self) -> str:
        """One line naming every conflict ('' when there is none)."""
        if not self.conflicts:
            return ""
        parts = []
        for j in self.conflicts:
            est = _back(self.data_estimate[j], self.spaces[j])
            c0 = _back(self.prior_center[j], self.spaces[j])
            parts.append(f"{self.names[j]} (z = {self.z[j]:+.1f}: the data alone say "
                         f"{est:.4g}, the prior {c0:.4g})")
        return ("prior-data conflict: " + "; ".join(parts)
                + " -- widen or change those priors (e.g. prior = \"lognormal\"), or the "
                  "model is wrong there")


def _back(v: float, space: str) -> float:
    """A value in t back in p (exp where t = ln p)."""
    return float(np.exp(v)) if space == "ln p" else float(v)


def prior_conflict(names, spaces, t_hat: np.ndarray, t0: np.ndarray,
                   prior_precision: np.ndarray, data_information: np.ndarray
                   ) -> PriorConflict:
    """The prior-data conflict check (module docstring).

    Parameters
    ----------
    names, spaces : sequence of str
        Parameter names and the space of each (``p`` or ``ln p``).
    t_hat, t0 : ndarray, shape (n_p,)
        The MAP and the prior center, in t.
    prior_precision : ndarray, shape (n_p,)
        Q_t⁻¹ (0: no prior, flat).
    data_information : ndarray, shape (n_p, n_p)
        H_d = J_tᵀJ_t at the MAP.

    Returns
    -------
    PriorConflict
    """
    P = np.asarray(prior_precision, dtype=float)
    Hd = np.asarray(data_information, dtype=float)
    has = P > 0
    ridge = 1e-10 * np.where(has, P, np.max(P, initial=1.0))
    Hd_reg = Hd + np.diag(ridge)
    try:
        Hd_inv = np.linalg.inv(Hd_reg)
        post = np.linalg.inv(Hd + np.diag(P))
    except np.linalg.LinAlgError:
        n = P.size
        Hd_inv, post = np.full((n, n), np.nan), np.full((n, n), np.nan)
    Hd_inv = 0.5 * (Hd_inv + Hd_inv.T)
    t_d = t_hat + Hd_inv @ (P * (t_hat - t0))
    with np.errstate(divide="ignore"):
        prior_var = np.where(has, 1.0 / np.where(has, P, 1.0), np.inf)
    denom = np.sqrt(np.where(has, prior_var, np.nan) + np.diag(Hd_inv))
    z = np.where(has, (t_d - t0) / denom, np.nan)
    informed = np.diag(post) < UNINFORMED * prior_var
    z = np.where(informed, z, np.nan)
    idx = np.flatnonzero(has)
    d2 = np.nan
    if idx.size:
        S = np.diag(prior_var[idx]) + Hd_inv[np.ix_(idx, idx)]
        r = (t_d - t0)[idx]
        try:
            d2 = float(r @ np.linalg.solve(S, r))
        except np.linalg.LinAlgError:
            d2 = np.nan
    p_val = float(stats.chi2.sf(d2, idx.size)) if idx.size and np.isfinite(d2) else np.nan
    uninformed = [n for n, h, inf in zip(names, has, informed) if h and not inf]
    return PriorConflict(list(names), list(spaces), z, t_d, np.sqrt(np.diag(Hd_inv)),
                         np.asarray(t0, dtype=float), np.sqrt(prior_var), d2, int(idx.size),
                         p_val, uninformed)
