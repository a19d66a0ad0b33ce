"""Convergence of an emcee chain: τ, burn-in, split R̂, ESS, and the stop rule.

The rule of :func:`~bayesupdate.sampling.sample.sample` (its docstring,
"Convergence" and "Burn-in and diagnostics"): τ_j by emcee's estimator
(``tol=0``) in the sampled coordinates z and in p, the larger taken; converged
when the chain is at least ``tau_factor · max_j τ_j`` steps long and, when asked,
every rank-normalized split R̂ ≤ ``max_rhat`` and bulk ESS ≥ ``min_ess``; the
first ``ceil(2 max τ)`` steps (at most half) are burn-in.  R̂ and ESS are
arviz's (0.2x or 1.x, through :mod:`.arviz_compat`), each walker taken as a chain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import emcee
import numpy as np

from . import arviz_compat

__all__ = ["chain_diagnostics"]


def chain_diagnostics(chain: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split R̂ and bulk/tail ESS (arviz) of a chain with walkers taken as chains.

    Parameters
    ----------
    chain : ndarray, shape (n_steps, walkers, n_p)
        Post-burn-in steps.

    Returns
    -------
    rhat, ess_bulk, ess_tail : ndarray, shape (n_p,)
    """
    draws = np.transpose(chain, (1, 0, 2))  # (walker = chain, draw, n_p)
    return (arviz_compat.split_rhat(draws), arviz_compat.ess(draws, "bulk"),
            arviz_compat.ess(draws, "tail"))


def _integrated_time(chain: np.ndarray) -> np.ndarray:
    """emcee's τ per parameter (``tol=0``); NaN for a chain too short (or constant)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(emcee.autocorr.integrated_time(chain, tol=0, quiet=True),
                          dtype=float)


def largest_tau(tau: np.ndarray) -> float:
    """The largest τ, at least 1 step (a τ below 1 from a very short chain is not an estimate)."""
    return max(float(np.max(tau)), 1.0) if np.all(np.isfinite(tau)) else float("nan")


@dataclass
class _Assessment:
    tau: np.ndarray
    burn_in: int
    rhat: np.ndarray
    ess: np.ndarray
    ess_tail: np.ndarray
    met: bool
    failures: list
    needed: int


def assess(chain_z, transform, tau_factor, max_rhat, min_ess) -> _Assessment:
    """τ, burn-in, R̂, ESS of a chain in z and whether it meets the criteria."""
    n = chain_z.shape[0]
    chain_p = transform.to_p(chain_z)
    tau = _integrated_time(chain_z)
    if not transform.is_identity:
        tau = np.fmax(tau, _integrated_time(chain_p)) if np.all(np.isfinite(tau)) else tau
    tau_max = largest_tau(tau)
    burn_in = int(min(math.ceil(2.0 * tau_max), n // 2)) if np.isfinite(tau_max) else n // 2
    rhat, ess, ess_tail = chain_diagnostics(chain_p[burn_in:])
    failures = []
    needs = []
    if not np.isfinite(tau_max):
        failures.append("no estimate of tau yet")
        needs.append(2 * n)
    else:
        needs.append(tau_factor * tau_max)
        if n < tau_factor * tau_max:
            failures.append(f"{n} steps < {tau_factor:g} x max tau = "
                            f"{tau_factor * tau_max:.0f}")
    kept = max(n - burn_in, 1)
    if max_rhat is not None:
        worst = float(np.max(rhat)) if np.all(np.isfinite(rhat)) else float("inf")
        if not worst <= max_rhat:
            failures.append(f"max R-hat {worst:.4f} > {max_rhat:g}")
            # split R-hat - 1 falls as tau / n for a stationary chain
            needs.append(burn_in + kept * min((worst - 1.0) / (max_rhat - 1.0), 10.0)
                         if np.isfinite(worst) else 2 * n)
    if min_ess is not None:
        low = float(np.min(ess)) if np.all(np.isfinite(ess)) else 0.0
        if not low >= min_ess:
            failures.append(f"min ESS {low:.0f} < {min_ess:g}")
            needs.append(burn_in + kept * min(min_ess / low, 10.0) if low > 0 else 2 * n)
    needed = n if not failures else int(math.ceil(max(max(needs), n + 1)))
    return _Assessment(tau, burn_in, rhat, ess, ess_tail, not failures, failures, needed)
