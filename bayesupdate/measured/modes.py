"""The test-modes container: what a modal test gives to the updating.

:class:`TestModes` holds the identified frequencies and the mode shapes at the
measured DOFs (given as global model DOF indices), with the optional noise
descriptions of the paper's Appendix (``sigma_omega`` in rad/s for Eq. A1,
``expected_mac`` for Eq. A2).  Without either, the data are perfect and the
residual weights are the identity (the paper's truss example).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError

__all__ = ["TestModes", "TestDataError", "UNSEEN_RATIO", "warn_frequency_order"]

#: A test mode whose shape norm at the sensors is at most this fraction of the largest
#: mode's is zero to round-off: the sensors do not see it (an out-of-plane mode of a
#: frame measured in its plane has 1e-13 of the in-plane modes' norm).
UNSEEN_RATIO = 1e-9


class TestDataError(InputError):
    """Test data that cannot be used (one clear message)."""

    __test__ = False  # not a pytest test class


@dataclass(frozen=True)
class TestModes:
    """Identified modes of a test.

    Parameters
    ----------
    frequencies_hz : ndarray, shape (n_modes,)
        Test natural frequencies, Hz (positive, finite).
    shapes : ndarray, shape (n_meas, n_modes)
        Mode shapes at the measured DOFs (any scale and sign).
    dofs : ndarray of int, shape (n_meas,)
        Global model DOF index of each measured DOF (distinct).
    sigma_omega : float or None
        Standard deviation of the frequency estimates, rad/s (Eq. A1).
    expected_mac : float or None
        Expected MAC between replicate shape estimates (Eq. A2).
    labels : sequence of str, optional
        Names of the test modes (default ``"1"``, ``"2"``, ...).
    meta : dict
        Free-form metadata (for example the truth a synthetic set was made at).
    """

    __test__ = False  # not a pytest test class

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    dofs: np.ndarray
    sigma_omega: float | None = None
    expected_mac: float | None = None
    labels: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = np.atleast_1d(np.asarray(self.frequencies_hz, dtype=float))
        s = np.asarray(self.shapes, dtype=float)
        d = np.atleast_1d(np.asarray(self.dofs))
        if f.ndim != 1 or f.size == 0:
            raise TestDataError("test data: frequencies must be a non-empty 1-D list")
        if not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise TestDataError("test data: every frequency must be finite and positive")
        if s.ndim == 1:
            s = s[:, None]
        if s.ndim != 2 or s.shape[1] != f.size:
            raise TestDataError(
                f"test data: shapes have shape {s.shape}, expected (n_meas, {f.size}) "
                f"(one column per frequency)"
            )
        if s.shape[0] != d.size:
            raise TestDataError(
                f"test data: shapes have {s.shape[0]} rows but {d.size} measured DOFs are listed"
            )
        if not np.all(np.isfinite(s)):
            raise TestDataError("test data: mode shapes contain NaN or inf")
        norms = np.linalg.norm(s, axis=0)
        if np.any(norms == 0):
            raise TestDataError("test data: a mode shape is all zeros")
        unseen = np.flatnonzero(norms <= UNSEEN_RATIO * norms.max())
        if unseen.size:
            raise TestDataError(
                f"test data: the shape of mode(s) {', '.join(str(k + 1) for k in unseen)} is "
                f"zero to round-off at every sensor (norm {norms[unseen[0]]:.2g} against "
                f"{norms.max():.2g}); a mode the sensors do not see cannot be paired or "
                "updated on: drop it, or measure the DOFs it moves")
        if d.dtype.kind not in "iu":
            if not np.all(np.equal(np.mod(d, 1), 0)):
                raise TestDataError("test data: DOF indices must be integers")
            d = d.astype(int)
        if len(set(d.tolist())) != d.size:
            raise TestDataError("test data: a measured DOF is listed twice")
        if np.any(d < 0):
            raise TestDataError("test data: negative DOF index")
        if self.sigma_omega is not None and not (np.isfinite(self.sigma_omega)
                                                 and self.sigma_omega > 0):
            raise TestDataError(
                f"test data: sigma_omega = {float(self.sigma_omega)!r} must be finite and positive "
                "(rad/s, Eq. A1): 0 would weight the frequencies without limit; leave out "
                "both sigma_omega and expected_mac for perfect data")
        if self.expected_mac is not None and not (0 < self.expected_mac <= 1):
            raise TestDataError("test data: expected_mac must lie in (0, 1]")
        labels = tuple(self.labels) or tuple(str(i + 1) for i in range(f.size))
        if len(labels) != f.size:
            raise TestDataError("test data: one label per mode is needed")
        object.__setattr__(self, "frequencies_hz", f)
        object.__setattr__(self, "shapes", s)
        object.__setattr__(self, "dofs", d.astype(int))
        object.__setattr__(self, "labels", labels)

    def __repr__(self) -> str:
        """A short summary: counts, frequencies and the noise model, not the arrays."""
        f = self.frequencies_hz
        hz = ", ".join(f"{v:.4g}" for v in f[:6]) + (", ..." if f.size > 6 else "")
        if self.perfect:
            noise = "perfect data (no noise model)"
        else:
            noise = ", ".join(
                ([f"sigma_omega={self.sigma_omega:.4g} rad/s"] if self.sigma_omega else [])
                + ([f"expected_mac={self.expected_mac:.4g}"]
                   if self.expected_mac is not None else []))
        return (f"TestModes({self.n_modes} modes at {self.n_meas} measured DOFs; "
                f"frequencies {hz} Hz; {noise})")

    __str__ = __repr__

    @property
    def n_modes(self) -> int:
        """Number of test modes."""
        return int(self.frequencies_hz.size)

    @property
    def n_meas(self) -> int:
        """Number of measured DOFs."""
        return int(self.dofs.size)

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies, rad/s, shape ``(n_modes,)``."""
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def eigenvalues(self) -> np.ndarray:
        """Test eigenvalues λ = ω², (rad/s)², shape ``(n_modes,)``."""
        return self.omega**2

    @property
    def perfect(self) -> bool:
        """True when no noise model is given (Q_i = I)."""
        return self.sigma_omega is None and self.expected_mac is None

    @property
    def frequency_only(self) -> bool:
        """True when only the frequencies carry information: σ_ω given, no Eq. A2 shape model.

        Ambient tests and textbook frames often give frequencies alone (shapes at
        one DOF, or none worth weighting); the modal-data density then has its
        frequency term only (Q_φ = 0 of the shapes' information: docs/DESIGN.md §4e).
        """
        return bool(self.sigma_omega) and self.expected_mac is None

    @property
    def n_data(self) -> int:
        """Independent data: one eigenvalue and n_meas − 1 shape components per mode.

        (The modal scale factor is profiled.)  Frequency-only data: one per mode.
        """
        return self.n_modes if self.frequency_only else self.n_modes * self.n_meas

    def check_against(self, n_dof: int) -> None:
        """Raise if a measured DOF index is outside a model of ``n_dof`` DOFs."""
        bad = self.dofs[(self.dofs < 0) | (self.dofs >= n_dof)]
        if bad.size:
            raise TestDataError(
                f"test data: DOF index {int(bad[0])} is out of range for a model of {n_dof} DOFs"
            )

    def select(self, modes: Sequence[int]) -> TestModes:
        """The subset of modes with the given 0-based positions."""
        idx = list(modes)
        return replace(
            self,
            frequencies_hz=self.frequencies_hz[idx],
            shapes=self.shapes[:, idx],
            labels=tuple(self.labels[i] for i in idx),
        )

    def with_noise(self, sigma_omega: float | None, expected_mac: float | None) -> TestModes:
        """A copy with another noise description."""
        return replace(self, sigma_omega=sigma_omega, expected_mac=expected_mac)


def warn_frequency_order(test: TestModes, source: str) -> None:
    """Warn, in one line naming the modes, when the test's frequencies are not ascending.

    A test may list its modes in another order than by frequency, so this is a
    warning, not a refusal; nothing downstream relies on the order (each estimator
    and the correlation tables pair every test mode with the model mode its shape and
    frequency match, and a case's ``modes`` and stages count the test's own
    numbers).  Two adjacent modes out of order are, however, the usual sign that the
    frequencies (or the shapes) of two modes were swapped in the test file.

    Parameters
    ----------
    test : TestModes
        The test data as read.
    source : str
        The file named in the message.
    """
    f = test.frequencies_hz
    pairs = [k for k in range(f.size - 1) if f[k] > f[k + 1]]
    if not pairs:
        return
    said = "; ".join(f"{test.labels[k]} and {test.labels[k + 1]} ({f[k]:.6g} Hz before "
                     f"{f[k + 1]:.6g} Hz)" for k in pairs[:3])
    more = f"; and {len(pairs) - 3} more" if len(pairs) > 3 else ""
    warnings.warn(f"{source}: test modes {said}{more} are out of frequency order; each test "
                  "mode is still paired with the model mode its shape and frequency match, "
                  "but check that the two modes' frequencies or shapes are not swapped",
                  UserWarning, stacklevel=3)
