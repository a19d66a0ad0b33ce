"""Appendix covariance models: Eq. A1 (frequencies), A2/A3 (shapes), two estimators.

Monte Carlo tolerances are stated in standard errors (SE) computed from the
samples themselves; with the fixed seed of the ``rng`` fixture every test is
deterministic, and the tolerances are chosen so that a correct implementation
would fail with a probability well below 1e-4 for any seed.
"""

import numpy as np
import pytest
from scipy import stats

from bayesupdate.measured import (
    align_replicates,
    draw_noisy_modes,
    expected_mac,
    frequency_covariance,
    mac_expectation,
    shape_variance,
    sigma_omega_from_estimators,
)

SIGMA_APPENDIX = np.sqrt(0.1140)  # rad/s, the paper's σ_ω


def _mac(x, ref):
    """MAC of every row of x (k, n) with ref (n,)."""
    return (x @ ref) ** 2 / (np.sum(x * x, axis=1) * (ref @ ref))


# --------------------------------------------------------------------- Eq. A1
def test_a1_hand_value():
    # 4 * 0.25 * 100 + 2 * 0.25**2 = 100.125
    np.testing.assert_allclose(frequency_covariance([10.0], 0.5), [100.125], rtol=1e-15)
    np.testing.assert_allclose(frequency_covariance([3.0, 4.0], 0.0), [0.0, 0.0])


def test_a1_rejects_negative_sigma():
    with pytest.raises(ValueError, match="non-negative"):
        frequency_covariance([10.0], -0.1)


def test_a1_is_exact_variance_of_omega_squared(rng):
    """Var(ω²) under ω ~ N(ω_E, σ²) equals A1 within 3 % (10^5 draws).

    The relative SE of a sample variance of n draws is √((μ4/σ⁴ − 1)/n): √(2/n) =
    0.45 % when ω² is nearly Gaussian (ω_E ≫ σ), 0.67 % at ω_E = 2σ where ω² is
    skewed (excess kurtosis 2.5).  3 % is therefore at least 4.4 SE; the test
    also asserts that from the samples.  At ω_E = 2σ the 2σ⁴ term is 11 % of the
    variance, so dropping it would fail by more than 10 SE (checked below).
    """
    n = 100_000
    s = SIGMA_APPENDIX
    omega_e = np.array([2.0 * s, 10.0 * s, 100.0 * s])
    w = omega_e + s * rng.standard_normal((n, omega_e.size))
    y = w**2
    var = y.var(axis=0, ddof=1)
    m4 = np.mean((y - y.mean(axis=0)) ** 4, axis=0)
    se = np.sqrt((m4 - var**2) / n)
    a1 = frequency_covariance(omega_e, s)
    assert np.all(0.03 * a1 >= 4.0 * se)
    np.testing.assert_allclose(var, a1, rtol=0.03)
    assert np.all(np.abs(var - a1) < 4.0 * se)
    naive = 4 * s**2 * omega_e[0] ** 2
    assert abs(var[0] - naive) > 10 * se[0]


# --------------------------------------------------------------------- Eq. A2
def test_a2_value_and_scaling():
    phi = np.array([[1.0, 0.0], [2.0, 1.0], [2.0, -1.0]])  # |φ|² = 9 and 2, N_m = 3
    np.testing.assert_allclose(shape_variance(phi, 0.99), [0.01 * 9 / 2, 0.01 * 2 / 2])
    np.testing.assert_allclose(shape_variance(phi, [0.9, 1.0]), [0.1 * 9 / 2, 0.0])
    # σ_φ² scales with the shape scale squared.
    np.testing.assert_allclose(shape_variance(3.0 * phi, 0.99), 9.0 * shape_variance(phi, 0.99))
    assert shape_variance(phi[:, 0], 0.99).shape == (1,)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, np.nan])
def test_a2_rejects_expected_mac_outside_unit_interval(bad):
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        shape_variance(np.ones((4, 1)), bad)


def test_a2_needs_two_measured_dofs():
    with pytest.raises(ValueError, match="two measured DOFs"):
        shape_variance(np.ones((1, 2)), 0.99)


# --------------------------------------------- exact E[MAC] (not in the paper)
def test_mac_expectation_closed_forms():
    # N_m = 2: ₁F₁(1; 2; −x) = (1 − e^{−x})/x, so 1 − E = (1 − e^{−x})/(2x), x = λ/2.
    phi = np.array([[3.0], [4.0]])  # |φ|² = 25
    for var in (0.1, 1.0, 10.0, 100.0):
        x = 25.0 / (2 * var)
        np.testing.assert_allclose(
            1 - mac_expectation(phi, var), (1 - np.exp(-x)) / (2 * x), rtol=1e-12)
    # Small noise: 1 − E = ε (1 − ε (N−2)/(N−1)) + O(ε³), ε = (N−1) σ²/|φ|².
    phi = np.linspace(1.0, 2.0, 10)[:, None]
    eps = 1e-3
    var = eps * np.sum(phi**2) / 9
    np.testing.assert_allclose(1 - mac_expectation(phi, var), eps * (1 - eps * 8 / 9), rtol=1e-5)
    assert mac_expectation(phi, 0.0)[0] == 1.0


def test_a2_noise_gives_mac_against_truth_only_to_first_order(rng):
    """A2 noise: E[MAC with the truth] = E[MAC] to first order in 1 − E[MAC].

    20000 draws; SE from the sample.  At E[MAC] = 0.999 the exact value is
    within 4 SE of the target (the second-order term is 0.09 % of 1 − E[MAC]);
    at E[MAC] = 0.9 with N_m = 10 the exact value (1 − E = 0.0917) is 8 % away
    from the target, and the samples resolve that.
    """
    n = 20_000
    phi = rng.standard_normal(10)
    for target in (0.999, 0.9):
        var = shape_variance(phi, target)[0]
        x = phi + np.sqrt(var) * rng.standard_normal((n, phi.size))
        mac = _mac(x, phi)
        se = mac.std(ddof=1) / np.sqrt(n)
        exact = mac_expectation(phi, var)[0]
        assert abs(mac.mean() - exact) < 4 * se
        if target == 0.999:
            assert abs(mac.mean() - target) < 4 * se
        else:
            assert abs(mac.mean() - target) > 20 * se
            np.testing.assert_allclose(1 - exact, 0.0917, atol=5e-4)


def test_mac_expectation_for_replicates_matches_monte_carlo(rng):
    """E[A3] for k replicates (unaligned mean) from the exact formula vs 20000 sets."""
    n_sets, k, n_m = 20_000, 3, 7
    phi = rng.standard_normal(n_m)
    var = shape_variance(phi, 0.95)[0]
    x = phi + np.sqrt(var) * rng.standard_normal((n_sets, k, n_m))
    mean = x.mean(axis=1)
    mac = np.einsum("skn,sn->sk", x, mean) ** 2 / (
        np.sum(x * x, axis=2) * np.sum(mean * mean, axis=1)[:, None])
    per_set = mac.mean(axis=1)
    se = per_set.std(ddof=1) / np.sqrt(n_sets)
    assert abs(per_set.mean() - mac_expectation(phi, var, replicates=k)[0]) < 4 * se


# --------------------------------------------------------------------- Eq. A3
def test_a3_aligns_sign_and_scale(rng):
    phi = rng.standard_normal((8, 3))
    factors = np.array([1.0, -0.5, 2.0, -1.7])[:, None, None] * np.array([1.0, -1.0, 3.0])
    reps = factors * phi[None]
    np.testing.assert_allclose(expected_mac(reps), 1.0, rtol=0, atol=1e-14)
    aligned = align_replicates(reps)
    np.testing.assert_allclose(aligned, np.broadcast_to(reps[0], reps.shape), atol=1e-14)
    # (φ, −φ): the plain mean is zero, so A3 without alignment would be 0/0.
    pair = np.stack([phi, -phi])
    assert np.all(pair.mean(axis=0) == 0)
    np.testing.assert_allclose(expected_mac(pair), 1.0, rtol=0, atol=1e-14)


def test_a3_needs_two_replicates():
    with pytest.raises(ValueError, match="two replicates"):
        expected_mac(np.ones((1, 4, 2)))


def test_a3_orthogonal_replicate_is_refused():
    reps = np.array([[[1.0], [0.0]], [[0.0], [1.0]]])
    with pytest.raises(ValueError, match="orthogonal"):
        expected_mac(reps)


def test_a3_gives_back_the_expected_mac_of_a2_noise(rng):
    """k = 1000 replicates drawn with A2 noise (random sign and scale) give E[MAC] back.

    SE: per mode, std of the k individual MACs (with the aligned mean) / √k,
    combined over the 4 modes; that is about 0.8 % of 1 − E[MAC].  The expected
    bias of A3, (1/k) + ε (N_m − 2)/(N_m − 1) relative in 1 − E[MAC], is 0.2 %,
    a quarter of an SE, so A3 agrees with the target within Monte Carlo error.
    """
    k, n_m, target = 1000, 10, 0.999
    phi = rng.standard_normal((n_m, 4))
    freqs = np.array([3.0, 7.0, 11.0, 17.0])
    draws = draw_noisy_modes(freqs, phi, sigma_omega=None, expected_mac=target, rng=rng,
                             replicates=k)
    reps = np.stack([s for _, s in draws])
    a3 = expected_mac(reps)
    aligned = align_replicates(reps)
    mean = aligned.mean(axis=0)
    se_modes = [_mac(aligned[:, :, i], mean[:, i]).std(ddof=1) / np.sqrt(k) for i in range(4)]
    se = np.sqrt(np.sum(np.square(se_modes))) / 4
    assert 0.2e-2 * (1 - target) < 0.5 * se
    assert abs(np.mean(a3) - target) < 4 * se
    corrected = expected_mac(reps, bias_correction=True)
    assert abs(np.mean(corrected) - target) < 4 * se


def test_a3_with_few_replicates_underestimates_the_noise(rng):
    """With k = 2, 1 − E[A3] ≈ (1 − 1/k)(1 − E[MAC]): half the noise A2 assumed.

    8000 independent pairs (2 modes, N_m = 7, E[MAC] = 0.99) drawn with random
    sign and scale: the mean of 1 − A3 is within 4 SE (SE from the spread over
    pairs) of the exact expectation for unaligned replicates (the least-squares
    alignment changes it by well under 1 SE here) and more than 50 SE from the
    1 − E[MAC] the data were drawn with.  The first-order factor k/(k − 1)
    (``bias_correction``) restores 1 − E[MAC] to within 1 %.
    """
    k, n_sets, n_m, target = 2, 8000, 7, 0.99
    phi = rng.standard_normal((n_m, 2))
    draws = draw_noisy_modes(np.array([4.0, 9.0]), phi, sigma_omega=None,
                             expected_mac=target, rng=rng, replicates=k * n_sets)
    reps = np.stack([s for _, s in draws]).reshape(n_sets, k, n_m, 2)
    one_minus = np.array([1 - expected_mac(r) for r in reps])  # (n_sets, 2)
    se = one_minus.std(axis=0, ddof=1) / np.sqrt(n_sets)
    exact = 1 - mac_expectation(phi, shape_variance(phi, target), replicates=k)
    assert np.all(np.abs(one_minus.mean(axis=0) - exact) < 4 * se)
    assert np.all(np.abs(one_minus.mean(axis=0) - (1 - target)) > 50 * se)
    np.testing.assert_allclose(k / (k - 1) * exact, 1 - target, rtol=0.01)
    corrected = 1 - expected_mac(reps[0], bias_correction=True)
    np.testing.assert_allclose(corrected, k / (k - 1) * one_minus[0], rtol=1e-12)


# ------------------------------------------------------------- two estimators
def test_two_estimators_hand_value():
    f1 = np.array([1.0, 2.0])
    f2 = np.array([1.0 + 1.0 / (2 * np.pi), 2.0])  # Δω = (−1, 0) rad/s
    assert sigma_omega_from_estimators(f1, f2) == pytest.approx(0.5)  # √(1/(2·2))
    # Mean removed: Δω − mean = (−1/2, 1/2), σ² = (1/2)/(2·1) = 1/4.
    assert sigma_omega_from_estimators(f1, f2, remove_mean=True) == pytest.approx(0.5)


def test_two_estimators_shape_mismatch():
    with pytest.raises(ValueError, match="same modes"):
        sigma_omega_from_estimators([1.0, 2.0], [1.0])


def test_two_estimators_recover_sigma_omega(rng):
    """The Appendix procedure recovers σ_ω² within its sampling error.

    2000 synthetic tests of 14 modes (as the paper's Table 4), each with a
    second estimator of independent N(0, σ_ω²) noise.  n σ̂²/σ² is χ²_n, so
    σ̂² has a relative SE of √(2/14) = 38 % per test; the mean over 2000 tests is
    within 4 SE (from the sample) of σ_ω², and a KS test against χ²_14 passes.
    """
    n_tests, n_modes = 2000, 14
    freqs = np.linspace(20.0, 200.0, n_modes)
    phi = np.ones((3, n_modes))
    draws = draw_noisy_modes(freqs, phi, sigma_omega=SIGMA_APPENDIX, expected_mac=None, rng=rng,
                             replicates=n_tests, second_estimator=True)
    s2 = np.array([sigma_omega_from_estimators(f1, f2) ** 2 for f1, _, f2 in draws])
    se = s2.std(ddof=1) / np.sqrt(n_tests)
    assert abs(s2.mean() - SIGMA_APPENDIX**2) < 4 * se
    np.testing.assert_allclose(se / SIGMA_APPENDIX**2, np.sqrt(2 / n_modes / n_tests), rtol=0.1)
    assert stats.kstest(n_modes * s2 / SIGMA_APPENDIX**2, stats.chi2(n_modes).cdf).pvalue > 1e-3


def test_two_estimators_offset(rng):
    """A constant offset b between estimators: kept by default, removed on request.

    Default: E[σ̂²] = σ² + b²/2 (the offset counts as error).  remove_mean: the
    (n − 1)-dof estimate is unbiased for σ² again.
    """
    n_tests, n_modes, sigma, b = 2000, 14, 0.3, 0.6  # b in rad/s
    freqs = np.linspace(20.0, 200.0, n_modes)
    draws = draw_noisy_modes(freqs, np.ones((3, n_modes)), sigma_omega=sigma, expected_mac=None,
                             rng=rng, replicates=n_tests, second_estimator=True)
    keep = np.array([sigma_omega_from_estimators(f1, f2 + b / (2 * np.pi)) ** 2
                     for f1, _, f2 in draws])
    rem = np.array([sigma_omega_from_estimators(f1, f2 + b / (2 * np.pi), remove_mean=True) ** 2
                    for f1, _, f2 in draws])
    for est, expect in ((keep, sigma**2 + b**2 / 2), (rem, sigma**2)):
        se = est.std(ddof=1) / np.sqrt(n_tests)
        assert abs(est.mean() - expect) < 4 * se
