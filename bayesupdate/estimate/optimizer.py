"""Damped Gauss–Newton (Levenberg–Marquardt) on a whitened least-squares objective.

Every estimator minimizes

    J(p) = ‖r(p)‖² + (p − p₀)ᵀ Q_p⁻¹ (p − p₀),

twice a negative log posterior up to a constant, with r the whitened data
residual and Q_p the diagonal prior covariance, and this module holds the one
loop they share (:func:`levenberg_marquardt`): a step on the curvature H with
diagonal (Marquardt) damping μ·diag(H), accepted when J falls by a fair
fraction of the decrease the quadratic model predicts, positive parameters
kept positive by shortening the step, convergence on the relative parameter
step.  The modal-data estimators (:mod:`bayesupdate.estimate.eigensens`,
:mod:`bayesupdate.estimate.constrained`, the evidence fits of
:mod:`bayesupdate.discovery.evidence`) use the Gauss–Newton curvature
JᵀJ + Q_p⁻¹; the paper's residual estimators (:mod:`bayesupdate.estimate.update`)
pass their own (:class:`Curvature`: Table 1's B̂ᵀB̂, Eq. 35's Ḡ(β), or the
exact Newton curvature where positive definite), undamped for Table 1.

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
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["Curvature", "LoopSettings", "Objective", "OptimizerResult", "inverse_or_nan", "is_pd",
           "keep_positive", "levenberg_marquardt", "tiny_gradient"]


#: Geodesic acceleration: the finite-difference step along v and the largest 2‖a‖/‖v‖.
ACCEL_H = 0.1
ACCEL_RATIO = 0.75
#: Steps shorter than this many posterior σ go without acceleration: near the estimate
#: r_vv is rounding, and Gauss–Newton converges there without it.
ACCEL_MIN_SIGMA = 1e-2


@dataclass(frozen=True)
class Curvature:
    """The quadratic model of J at the current point: one step's gradient and curvature.

    Attributes
    ----------
    gradient : ndarray, shape (n_p,)
        ½ ∂J/∂p (the prior term included).
    hessian : ndarray, shape (n_p, n_p)
        ½ ∂²J/∂p² or its approximation (Gauss–Newton, the paper's Ḡ of Eq. 35).
    note : str
        For the iteration record (e.g. "Newton curvature", a β back-off).
    beta : float, optional
        β of Eq. 35 behind ``hessian``, for the iteration record.
    """

    gradient: np.ndarray
    hessian: np.ndarray
    note: str = ""
    beta: float | None = None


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


#: A step is accepted when J falls by at least this fraction of the decrease the quadratic
#: model predicts (a sufficient decrease; a step that leaves J unchanged is damped further).
SUFFICIENT_DECREASE = 1e-4
#: Relative rounding of J: a Newton decrement gᵀH⁻¹g below this times |J| cannot be seen in J.
ROUNDING = 1e-13
#: When no damped step lowers J, the run has still converged if the Newton step is
#: shorter than this many posterior σ (√(gᵀH⁻¹g)): J is flat there to its rounding or
#: to the noise of an iterative eigen-solution, and no statistic of the estimate can see
#: the rest of the way.
STALL_SIGMA = 1e-2
#: A step shorter than ``tol`` taken with a damping μ at or above this is a stall, not
#: convergence, unless the gradient vanishes.
STALL_DAMPING = 1.0


@dataclass(frozen=True)
class Objective:
    """The problem's side of :func:`levenberg_marquardt`: how to evaluate and complete fits.

    Attributes
    ----------
    trial_fit : callable ``(p, base_fit) -> fit or None``
        The fit at a trial point (``None`` where the model cannot be
        evaluated there); ``base_fit`` is the current accepted fit (a warm
        start for problems with latent state).
    jacobian : callable ``(fit) -> fit or None``
        Completes an accepted fit: fills its ``jac`` in place (returning
        ``None``) or returns the complete fit, whose J is then taken.
    curvature : callable ``(fit) -> Curvature``, optional
        The gradient and curvature at a fit (default: Gauss–Newton from
        ``fit.residual`` and ``fit.jac``).
    on_accept : callable ``(iteration, old_fit, new_fit) -> str``, optional
        A note for the iteration record (e.g. a change of mode pairing).
    after_step : callable ``(step, fit) -> (fit, note) or None``, optional
        Called after each recorded step with its relative size; a returned fit
        replaces the current one (its J is taken, the note added to the
        record), e.g. the residual estimator freezing its Q_i.
    """

    trial_fit: Callable[[np.ndarray, Any], Any | None]
    jacobian: Callable[[Any], Any | None]
    curvature: Callable[[Any], Curvature] | None = None
    on_accept: Callable[[int, Any, Any], str] | None = None
    after_step: Callable[[float, Any], tuple[Any, str] | None] | None = None


@dataclass(frozen=True)
class LoopSettings:
    """The prior and the stopping rules of :func:`levenberg_marquardt`.

    Attributes
    ----------
    precision : ndarray, shape (n_p,)
        Diagonal prior precision Q_p⁻¹ (0 for no prior; in t with ``log``).
    p0 : ndarray, shape (n_p,)
        Prior mean (in t with ``log``).
    positive : ndarray of bool, shape (n_p,)
        Parameters kept positive.
    max_iter : int
    tol : float
        Convergence threshold on the relative parameter step.
    sigma_tol : float
        Also converged when an accepted step is shorter than ``sigma_tol``
        posterior standard deviations, √(Δpᵀ H Δp) < sigma_tol with H the
        Gauss–Newton curvature (the inverse Laplace covariance): a step that
        no statistic of the estimate can see.  0 (the default) disables it.
    acceleration : bool
        Retry a trial step that raised J with its geodesic acceleration before
        damping more (module docstring; one more ``trial_fit`` per retry).
    damped : bool
        Levenberg–Marquardt steps with the acceptance test (the default); with
        ``False`` the full step Δp = −H⁻¹g is taken every iteration, as in the
        paper's Table 1 (a singular H or a non-finite J after it stops the run).
    log : ndarray of bool, shape (n_p,), optional
        Parameters with a lognormal prior (:mod:`bayesupdate.fem.prior`): the
        loop runs in t = ln p for them, with ``precision`` and ``p0`` given in t
        (Q_t⁻¹ and ln p₀) and the Jacobian ∂r/∂t = p ∂r/∂p; their relative step
        is |Δ ln p|.  The fits the problem sees, the records and the result stay
        in p.  A ``curvature`` callback then returns the gradient and curvature in t.
    unit_step : ndarray of bool, shape (n_p,), optional
        Parameters whose step counts as absolute, not relative (logarithms; set
        by ``log``).
    callback : callable, optional
        Called with every :class:`~bayesupdate.estimate.results.IterationRecord`.
    """

    precision: np.ndarray
    p0: np.ndarray
    positive: np.ndarray
    max_iter: int
    tol: float
    sigma_tol: float = 0.0
    acceleration: bool = False
    damped: bool = True
    log: np.ndarray | None = None
    unit_step: np.ndarray | None = None
    callback: Callable | None = None


def levenberg_marquardt(fit: Any, objective: Objective, settings: LoopSettings
                        ) -> OptimizerResult:
    """Minimize J(p) = ‖r(p)‖² + (p − p₀)ᵀ diag(precision) (p − p₀) by damped Gauss–Newton.

    The one loop of every estimator: the modal-data ones (Gauss–Newton curvature
    JᵀJ + Q_p⁻¹ from ``fit.jac``) and the paper's residual ones (their curvature
    from ``objective.curvature``; Table 1 undamped with ``damped=False``).

    Parameters
    ----------
    fit : object
        The fit at the starting point, with its Jacobian.
    objective : Objective
        The problem's callbacks.
    settings : LoopSettings
        The prior, positivity, and the stopping rules.

    Returns
    -------
    OptimizerResult

    Notes
    -----
    A damped step is accepted when J falls by at least
    :data:`SUFFICIENT_DECREASE` of the predicted decrease (or, where the
    Newton decrement is below J's rounding, when J does not rise); μ falls tenfold
    after an accepted step and rises tenfold after a refused one.  When no
    damped step is accepted, the run has converged if the Newton decrement
    vanishes (:func:`tiny_gradient`) or the Newton step is shorter than
    :data:`STALL_SIGMA` posterior σ, and stopped otherwise.  A step shorter
    than ``tol`` (relative) is convergence unless it was taken with μ ≥
    :data:`STALL_DAMPING` and the gradient does not vanish.
    """
    if settings.log is not None and np.any(settings.log):
        return _in_log_space(fit, objective, settings)
    loop = _Loop(fit, objective, settings)
    s = settings
    reason = f"reached the iteration limit ({s.max_iter}) before the step fell below tol"
    converged = False
    it = 0
    for it in range(1, s.max_iter + 1):
        c = loop.curvature()
        # once per damped iteration: its acceptance, stall and convergence tests
        dec = newton_decrement(c.gradient, c.hessian) if s.damped else np.nan
        if s.damped:
            taken = loop.damped_step(c, dec)
            if taken is None:
                converged, reason = loop.no_step(it, c, dec)
                break
        else:
            taken = loop.full_step(c)
            if isinstance(taken, str):
                reason = taken
                break
        dp, trial, J_trial, note, mu_used = taken
        step = loop.accept(it, c, dp, trial, J_trial, note)
        if not np.all(np.isfinite(loop.p)):
            reason = "stopped: parameters became non-finite"
            break
        if step < s.tol and (mu_used is None or mu_used < STALL_DAMPING
                             or _tiny(dec, c.hessian)):
            # a tiny step taken under heavy damping is a stall, not convergence
            converged, reason = True, f"converged: relative step {step:.2e} < tol {s.tol:.1e}"
            break
        sigma_step = float(np.sqrt(max(dp @ (c.hessian @ dp), 0.0)))
        if sigma_step < s.sigma_tol:
            converged, reason = True, (f"converged: step {sigma_step:.1e} posterior sigma "
                                       f"< {s.sigma_tol:.0e}")
            break
    return OptimizerResult(loop.fit, loop.p, loop.J, converged, reason, it, loop.history)


class _Loop:
    """The state of one :func:`levenberg_marquardt` run: point, fit, J, damping, records."""

    def __init__(self, fit: Any, objective: Objective, settings: LoopSettings):
        self.o, self.s = objective, settings
        self.scale = np.maximum(np.abs(settings.p0), 1e-12)
        self.fit = fit
        self.p = fit.p.copy()
        self.J = self.objective(fit)
        self.history: list = []
        self.mu = 1e-4 if settings.damped else None

    def objective(self, f) -> float:
        """J of a fit."""
        dp = f.p - self.s.p0
        return f.misfit + float(dp @ (self.s.precision * dp))

    def curvature(self) -> Curvature:
        """The problem's curvature at the current fit, or Gauss–Newton's."""
        if self.o.curvature is not None:
            return self.o.curvature(self.fit)
        f, prec = self.fit, self.s.precision
        return Curvature(f.jac.T @ f.residual + prec * (f.p - self.s.p0),
                         f.jac.T @ f.jac + np.diag(prec))

    def full_step(self, c: Curvature) -> tuple | str:
        """Table 1's undamped step −H⁻¹g, or why the run stops."""
        try:
            dp = -np.linalg.solve(c.hessian, c.gradient)
        except np.linalg.LinAlgError:
            return "stopped: the curvature matrix is singular"
        dp, cut = keep_positive(self.p, dp, self.s.positive)
        trial = self.o.trial_fit(self.p + dp, self.fit)
        J_trial = self.objective(trial) if trial is not None else np.inf
        if not np.isfinite(J_trial):
            return "stopped: the objective is not finite after the step"
        return dp, trial, J_trial, _join(c.note, "step shortened to stay positive"
                                         if cut else ""), None

    def damped_step(self, c: Curvature, dec: float) -> tuple | None:
        """One accepted Levenberg–Marquardt step, raising μ until J falls enough.

        Returns ``(dp, trial, J_trial, note, mu_used)``, or None when no step
        in 30 dampings is accepted (μ is then the last one tried).
        """
        g, H = c.gradient, c.hessian
        dH = np.maximum(np.diag(H), 1e-300)
        invisible = dec < ROUNDING * abs(self.J)
        mu = self.mu
        for _ in range(30):
            try:
                v = -np.linalg.solve(H + mu * np.diag(dH), g)
            except np.linalg.LinAlgError:
                mu = max(mu * 10, 1e-8)
                continue
            found = self._try(v, c, H + mu * np.diag(dH), dH, invisible)
            if found is not None:
                self.mu = max(mu / 10.0, 1e-12)
                return (*found, mu)
            mu = max(mu * 10.0, 1e-8)
        self.mu = mu
        return None

    def _try(self, v: np.ndarray, c: Curvature, A: np.ndarray, dH: np.ndarray,
             invisible: bool) -> tuple | None:
        """The plain step ``v``, then (where it raises J) v with its geodesic acceleration."""
        candidates = [v]
        if self.s.acceleration and v @ (c.hessian @ v) > ACCEL_MIN_SIGMA**2:
            candidates.append(None)
        note = c.note
        for dp in candidates:
            if dp is None:
                dp = _accelerated(v, self.p, A, dH, self.fit, self.o.trial_fit)
                if dp is None:
                    return None
                note = _join(c.note, "geodesic acceleration")
            dp, cut = keep_positive(self.p, dp, self.s.positive)
            trial = self.o.trial_fit(self.p + dp, self.fit)
            J_trial = self.objective(trial) if trial is not None else np.inf
            if np.isfinite(J_trial) and _sufficient(self.J, J_trial, c.gradient, c.hessian,
                                                     dp, invisible):
                return dp, trial, J_trial, _join(note, "step shortened to stay positive"
                                                 if cut else "")
        return None

    def no_step(self, it: int, c: Curvature, dec: float) -> tuple[bool, str]:
        """Record a refused iteration; (converged, reason) of the stop."""
        from .results import IterationRecord

        self.history.append(IterationRecord(it, self.p.copy(), self.J, 0.0, None, self.mu,
                                            "no damped step decreases J"))
        newton = _sigma(dec)
        if _tiny(dec, c.hessian):
            return True, "converged: the gradient vanishes (no damped step decreases J)"
        if newton < STALL_SIGMA:
            return True, (f"converged: no damped step decreases J, and the Newton step is "
                          f"{newton:.1e} posterior sigma (J is flat to its rounding or "
                          "noise here)")
        return False, ("stopped: no damped step decreases J although the gradient is "
                       "not small (the objective may be non-smooth here)")

    def accept(self, it: int, c: Curvature, dp: np.ndarray, trial: Any, J_trial: float,
               note: str) -> float:
        """Move to the trial point, complete its fit, record the iteration; its relative step."""
        from .results import IterationRecord

        s, o = self.s, self.o
        denom = np.maximum(np.abs(self.p), self.scale)
        if s.unit_step is not None:
            denom = np.where(s.unit_step, 1.0, denom)
        step = float(np.max(np.abs(dp) / denom))
        if o.on_accept is not None:
            note = _join(note, o.on_accept(it, self.fit, trial))
        self.p, self.fit, self.J = self.p + dp, trial, J_trial
        complete = o.jacobian(self.fit)
        if complete is not None:
            self.fit = complete
            self.J = self.objective(self.fit)
        rec = IterationRecord(it, self.p.copy(), self.J, step, c.beta, self.mu, note)
        self.history.append(rec)
        if s.callback is not None:
            s.callback(rec)
        if o.after_step is not None and np.all(np.isfinite(self.p)):
            changed = o.after_step(step, self.fit)
            if changed is not None:
                self.fit, extra = changed
                self.J = self.objective(self.fit)
                self.history[-1] = IterationRecord(it, self.p.copy(), self.J, step, c.beta,
                                                   self.mu, _join(note, extra))
        return step


class _InT:
    """A fit seen in t (ln p where lognormal): ``p`` and ``jac`` transformed, the rest as is."""

    def __init__(self, raw: Any, log: np.ndarray):
        self.raw = raw
        self._log = log

    @property
    def p(self) -> np.ndarray:
        p = self.raw.p
        return np.where(self._log, np.log(np.where(self._log, p, 1.0)), p)

    @property
    def jac(self) -> np.ndarray:
        return self.raw.jac * np.where(self._log, self.raw.p, 1.0)

    def __getattr__(self, name: str):
        if name in ("raw", "_log"):
            raise AttributeError(name)
        return getattr(self.raw, name)


def _in_log_space(fit: Any, objective: Objective, settings: LoopSettings) -> OptimizerResult:
    """:func:`levenberg_marquardt` in t = ln p for the ``log`` parameters (its ``log`` option).

    A ``curvature`` callback gets the raw fit (in p) and returns the gradient and
    curvature in t.
    """
    log = np.asarray(settings.log, dtype=bool)
    o = objective

    def to_p(t: np.ndarray) -> np.ndarray:
        return np.where(log, np.exp(np.where(log, t, 0.0)), t)

    def wrap(f):
        return None if f is None else _InT(f, log)

    def record_in_p(rec):
        return type(rec)(rec.iteration, to_p(rec.p), rec.objective, rec.step, rec.beta,
                         rec.damping, rec.note)

    def jacobian_t(view):
        out = o.jacobian(view.raw)
        return None if out is None else wrap(out)

    def after_t(step, view):
        out = o.after_step(step, view.raw)
        return None if out is None else (wrap(out[0]), out[1])

    in_t = Objective(
        lambda t, base: wrap(o.trial_fit(to_p(t), base.raw)), jacobian_t,
        curvature=None if o.curvature is None else (lambda view: o.curvature(view.raw)),
        on_accept=None if o.on_accept is None else (
            lambda it, old, new: o.on_accept(it, old.raw, new.raw)),
        after_step=None if o.after_step is None else after_t)
    cb = settings.callback
    res = levenberg_marquardt(wrap(fit), in_t, replace(
        settings, positive=np.asarray(settings.positive) & ~log, log=None, unit_step=log,
        callback=None if cb is None else (lambda rec: cb(record_in_p(rec)))))
    return OptimizerResult(res.fit.raw, to_p(res.p), res.objective, res.converged, res.reason,
                           res.iterations, [record_in_p(r) for r in res.history])


def _join(note: str, extra: str) -> str:
    return f"{note}; {extra}" if note and extra else (note or extra)


def _sufficient(J: float, J_trial: float, g: np.ndarray, H: np.ndarray, dp: np.ndarray,
                invisible: bool) -> bool:
    """Whether J falls by :data:`SUFFICIENT_DECREASE` of the predicted decrease.

    Where the whole decrease left, the Newton decrement gᵀH⁻¹g, is below J's
    rounding (``invisible``), J cannot tell steps apart: a step that does not
    raise J is accepted, so that the iteration refines the estimate to ``tol``
    instead of stopping at √ε.
    """
    if invisible:
        return J_trial <= J
    predicted = -2.0 * float(g @ dp + 0.5 * dp @ (H @ dp))
    return predicted > 0 and J - J_trial >= SUFFICIENT_DECREASE * predicted


def _accelerated(v: np.ndarray, p: np.ndarray, A: np.ndarray, dH: np.ndarray, fit: Any,
                 trial_fit: Callable):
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
    r, Jr = fit.residual, fit.jac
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


def newton_decrement(g: np.ndarray, H: np.ndarray) -> float:
    """The Newton decrement gᵀH⁻¹g (inf if H is singular)."""
    try:
        return float(g @ np.linalg.solve(H, g))
    except np.linalg.LinAlgError:
        return np.inf


def newton_sigma(g: np.ndarray, H: np.ndarray) -> float:
    """Length of the Newton step −H⁻¹g in posterior σ, √(gᵀH⁻¹g) (inf if H is singular)."""
    return _sigma(newton_decrement(g, H))


def tiny_gradient(g: np.ndarray, H: np.ndarray) -> bool:
    """Newton decrement g H⁻¹ g is negligible (J cannot decrease by rounding)."""
    return _tiny(newton_decrement(g, H), H)


def _sigma(dec: float) -> float:
    return float(np.sqrt(max(dec, 0.0)))


def _tiny(dec: float, H: np.ndarray) -> bool:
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
