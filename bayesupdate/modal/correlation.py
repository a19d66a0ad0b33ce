"""Test–analysis correlation: MAC, mass-weighted MAC (Eq. 30), COMAC, pairing, tables.

The modal assurance criterion between two shape vectors a and b is

    MAC(a, b) = |aᴴ b|² / ((aᴴ a)(bᴴ b)),

independent of the scale, sign (or complex phase) of either vector; the
mass-weighted variant of the paper's Eq. (30) puts M between them.  Test modes
are paired with model modes by the assignment that maximizes the total MAC
(``scipy.optimize.linear_sum_assignment``), and a correlation table in the form
of the paper's Tables 4 and 6 reports the frequency difference
100 (f_model − f_test) / f_test (Table 4: model 72.3633 Hz against test
78.9674 Hz is −8.36 %) and the MAC of each pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment

from .eigen import ModalError

__all__ = [
    "CorrelationRow",
    "assign_pairs",
    "comac",
    "correlation_table",
    "format_correlation_table",
    "frequency_error_summary",
    "mac",
    "mass_weighted_mac",
    "pair_modes",
]

#: Weight of the relative frequency difference that breaks ties between equal MACs.
_FREQ_TIE_WEIGHT = 1e-6


def _as_columns(a: object, name: str, *, allow_zero: bool = False) -> np.ndarray:
    """Return ``a`` as a 2-D array of column vectors, checked finite and non-zero."""
    arr = np.asarray(a)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ModalError(f"{name} must be an (n, k) array of shape vectors, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise ModalError(f"{name} must be numeric")
    if not np.all(np.isfinite(arr)):
        raise ModalError(f"{name} contains NaN or inf")
    if not allow_zero and np.any(np.all(arr == 0, axis=0)):
        bad = int(np.flatnonzero(np.all(arr == 0, axis=0))[0])
        raise ModalError(f"{name}: column {bad} is all zeros (its MAC is undefined)")
    return arr


def _same_rows(a: np.ndarray, b: np.ndarray) -> None:
    if a.shape[0] != b.shape[0]:
        raise ModalError(
            f"the shape sets have {a.shape[0]} and {b.shape[0]} rows (DOFs); they must match"
        )


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between every column of ``a`` and of ``b``.

    MAC_ij = |a_iᴴ b_j|² / ((a_iᴴ a_i)(b_jᴴ b_j)); real or complex shapes.

    Parameters
    ----------
    a : ndarray, shape (n, ka) or (n,)
        First set of shapes, one per column (a 1-D array is one shape).
    b : ndarray, shape (n, kb) or (n,)
        Second set of shapes at the same n DOFs.

    Returns
    -------
    ndarray, shape (ka, kb)
        MAC values in [0, 1], invariant to the scale, sign and phase of each column.

    Raises
    ------
    ModalError
        On mismatched rows, non-finite values or an all-zero column.
    """
    A = _as_columns(a, "a")
    B = _as_columns(b, "b")
    _same_rows(A, B)
    num = np.abs(A.conj().T @ B) ** 2
    den = np.outer(np.sum(np.abs(A) ** 2, axis=0), np.sum(np.abs(B) ** 2, axis=0))
    return np.minimum(num / den, 1.0)


def mass_weighted_mac(a: np.ndarray, b: np.ndarray, M: np.ndarray | sp.spmatrix) -> np.ndarray:
    """Mass-weighted MAC between every column of ``a`` and of ``b`` (Eq. 30).

    MAC̄_ij = |a_iᴴ M b_j|² / ((a_iᴴ M a_i)(b_jᴴ M b_j)).  In the paper a holds the
    (expanded) test shapes φ_E,i and b the model shapes φ_j; the value is symmetric
    in the two roles.

    Parameters
    ----------
    a : ndarray, shape (n_dof, ka) or (n_dof,)
        First set of shapes on all DOFs of M.
    b : ndarray, shape (n_dof, kb) or (n_dof,)
        Second set of shapes.
    M : ndarray or sparse matrix, shape (n_dof, n_dof)
        Mass matrix (symmetric positive semi-definite).

    Returns
    -------
    ndarray, shape (ka, kb)
        Mass-weighted MAC values in [0, 1]; 0 for M-orthogonal shapes.

    Raises
    ------
    ModalError
        On mismatched shapes, non-finite values or a shape with zero modal mass.
    """
    A = _as_columns(a, "a")
    B = _as_columns(b, "b")
    _same_rows(A, B)
    if M.ndim != 2 or M.shape != (A.shape[0], A.shape[0]):
        raise ModalError(f"M has shape {M.shape}, expected ({A.shape[0]}, {A.shape[0]})")
    MB = M @ B
    ma = np.real(np.einsum("ik,ik->k", A.conj(), M @ A))
    mb = np.real(np.einsum("ik,ik->k", B.conj(), MB))
    if np.any(ma <= 0.0) or np.any(mb <= 0.0):
        raise ModalError(
            "a shape has zero or negative modal mass; its mass-weighted MAC is undefined"
        )
    num = np.abs(A.conj().T @ MB) ** 2
    return np.minimum(num / np.outer(ma, mb), 1.0)


def comac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coordinate modal assurance criterion per DOF, over paired columns.

    Each column is first scaled to unit Euclidean norm, then (Lieven and Ewins,
    IMAC 1988)

        COMAC_d = (Σ_i |a_di b_di|)² / (Σ_i |a_di|² Σ_i |b_di|²).

    Parameters
    ----------
    a : ndarray, shape (n, k)
        First set of shapes; column i is paired with column i of ``b``.
    b : ndarray, shape (n, k)
        Second set of shapes at the same DOFs.

    Returns
    -------
    ndarray, shape (n,)
        COMAC of each DOF in [0, 1] (1 where the two sets agree); NaN at a DOF
        where either set is zero in every mode.

    Raises
    ------
    ModalError
        If the two sets do not have the same shape, or hold non-finite values.
    """
    A = _as_columns(a, "a")
    B = _as_columns(b, "b")
    if A.shape != B.shape:
        raise ModalError(f"comac needs paired shapes of equal size, got {A.shape} and {B.shape}")
    A = np.abs(A) / np.linalg.norm(A, axis=0)
    B = np.abs(B) / np.linalg.norm(B, axis=0)
    num = np.sum(A * B, axis=1) ** 2
    den = np.sum(A**2, axis=1) * np.sum(B**2, axis=1)
    out = np.full(A.shape[0], np.nan)
    np.divide(num, den, out=out, where=den > 0.0)
    return np.minimum(out, 1.0, out=out, where=den > 0.0)


def _as_freq(f: object, k: int, name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(f, dtype=float))
    if arr.ndim != 1 or arr.size != k:
        raise ModalError(f"{name} must have one value per shape ({k}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ModalError(f"{name} must be finite and positive")
    return arr


def pair_modes(
    test_shapes: np.ndarray,
    model_shapes: np.ndarray,
    test_freq: np.ndarray | None = None,
    model_freq: np.ndarray | None = None,
    *,
    min_mac: float = 0.0,
    frequency_weight: float | None = None,
    frequency_cap: float = 1.0,
) -> np.ndarray:
    """Pair each test mode with a model mode by maximizing the total MAC.

    The one-to-one assignment maximizing Σ MAC over the accepted pairs is found by
    ``scipy.optimize.linear_sum_assignment``; MAC values below ``min_mac`` count as
    zero, and such pairs are reported unpaired.  When frequencies are given, the
    relative frequency difference, weighted by 1e-6, breaks ties between modes of
    (nearly) equal MAC, as for repeated or symmetric modes.

    Parameters
    ----------
    test_shapes : ndarray, shape (n_meas, n_test)
        Test mode shapes at the measured DOFs.
    model_shapes : ndarray, shape (n_meas, n_model)
        Model mode shapes at the same DOFs.
    test_freq : ndarray, shape (n_test,), optional
        Test frequencies (any consistent unit, e.g. Hz).
    model_freq : ndarray, shape (n_model,), optional
        Model frequencies, same unit; needed with ``test_freq``.
    min_mac : float, optional
        Smallest MAC accepted for a pair, in [0, 1].
    frequency_weight : float, optional
        Weight of the relative frequency difference (capped at 1) against a
        MAC deficit; default 1e-6, a tie-break.  Where a model's modes are
        repeated their individual MACs are those of an arbitrary basis, and a
        weight of 1 keeps the partners near in frequency (as
        :mod:`bayesupdate.modalfit.clusters` needs).
    frequency_cap : float, optional
        The relative frequency difference is capped at this value (``inf``:
        not capped, so that a mode far away in frequency never wins on MAC).

    Returns
    -------
    ndarray of int, shape (n_test,)
        The 0-based model mode paired with each test mode, or −1 when none is
        (MAC below ``min_mac``, or fewer model modes than test modes).
    """
    mm = mac(test_shapes, model_shapes)
    if not 0.0 <= min_mac <= 1.0:
        raise ModalError(f"min_mac must be in [0, 1], got {min_mac!r}")
    if (test_freq is None) != (model_freq is None):
        raise ModalError("give both test_freq and model_freq, or neither")
    ft = fm = None
    if test_freq is not None:
        ft = _as_freq(test_freq, mm.shape[0], "test_freq")
        fm = _as_freq(model_freq, mm.shape[1], "model_freq")
    weight = _FREQ_TIE_WEIGHT if frequency_weight is None else float(frequency_weight)
    return assign_pairs(mm, ft, fm, weight=weight, cap=frequency_cap, min_mac=min_mac)


def assign_pairs(mm: np.ndarray, test_freq: np.ndarray | None = None,
                 model_freq: np.ndarray | None = None, *, weight: float = _FREQ_TIE_WEIGHT,
                 cap: float = 1.0, min_mac: float = 0.0) -> np.ndarray:
    """The assignment of :func:`pair_modes` from a MAC matrix, without input checks.

    The inner-loop form (the estimators' pairing at every evaluation): the cost
    of a pair is −MAC (0 below ``min_mac``) + ``weight`` · min(|f_m − f_t| / f_t,
    ``cap``).

    Parameters
    ----------
    mm : ndarray, shape (n_test, n_model)
        MAC of each test mode with each model mode.
    test_freq : ndarray, shape (n_test,), optional
    model_freq : ndarray, shape (n_model,), optional
        Positive frequencies in one unit (both or neither).
    weight, cap, min_mac : float
        As in :func:`pair_modes`.

    Returns
    -------
    ndarray of int, shape (n_test,)
        0-based model mode per test mode, −1 where none.
    """
    cost = -np.where(mm >= min_mac, mm, 0.0)
    if test_freq is not None:
        rel = np.minimum(np.abs(model_freq[None, :] - test_freq[:, None]) / test_freq[:, None],
                         cap)
        cost = cost + weight * rel
    rows, cols = linear_sum_assignment(cost)
    out = np.full(mm.shape[0], -1, dtype=int)
    for r, c in zip(rows, cols):
        if mm[r, c] >= min_mac:
            out[r] = c
    return out


@dataclass(frozen=True)
class CorrelationRow:
    """One line of a test–analysis correlation table (paper Tables 4 and 6).

    Parameters
    ----------
    test_mode : int
        Test mode number, 1-based.
    test_hz : float
        Test frequency, Hz.
    model_mode : int
        Paired model mode number, 1-based (0 when unpaired).
    model_hz : float
        Model frequency, Hz (NaN when unpaired).
    diff_pct : float
        Frequency difference 100 (model − test) / test, % (NaN when unpaired).
    mac : float
        MAC of the pair (NaN when unpaired).
    """

    test_mode: int
    test_hz: float
    model_mode: int
    model_hz: float
    diff_pct: float
    mac: float

    @property
    def paired(self) -> bool:
        """Whether the test mode has a model partner."""
        return self.model_mode > 0


def correlation_table(
    test_hz: np.ndarray,
    test_shapes: np.ndarray,
    model_hz: np.ndarray,
    model_shapes_at_measured: np.ndarray,
    *,
    min_mac: float = 0.0,
) -> list[CorrelationRow]:
    """Pair test and model modes and tabulate frequency differences and MAC (Table 4).

    Parameters
    ----------
    test_hz : ndarray, shape (n_test,)
        Test frequencies, Hz.
    test_shapes : ndarray, shape (n_meas, n_test)
        Test mode shapes at the measured DOFs.
    model_hz : ndarray, shape (n_model,)
        Model frequencies, Hz.
    model_shapes_at_measured : ndarray, shape (n_meas, n_model)
        Model mode shapes restricted to the measured DOFs, in the same order.
    min_mac : float, optional
        Smallest MAC accepted for a pair (see :func:`pair_modes`).

    Returns
    -------
    list of CorrelationRow
        One row per test mode, in test order, with
        ``diff_pct = 100 (model_hz − test_hz) / test_hz``.
    """
    ts = _as_columns(test_shapes, "test_shapes")
    ms = _as_columns(model_shapes_at_measured, "model_shapes_at_measured")
    ft = _as_freq(test_hz, ts.shape[1], "test_hz")
    fm = _as_freq(model_hz, ms.shape[1], "model_hz")
    pairs = pair_modes(ts, ms, ft, fm, min_mac=min_mac)
    mm = mac(ts, ms)
    rows: list[CorrelationRow] = []
    for i, j in enumerate(pairs):
        if j < 0:
            rows.append(CorrelationRow(i + 1, float(ft[i]), 0, np.nan, np.nan, np.nan))
            continue
        diff = 100.0 * (fm[j] - ft[i]) / ft[i]
        rows.append(
            CorrelationRow(
                i + 1, float(ft[i]), int(j) + 1, float(fm[j]), float(diff), float(mm[i, j])
            )
        )
    return rows


def format_correlation_table(rows: Sequence[CorrelationRow], title: str = "") -> str:
    """Render correlation rows as text in the layout of the paper's Table 4.

    Parameters
    ----------
    rows : sequence of CorrelationRow
        Rows from :func:`correlation_table`.
    title : str, optional
        A first line (for example ``"Table 4 Initial LADDER model test comparison"``).

    Returns
    -------
    str
        The table: columns Test mode, Test freq Hz, Model mode, Model freq Hz,
        % Diff, MAC (frequencies to 4 decimals, % to 2, MAC to 4), newline-ended.
    """
    header = (
        f"{'Test mode':>9}  {'Test freq, Hz':>13}  {'Model mode':>10}  "
        f"{'Model freq, Hz':>14}  {'% Diff':>7}  {'MAC':>6}"
    )
    lines = [title] if title else []
    lines += [header, "-" * len(header)]
    for r in rows:
        if r.paired:
            lines.append(
                f"{r.test_mode:>9d}  {r.test_hz:>13.4f}  {r.model_mode:>10d}  "
                f"{r.model_hz:>14.4f}  {r.diff_pct:>7.2f}  {r.mac:>6.4f}"
            )
        else:
            lines.append(
                f"{r.test_mode:>9d}  {r.test_hz:>13.4f}  {'-':>10}  {'-':>14}  {'-':>7}  {'-':>6}"
            )
    return "\n".join(lines) + "\n"


def frequency_error_summary(rows: Sequence[CorrelationRow]) -> dict[str, float]:
    """Summary of a correlation table over its paired rows.

    Parameters
    ----------
    rows : sequence of CorrelationRow
        Rows from :func:`correlation_table`.

    Returns
    -------
    dict
        ``max_abs_pct`` and ``mean_abs_pct`` (largest and mean |% Diff|),
        ``mean_mac`` and ``min_mac`` (mean and smallest MAC), over paired rows.

    Raises
    ------
    ModalError
        If no row is paired.
    """
    paired = [r for r in rows if r.paired]
    if not paired:
        raise ModalError("the correlation table has no paired modes")
    d = np.abs([r.diff_pct for r in paired])
    m = np.array([r.mac for r in paired])
    return {
        "max_abs_pct": float(d.max()),
        "mean_abs_pct": float(d.mean()),
        "mean_mac": float(m.mean()),
        "min_mac": float(m.min()),
    }
