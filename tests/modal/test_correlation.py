"""Tests of bayesupdate.modal.correlation: MAC, mass-weighted MAC, COMAC, pairing, tables."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bayesupdate.modal import (
    CorrelationRow,
    ModalError,
    comac,
    correlation_table,
    format_correlation_table,
    frequency_error_summary,
    mac,
    mass_weighted_mac,
    pair_modes,
)

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
scales = st.one_of(st.floats(-1e3, -1e-3), st.floats(1e-3, 1e3))


def spd_pencil(rng, n):
    """A random symmetric positive definite K, M pair and its M-orthonormal modes."""
    a = rng.standard_normal((n, n))
    b = rng.standard_normal((n, n))
    K = a @ a.T + n * np.eye(n)
    M = b @ b.T + n * np.eye(n)
    _, phi = sla.eigh(K, M)
    return K, M, phi


# ---------------------------------------------------------------------------
# MAC
# ---------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, database=None)
@given(
    a=arrays(np.float64, (6, 3), elements=finite),
    b=arrays(np.float64, (6, 2), elements=finite),
    sa=st.lists(scales, min_size=3, max_size=3),
    sb=st.lists(scales, min_size=2, max_size=2),
)
def test_mac_invariant_to_scale_and_sign(a, b, sa, sb):
    # MAC is a ratio of quadratic forms, homogeneous of degree 0 in each column:
    # exact invariance, checked to 1e-10 absolute (round-off on values <= 1).
    assume(np.all(np.linalg.norm(a, axis=0) > 1e-2) and np.all(np.linalg.norm(b, axis=0) > 1e-2))
    ref = mac(a, b)
    assert ref.shape == (3, 2)
    assert np.all((ref >= 0.0) & (ref <= 1.0))
    np.testing.assert_allclose(mac(a * np.array(sa), b * np.array(sb)), ref, atol=1e-10)
    np.testing.assert_allclose(mac(b, a), ref.T, atol=1e-12)
    np.testing.assert_allclose(np.diag(mac(a, a)), 1.0, rtol=1e-12)


def test_mac_complex_phase_invariance_and_known_value(rng):
    # Complex shapes: a unit phase factor e^{iθ} leaves |aᴴb|² unchanged.  Known
    # value: a = (1, 0), b = (1, 1) -> MAC = 1 / 2 exactly.
    a = rng.standard_normal((5, 2)) + 1j * rng.standard_normal((5, 2))
    b = rng.standard_normal((5, 3)) + 1j * rng.standard_normal((5, 3))
    ref = mac(a, b)
    np.testing.assert_allclose(mac(a * np.exp(0.7j), b * np.exp(-2.1j) * 3.0), ref, atol=1e-12)
    np.testing.assert_allclose(np.diag(mac(a, a)), 1.0, rtol=1e-12)
    assert mac(np.array([1.0, 0.0]), np.array([1.0, 1.0])).shape == (1, 1)
    np.testing.assert_allclose(mac(np.array([1.0, 0.0]), np.array([1.0, 1.0])), [[0.5]], rtol=1e-15)


def test_mac_orthogonal_is_zero():
    eye = np.eye(4)
    np.testing.assert_allclose(mac(eye, eye), eye, atol=0.0)


def test_mass_weighted_mac_eq30(rng):
    # Eq. (30): M-orthonormal modes have mass-weighted MAC = δ_ij (1e-12 absolute,
    # round-off of the eigen-solution); with M = I it is the plain MAC; a mode
    # with itself is 1 in any scale.
    _, M, phi = spd_pencil(rng, 8)
    mw = mass_weighted_mac(phi, phi, M)
    np.testing.assert_allclose(mw, np.eye(8), atol=1e-12)
    np.testing.assert_allclose(
        mass_weighted_mac(phi[:, :3] * -4.0, phi, sp.csr_matrix(M)), mw[:3], atol=1e-12
    )
    a = rng.standard_normal((8, 3))
    b = rng.standard_normal((8, 2))
    np.testing.assert_allclose(mass_weighted_mac(a, b, np.eye(8)), mac(a, b), rtol=1e-12)
    # the plain MAC of M-orthogonal modes is generally not zero (that is why Eq. 30 weights by M)
    assert np.max(mac(phi, phi) - np.eye(8)) > 1e-3


def test_mass_weighted_mac_errors():
    with pytest.raises(ModalError, match="M has shape"):
        mass_weighted_mac(np.ones((3, 1)), np.ones((3, 1)), np.eye(4))
    with pytest.raises(ModalError, match="modal mass"):
        mass_weighted_mac(np.array([1.0, 0.0]), np.array([1.0, 1.0]), np.diag([0.0, 1.0]))


# ---------------------------------------------------------------------------
# COMAC
# ---------------------------------------------------------------------------


def test_comac(rng):
    # Identical sets (any column scale and sign) give COMAC = 1 at every DOF
    # (Cauchy-Schwarz equality, 1e-12); corrupting one DOF makes it the lowest.
    a = rng.standard_normal((10, 4))
    b = a * np.array([2.0, -1.0, 0.5, -3.0])
    np.testing.assert_allclose(comac(a, b), 1.0, rtol=1e-12)
    c = b.copy()
    c[3] = rng.standard_normal(4) * 5.0
    out = comac(a, c)
    assert out.shape == (10,)
    assert np.argmin(out) == 3 and out[3] < 0.99
    assert np.all((out >= 0.0) & (out <= 1.0))
    z = a.copy()
    z[5] = 0.0
    out = comac(z, b)
    assert np.isnan(out[5]) and np.all(np.isfinite(np.delete(out, 5)))
    with pytest.raises(ModalError, match="paired"):
        comac(a, a[:, :3])


# ---------------------------------------------------------------------------
# pairing
# ---------------------------------------------------------------------------


def _orthonormal(rng, n, k):
    q, _ = np.linalg.qr(rng.standard_normal((n, k)))
    return q


def test_pair_modes_recovers_permutation(rng):
    # Model = test shapes shuffled, rescaled, sign-flipped and slightly perturbed:
    # the assignment must undo the shuffle exactly.
    test = _orthonormal(rng, 20, 8)
    perm = rng.permutation(8)
    model = test[:, perm] * rng.choice([-1.0, 1.0], 8) * rng.uniform(0.5, 2.0, 8)
    model = model + 1e-3 * rng.standard_normal(model.shape)
    pairs = pair_modes(test, model)
    np.testing.assert_array_equal(pairs, np.argsort(perm))
    np.testing.assert_array_equal(perm[pairs], np.arange(8))
    # with frequencies and more model than test modes
    extra = np.column_stack([model, _orthonormal(rng, 20, 3)])
    f_model = np.linspace(10.0, 30.0, 11)
    f_test = f_model[np.argsort(perm)]
    np.testing.assert_array_equal(pair_modes(test, extra, f_test, f_model), np.argsort(perm))


def test_pair_modes_maximizes_total_mac(rng):
    # Against brute force over all one-to-one assignments (4 test modes, 5 model
    # modes: 120 injections) on random, strongly coupled shapes: the total MAC of
    # the returned pairing equals the optimum (1e-12 relative).
    for _ in range(20):
        test = rng.standard_normal((4, 4))
        model = rng.standard_normal((4, 5))
        mm = mac(test, model)
        best = max(mm[np.arange(4), list(p)].sum() for p in itertools.permutations(range(5), 4))
        pairs = pair_modes(test, model)
        assert len(set(pairs.tolist())) == 4 and np.all(pairs >= 0)
        np.testing.assert_allclose(mm[np.arange(4), pairs].sum(), best, rtol=1e-12)


def test_pair_modes_min_mac_and_missing_modes(rng):
    q = _orthonormal(rng, 12, 6)
    test, model = q[:, :3], q[:, 3:]
    np.testing.assert_array_equal(pair_modes(test, model, min_mac=0.5), [-1, -1, -1])
    # fewer model modes than test modes: one test mode stays unpaired
    pairs = pair_modes(q[:, :3], q[:, [2, 0]])
    np.testing.assert_array_equal(pairs, [1, -1, 0])


def test_pair_modes_frequency_breaks_tie():
    # Two model modes with identical shapes (MAC tie): the closer frequency wins.
    test = np.array([[1.0], [0.0]])
    model = np.array([[1.0, 1.0], [0.0, 0.0]])
    assert pair_modes(test, model, [10.0], [20.0, 10.5])[0] == 1
    assert pair_modes(test, model, [10.0], [10.5, 20.0])[0] == 0


def test_pair_modes_errors():
    a = np.eye(3)
    with pytest.raises(ModalError, match="rows"):
        pair_modes(a, np.eye(4))
    with pytest.raises(ModalError, match="NaN"):
        pair_modes(np.full((3, 1), np.nan), a)
    with pytest.raises(ModalError, match="all zeros"):
        pair_modes(np.zeros((3, 1)), a)
    with pytest.raises(ModalError, match="both"):
        pair_modes(a, a, test_freq=[1.0, 2.0, 3.0])
    with pytest.raises(ModalError, match="min_mac"):
        pair_modes(a, a, min_mac=1.5)
    with pytest.raises(ModalError, match="one value per shape"):
        pair_modes(a, a, [1.0, 2.0], [1.0, 2.0, 3.0])


# ---------------------------------------------------------------------------
# correlation table (paper Table 4)
# ---------------------------------------------------------------------------

# First three rows of the paper's Table 4 (Alvin 1997): test mode 2 pairs with
# model mode 3 and test mode 3 with model mode 2.
TABLE4 = [
    # test mode, test Hz, model mode, model Hz, % diff, MAC
    (1, 78.9674, 1, 72.3633, -8.36, 0.9973),
    (2, 170.6259, 3, 174.9456, 2.53, 0.9963),
    (3, 174.4670, 2, 161.5404, -7.41, 0.9934),
]


def _table4_data():
    """Shapes built so that MAC(test i, its model partner) is the Table 4 value.

    Test shapes e_1..e_3 in R^6; model shape j = sqrt(MAC) e_i + sqrt(1 - MAC) e_{i+3}
    for its partner i, so every cross MAC is 0.
    """
    test = np.eye(6)[:, :3]
    model = np.zeros((6, 3))
    model_hz = np.zeros(3)
    for t_mode, _, m_mode, m_hz, _, m_mac in TABLE4:
        i, j = t_mode - 1, m_mode - 1
        model[i, j] = np.sqrt(m_mac)
        model[i + 3, j] = np.sqrt(1 - m_mac)
        model_hz[j] = m_hz
    test_hz = np.array([r[1] for r in TABLE4])
    return test_hz, test, model_hz, model


def test_correlation_table_sign_convention_table4():
    # diff_pct = 100 (model - test) / test: Table 4 prints -8.36 for model
    # 72.3633 Hz against test 78.9674 Hz (checked to the table's 2 decimals).
    test_hz, test, model_hz, model = _table4_data()
    rows = correlation_table(test_hz, test, model_hz, model)
    assert len(rows) == 3
    for row, (t_mode, t_hz, m_mode, m_hz, pct, m_mac) in zip(rows, TABLE4):
        assert isinstance(row, CorrelationRow)
        assert (row.test_mode, row.model_mode) == (t_mode, m_mode)
        assert row.test_hz == t_hz and row.model_hz == m_hz
        assert round(row.diff_pct, 2) == pct
        np.testing.assert_allclose(row.diff_pct, 100 * (m_hz - t_hz) / t_hz, rtol=1e-14)
        np.testing.assert_allclose(row.mac, m_mac, rtol=1e-12)
    assert rows[0].diff_pct < 0  # model below test is a negative difference


def test_format_correlation_table_layout():
    # The printed rows read exactly as the paper's Table 4 (same rounding).
    test_hz, test, model_hz, model = _table4_data()
    text = format_correlation_table(correlation_table(test_hz, test, model_hz, model), "Table 4")
    lines = text.splitlines()
    assert lines[0] == "Table 4"
    for name in ("Test mode", "Test freq, Hz", "Model mode", "Model freq, Hz", "% Diff", "MAC"):
        assert name in lines[1]
    body = [ln.split() for ln in lines[3:]]
    expected = [
        ["1", "78.9674", "1", "72.3633", "-8.36", "0.9973"],
        ["2", "170.6259", "3", "174.9456", "2.53", "0.9963"],
        ["3", "174.4670", "2", "161.5404", "-7.41", "0.9934"],
    ]
    assert body == expected
    assert text.endswith("\n")
    assert not format_correlation_table([]).startswith("\n")


def test_frequency_error_summary_and_unpaired_rows():
    test_hz, test, model_hz, model = _table4_data()
    rows = correlation_table(test_hz, test, model_hz, model)
    summary = frequency_error_summary(rows)
    pct = np.array([100 * (r[3] - r[1]) / r[1] for r in TABLE4])
    macs = np.array([r[5] for r in TABLE4])
    np.testing.assert_allclose(summary["max_abs_pct"], np.max(np.abs(pct)), rtol=1e-12)
    np.testing.assert_allclose(summary["mean_abs_pct"], np.mean(np.abs(pct)), rtol=1e-12)
    np.testing.assert_allclose(summary["mean_mac"], macs.mean(), rtol=1e-12)
    np.testing.assert_allclose(summary["min_mac"], macs.min(), rtol=1e-12)
    # drop model mode 2: test mode 3 (whose partner it was) stays unpaired
    rows = correlation_table(test_hz, test, model_hz[[0, 2]], model[:, [0, 2]])
    assert [r.model_mode for r in rows] == [1, 2, 0]
    assert not rows[2].paired and np.isnan(rows[2].diff_pct)
    assert format_correlation_table(rows).splitlines()[-1].split()[2:] == ["-"] * 4
    assert frequency_error_summary(rows)["min_mac"] == pytest.approx(0.9963, rel=1e-12)
    with pytest.raises(ModalError, match="no paired"):
        frequency_error_summary(rows[2:])


def test_correlation_table_errors():
    test_hz, test, model_hz, model = _table4_data()
    with pytest.raises(ModalError, match="positive"):
        correlation_table(-test_hz, test, model_hz, model)
    with pytest.raises(ModalError, match="one value per shape"):
        correlation_table(test_hz[:2], test, model_hz, model)
    with pytest.raises(ModalError, match="rows"):
        correlation_table(test_hz, test, model_hz, model[:5])
