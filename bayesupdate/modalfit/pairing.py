"""Which model mode each test mode is fitted to: the strict and the robust rule.

Both are one-to-one assignments (``scipy.optimize.linear_sum_assignment``) of
:func:`~bayesupdate.modal.correlation.assign_pairs`, from MACs of the unit test
shapes computed without input checks (:func:`unit_mac`, the inner-loop path):

* **strict** (:func:`pair_strict`; the estimators and the modal density): every test
  mode gets a partner, maximizing Σ (MAC − w · min(|f_m − f_t| / f_t, cap)).  The
  weight w is a tie-break (1e-6) until clusters of close modes are known and 1 after
  (:data:`~bayesupdate.modalfit.clusters.CLUSTER_FREQUENCY_WEIGHT`); the latent
  modes' start uses w = 1 uncapped (:func:`pair_start`).
* **robust** (:func:`pair_robust`; discovery): a model with fewer candidate modes
  than test modes pairs what it can, and the unpaired test modes are left to the
  outlier mixture of :mod:`bayesupdate.discovery.evidence`.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..modal.correlation import assign_pairs

__all__ = ["TIE_WEIGHT", "pair_robust", "pair_start", "pair_strict", "unit_mac"]

#: Frequency weight of a tie-break between modes of (nearly) equal MAC.
TIE_WEIGHT = 1e-6


def unit_mac(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """MAC of unit test shapes with model shapes, (tᵀa)² / aᵀa, without input checks.

    Parameters
    ----------
    t : ndarray, shape (n_meas, n_test)
        Test shapes of unit norm.
    a : ndarray, shape (n_meas, n_model)
        Model shapes at the same DOFs.

    Returns
    -------
    ndarray, shape (n_test, n_model)
    """
    return (t.T @ a) ** 2 / np.maximum(np.sum(a**2, axis=0), 1e-300)[None, :]


def pair_strict(t: np.ndarray, a: np.ndarray, f_test: np.ndarray, f_model: np.ndarray, *,
                frequency_weight: float | None = None, cap: float = 1.0,
                min_mac: float = 0.0) -> np.ndarray:
    """The strict rule: one partner per test mode (−1 only below ``min_mac``).

    Parameters
    ----------
    t : ndarray, shape (n_meas, n_test)
        Unit test shapes.
    a : ndarray, shape (n_meas, n_model)
        Candidate model shapes at the sensors (n_model ≥ n_test).
    f_test, f_model : ndarray, shapes (n_test,), (n_model,)
        Frequencies, Hz (positive).
    frequency_weight : float, optional
        w of the module docstring (default :data:`TIE_WEIGHT`).
    cap : float
        Cap of the relative frequency distance (``inf``: none).
    min_mac : float
        Smallest MAC accepted for a pair.

    Returns
    -------
    ndarray of int, shape (n_test,)
    """
    w = TIE_WEIGHT if frequency_weight is None else float(frequency_weight)
    return assign_pairs(unit_mac(t, a), f_test, f_model, weight=w, cap=cap, min_mac=min_mac)


def pair_start(t: np.ndarray, a: np.ndarray, f_test: np.ndarray, f_model: np.ndarray
               ) -> np.ndarray:
    """Start partners of the latent modes: Σ (MAC − |f_m − f_t| / f_t), uncapped.

    MAC alone can pair the first bending mode of a tall tower with a much
    higher one of the same direction (MAC 0.93 at 8 sensor levels, 6.6 times
    the frequency); the relative frequency distance, weighted like a MAC
    deficit and not capped, keeps the partners near in frequency.

    Parameters
    ----------
    t, a, f_test, f_model
        As in :func:`pair_strict`.

    Returns
    -------
    ndarray of int, shape (n_test,)
    """
    return pair_strict(t, a, f_test, f_model, frequency_weight=1.0, cap=np.inf)


def pair_robust(t: np.ndarray, a: np.ndarray, f_test: np.ndarray, f_model: np.ndarray
                ) -> np.ndarray:
    """The robust rule: the strict pairing, or as many pairs as the model has modes.

    Parameters
    ----------
    t, a, f_test, f_model
        As in :func:`pair_strict` (``a`` may have fewer columns than ``t``).

    Returns
    -------
    ndarray of int, shape (n_test,)
        −1 for a test mode without a partner.
    """
    n_t, n_c = t.shape[1], a.shape[1]
    if n_c >= n_t:
        return pair_strict(t, a, f_test, f_model)
    pairing = np.full(n_t, -1)
    if n_c > 0:  # fewer model modes than test modes: pair what can be paired
        r, c = linear_sum_assignment(-unit_mac(t, a))
        pairing[r] = c
    return pairing
