"""Covariance models of the test data (the paper's Appendix, Eqs. A1–A3).

Plain array functions: frequencies and mode shapes in, variances out.

* :func:`frequency_covariance` — Eq. A1, the variance of ω² when ω ~ N(ω_E, σ_ω²).
* :func:`shape_variance` — Eq. A2, the isotropic mode-shape variance σ_φ² that
  corresponds to an expected MAC.
* :func:`expected_mac` — Eq. A3, E[MAC] from k replicate shape estimates.
* :func:`sigma_omega_from_estimators` — the Appendix procedure: σ_ω from the
  differences of two frequency estimators applied to the same FRFs.
* :func:`mac_expectation` — not in the paper: the exact E[MAC] produced by
  isotropic Gaussian shape noise, against the true shape or (A3) against the
  mean of k replicates.  It quantifies how far A2 and A3 are consistent.

What E[MAC] means, and how far A2 and A3 agree
----------------------------------------------
Let φ̃ = φ + e with e ~ N(0, σ² I) over the N_m measured DOFs and
MAC(φ̃, φ) = (φ̃ᵀφ)² / (φ̃ᵀφ̃ φᵀφ).  In a frame whose first axis is φ, MAC is
X / (X + S) with X/σ² a non-central χ²₁(λ) and S/σ² a χ²_{N_m−1}, λ = φᵀφ/σ²,
so MAC has a non-central beta distribution and, exactly,

    1 − E[MAC] = ((N_m − 1)/N_m) · ₁F₁(1; N_m/2 + 1; −λ/2)
               = ε (1 − ε (N_m − 2)/(N_m − 1)) + O(ε³),   ε = (N_m − 1) σ²/φᵀφ.

Eq. A2 is the first-order inversion σ² = ε φᵀφ/(N_m − 1) of this relation, so
shapes drawn with A2 noise have E[MAC against the truth] = E[MAC] up to a
relative error ε (N_m − 2)/(N_m − 1) in 1 − E[MAC]: 8·10⁻⁴ for E[MAC] = 0.999
and N_m = 7, but 8 % for E[MAC] = 0.9 and N_m = 10, and 1 − E[MAC] = 0.335
instead of 0.5 for E[MAC] = 0.5 and N_m = 20.

Eq. A3 does not compare with the truth but with the mean φ̄ of the k replicates,
which carries part of the noise.  Given φ̄, φ^(j) − φ̄ is independent of φ̄ with
variance σ²(1 − 1/k), so the same formula holds conditionally and, to first
order, 1 − E[A3] = (1 − 1/k)(1 − E[MAC against the truth]).  A3 therefore reads
too high a MAC (too little noise) by the factor (1 − 1/k) in 1 − E[MAC]: half the
noise for k = 2, 10 % low for k = 10, and it converges to the A2 value as k → ∞.
:func:`expected_mac` offers ``bias_correction=True`` to undo that factor.  The
sign/scale alignment that A3 needs (see :func:`expected_mac`) changes 1 − E[A3]
only by a relative O(ε) (−0.08 % at E[MAC] = 0.99, N_m = 7, k = 2, measured).
"""

from __future__ import annotations

import numpy as np
from scipy import special, stats

__all__ = [
    "frequency_covariance",
    "shape_variance",
    "expected_mac",
    "align_replicates",
    "sigma_omega_from_estimators",
    "mac_expectation",
]


def _as_modes(phi: np.ndarray, name: str) -> np.ndarray:
    phi = np.asarray(phi, dtype=float)
    if phi.ndim == 1:
        phi = phi[:, None]
    if phi.ndim != 2:
        raise ValueError(f"{name} must have shape (n_meas, n_modes), got {phi.shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError(f"{name} contains NaN or inf")
    return phi


def frequency_covariance(omega: np.ndarray, sigma_omega: float | np.ndarray) -> np.ndarray:
    """Variance of the test eigenvalues ω², the diagonal of Q_ω² (Eq. A1).

    Q_ω² = 4 σ_ω² Ω² + 2 (σ_ω²)² I with Ω² = diag(ω_E²).  This is the exact
    variance of ω² when ω ~ N(ω_E, σ_ω²): with ω = ω_E + z,
    ω² = ω_E² + 2 ω_E z + z², the two terms are uncorrelated and
    Var(z²) = 2 σ_ω⁴.  (The mean of ω² is ω_E² + σ_ω², not ω_E².)

    Parameters
    ----------
    omega : ndarray, shape (n_modes,)
        Test circular frequencies ω_E, rad/s.
    sigma_omega : float or ndarray, shape (n_modes,)
        Standard deviation σ_ω of the frequency estimates, rad/s.

    Returns
    -------
    ndarray, shape (n_modes,)
        Var(ω²) per mode, (rad/s)⁴.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    s2 = np.asarray(sigma_omega, dtype=float) ** 2
    if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(s2))):
        raise ValueError("frequency_covariance: omega and sigma_omega must be finite")
    if np.any(np.asarray(sigma_omega) < 0):
        raise ValueError("frequency_covariance: sigma_omega must be non-negative")
    return 4.0 * s2 * omega**2 + 2.0 * s2**2


def shape_variance(phi_m: np.ndarray, expected_mac: float | np.ndarray) -> np.ndarray:
    """Isotropic mode-shape variance σ_φ² per mode, Q_φm = σ_φ² I (Eq. A2).

    σ_φ² = (1 − E[MAC]) φ_mᵀφ_m / (N_m − 1).  This is the first-order
    (small-noise) relation between isotropic Gaussian noise on φ_m and the
    expected MAC between a noisy shape and the noise-free one; see the module
    docstring and :func:`mac_expectation` for the exact relation.  The variance
    scales with φ_mᵀφ_m, so it is in the units (and the scale) of ``phi_m``.

    Parameters
    ----------
    phi_m : ndarray, shape (n_meas, n_modes)
        Mode shapes at the N_m = n_meas measured DOFs (a 1-D array is one mode).
    expected_mac : float or ndarray, shape (n_modes,)
        E[MAC] per mode, in (0, 1].

    Returns
    -------
    ndarray, shape (n_modes,)
        σ_φ² per mode.
    """
    phi = _as_modes(phi_m, "phi_m")
    n_m = phi.shape[0]
    if n_m < 2:
        raise ValueError("shape_variance: Eq. A2 needs at least two measured DOFs")
    emac = np.broadcast_to(np.asarray(expected_mac, dtype=float), (phi.shape[1],))
    if np.any(~np.isfinite(emac)) or np.any(emac <= 0) or np.any(emac > 1):
        raise ValueError("shape_variance: expected_mac must lie in (0, 1]")
    return (1.0 - emac) * np.sum(phi**2, axis=0) / (n_m - 1)


def align_replicates(replicates: np.ndarray) -> np.ndarray:
    """Scale and sign of every replicate fitted by least squares to the first.

    For each mode, replicate j is multiplied by
    α_j = φ^(j)ᵀφ^(1) / φ^(j)ᵀφ^(j), the minimizer of ‖α φ^(j) − φ^(1)‖².

    Parameters
    ----------
    replicates : ndarray, shape (k, n_meas, n_modes)
        k replicate estimates of the same modes, any sign and scale.

    Returns
    -------
    ndarray, shape (k, n_meas, n_modes)
        The aligned replicates (the first one unchanged).
    """
    x = np.asarray(replicates, dtype=float)
    ref = x[0]
    num = np.einsum("kmi,mi->ki", x, ref)
    den = np.einsum("kmi,kmi->ki", x, x)
    if np.any(den == 0):
        raise ValueError("align_replicates: a replicate mode shape is all zeros")
    bad = np.argwhere(num == 0)
    if bad.size:
        j, i = bad[0]
        raise ValueError(
            f"align_replicates: replicate {j} of mode {i} is orthogonal to the first "
            "replicate; the mode identity is lost"
        )
    return x * (num / den)[:, None, :]


def expected_mac(replicates: np.ndarray, *, bias_correction: bool = False) -> np.ndarray:
    """Expected MAC from k replicate mode-shape sets (Eq. A3).

    E[MAC_i] = (1/k) Σ_j (φ_i^(j)ᵀ φ̄_i)² / ((φ_i^(j)ᵀ φ_i^(j)) (φ̄_iᵀ φ̄_i)),
    φ̄_i = (1/k) Σ_j φ_i^(j).

    Each MAC is invariant to the sign and scale of φ^(j), but the mean φ̄ is
    not: averaging shapes of random sign (or very different scales) is
    meaningless.  Before averaging, every replicate is therefore aligned to the
    first one by the least-squares factor α_j = φ^(j)ᵀφ^(1)/φ^(j)ᵀφ^(j), which
    fixes both its sign and its scale (:func:`align_replicates`).

    Because φ̄ contains part of the noise, for isotropic noise of variance σ²
    1 − E[A3] ≈ (1 − 1/k)(1 − E[MAC against the truth]) (module docstring).

    Parameters
    ----------
    replicates : ndarray, shape (k, n_meas, n_modes)
        k ≥ 2 replicate estimates of the same modes at the same measured DOFs,
        columns in the same mode order (a 2-D ``(k, n_meas)`` array is one mode).
    bias_correction : bool
        If True, return 1 − (k/(k − 1))(1 − A3), the first-order estimate of the
        E[MAC] against the truth that Eq. A2 assumes.  Default False (the paper's
        Eq. A3 as written).

    Returns
    -------
    ndarray, shape (n_modes,)
        E[MAC] per mode.
    """
    x = np.asarray(replicates, dtype=float)
    if x.ndim == 2:
        x = x[:, :, None]
    if x.ndim != 3:
        raise ValueError(f"expected_mac: replicates must be (k, n_meas, n_modes), got {x.shape}")
    k = x.shape[0]
    if k < 2:
        raise ValueError("expected_mac: Eq. A3 needs at least two replicates")
    if not np.all(np.isfinite(x)):
        raise ValueError("expected_mac: replicates contain NaN or inf")
    x = align_replicates(x)
    mean = x.mean(axis=0)
    num = np.einsum("kmi,mi->ki", x, mean) ** 2
    den = np.einsum("kmi,kmi->ki", x, x) * np.sum(mean**2, axis=0)
    emac = np.mean(num / den, axis=0)
    if bias_correction:
        emac = 1.0 - (1.0 - emac) * k / (k - 1)
    return emac


def sigma_omega_from_estimators(
    f1_hz: np.ndarray, f2_hz: np.ndarray, *, remove_mean: bool = False
) -> float:
    """σ_ω from two frequency estimators fitted to the same FRFs (Appendix).

    With Δω_i = 2π (f1_i − f2_i) and independent errors of variance σ_ω² in
    each estimator, Var(Δω) = 2 σ_ω², so

        σ_ω² = Σ_i Δω_i² / (2 n)                 (``remove_mean=False``)
        σ_ω² = Σ_i (Δω_i − mean Δω)² / (2 (n − 1))   (``remove_mean=True``).

    Both are unbiased under their assumption; n σ_ω²_est / σ_ω² is χ²_n
    (χ²_{n−1}), a relative standard error of √(2/n) (√(2/(n−1))).

    The default keeps the mean difference.  The Appendix (and Eq. A1) model the
    errors as zero-mean; a constant offset between the two estimators means at
    least one of them is biased, which is a frequency error the weights should
    cover, not something to subtract.  It also keeps all n degrees of freedom,
    which matters for the dozen modes of a test.  Use ``remove_mean=True`` when
    the offset is known to be a harmless convention (for example a different
    damping definition shifting every frequency).

    Two estimators fitted to the *same* FRFs share the measurement noise, so
    their errors are positively correlated and the difference understates σ_ω;
    it measures the estimator (curve-fit) scatter, as in the paper.

    Parameters
    ----------
    f1_hz, f2_hz : ndarray, shape (n_modes,)
        The two sets of frequency estimates of the same modes, Hz.
    remove_mean : bool
        Subtract the mean difference (see above).  Default False.

    Returns
    -------
    float
        σ_ω, rad/s.
    """
    f1 = np.atleast_1d(np.asarray(f1_hz, dtype=float))
    f2 = np.atleast_1d(np.asarray(f2_hz, dtype=float))
    if f1.shape != f2.shape or f1.ndim != 1:
        raise ValueError(
            f"sigma_omega_from_estimators: the two frequency sets have shapes {f1.shape} "
            f"and {f2.shape}; they must be 1-D lists of the same modes"
        )
    if not (np.all(np.isfinite(f1)) and np.all(np.isfinite(f2))):
        raise ValueError("sigma_omega_from_estimators: frequencies must be finite")
    d = 2.0 * np.pi * (f1 - f2)
    n = d.size
    if remove_mean:
        if n < 2:
            raise ValueError("sigma_omega_from_estimators: remove_mean needs two modes or more")
        var = np.sum((d - d.mean()) ** 2) / (2.0 * (n - 1))
    else:
        if n < 1:
            raise ValueError("sigma_omega_from_estimators: no frequencies given")
        var = np.sum(d**2) / (2.0 * n)
    return float(np.sqrt(var))


# Gauss–Legendre rule in probability space for the outer expectation over |φ̄|².
_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)
_GL_U, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W


def _one_minus_mac(norm2: np.ndarray, var: float | np.ndarray, n_m: int) -> np.ndarray:
    """1 − E[MAC(φ + e, φ)], e ~ N(0, var I), for φᵀφ = norm2 (exact)."""
    return (n_m - 1) / n_m * special.hyp1f1(1.0, n_m / 2.0 + 1.0, -norm2 / (2.0 * var))


def mac_expectation(
    phi_m: np.ndarray, variance: float | np.ndarray, *, replicates: int | None = None
) -> np.ndarray:
    """Exact expected MAC produced by isotropic Gaussian mode-shape noise.

    Not an equation of the paper: the exact counterpart of Eqs. A2/A3 (module
    docstring).  Noise e ~ N(0, σ² I) on every replicate of φ_m.

    * ``replicates=None``: E[MAC(φ_m + e, φ_m)] against the true shape,
      1 − ((N_m − 1)/N_m) ₁F₁(1; N_m/2 + 1; −φ_mᵀφ_m/(2σ²)) (non-central beta).
    * ``replicates=k``: the expectation of Eq. A3 for k replicates of the same
      scale (no sign/scale alignment).  Given the mean φ̄, φ^(j) − φ̄ is
      independent of φ̄ with variance σ²(1 − 1/k), so the formula above holds
      with φ̄ᵀφ̄ and σ²(1 − 1/k); k φ̄ᵀφ̄/σ² is non-central χ²_{N_m}(k φ_mᵀφ_m/σ²)
      and the outer expectation is a 48-point Gauss–Legendre rule in
      probability space (a normal approximation beyond a non-centrality of 10⁶).

    Parameters
    ----------
    phi_m : ndarray, shape (n_meas, n_modes)
        True mode shapes at the measured DOFs (a 1-D array is one mode).
    variance : float or ndarray, shape (n_modes,)
        σ² of the noise on each component, in the units of ``phi_m`` squared.
    replicates : int or None
        Number k ≥ 2 of replicates for the A3 expectation; None for the MAC
        against the truth.

    Returns
    -------
    ndarray, shape (n_modes,)
        E[MAC] per mode.
    """
    phi = _as_modes(phi_m, "phi_m")
    n_m = phi.shape[0]
    norm2 = np.sum(phi**2, axis=0)
    var = np.broadcast_to(np.asarray(variance, dtype=float), norm2.shape)
    if np.any(var < 0) or not np.all(np.isfinite(var)):
        raise ValueError("mac_expectation: variance must be finite and non-negative")
    out = np.ones_like(norm2)
    noisy = var > 0
    if replicates is None:
        out[noisy] = 1.0 - _one_minus_mac(norm2[noisy], var[noisy], n_m)
        return out
    k = int(replicates)
    if k < 2:
        raise ValueError("mac_expectation: replicates must be at least 2")
    for i in np.flatnonzero(noisy):
        s2 = var[i]
        nc = k * norm2[i] / s2
        if nc <= 1e6:
            q = stats.ncx2.ppf(_GL_U, n_m, nc)
        else:
            q = (n_m + nc) + np.sqrt(2.0 * (n_m + 2.0 * nc)) * stats.norm.ppf(_GL_U)
        out[i] = 1.0 - np.sum(_GL_W * _one_minus_mac(q * s2 / k, s2 * (1.0 - 1.0 / k), n_m))
    return out
