"""Damped Gauss–Newton (Levenberg–Marquardt) on a whitened least-squares objective.

The modal-data estimators (:mod:`bayesupdate.estimate.eigensens`,
:mod:`bayesupdate.estimate.constrained`) minimize

    J(p) = ‖r(p)‖² + (p − p₀)ᵀ Q_p⁻¹ (p − p₀),

twice a negative log posterior up to a constant, with r the whitened data
residual and Q_p the diagonal prior covariance.  This module holds the one
loop they share: a Levenberg–Marquardt step on the Gauss–Newton curvature
JᵀJ + Q_p⁻¹ with diagonal (Marquardt) scaling, accepted when J does not
increase, positive parameters kept positive by shortening the step,
convergence on the relative parameter step.

Optionally (``acceleration``, used by the constrained estimator) a trial step
that raises J is tried again, before more damping, with the geodesic
acceleration of Transtrum and Sethna ("Improvements
to the Levenberg–Marquardt algorithm for nonlinear least-squares
minimization", arXiv:1201.5885, 2012): with v the damped Gauss–Newton step,
the second directional derivative r_vv of the residual along v is taken by
one more residual at p + h v, and the step is v + a/2 with
a = −(JᵀJ + Q_p⁻¹ + μD)⁻¹ Jᵀ r_vv, refused (and μ raised) where 2‖a‖/‖v‖ >
0.75; steps shorter than 0.01 posterior σ go without it (r_vv would be
rounding).  It follows a curved valley to second order.  Few sensors leave such
valleys: on a 768-DOF space truss with 12 sensors the data fix a curved
combination of the batten and diagonal moduli, the undamped Gauss–Newton step
raised J, and the plain loop crept along the valley (21 of 100 replicates
short of converging after 60 iterations, 73 iterations for one of them);
with the acceleration all of the first 25 converged, that one in 7, at the
same estimates.  (Accelerating every step instead sent some replicates of
the 3072-DOF truss astray: the plain step stays first.)

A *fit* is any object with attributes ``p`` (ndarray, shape (n_p,)),
``residual`` (ndarray, shape (n_r,)), ``misfit`` (‖r‖²) and ``jac`` (∂r/∂p,
shape (n_r, n_p), filled by the problem's ``jacobian``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["OptimizerResult", "levenberg_marquardt", "keep_positive", "tiny_gradient",
           "inverse_or_nan", "is_pd"]


#: Geodesic acceleration: the finite-difference step along v and the largest 2‖a‖/‖v‖.
ACCEL_H = 0.1
ACCEL_RATIO = 0.75
#: Steps shorter than this many posterior σ go without acceleration: near the estimate
#: r_vv is rounding, and Gauss–Newton converges there without it.
ACCEL_MIN_SIGMA = 1e-2


@dataclass
class OptimizerResult:
    """The end of :func:`levenberg_marquardt`.

    Attributes
    ----------
    fit : object
        The fit at the estimate (its ``jac`` filled).
    p : ndarray, shape (n_p,)
    objective : float
        J at ``p``.
    converged : bool
    reason : str
    iterations : int
    history : list of IterationRecord
    """

    fit: Any
    p: np.ndarray
    objective: float
    converged: bool
    reason: str
    iterations: int
    history: list


def levenberg_marquardt(
    fit: Any,
    trial_fit: Callable[[np.ndarray, Any], Any | None],
    jacobian: Callable[[Any], None],
    *,
    precision: np.ndarray,
    p0: np.ndarray,
    positive: np.ndarray,
    max_iter: int,
    tol: float,
    callback: Callable | None = None,
    on_accept: Callable[[int, Any, Any], str] | None = None,
    sigma_tol: float = 0.0,
    acceleration: bool = False,
) -> OptimizerResult:
    """Minimize J(p) = ‖r(p)‖² + (p − p₀)ᵀ diag(precision) (p − p₀) by damped Gauss–Newton.

    Parameters
    ----------
    fit : object
        The fit at the starting point, with its Jacobian.
    trial_fit : callable ``(p, base_fit) -> fit or None``
        The fit at a trial point (``None`` where the model cannot be
        evaluated there); ``base_fit`` is the current accepted fit (a warm
        start for problems with latent state).
    jacobian : callable ``(fit) -> None``
        Fills ``fit.jac`` of an accepted fit (a no-op where ``trial_fit``
        already did).
    precision : ndarray, shape (n_p,)
        Diagonal prior precision Q_p⁻¹ (0 for no prior).
    p0 : ndarray, shape (n_p,)
        Prior mean.
    positive : ndarray of bool, shape (n_p,)
        Parameters kept positive.
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    callback : callable, optional
        Called with every :class:`~bayesupdate.estimate.update.IterationRecord`.
    on_accept : callable ``(iteration, old_fit, new_fit) -> str``, optional
        A note for the iteration record (e.g. a change of mode pairing).
    acceleration : bool
        Retry a trial step that raised J with its geodesic acceleration before
        damping more (module docstring; one more ``trial_fit`` per retry).
    sigma_tol : float
        Also converged when an accepted step is shorter than ``sigma_tol``
        posterior standard deviations, √(Δpᵀ H Δp) < sigma_tol with H the
        Gauss–Newton curvature (the inverse Laplace covariance): a step that
        no statistic of the estimate can see.  0 (the default) disables it.

    Returns
    -------
    OptimizerResult
    """
    from .results import IterationRecord

    scale = np.maximum(np.abs(p0), 1e-12)

    def objective(f) -> float:
        dp = f.p - p0
        return f.misfit + float(dp @ (precision * dp))

    p = fit.p.copy()
    J = objective(fit)
    history: list = []
    mu = 1e-4
    converged = False
    reason = f"reached the iteration limit ({max_iter}) before the step fell below tol"
    it = 0
    for it in range(1, max_iter + 1):
        r, Jr = fit.residual, fit.jac
        g = Jr.T @ r + precision * (p - p0)
        H = Jr.T @ Jr + np.diag(precision)
        accepted = False
        note = ""
        dH = np.maximum(np.diag(H), 1e-300)
        dp = np.zeros_like(p)
        trial, J_trial = None, np.inf
        for _ in range(30):
            try:
                v = -np.linalg.solve(H + mu * np.diag(dH), g)
            except np.linalg.LinAlgError:
                mu = max(mu * 10, 1e-8)
                continue
            # the plain step first; where it raises J, the same step with its geodesic
            # acceleration before more damping
            candidates = [v]
            if acceleration and v @ (H @ v) > ACCEL_MIN_SIGMA**2:
                candidates.append(None)
            for dp in candidates:
                if dp is None:
                    dp = _accelerated(v, p, r, Jr, H + mu * np.diag(dH), dH, fit, trial_fit)
                    if dp is None:
                        break
                    note = "geodesic acceleration"
                dp, cut = keep_positive(p, dp, positive)
                trial = trial_fit(p + dp, fit)
                J_trial = objective(trial) if trial is not None else np.inf
                if trial is not None and np.isfinite(J_trial) and J_trial <= J:
                    accepted = True
                    break
            if accepted:
                if cut:
                    note = f"{note}; step shortened to stay positive" if note else (
                        "step shortened to stay positive")
                mu = max(mu / 10.0, 1e-12)
                break
            note = ""
            mu = max(mu * 10.0, 1e-8)
        if not accepted:
            step = float(np.max(np.abs(dp) / np.maximum(np.abs(p), scale)))
            history.append(IterationRecord(it, p.copy(), J, 0.0, None, mu, "no step decreases J"))
            if step < 1e2 * tol or tiny_gradient(g, H):
                converged, reason = True, "converged: no damped step decreases J (stationary)"
            else:
                reason = "stopped: no damped step decreases J (the objective may be non-smooth)"
            break
        step = float(np.max(np.abs(dp) / np.maximum(np.abs(p), scale)))
        if on_accept is not None:
            extra = on_accept(it, fit, trial)
            if extra:
                note = f"{note}; {extra}" if note else extra
        p, fit, J = p + dp, trial, J_trial
        jacobian(fit)
        rec = IterationRecord(it, p.copy(), J, step, None, mu, note)
        history.append(rec)
        if callback is not None:
            callback(rec)
        if not np.all(np.isfinite(p)):
            reason = "stopped: parameters became non-finite"
            break
        if step < tol:
            converged, reason = True, f"converged: relative step {step:.2e} < tol {tol:.1e}"
            break
        sigma_step = float(np.sqrt(max(dp @ (H @ dp), 0.0)))
        if sigma_step < sigma_tol:
            converged, reason = True, (f"converged: step {sigma_step:.1e} posterior sigma "
                                       f"< {sigma_tol:.0e}")
            break
    return OptimizerResult(fit, p, J, converged, reason, it, history)


def _accelerated(v: np.ndarray, p: np.ndarray, r: np.ndarray, Jr: np.ndarray,
                 A: np.ndarray, dH: np.ndarray, fit: Any, trial_fit: Callable):
    """v + a/2 with the geodesic acceleration a (module docstring); None if refused.

    r_vv, the second directional derivative of the residual along v, comes from
    one more residual at p + h v (h = :data:`ACCEL_H`):
    r_vv ≈ (2/h) ((r(p + h v) − r(p)) / h − J v), and a = −A⁻¹ Jᵀ r_vv with
    A the damped curvature of the step.  Refused where 2‖a‖/‖v‖ (scaled by
    the curvature's diagonal) exceeds :data:`ACCEL_RATIO`.
    """
    probe = trial_fit(p + ACCEL_H * v, fit)
    if probe is None:
        return None
    r_vv = (2.0 / ACCEL_H) * ((probe.residual - r) / ACCEL_H - Jr @ v)
    acc = -np.linalg.solve(A, Jr.T @ r_vv)
    ratio = 2.0 * np.sqrt(acc @ (dH * acc) / max(v @ (dH * v), 1e-300))
    return v + 0.5 * acc if ratio <= ACCEL_RATIO else None


def is_pd(H: np.ndarray) -> bool:
    """Whether the symmetric ``H`` is finite and positive definite (Cholesky succeeds)."""
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(np.isfinite(H)))


def inverse_or_nan(H: np.ndarray) -> np.ndarray:
    """Symmetrized inverse of a positive definite ``H``; NaN-filled otherwise."""
    if is_pd(H):
        inv = np.linalg.inv(H)
        return 0.5 * (inv + inv.T)
    return np.full_like(H, np.nan)


def tiny_gradient(g: np.ndarray, H: np.ndarray) -> bool:
    """Newton decrement g H⁻¹ g is negligible (J cannot decrease by rounding)."""
    try:
        dec = float(g @ np.linalg.solve(H, g))
    except np.linalg.LinAlgError:
        return False
    return dec < 1e-14 * max(1.0, float(np.abs(np.diag(H)).max()))


def keep_positive(p: np.ndarray, dp: np.ndarray, positive: np.ndarray):
    """Shorten ``dp`` so that positive parameters fall at most to 10 % of their value.

    Returns
    -------
    dp : ndarray, shape (n_p,)
    cut : bool
        Whether the step was shortened.
    """
    new = p + dp
    bad = positive & (new < 0.1 * p)
    if not np.any(bad):
        return dp, False
    factor = np.min((0.9 * p[bad]) / (-dp[bad]))
    return dp * factor, True
