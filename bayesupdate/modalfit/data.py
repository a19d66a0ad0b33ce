"""The modal data of every modal-data fit: unit test shapes and their whitening weights.

One definition of the data covariances the modal-data estimators, discovery and the
modal density whiten with: Eq. A1 (eigenvalues), Eq. A2 (shapes, on the unit test
shape), frequency-only data (docs/DESIGN.md §4e) and the relative weights of perfect
data.  :class:`ModalData` carries them with the test modes.
"""

from __future__ import annotations

import numpy as np

from ..measured.covariance import frequency_covariance, shape_variance
from ..measured.modes import TestModes

__all__ = ["ModalData", "ModalDataError", "modal_weights"]


class ModalDataError(ValueError):
    """Data or modes a modal-data fit cannot use (one clear message)."""


def modal_weights(test: TestModes) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Unit test shapes and the standard deviations that whiten the modal residuals.

    With a noise model (``sigma_omega`` and ``expected_mac`` both given) s_λ,i²
    is the variance of ω² of Eq. A1 and s_φ,i² the shape variance of Eq. A2 on
    the unit test shape; with ``sigma_omega`` alone (frequency-only data,
    :attr:`~bayesupdate.measured.modes.TestModes.frequency_only`) s_φ,i = ∞,
    so that the shapes carry no weight; with perfect data (neither given) the
    weights are relative: s_λ,i = λ_E,i and s_φ,i = 1.

    Parameters
    ----------
    test : TestModes

    Returns
    -------
    t : ndarray, shape (n_meas, n_test)
        Test shapes scaled to unit norm.
    s_lambda : ndarray, shape (n_test,)
        (rad/s)².
    s_phi : ndarray, shape (n_test,)
    description : str

    Raises
    ------
    ModalDataError
        A noise model with only one of the two variances, or fewer than two
        measured DOFs with Eq. A2.
    """
    t = test.shapes / np.linalg.norm(test.shapes, axis=0)
    if test.perfect:
        return (t, test.eigenvalues.copy(), np.ones(test.n_modes),
                "relative (perfect data): lambda error / lambda_test, unit shapes")
    if test.frequency_only:
        # the frequencies alone (docs/DESIGN.md §4e): an infinite shape sd whitens every shape
        # residual, and its Jacobian, to zero; the shapes still pair the modes
        return (t, np.sqrt(frequency_covariance(test.omega, test.sigma_omega)),
                np.full(test.n_modes, np.inf),
                "data covariances: Eq. A1 (lambda); frequency-only (no Eq. A2: shapes unweighted)")
    if not (test.sigma_omega and test.expected_mac is not None and test.expected_mac < 1.0):
        raise ModalDataError(
            "modal-data weights need sigma_omega > 0 (Eq. A1), with or without "
            "expected_mac < 1 (Eq. A2), or neither (perfect data, relative weights); "
            f"got sigma_omega={test.sigma_omega!r}, expected_mac={test.expected_mac!r}")
    if test.n_meas < 2:
        raise ModalDataError("Eq. A2 needs at least two measured DOFs")
    s_lambda = np.sqrt(frequency_covariance(test.omega, test.sigma_omega))
    s_phi = np.sqrt(shape_variance(t, test.expected_mac))
    return t, s_lambda, s_phi, "data covariances: Eq. A1 (lambda), Eq. A2 (unit shapes)"



class ModalData:
    """Test modes with their unit shapes and whitening weights (:func:`modal_weights`).

    Parameters
    ----------
    test : TestModes

    Attributes
    ----------
    test : TestModes
    t : ndarray, shape (n_meas, n_test)
        Unit test shapes.
    s_lambda, s_phi : ndarray, shape (n_test,)
        Whitening standard deviations of the eigenvalue, (rad/s)², and shape residuals.
    weights : str
        Their description.
    m : ndarray of int, shape (n_meas,)
        Measured DOFs.
    lam_t : ndarray, shape (n_test,)
        Test eigenvalues, (rad/s)².
    """

    def __init__(self, test: TestModes):
        self.test = test
        self.t, self.s_lambda, self.s_phi, self.weights = modal_weights(test)
        self.m = np.asarray(test.dofs, dtype=int)
        self.lam_t = test.eigenvalues

    @property
    def n_modes(self) -> int:
        """Number of test modes."""
        return self.test.n_modes

    @property
    def shapes_weighted(self) -> bool:
        """Whether the shape residuals carry weight (not frequency-only data)."""
        return bool(np.all(np.isfinite(self.s_phi)))

    @property
    def noise(self) -> np.ndarray | None:
        """s_λ for noisy data, None for perfect data (the clusters' noise criterion)."""
        return None if self.test.perfect else self.s_lambda
