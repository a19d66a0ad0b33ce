"""Calibrated ("honest") parameter covariance: the sandwich around Eq. 36.

Eq. 36 reports Q̂_p = Ḡ⁻¹, the inverse curvature of J at the estimate.  That is
the covariance of the estimate only if the whitened residuals R̂_i = Q_i^{-1/2} R̄_i
have unit covariance — if Eq. 34's diagonal Q_i *were* the covariance of the
residual.  It is not: the residual of mode i is driven by the N_m + 1 data items
of that mode (φ_m and ω_E), so its covariance has rank ≤ N_m + 1 on n_dof
components and strong off-diagonal terms, which the diagonal Q_i ignores.

Here the data covariance of the Appendix is propagated through the estimator
itself.  The estimate p̂ solves the stationarity condition

    g(p̂, y) = Σ_i B̂_iᵀ R̂_i + Q_p⁻¹ (p̂ − p₀) = 0

(the half gradient of J, with Q_i recomputed from the data and p but not
differentiated, exactly as :func:`bayesupdate.estimate.update.update` iterates it).  By
the implicit function theorem dp̂/dy = −H⁻¹ ∂g/∂y with H = ∂g/∂p, hence the
first-order (delta-method) sandwich

    Cov(p̂) ≈ H⁻¹ (∂g/∂y) Σ_y (∂g/∂y)ᵀ H⁻ᵀ,

y = (ω_E,1 … ω_E,k in rad/s, every entry of every measured shape φ_m,i as
delivered), Σ_y = diag(σ_ω² …, σ_φ,i² …) with σ_ω of Eq. A1's model and σ_φ,i²
of Eq. A2 at the test shape's own scale (the kernel normalizes the shapes, so
the product ∂g/∂φ · σ_φ does not depend on that scale).

Choices (and why)
-----------------
``∂g/∂y``
    Central finite differences of the kernel gradient with respect to every
    data item, on perturbed copies of :class:`TestModes`, with a step of ``h``
    standard deviations of that item.  The kernel treats the test modes
    independently (Z_i, Q_i, the projection and its floor depend on mode i's
    data only), so item j of *every* mode is perturbed at once and mode i's
    share B̂_iᵀR̂_i is read from ``evaluation.modes[i]``: 2 (N_m + 1)
    evaluations instead of 2 k (N_m + 1).  ``batch_modes=False`` does it item
    by item (a check of that independence).  ``scheme="forward"`` halves the
    cost: g varies on the scale of the data themselves (|φ_m|, ω_E), not of
    their noise, so a one-sided step of h σ has a relative truncation error
    of about h σ_φ/|φ_entry| = h sqrt((1 − E[MAC])/(N_m − 1)) (1e-4 on the
    truss, 3e-5 on the ladder at the Appendix noise and h = 1e-2), far below
    what a covariance needs (checked against the central scheme in the tests).
``Q_i`` held at the estimate (``hold_q=True``, the default)
    Q_i depends on the data (Eq. A1 on ω_E, the predictor–corrector projection
    of φ_m).  But g depends on Q_i only through terms proportional to R̂_i,
    which is O(noise) at the estimate; the ∂Q/∂y contribution to dp̂ is
    therefore O(noise²), beyond the first order the sandwich claims.  Holding
    Q_i at its value at (p̂, y) keeps the first-order term exactly and skips
    the predictor–corrector in every perturbed evaluation (about half the
    cost).  ``hold_q=False`` recomputes Q_i; the Monte Carlo checks in
    ``tests/estimate/test_calibrated.py`` and ``studies/noise_coverage.py`` find the two
    indistinguishable at the Appendix noise level.
``H``
    ``curvature="newton"``: the Newton form Ḡ(β = 1) + Q_p⁻¹ of Eq. 36, which
    is ∂g/∂p with Q_i held fixed for affine K(p), M(p) and a held W.  With it
    the calibrated and the paper's covariance share H and differ only in the
    "meat" (∂g/∂y) Σ_y (∂g/∂y)ᵀ versus Ḡ, which isolates what is miscalibrated.
    ``curvature="fd"``: a central finite-difference Jacobian of g in p (with
    Q_i held or recomputed as ``hold_q`` says): the exact derivative of the
    estimator's stationarity condition, also for non-affine models or
    ``flexibility-updated`` weighting; the neglected ∂Q/∂p part is again
    proportional to R̂.
The prior
    With ``prior_term=False`` (default) the result is the sampling covariance
    of the estimator about its mean for a fixed truth (the formula above).
    ``prior_term=True`` adds Q_p⁻¹ to the meat: H⁻¹(∂g/∂y Σ_y ∂g/∂yᵀ + Q_p⁻¹)H⁻ᵀ
    is the covariance of p̂ − p when p is drawn from the prior, and reduces to
    Eq. 36 exactly when the data model is right (linear-Gaussian case).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..fem.parametric import ParametricModel
from ..kernel.residual import KernelEvaluation, ResidualProblem
from ..measured.covariance import shape_variance
from ..measured.modes import TestModes
from ..options import Options

__all__ = [
    "SandwichOptions",
    "SandwichParts",
    "sandwich_covariance",
    "sandwich_parts",
    "data_variances",
    "residual_covariance_check",
]

#: Default finite-difference step, in standard deviations of each data item.
DEFAULT_H = 1e-2
#: Relative finite-difference step in the parameters (``curvature="fd"``).
DEFAULT_HP = 1e-5


@dataclass(frozen=True)
class SandwichParts:
    """Everything the sandwich is made of (for diagnostics).

    Data items are ordered mode by mode: for mode i, first ω_E,i, then the
    N_m entries of φ_m,i; ``n_y = k (N_m + 1)``.

    Attributes
    ----------
    covariance : ndarray, shape (n_p, n_p)
        H⁻¹ S H⁻ᵀ (plus H⁻¹ Q_p⁻¹ H⁻ᵀ with ``prior_term``).
    laplace : ndarray, shape (n_p, n_p)
        Eq. 36, (Ḡ(β = 1) + Q_p⁻¹)⁻¹ at the estimate (NaN if not positive definite).
    curvature : ndarray, shape (n_p, n_p)
        H = ∂g/∂p used.
    data_jacobian : ndarray, shape (n_p, n_y)
        ∂g/∂y.
    data_variance : ndarray, shape (n_y,)
        Diagonal of Σ_y: σ_ω², (rad/s)², then σ_φ,i² (units of the shapes²).
    meat : ndarray, shape (n_p, n_p)
        S = (∂g/∂y) Σ_y (∂g/∂y)ᵀ.
    residual_jacobians : list of ndarray, shape (n_dof, N_m + 1)
        ∂R̂_i/∂y_i per mode (whitened residual, same FD), for
        :func:`residual_covariance_check`.
    evaluation : KernelEvaluation
        The kernel at the estimate with the observed data.
    hold_q : bool
    curvature_kind : str
    """

    covariance: np.ndarray
    laplace: np.ndarray
    curvature: np.ndarray
    data_jacobian: np.ndarray
    data_variance: np.ndarray
    meat: np.ndarray
    residual_jacobians: list
    evaluation: KernelEvaluation
    hold_q: bool
    curvature_kind: str


def data_variances(test: TestModes) -> tuple[np.ndarray, np.ndarray]:
    """Variances of the data items under the Appendix noise model.

    Parameters
    ----------
    test : TestModes

    Returns
    -------
    var_omega : ndarray, shape (n_modes,)
        σ_ω² per mode, (rad/s)² (zeros without ``sigma_omega``).
    var_phi : ndarray, shape (n_modes,)
        σ_φ,i² of Eq. A2 at the scale of ``test.shapes`` (zeros without
        ``expected_mac``).
    """
    k = test.n_modes
    var_omega = np.full(k, float(test.sigma_omega) ** 2 if test.sigma_omega else 0.0)
    if test.expected_mac is None:
        var_phi = np.zeros(k)
    else:
        var_phi = shape_variance(test.shapes, test.expected_mac)
    return var_omega, var_phi


def _mode_gradients(ev: KernelEvaluation) -> np.ndarray:
    """Mode shares B̂_iᵀR̂_i of the kernel gradient, shape ``(n_modes, n_p)``."""
    return np.stack([m.B.T @ m.r for m in ev.modes])


def _curvature_fd(problem: ResidualProblem, p: np.ndarray, prec: np.ndarray,
                  q_fixed, hp: float) -> np.ndarray:
    """Central-difference Jacobian of g(p) = Σ B̂ᵀR̂ + Q_p⁻¹(p − p₀) in p."""
    n_p = p.size
    H = np.empty((n_p, n_p))
    for j in range(n_p):
        step = hp * max(abs(p[j]), 1e-12)
        gs = []
        for s in (1.0, -1.0):
            pj = p.copy()
            pj[j] += s * step
            ev = problem.evaluate(pj, q_fixed=q_fixed)
            gs.append(ev.gradient + prec * (pj - problem.model.initial))
        H[:, j] = (gs[0] - gs[1]) / (2.0 * step)
    return H


@dataclass(frozen=True)
class SandwichOptions(Options):
    """How :func:`sandwich_covariance` differentiates; each field is also its keyword.

    Attributes
    ----------
    weighting : str
        W of Eq. 32, as used by the estimator.
    h : float
        Finite-difference step in standard deviations of each data item.
    hold_q : bool
        Hold Q_i at its value at (p̂, y) while differentiating (default), or
        recompute it from the perturbed data.
    curvature : {"newton", "fd"}
        H: Ḡ(β = 1) + Q_p⁻¹ (the matrix of Eq. 36), or a finite-difference
        Jacobian of g in p.
    prior_term : bool
        Add Q_p⁻¹ to the meat (covariance of p̂ − p for p drawn from the prior).
    batch_modes : bool
        Perturb one data item of every mode at once (the modes' kernels are
        independent), or mode by mode.
    scheme : {"central", "forward"}
        Finite differences in the data: 2 or 1 kernel evaluations per item.
    """

    weighting: str = "flexibility"
    h: float = DEFAULT_H
    hold_q: bool = True
    curvature: str = "newton"
    prior_term: bool = False
    batch_modes: bool = True
    scheme: str = "central"

    owner = "sandwich_covariance()"

    def __post_init__(self) -> None:
        if self.scheme not in ("central", "forward"):
            raise ValueError(f"unknown scheme {self.scheme!r}; use 'central' or 'forward'")
        if self.curvature not in ("newton", "fd"):
            raise ValueError(f"unknown curvature {self.curvature!r}; use 'newton' or 'fd'")
        if not (np.isfinite(self.h) and self.h > 0):
            raise ValueError("h must be a positive number of standard deviations")


def sandwich_parts(
    model: ParametricModel,
    test: TestModes,
    estimate: np.ndarray,
    options: SandwichOptions | None = None,
    *,
    problem: ResidualProblem | None = None,
    **changes: Any,
) -> SandwichParts:
    """The sandwich covariance with its ingredients; see :func:`sandwich_covariance`.

    Returns
    -------
    SandwichParts
    """
    opts = (options or SandwichOptions()).with_changes(changes)
    weighting, h, hold_q, curvature = opts.weighting, opts.h, opts.hold_q, opts.curvature
    prior_term, batch_modes, scheme = opts.prior_term, opts.batch_modes, opts.scheme
    p = model.check_p(estimate)
    if problem is None:
        problem = ResidualProblem(model, test, weighting=weighting)
    elif problem.test is not test:
        problem = problem.with_test(test)
    prec = model.prior.precision_p
    ev0 = problem.evaluate(p)
    q0 = [m.q for m in ev0.modes] if hold_q else None

    k, n_m, n_p = test.n_modes, test.n_meas, model.n_params
    var_omega, var_phi = data_variances(test)
    sd_omega, sd_phi = np.sqrt(var_omega), np.sqrt(var_phi)
    n_item = n_m + 1
    D = np.zeros((k, n_p, n_item))
    dR = np.zeros((k, model.n_dof, n_item))

    def perturbed(item: int, modes: np.ndarray, sign: float) -> TestModes:
        if item == 0:
            omega = test.omega.copy()
            omega[modes] += sign * h * sd_omega[modes]
            return replace(test, frequencies_hz=omega / (2.0 * np.pi))
        shapes = test.shapes.copy()
        shapes[item - 1, modes] += sign * h * sd_phi[modes]
        return replace(test, shapes=shapes)

    base_values = (_mode_gradients(ev0), np.stack([m.r for m in ev0.modes]))
    groups = [np.arange(k)] if batch_modes else [np.array([i]) for i in range(k)]
    for item in range(n_item):
        sd = sd_omega if item == 0 else sd_phi
        for modes in groups:
            modes = modes[sd[modes] > 0]
            if modes.size == 0:
                continue
            out = []
            for sign in (1.0, -1.0) if scheme == "central" else (1.0,):
                ev = problem.with_test(perturbed(item, modes, sign)).evaluate(
                    p, q_fixed=q0)
                out.append((_mode_gradients(ev), np.stack([m.r for m in ev.modes])))
            if scheme == "forward":
                out.append(base_values)
            step = (2.0 if scheme == "central" else 1.0) * h * sd[modes]
            D[modes, :, item] = (out[0][0][modes] - out[1][0][modes]) / step[:, None]
            dR[modes, :, item] = (out[0][1][modes] - out[1][1][modes]) / step[:, None]

    var = np.column_stack([var_omega, np.repeat(var_phi[:, None], n_m, axis=1)])  # (k, n_item)
    D_flat = np.transpose(D, (1, 0, 2)).reshape(n_p, k * n_item)
    var_flat = var.reshape(-1)
    meat = (D_flat * var_flat) @ D_flat.T
    meat = 0.5 * (meat + meat.T)

    H_newton = ev0.hessian("consistent", 1.0) + np.diag(prec)
    if curvature == "newton":
        H = H_newton
    else:
        H = _curvature_fd(problem, p, prec, q0, DEFAULT_HP)
    middle = meat + np.diag(prec) if prior_term else meat
    A = np.linalg.solve(H, np.eye(n_p))
    cov = A @ middle @ A.T
    cov = 0.5 * (cov + cov.T)
    try:
        np.linalg.cholesky(H_newton)
        lap = np.linalg.inv(H_newton)
        lap = 0.5 * (lap + lap.T)
    except np.linalg.LinAlgError:
        lap = np.full((n_p, n_p), np.nan)
    return SandwichParts(
        covariance=cov, laplace=lap, curvature=H, data_jacobian=D_flat,
        data_variance=var_flat, meat=meat, residual_jacobians=list(dR), evaluation=ev0,
        hold_q=hold_q, curvature_kind=curvature,
    )


def sandwich_covariance(
    model: ParametricModel,
    test: TestModes,
    estimate: np.ndarray,
    options: SandwichOptions | None = None,
    *,
    problem: ResidualProblem | None = None,
    **changes: Any,
) -> np.ndarray:
    """Calibrated covariance of the estimate: H⁻¹ (∂g/∂y) Σ_y (∂g/∂y)ᵀ H⁻ᵀ.

    The data covariance of Eqs. A1/A2 (frequencies ω_E in rad/s, shape entries
    φ_m) propagated through the estimator's stationarity condition g(p̂, y) = 0
    (implicit function theorem); see the module docstring for the choices.

    Parameters
    ----------
    model : ParametricModel
        The model the estimate was made with (its ``initial`` is the prior
        mean p₀, its prior COVs give Q_p).
    test : TestModes
        The test data the estimate was made from, with ``sigma_omega`` and/or
        ``expected_mac`` (perfect data give a zero matrix).
    estimate : ndarray, shape (n_p,)
        The converged estimate p̂.
    options : SandwichOptions, optional
        The finite-difference settings (default :class:`SandwichOptions`()).
    problem : ResidualProblem, optional
        A prepared kernel whose weighting operator is reused (any test data at
        the same DOFs); its weighting, backend and floor are used and
        ``weighting`` is then ignored.
    **changes
        Fields of :class:`SandwichOptions` to change (``h=0.5``, ``hold_q=False``, ...).

    Returns
    -------
    ndarray, shape (n_p, n_p)
    """
    return sandwich_parts(model, test, estimate, options, problem=problem, **changes).covariance


def residual_covariance_check(parts: SandwichParts, test: TestModes) -> dict:
    """How far Eq. 34's diagonal Q_i is from the covariance of the residual.

    From the finite-difference ∂R̂_i/∂y_i of :func:`sandwich_parts`, the
    first-order covariance of the whitened residual is
    C_i = (∂R̂_i/∂y_i) Σ_y,i (∂R̂_i/∂y_i)ᵀ.  If Q_i were the residual covariance,
    C_i would be the identity; Eq. 36 assumes it is.

    Parameters
    ----------
    parts : SandwichParts
    test : TestModes
        The data ``parts`` were computed from.

    Returns
    -------
    dict
        ``diag_mean`` (k,): mean of diag(C_i) (1 if the variances of Eq. 34 are
        right on average); ``diag_range`` (k, 2); ``rank`` (k,): numerical rank of
        C_i (≤ N_m + 1) against n_dof components; ``trace`` (k,);
        ``top_eigenvalues`` (k, 3); ``laplace_meat_ratio`` (n_p,): the
        diagonal of (Σ jacᵀ C jac) over that of Σ jacᵀjac (the variance factor
        Eq. 36 misses, per parameter, in the Gauss–Newton metric);
        ``diag_only_ratio`` (n_p,): the same with C_i replaced by diag(C_i)
        (what is left when only the variances are corrected, not the
        correlations).
    """
    var_omega, var_phi = data_variances(test)
    n_m = test.n_meas
    out = {"diag_mean": [], "diag_range": [], "rank": [], "trace": [], "top_eigenvalues": []}
    n_p = parts.curvature.shape[0]
    gn = np.zeros((n_p, n_p))
    full = np.zeros((n_p, n_p))
    diag = np.zeros((n_p, n_p))
    for i, (J, m) in enumerate(zip(parts.residual_jacobians, parts.evaluation.modes)):
        v = np.concatenate([[var_omega[i]], np.full(n_m, var_phi[i])])
        C = (J * v) @ J.T
        ev = np.linalg.eigvalsh(C)[::-1]
        d = np.diag(C)
        out["diag_mean"].append(float(d.mean()))
        out["diag_range"].append([float(d.min()), float(d.max())])
        out["rank"].append(int(np.sum(ev > 1e-10 * max(ev[0], 1e-300))))
        out["trace"].append(float(ev.sum()))
        out["top_eigenvalues"].append([float(x) for x in ev[:3]])
        jac = m.jac
        gn += jac.T @ jac
        full += jac.T @ C @ jac
        diag += jac.T @ (d[:, None] * jac)
    out["laplace_meat_ratio"] = [float(x) for x in np.diag(full) / np.diag(gn)]
    out["diag_only_ratio"] = [float(x) for x in np.diag(diag) / np.diag(gn)]
    return out
