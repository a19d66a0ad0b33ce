"""Synthetic test data: noise models, mode identity, reproducibility, `simulate`."""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from scipy import stats

from bayesupdate.fem.parametric import Parameter, ParametricModel
from bayesupdate.measured import (
    SimulateOptions,
    TestModes,
    appendix_noise,
    draw_noisy_modes,
    mac_expectation,
    shape_variance,
    simulate,
)

K_SPRING = 1000.0  # N/m
MASS = 2.0  # kg
N = 6


def _spring(n, i, j):
    """Stiffness pattern of a unit spring between DOFs i and j (j = None: to ground)."""
    k = sp.lil_matrix((n, n))
    k[i, i] += 1.0
    if j is not None:
        k[j, j] += 1.0
        k[i, j] -= 1.0
        k[j, i] -= 1.0
    return sp.csr_matrix(k)


def chain(n=N, fixed=True):
    """n masses in a line; spring j joins mass j−1 and j (spring 1 to ground if fixed).

    One multiplier parameter per spring, k1..kn (k2..kn when free).
    """
    springs = [(0, None)] if fixed else []
    springs += [(j, j - 1) for j in range(1, n)]
    dk = {}
    params = []
    for s, (i, j) in enumerate(springs, start=1 if fixed else 2):
        name = f"k{s}"
        params.append(Parameter(name, 1.0))
        dk[name] = K_SPRING * _spring(n, i, j)
    K = sum(dk.values())
    M = MASS * sp.identity(n, format="csr")
    return ParametricModel.from_matrices(K, M, params, dK=dk)


def mac(a, b):
    return (a @ b) ** 2 / ((a @ a) * (b @ b))


def fixed_free_chain_hz(n, k, m):
    """ω_r = 2 √(k/m) sin((2r − 1)π / (2(2n + 1))), r = 1..n (uniform fixed–free chain)."""
    r = np.arange(1, n + 1)
    return 2 * np.sqrt(k / m) * np.sin((2 * r - 1) * np.pi / (2 * (2 * n + 1))) / (2 * np.pi)


# ----------------------------------------------------------------- simulate
# The noise levels of studies/laplace_vs_mcmc.py (factors 0.1, 100) and
# studies/noise_coverage.py (levels 1, 10), both set by appendix_noise.
@pytest.mark.parametrize("factor, sigma2, emac", [
    (0.1, 0.01140, 0.9999),
    (1.0, 0.1140, 0.999),
    (10.0, 1.140, 0.99),
    (100.0, 11.40, 0.9),
])
def test_appendix_noise_scales_the_appendix_variances(factor, sigma2, emac):
    s, e = appendix_noise(factor)
    assert s**2 == pytest.approx(sigma2) and e == pytest.approx(emac)


def test_simulate_perfect_data_matches_closed_form(rng):
    model = chain()
    dofs = np.array([1, 3, 5])
    (test,) = simulate(model, dofs, 4, rng=rng, random_scale=False)
    assert isinstance(test, TestModes)
    np.testing.assert_allclose(test.frequencies_hz, fixed_free_chain_hz(N, K_SPRING, MASS)[:4],
                               rtol=1e-10)
    np.testing.assert_array_equal(test.dofs, dofs)
    assert test.perfect and test.shapes.shape == (3, 4)
    np.testing.assert_array_equal(test.shapes, test.meta["shapes_true"])
    assert test.meta["truth"] == {f"k{j}": 1.0 for j in range(1, N + 1)}
    assert test.meta["hidden_effect"] is False
    # Uniform stiffening by 1.21 raises every frequency by 1.1.
    (stiff,) = simulate(model, dofs, 4, truth={f"k{j}": 1.21 for j in range(1, N + 1)}, rng=rng)
    np.testing.assert_allclose(stiff.frequencies_hz, 1.1 * test.frequencies_hz, rtol=1e-10)


def test_simulate_partial_truth_dict_and_array(rng):
    model = chain()
    p = model.initial.copy()
    p[0] = 1.5
    (a,) = simulate(model, [0, 2, 4], 3, truth={"k1": 1.5}, rng=rng)
    (b,) = simulate(model, [0, 2, 4], 3, truth=p, rng=rng)
    lam = sla.eigh(model.stiffness(p, dense=True), model.mass(p, dense=True), eigvals_only=True)
    np.testing.assert_allclose(a.frequencies_hz, np.sqrt(lam[:3]) / (2 * np.pi), rtol=1e-10)
    np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-14)
    assert a.meta["truth"]["k1"] == 1.5 and a.meta["truth"]["k2"] == 1.0
    with pytest.raises(ValueError, match="unknown parameters"):
        simulate(model, [0], 1, truth={"kx": 2.0}, rng=rng)


def test_simulate_skips_rigid_body_mode(rng):
    """Free–free chain: λ_r = 4k/m sin²(rπ/(2n)), r = 0 (rigid) .. n − 1."""
    model = chain(fixed=False)
    (test,) = simulate(model, np.arange(N), 3, rng=rng)
    r = np.arange(1, 4)
    expect = 2 * np.sqrt(K_SPRING / MASS) * np.sin(r * np.pi / (2 * N)) / (2 * np.pi)
    np.testing.assert_allclose(test.frequencies_hz, expect, rtol=1e-9)


def test_simulate_hidden_effect(rng):
    """extra_stiffness / extra_mass act on the truth only and are flagged in meta."""
    model = chain()
    dofs = [1, 3, 5]
    tip_spring = 500.0 * _spring(N, N - 1, None)
    tip_mass = sp.csr_matrix(([0.7], ([N - 1], [N - 1])), shape=(N, N))
    (plain,) = simulate(model, dofs, 3, rng=rng)
    (hidden,) = simulate(model, dofs, 3, rng=rng, extra_stiffness=tip_spring, extra_mass=tip_mass)
    K = model.stiffness(dense=True) + tip_spring.toarray()
    M = model.mass(dense=True) + tip_mass.toarray()
    lam = sla.eigh(K, M, eigvals_only=True)[:3]
    np.testing.assert_allclose(hidden.frequencies_hz, np.sqrt(lam) / (2 * np.pi), rtol=1e-10)
    assert np.all(np.abs(hidden.frequencies_hz / plain.frequencies_hz - 1) > 1e-3)
    assert hidden.meta["hidden_effect"] is True
    with pytest.raises(ValueError, match="extra_stiffness has shape"):
        simulate(model, dofs, 3, rng=rng, extra_stiffness=sp.identity(3))


def test_simulate_same_seed_same_data():
    model = chain()
    kw = dict(truth={"k2": 0.8}, sigma_omega=0.3, expected_mac=0.99, replicates=3,
              second_estimator=True)
    a = simulate(model, [0, 2, 3, 5], 3, rng=np.random.default_rng(7), **kw)
    b = simulate(model, [0, 2, 3, 5], 3, rng=np.random.default_rng(7), **kw)
    c = simulate(model, [0, 2, 3, 5], 3, rng=np.random.default_rng(8), **kw)
    for x, y, z in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(x.frequencies_hz, y.frequencies_hz)
        np.testing.assert_array_equal(x.shapes, y.shapes)
        np.testing.assert_array_equal(x.meta["frequencies_hz_estimator2"],
                                      y.meta["frequencies_hz_estimator2"])
        assert not np.array_equal(x.shapes, z.shapes)
    assert [t.meta["replicate"] for t in a] == [0, 1, 2]
    assert a[0].sigma_omega == 0.3 and a[0].expected_mac == 0.99


def test_simulate_takes_its_options_or_their_keywords():
    model, dofs = chain(), [0, 2, 3, 5]
    opts = SimulateOptions(sigma_omega=0.3, expected_mac=0.99, replicates=2)
    a = simulate(model, dofs, 3, opts, rng=7)
    b = simulate(model, dofs, 3, sigma_omega=0.3, expected_mac=0.99, replicates=2, rng=7)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.shapes, y.shapes)
    # a keyword beside the options changes that one field
    (one,) = simulate(model, dofs, 3, opts, rng=7, replicates=1)
    np.testing.assert_array_equal(one.frequencies_hz, a[0].frequencies_hz)
    with pytest.raises(TypeError, match=r"simulate\(\) got unexpected keyword arguments "
                                        r"\['sigma'\]"):
        simulate(model, dofs, 3, rng=7, sigma=0.3)


def test_simulate_replicates_keep_mode_identity(rng):
    model = chain()
    tests = simulate(model, [0, 1, 3, 5], 4, sigma_omega=0.5, expected_mac=0.99,
                     replicates=50, rng=rng)
    true = tests[0].meta["shapes_true"]
    for t in tests:
        m = np.array([[mac(t.shapes[:, i], true[:, j]) for j in range(4)] for i in range(4)])
        assert np.all(np.argmax(m, axis=1) == np.arange(4))
        assert np.all(np.diag(m) > 0.9)


def test_simulate_rejects_bad_dofs(rng):
    model = chain()
    with pytest.raises(ValueError, match="out of range"):
        simulate(model, [0, 6], 2, rng=rng)
    with pytest.raises(ValueError, match="listed twice"):
        simulate(model, [1, 1], 2, rng=rng)


# ------------------------------------------------------------ draw_noisy_modes
def test_draw_keeps_mode_identity_when_frequencies_cross(rng):
    """Two modes 0.02 Hz apart with σ_ω = 0.2 rad/s (0.032 Hz): the noisy
    frequencies cross in many replicates, the columns never move."""
    freqs = np.array([10.0, 10.02, 30.0])
    phi = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0], [1.0, 1.0, -2.0], [1.0, -1.0, 0.5]])
    draws = draw_noisy_modes(freqs, phi, sigma_omega=0.2, expected_mac=0.999, rng=rng,
                             replicates=200)
    crossed = sum(f[0] > f[1] for f, _ in draws)
    assert crossed > 20
    for _, s in draws:
        for i in range(3):
            macs = [mac(s[:, i], phi[:, j]) for j in range(3)]
            assert np.argmax(macs) == i and macs[i] > 0.99


def test_draw_frequency_noise_statistics(rng):
    """ω − ω_true over 20000 replicates: mean 0 and variance σ_ω² within 4 SE."""
    k, sigma = 20_000, 0.4
    freqs = np.array([5.0, 50.0])
    draws = draw_noisy_modes(freqs, np.eye(2), sigma_omega=sigma, expected_mac=None, rng=rng,
                             replicates=k)
    dw = np.array([2 * np.pi * f for f, _ in draws]) - 2 * np.pi * freqs
    assert np.all(np.abs(dw.mean(axis=0)) < 4 * sigma / np.sqrt(k))
    assert np.all(np.abs(dw.var(axis=0, ddof=1) - sigma**2) < 4 * sigma**2 * np.sqrt(2 / k))


def test_draw_shape_noise_mac_with_truth(rng):
    """Random sign and scale do not change the MAC: its mean with the truth is the
    exact expectation for A2 noise within 4 SE (10000 replicates)."""
    k = 10_000
    phi = rng.standard_normal((8, 2))
    draws = draw_noisy_modes(np.array([3.0, 6.0]), phi, sigma_omega=None, expected_mac=0.995,
                             rng=rng, replicates=k)
    macs = np.array([[mac(s[:, i], phi[:, i]) for i in range(2)] for _, s in draws])
    se = macs.std(axis=0, ddof=1) / np.sqrt(k)
    exact = mac_expectation(phi, shape_variance(phi, 0.995))
    assert np.all(np.abs(macs.mean(axis=0) - exact) < 4 * se)


def test_draw_random_sign_and_scale(rng):
    """Without noise each shape is s·φ with |s| log-uniform in [0.5, 2] and both signs."""
    k = 2000
    phi = np.array([[1.0], [2.0], [-1.0]])
    draws = draw_noisy_modes(np.array([4.0]), phi, sigma_omega=None, expected_mac=None, rng=rng,
                             replicates=k)
    s = np.array([sh[0, 0] / phi[0, 0] for _, sh in draws])
    for _, sh in draws:
        np.testing.assert_allclose(sh[:, 0], sh[0, 0] / phi[0, 0] * phi[:, 0], rtol=1e-14)
    assert 0.45 < np.mean(s > 0) < 0.55  # ±5 SE of a fair coin over 2000 draws is ±0.056
    a = np.abs(s)
    assert a.min() >= 0.5 and a.max() <= 2.0
    assert stats.kstest(np.log(a), stats.uniform(np.log(0.5), np.log(4.0)).cdf).pvalue > 1e-3
    (f, same), = draw_noisy_modes(np.array([4.0]), phi, sigma_omega=None, expected_mac=None,
                                  rng=rng, random_scale=False)
    np.testing.assert_array_equal(same, phi)
    np.testing.assert_array_equal(f, [4.0])


def test_draw_second_estimator_is_independent_and_leaves_primary_unchanged():
    freqs = np.array([5.0, 12.0, 40.0])
    phi = np.ones((4, 3)) + np.eye(4, 3)
    kw = dict(sigma_omega=0.3, expected_mac=0.99, replicates=5000)
    one = draw_noisy_modes(freqs, phi, rng=np.random.default_rng(3), **kw)
    two = draw_noisy_modes(freqs, phi, rng=np.random.default_rng(3), second_estimator=True, **kw)
    for (f, s), (f2, s2, _) in zip(one, two, strict=True):
        np.testing.assert_array_equal(f, f2)
        np.testing.assert_array_equal(s, s2)
    e1 = np.array([f for f, _, _ in two]) - freqs
    e2 = np.array([g for _, _, g in two]) - freqs
    for i in range(3):  # correlation of independent errors: |r| < 4/√k
        assert abs(np.corrcoef(e1[:, i], e2[:, i])[0, 1]) < 4 / np.sqrt(5000)
    np.testing.assert_allclose(e2.std(axis=0) * 2 * np.pi, 0.3, rtol=4 * np.sqrt(1 / (2 * 5000)))


def test_draw_same_seed_same_data():
    args = (np.array([3.0, 8.0]), np.arange(6.0).reshape(3, 2) + 1)
    kw = dict(sigma_omega=0.2, expected_mac=0.98, replicates=4)
    a = draw_noisy_modes(*args, rng=np.random.default_rng(11), **kw)
    b = draw_noisy_modes(*args, rng=11, **kw)
    for (fa, sa), (fb, sb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa, fb)
        np.testing.assert_array_equal(sa, sb)


def test_draw_refuses_a_non_positive_frequency(rng):
    with pytest.raises(ValueError, match="not positive"):
        draw_noisy_modes(np.array([0.01]), np.ones((2, 1)), sigma_omega=5.0, expected_mac=None,
                         rng=rng, replicates=100)


def test_draw_checks_shapes(rng):
    with pytest.raises(ValueError, match="expected \\(n_meas, 2\\)"):
        draw_noisy_modes(np.array([1.0, 2.0]), np.ones((3, 3)), sigma_omega=None,
                         expected_mac=None, rng=rng)


def _beam_measured_in_y():
    """A clamped Beam3D cantilever measured in uy only: its z-bending and axial modes are unseen."""
    from bayesupdate.fem import Beam3D, Model

    m = Model("cantilever")
    props = {"E": 2.0e5, "A": 100.0, "I1": 1.0e4, "I2": 1.3e4, "J": 1.5e4, "rho": 7.85e-9}
    for i in range(7):
        m.add_node(i + 1, 100.0 * i, 0.0, 0.0)
    for i in range(6):
        m.add(Beam3D(i + 1, (i + 1, i + 2), dict(props), group="beam", v=(0.0, 1.0, 0.0)))
    m.fix(1)
    m.add_parameter("I1", "I1", group="beam")
    pm = m.assemble()
    return pm, np.array([pm.dofs.index(n, "uy") for n in (3, 5, 7)])


def test_simulate_skips_the_modes_the_sensors_do_not_see():
    """Reference: the model's own eigen-solution; the y-bending modes are its modes that move uy."""
    from bayesupdate.modal import solve_modes

    pm, dofs = _beam_measured_in_y()
    sol = solve_modes(pm.stiffness(), pm.mass(), 12)
    moves = np.linalg.norm(sol.shapes[dofs], axis=0) > 1e-6 * np.abs(sol.shapes).max(axis=0)
    assert not moves.all()  # z-bending (I2 > I1: above each y mode) and axial modes in between
    test = simulate(pm, dofs, 3, truth=pm.initial, sigma_omega=None, expected_mac=None,
                    rng=np.random.default_rng(0))[0]
    np.testing.assert_allclose(test.frequencies_hz, sol.frequencies_hz[moves][:3], rtol=1e-10)
    assert test.meta["unseen_modes"] == [int(j) + 1 for j in np.flatnonzero(~moves)
                                         if j < np.flatnonzero(moves)[2]]


def test_a_test_mode_zero_at_every_sensor_is_refused():
    from bayesupdate.measured.modes import TestDataError

    shapes = np.array([[1.0, 1e-14], [0.5, -2e-14]])
    with pytest.raises(TestDataError, match=r"mode\(s\) 2 is zero to round-off"):
        TestModes(np.array([1.0, 2.0]), shapes, np.array([0, 1]))
