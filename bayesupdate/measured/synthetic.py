"""Synthetic modal test data with the Appendix noise models (Eqs. A1, A2).

* :func:`draw_noisy_modes` adds noise to given true frequencies and shapes:
  ω ~ N(ω_true, σ_ω²) (the model behind Eq. A1) and φ̃ = φ + e,
  e ~ N(0, σ_φ² I) with σ_φ² from Eq. A2 evaluated on the *true* shape, then a
  random sign and a random scale, as a real test would deliver them.
* :func:`simulate` eigen-solves a :class:`~bayesupdate.fem.parametric.ParametricModel`
  at a "truth" (optionally with a hidden stiffness or mass effect added), keeps
  the lowest flexible modes at the measured DOFs and returns one
  :class:`~bayesupdate.measured.modes.TestModes` per replicate; its noise,
  replicates and hidden effect are a :class:`SimulateOptions`.

What the shape noise means.  With σ_φ² from A2, E[MAC(φ̃, φ_true)] equals the
requested E[MAC] to first order; the exact value is
1 − ((N_m − 1)/N_m) ₁F₁(1; N_m/2 + 1; −φᵀφ/(2σ_φ²)), which differs from the
target by a relative ε(N_m − 2)/(N_m − 1) in ε = 1 − E[MAC] (8·10⁻⁴ for
E[MAC] = 0.999, N_m = 7).  Eq. A3 applied to k replicates compares each with
their mean and returns about 1 − (1 − 1/k) ε; see
:mod:`bayesupdate.measured.covariance` for the derivation and
:func:`~bayesupdate.measured.covariance.mac_expectation` for exact values.

Mode identity.  Replicate columns always follow the order of the true modes;
they are never re-sorted by their noisy frequencies, even when noise makes two
close frequencies cross.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..options import Options
from .covariance import shape_variance
from .modes import TestModes

__all__ = ["APPENDIX_EXPECTED_MAC", "APPENDIX_SIGMA_OMEGA2", "SimulateOptions", "appendix_noise",
           "draw_noisy_modes", "seen_modes", "simulate"]

#: The Appendix's frequency noise: σ_ω² = 0.1140 (rad/s)² (Eq. A1).
APPENDIX_SIGMA_OMEGA2 = 0.1140
#: The Appendix's shape noise: E[MAC] = 0.999 (Eq. A2).
APPENDIX_EXPECTED_MAC = 0.999

#: Range of the random log-uniform scale given to each noisy shape.
SCALE_RANGE = (0.5, 2.0)
#: Largest model solved densely by :func:`simulate` (``scipy.linalg.eigh``).
DENSE_MAX_DOF = 2000


def _as_rng(rng: np.random.Generator | int) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def appendix_noise(factor: float = 1.0) -> tuple[float, float]:
    """The Appendix noise with its variances scaled by ``factor``.

    Parameters
    ----------
    factor : float
        Multiple of the Appendix variances: σ_ω² = factor × 0.1140 (rad/s)²
        (Eq. A1) and 1 − E[MAC] = factor × 0.001 (Eq. A2).

    Returns
    -------
    sigma_omega : float
        σ_ω, rad/s.
    expected_mac : float
        E[MAC].
    """
    return (float(np.sqrt(factor * APPENDIX_SIGMA_OMEGA2)),
            1.0 - factor * (1.0 - APPENDIX_EXPECTED_MAC))


def draw_noisy_modes(
    frequencies_hz: np.ndarray,
    shapes_m: np.ndarray,
    *,
    sigma_omega: float | np.ndarray | None,
    expected_mac: float | np.ndarray | None,
    rng: np.random.Generator | int,
    replicates: int = 1,
    random_scale: bool = True,
    second_estimator: bool = False,
) -> list[tuple[np.ndarray, ...]]:
    """Noisy replicates of a set of true modes (noise of Eqs. A1 and A2).

    For every replicate and mode, independently:

    * frequency: ω = ω_true + σ_ω z, z ~ N(0, 1), ω_true = 2π f_true (rad/s), so
      Var(ω²) is exactly Eq. A1;
    * shape: φ̃ = φ_true + e, e ~ N(0, σ_φ² I), σ_φ² = (1 − E[MAC]) φᵀφ/(N_m − 1)
      from Eq. A2 on the *true* shape (so E[MAC(φ̃, φ_true)] ≈ E[MAC]);
    * with ``random_scale``: φ̃ is multiplied by a random sign and a scale drawn
      log-uniformly in [0.5, 2] (the noise scales with it, so Eq. A2 applied to
      the delivered shape still describes it);
    * with ``second_estimator``: a second frequency set ω + σ_ω z' with an
      independent z', the same true value and σ_ω (a second curve-fitter).

    Columns keep the order of the true modes (never re-sorted by the noisy
    frequency).  The random stream is laid out the same way whatever the noise
    levels and flags, so switching ``second_estimator`` on does not change the
    other draws.

    Parameters
    ----------
    frequencies_hz : ndarray, shape (n_modes,)
        True natural frequencies, Hz.
    shapes_m : ndarray, shape (n_meas, n_modes)
        True mode shapes at the measured DOFs.
    sigma_omega : float or ndarray, shape (n_modes,), or None
        Frequency standard deviation σ_ω, rad/s; None or 0 for exact frequencies.
    expected_mac : float or ndarray, shape (n_modes,), or None
        E[MAC] of Eq. A2, in (0, 1]; None or 1 for exact shapes.
    rng : numpy.random.Generator or int
        Random generator (or a seed for ``numpy.random.default_rng``).
    replicates : int
        Number k of independent replicate tests.
    random_scale : bool
        Give each noisy shape a random sign and log-uniform scale in [0.5, 2].
        False keeps the scale and sign of ``shapes_m``.
    second_estimator : bool
        Also return a second, independent frequency estimate per replicate.

    Returns
    -------
    list of tuple
        ``k`` tuples ``(frequencies_hz (n_modes,), shapes (n_meas, n_modes))``, or
        ``(frequencies_hz, shapes, frequencies_hz_estimator2)`` with
        ``second_estimator``.

    Raises
    ------
    ValueError
        On inconsistent shapes, invalid noise levels, or when a drawn frequency
        is not positive (σ_ω too large for the Gaussian model of Eq. A1).
    """
    rng = _as_rng(rng)
    f, phi = _true_modes(frequencies_hz, shapes_m)
    k = int(replicates)
    if k < 1:
        raise ValueError("draw_noisy_modes: replicates must be at least 1")
    n_meas, n_modes = phi.shape
    s_om, s_phi = _noise_levels(phi, sigma_omega, expected_mac)

    z_om, z_phi, sign_scale, z_om2 = _standard_draws(rng, k, n_meas, n_modes, second_estimator)
    omega = 2.0 * np.pi * f
    om = omega + s_om * z_om
    om2 = omega + s_om * z_om2 if second_estimator else None
    for name, w in (("", om), (" (second estimator)", om2)):
        if w is not None and np.any(w <= 0):
            j, i = np.argwhere(w <= 0)[0]
            raise ValueError(
                f"draw_noisy_modes: replicate {j}, mode {i}{name}: a drawn frequency is not "
                f"positive (f_true = {f[i]:.6g} Hz, sigma_omega = {s_om[i]:.6g} rad/s); the "
                "Gaussian model of Eq. A1 needs sigma_omega much smaller than omega"
            )
    shapes = phi[None] + s_phi[None, None, :] * z_phi
    if random_scale:
        shapes = shapes * sign_scale[:, None, :]

    out: list[tuple[np.ndarray, ...]] = []
    for j in range(k):
        item: tuple[np.ndarray, ...] = (om[j] / (2.0 * np.pi), shapes[j])
        if second_estimator:
            item = item + (om2[j] / (2.0 * np.pi),)
        out.append(item)
    return out


def _true_modes(frequencies_hz: np.ndarray, shapes_m: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The true modes as ``f (n_modes,)`` and ``phi (n_meas, n_modes)``, checked."""
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    phi = np.asarray(shapes_m, dtype=float)
    if phi.ndim == 1:
        phi = phi[:, None]
    if f.ndim != 1 or phi.ndim != 2 or phi.shape[1] != f.size:
        raise ValueError(
            f"draw_noisy_modes: shapes_m has shape {phi.shape}, expected (n_meas, {f.size})"
        )
    if not (np.all(np.isfinite(f)) and np.all(f > 0)):
        raise ValueError("draw_noisy_modes: true frequencies must be finite and positive")
    return f, phi


def _noise_levels(phi: np.ndarray, sigma_omega: float | np.ndarray | None,
                  expected_mac: float | np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """σ_ω (rad/s) and σ_φ (Eq. A2 on the true shapes ``phi``) per mode, each ``(n_modes,)``."""
    n_modes = phi.shape[1]
    s_om = np.zeros(n_modes) if sigma_omega is None else np.broadcast_to(
        np.asarray(sigma_omega, dtype=float), (n_modes,))
    if not np.all(np.isfinite(s_om)) or np.any(s_om < 0):
        raise ValueError("draw_noisy_modes: sigma_omega must be finite and non-negative")
    if expected_mac is None:
        s_phi = np.zeros(n_modes)
    else:
        s_phi = np.sqrt(shape_variance(phi, expected_mac))
    return s_om, s_phi


def _standard_draws(rng: np.random.Generator, k: int, n_meas: int, n_modes: int,
                    second_estimator: bool) -> tuple[np.ndarray, ...]:
    """The random stream of :func:`draw_noisy_modes`, in its fixed layout.

    Returns
    -------
    z_om : ndarray, shape (k, n_modes)
        Standard normal frequency draws.
    z_phi : ndarray, shape (k, n_meas, n_modes)
        Standard normal shape draws.
    sign_scale : ndarray, shape (k, n_modes)
        A random sign times a log-uniform scale in :data:`SCALE_RANGE`.
    z_om2 : ndarray, shape (k, n_modes), or None
        The second estimator's frequency draws (drawn last, so that the others
        do not depend on ``second_estimator``).
    """
    z_om = rng.standard_normal((k, n_modes))
    z_phi = rng.standard_normal((k, n_meas, n_modes))
    sign = rng.choice(np.array([-1.0, 1.0]), size=(k, n_modes))
    log_lo, log_hi = np.log(SCALE_RANGE[0]), np.log(SCALE_RANGE[1])
    scale = np.exp(rng.uniform(log_lo, log_hi, size=(k, n_modes)))
    z_om2 = rng.standard_normal((k, n_modes)) if second_estimator else None
    return z_om, z_phi, sign * scale, z_om2


def _truth_vector(
    model: ParametricModel, truth: Mapping[str, float] | Sequence[float] | np.ndarray | None
) -> np.ndarray:
    """Full parameter vector from a {name: value} subset, an array, or None (initial)."""
    if truth is None:
        return model.initial
    if isinstance(truth, Mapping):
        try:
            p = model.vector(truth)
        except ModelError as exc:
            raise ValueError(f"simulate: truth names {exc}") from None
        return model.check_p(p)
    return model.check_p(truth)


def _sensor_dofs(measured_dofs: Sequence[int] | np.ndarray, n: int) -> np.ndarray:
    """The sensors' global DOF indices ``(n_meas,)``, checked against ``n`` DOFs."""
    dofs = np.atleast_1d(np.asarray(measured_dofs))
    if dofs.ndim != 1 or dofs.size == 0 or dofs.dtype.kind not in "iu":
        raise ValueError("simulate: measured_dofs must be a non-empty 1-D array of integers")
    if np.any((dofs < 0) | (dofs >= n)):
        bad = int(dofs[(dofs < 0) | (dofs >= n)][0])
        raise ValueError(f"simulate: measured DOF {bad} is out of range for {n} DOFs")
    if len(set(dofs.tolist())) != dofs.size:
        raise ValueError("simulate: a measured DOF is listed twice")
    return dofs


def _extra(mat: sp.spmatrix | np.ndarray | None, n: int, name: str) -> sp.csr_matrix | None:
    if mat is None:
        return None
    out = sp.csr_matrix(mat, dtype=float)
    if out.shape != (n, n):
        raise ValueError(f"simulate: {name} has shape {out.shape}, expected {(n, n)}")
    return out


@dataclass(frozen=True)
class SimulateOptions(Options):
    """The noise and the truth model of :func:`simulate`; each field is also its keyword.

    An :class:`~bayesupdate.options.Options`: :meth:`with_changes`, one TypeError line
    for an unknown name.

    Attributes
    ----------
    sigma_omega : float or None
        Frequency noise σ_ω, rad/s (Eq. A1); None for exact frequencies.
    expected_mac : float or None
        E[MAC] of the shape noise (Eq. A2); None for exact shapes.
    replicates : int
        Number of independent replicate tests.
    second_estimator : bool
        Also draw a second frequency estimate per replicate (independent noise,
        same σ_ω), stored in ``meta["frequencies_hz_estimator2"]``.
    random_scale : bool
        Random sign and log-uniform scale in [0.5, 2] for every shape.
    extra_stiffness, extra_mass : sparse matrix, shape (n_dof, n_dof), or None
        Hidden effect added to the truth model only (see :func:`simulate`).
    """

    sigma_omega: float | None = None
    expected_mac: float | None = None
    replicates: int = field(default=1, metadata={"help": "number of test files"})
    second_estimator: bool = field(default=False, metadata={
        "help": "also draw a second estimator's frequencies (Appendix)"})
    random_scale: bool = True
    extra_stiffness: sp.spmatrix | np.ndarray | None = None
    extra_mass: sp.spmatrix | np.ndarray | None = None

    #: The function the options belong to, for error messages.
    owner = "simulate()"


def seen_modes(K, M, dofs: np.ndarray, n_modes: int
               ) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The lowest ``n_modes`` flexible modes that move at the sensors.

    A mode whose shape at the sensors is zero to round-off (norm at most
    :data:`~bayesupdate.measured.modes.UNSEEN_RATIO` of its largest entry; an
    out-of-plane mode of a frame measured in its plane) is not what a modal test
    identifies; it is skipped, and more modes are solved for until ``n_modes``
    seen ones are found.

    Returns
    -------
    f_hz : ndarray, shape (n_modes,)
    shapes : ndarray, shape (n_meas, n_modes)
        Mass-normalized, at the sensors.
    unseen : list of int
        1-based indices (among the flexible modes) of the skipped modes.
    """
    # imported here so that the test-data package (TestModes, file I/O) does not
    # depend on the modal package at import time
    from ..modal.eigen import FewerModesError, solve_modes
    from .modes import UNSEEN_RATIO

    def solved(k: int):
        sol = solve_modes(K, M, k, dense_threshold=DENSE_MAX_DOF)
        at = sol.shapes[dofs, :]
        return sol, at, np.linalg.norm(at, axis=0) > UNSEEN_RATIO * np.abs(sol.shapes).max(axis=0)

    k = n_modes
    sol, at, seen = solved(k)  # FewerModesError here: the model has fewer modes than asked
    top = K.shape[0]  # an upper bound of the flexible modes, lowered when solve_modes says so
    while np.count_nonzero(seen) < n_modes and k < top - 1:
        more = min(top - 1, max(2 * k, k + n_modes - int(np.count_nonzero(seen))))
        try:
            sol, at, seen = solved(more)
            k = more
        except FewerModesError:
            top = more  # more than the model has: try one fewer
            if more - k <= 1:
                break
    keep = np.flatnonzero(seen)[:n_modes]
    if keep.size < n_modes:
        raise InputError(f"the sensors see only {keep.size} of the model's {k} lowest flexible "
                         f"modes, {n_modes} requested: measure more DOFs or ask for fewer modes")
    unseen = [int(j) + 1 for j in np.flatnonzero(~seen) if j < keep[-1]]
    return sol.frequencies_hz[keep], at[:, keep], unseen


def simulate(
    model: ParametricModel,
    measured_dofs: Sequence[int] | np.ndarray,
    n_modes: int,
    options: SimulateOptions | None = None,
    *,
    truth: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
    rng: np.random.Generator | int,
    **changes: Any,
) -> list[TestModes]:
    """Synthetic test data from a parametric model at a known truth.

    The truth model K(p_true) + ``extra_stiffness``, M(p_true) + ``extra_mass`` is
    eigen-solved with :func:`bayesupdate.modal.eigen.solve_modes` (dense
    ``scipy.linalg.eigh`` up to 2000 DOFs, shift-invert Lanczos beyond; rigid-body
    modes, |λ| < 1e-6 of the largest computed eigenvalue, are skipped).  The
    lowest ``n_modes`` flexible modes that move at the sensors (:func:`seen_modes`:
    one whose shape there is zero to round-off, such as an out-of-plane mode of a
    frame measured in its plane, is skipped and listed in ``meta["unseen_modes"]``),
    mass-normalized, restricted to the measured DOFs, are passed to
    :func:`draw_noisy_modes`.

    The hidden-effect hook: ``extra_stiffness`` / ``extra_mass`` are sparse
    ``(n_dof, n_dof)`` matrices added to the truth model only (a joint
    compliance, an unmodelled mass, a support spring, a local stiffness loss),
    so that the data contain an effect that no parameter of ``model`` can
    represent.  The discovery workflow builds them.

    Parameters
    ----------
    model : ParametricModel
        The model; K(p) and M(p) are evaluated at the truth.
    measured_dofs : array of int, shape (n_meas,)
        Global (0-based) model DOF indices of the sensors, distinct.
    n_modes : int
        Number of flexible modes to keep.
    options : SimulateOptions, optional
        The noise, the replicates and the hidden effect (default
        :class:`SimulateOptions`(): one replicate of exact data).
    truth : dict or ndarray or None
        True parameter values: ``{name: value}`` (names not given stay at their
        initial values), a full vector ``(n_p,)``, or None for the initial values.
    rng : numpy.random.Generator or int
        Random generator (or a seed).
    **changes
        Fields of :class:`SimulateOptions` to change (``sigma_omega=0.34``,
        ``expected_mac=0.999``, ``replicates=5``, ...).

    Returns
    -------
    list of TestModes
        One per replicate, with ``sigma_omega`` and ``expected_mac`` set to the
        noise used, and ``meta`` holding ``"truth"`` ({name: value}),
        ``"replicate"`` (index), ``"frequencies_hz_true"`` (n_modes,),
        ``"shapes_true"`` (n_meas, n_modes; mass-normalized),
        ``"hidden_effect"`` (bool) and, with ``second_estimator``,
        ``"frequencies_hz_estimator2"`` (n_modes,).
    """
    opts = (options or SimulateOptions()).with_changes(changes)
    sigma_omega, expected_mac = opts.sigma_omega, opts.expected_mac
    p = _truth_vector(model, truth)
    n = model.n_dof
    dofs = _sensor_dofs(measured_dofs, n)

    K = model.stiffness(p)
    M = model.mass(p)
    dk = _extra(opts.extra_stiffness, n, "extra_stiffness")
    dm = _extra(opts.extra_mass, n, "extra_mass")
    if dk is not None:
        K = K + dk
    if dm is not None:
        M = M + dm
    f_true, phi_true, unseen = seen_modes(K, M, dofs, int(n_modes))

    draws = draw_noisy_modes(
        f_true, phi_true, sigma_omega=sigma_omega, expected_mac=expected_mac, rng=rng,
        replicates=opts.replicates, random_scale=opts.random_scale,
        second_estimator=opts.second_estimator,
    )
    truth_dict = {name: float(v) for name, v in zip(model.names, p)}
    out = []
    for j, draw in enumerate(draws):
        meta = {
            "truth": dict(truth_dict),
            "replicate": j,
            "frequencies_hz_true": f_true.copy(),
            "shapes_true": phi_true.copy(),
            "hidden_effect": dk is not None or dm is not None,
            "unseen_modes": unseen,
        }
        if opts.second_estimator:
            meta["frequencies_hz_estimator2"] = draw[2]
        out.append(TestModes(
            frequencies_hz=draw[0], shapes=draw[1], dofs=dofs, sigma_omega=sigma_omega,
            expected_mac=expected_mac, meta=meta,
        ))
    return out
