"""The modal density ``modal`` of Eqs. A1/A2 (formulas: :mod:`.likelihood`).

Registered in :mod:`bayesupdate.sampling.likelihood`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..kernel.residual import ResidualProblem
from ..modal.correlation import mac, pair_modes
from ..modal.eigen import RIGID_TOL, solve_modes
from ..testdata.covariance import frequency_covariance
from .densities import Density

__all__ = ["ModalDensity"]


class ModalDensity(Density):
    """The eigen-solution likelihood: paired frequencies (A1) and MACs (A2).

    Parameters
    ----------
    problem : ResidualProblem
        Its model and test modes (the residual kernel is not evaluated).
    n_model_modes : int, optional
        Flexible model modes solved for the pairing (default: the number of
        test modes + 4, at most what the model has).
    min_mac : float
        Smallest MAC accepted for a pair; below it, −inf.
    dense_threshold : int
        Models with at most this many DOFs (M positive definite on the DOFs
        that have mass; those without, condensed out exactly) are eigen-solved
        by one dense LAPACK call; 0 always uses
        :func:`~bayesupdate.modal.solve_modes`.
    """

    def __init__(self, problem: ResidualProblem, *, n_model_modes: int | None = None,
                 min_mac: float = 0.0, dense_threshold: int = 600):
        test = problem.test
        if not test.sigma_omega:
            raise ValueError("the modal likelihood needs the frequency noise sigma_omega (Eq. A1)")
        if test.expected_mac is not None and not test.expected_mac < 1.0:
            raise ValueError("the modal likelihood needs expected_mac < 1 (noise-free shapes "
                             "have zero variance); give expected_mac=None to drop the shapes")
        if test.expected_mac is not None and test.n_meas < 2:
            raise ValueError("the modal shape term needs at least two measured DOFs (Eq. A2)")
        self.problem = problem
        model = problem.model
        sol = solve_modes(model.stiffness(), model.mass(), test.n_modes)
        if n_model_modes is None:
            # massless DOFs have no mode (infinite eigenvalues): not flexible modes
            n_flex = model.n_dof - sol.n_rigid - sol.n_massless
            n_model_modes = min(test.n_modes + 4, n_flex)
        # the dense path: M positive definite on the DOFs with mass, the others
        # (a CBAR's rotations under lumped mass) condensed out exactly
        self.n_rigid = int(sol.n_rigid)
        self.dense = False
        if model.n_dof <= int(dense_threshold):
            M0 = model.mass(dense=True)
            self._massless = np.flatnonzero(~np.any(M0, axis=1))
            self._massy = np.setdiff1d(np.arange(model.n_dof), self._massless)
            self.dense = (sol.n_massless == self._massless.size
                          and _positive_definite(M0[np.ix_(self._massy, self._massy)]))
        if n_model_modes < test.n_modes:
            raise ValueError(f"n_model_modes = {n_model_modes} is fewer than the "
                             f"{test.n_modes} test modes")
        self.n_model_modes = int(n_model_modes)
        self.min_mac = float(min_mac)
        self.q_lambda = frequency_covariance(test.omega, test.sigma_omega)
        if test.expected_mac is None:
            self.shape_weight = None
        else:
            self.shape_weight = (test.n_meas - 1) / (1.0 - float(test.expected_mac))

    def model_modes(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lowest ``n_model_modes`` flexible eigenvalues (n,) and shapes (n_dof, n) at p."""
        model = self.problem.model
        if self.dense:
            modes = self._dense_modes(model.stiffness(p, dense=True), model.mass(p, dense=True))
            if modes is not None:
                return modes
        sol = solve_modes(model.stiffness(p), model.mass(p), self.n_model_modes)
        return sol.eigenvalues, sol.shapes

    def _dense_modes(self, K: np.ndarray, M: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray] | None:
        """One LAPACK call on the pencil, its massless DOFs z condensed out exactly.

        With M_zz = 0 the modes satisfy φ_z = −K_zz⁻¹ K_za φ_a and
        (K_aa − K_az K_zz⁻¹ K_za) φ_a = λ M_aa φ_a (static condensation is exact
        for DOFs without mass).  None when the general solver must decide: K_zz
        not positive definite, mass on z at this p, or rigid-body modes not
        cleanly apart from the flexible ones.
        """
        a, z = self._massy, self._massless
        k = self.n_rigid + self.n_model_modes
        if z.size == 0:
            lam, vecs = sla.eigh(K, M, subset_by_index=[0, k - 1], check_finite=False)
        else:
            if np.any(M[z]):
                return None
            try:
                factor = sla.cho_factor(K[np.ix_(z, z)], check_finite=False)
            except np.linalg.LinAlgError:
                return None
            X = sla.cho_solve(factor, K[np.ix_(z, a)], check_finite=False)
            Kc = K[np.ix_(a, a)] - K[np.ix_(a, z)] @ X
            lam, va = sla.eigh(Kc, M[np.ix_(a, a)], subset_by_index=[0, k - 1],
                               check_finite=False)
            vecs = np.empty((K.shape[0], k))
            vecs[a], vecs[z] = va, -X @ va
        r = self.n_rigid
        # strain energy |φᵀKφ| / (|φ|ᵀ|K||φ|) of the rigid modes and of the first flexible
        phi = vecs[:, :r + 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = (np.abs(np.einsum("ik,ik->k", phi, K @ phi))
                     / np.einsum("ik,ik->k", np.abs(phi), np.abs(K) @ np.abs(phi)))
        if np.all(ratio[:r] <= RIGID_TOL) and ratio[r] > RIGID_TOL and lam[r] > 0.0:
            return lam[r:], vecs[:, r:]
        return None

    def terms(self, p: np.ndarray) -> dict[str, float]:
        """``frequency`` (Σ (λ_E − λ)²/q_λ) and ``shape`` (Σ (N_m−1)(1−MAC)/(1−E[MAC]))."""
        test = self.problem.test
        lam, shapes = self.model_modes(p)
        psi = shapes[test.dofs]
        macs = mac(test.shapes, psi)
        pairs = pair_modes(test.shapes, psi, test.frequencies_hz,
                           np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi), min_mac=self.min_mac)
        if np.any(pairs < 0):
            return {"frequency": np.inf, "shape": np.inf}
        freq = float(np.sum((test.eigenvalues - lam[pairs]) ** 2 / self.q_lambda))
        shape = 0.0
        if self.shape_weight is not None:
            shape = float(self.shape_weight
                          * np.sum(1.0 - macs[np.arange(test.n_modes), pairs]))
        return {"frequency": freq, "shape": shape}

    def describe(self) -> dict[str, str]:
        """``n_model_modes`` and whether the shape term is on."""
        return {"n_model_modes": str(self.n_model_modes),
                "shape_term": "off" if self.shape_weight is None else "on"}

    @classmethod
    def start_method(cls, test) -> str | None:
        """The constrained estimate when both noise models are given (DESIGN §4c)."""
        both = (bool(test.sigma_omega) and test.expected_mac is not None
                and test.expected_mac < 1)
        return "constrained" if both else None


def _positive_definite(M: np.ndarray) -> bool:
    """True when the dense symmetric M has a Cholesky factor."""
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        return False
    return True
