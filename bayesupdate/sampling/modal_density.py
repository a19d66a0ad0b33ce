"""The modal density ``modal`` of Eqs. A1/A2 (formulas: :mod:`.likelihood`).

Registered in :mod:`bayesupdate.sampling.likelihood`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..kernel.residual import ResidualProblem
from ..modal.eigen import RIGID_TOL, solve_modes
from ..modal.massless import dense_mass_coordinates
from ..modalfit.clusters import CLUSTER_FREQUENCY_WEIGHT, model_clusters, model_slots
from ..modalfit.data import ModalData
from ..modalfit.misfit import clustered_residuals
from ..modalfit.pairing import pair_strict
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
        Models with at most this many DOFs are eigen-solved by one dense LAPACK
        call (massless coordinates of M condensed out exactly); 0 always uses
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
        # the dense path: M diagonalized, its massless coordinates condensed out exactly
        self.n_rigid = int(sol.n_rigid)
        self.n_massless = int(sol.n_massless)
        self.dense = False
        if model.n_dof <= int(dense_threshold):
            _, mu = dense_mass_coordinates(model.mass(dense=True))
            self.dense = int(np.count_nonzero(mu == 0.0)) == self.n_massless
        if n_model_modes < test.n_modes:
            raise ValueError(f"n_model_modes = {n_model_modes} is fewer than the "
                             f"{test.n_modes} test modes")
        self.n_model_modes = int(n_model_modes)
        self.min_mac = float(min_mac)
        # the whitening of every modal-data fit: Eq. A1, and Eq. A2 unless frequency-only
        self.data = ModalData(test)
        # close and repeated modes as subspaces, as the estimators fit them (found at p0)
        lam0, shapes0 = self.model_modes(model.initial)
        pairs0 = pair_strict(self.data.t, shapes0[test.dofs], test.frequencies_hz,
                             _hz(lam0), frequency_weight=CLUSTER_FREQUENCY_WEIGHT)
        self.clusters = [] if np.any(pairs0 < 0) else model_clusters(
            test.eigenvalues, self.data.s_lambda, pairs0, lam0, test.n_meas)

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
        """One LAPACK call on the pencil, its massless coordinates condensed out exactly.

        In coordinates where M is diagonal (φ = B φ̃,
        :func:`~bayesupdate.modal.massless.dense_mass_coordinates`), the modes of
        K̃ = BᵀKB satisfy φ̃_z = −K̃_zz⁻¹ K̃_za φ̃_a on the massless set z and
        (K̃_aa − K̃_az K̃_zz⁻¹ K̃_za) φ̃_a = λ diag(μ_a) φ̃_a (static condensation
        is exact without mass).  None when the general solver must decide: a
        massless count other than the model's, K̃_zz not positive definite, or
        rigid-body modes not cleanly apart from the flexible ones.
        """
        k = self.n_rigid + self.n_model_modes
        try:
            if self.n_massless == 0:
                lam, vecs = sla.eigh(K, M, subset_by_index=[0, k - 1], check_finite=False)
            else:
                B, mu = dense_mass_coordinates(M)
                z = mu == 0.0
                if int(np.count_nonzero(z)) != self.n_massless:
                    return None
                Ba, Bz = B[:, ~z], B[:, z]
                KBz = K @ Bz
                Kza = KBz.T @ Ba
                X = sla.cho_solve(sla.cho_factor(Bz.T @ KBz, check_finite=False), Kza,
                                  check_finite=False)
                Kc = Ba.T @ (K @ Ba) - Kza.T @ X
                lam, va = sla.eigh(0.5 * (Kc + Kc.T), np.diag(mu[~z]),
                                   subset_by_index=[0, k - 1], check_finite=False)
                vecs = Ba @ va - Bz @ (X @ va)
        except np.linalg.LinAlgError:  # K_zz or M not positive definite at this p
            return None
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
        """``frequency`` (Σ (λ_E − λ)²/q_λ) and ``shape`` (Σ (N_m−1)(1−MAC)/(1−E[MAC])).

        The misfit of :func:`~bayesupdate.modalfit.misfit.clustered_residuals` split
        into its two terms: ‖r_φ,i‖² = (1 − MAC_i)/s_φ,i² with s_φ² = (1 − E[MAC])/(N_m − 1)
        on the unit test shape (Eq. A2), zero for frequency-only data.
        """
        d = self.data
        lam, shapes = self.model_modes(p)
        psi = shapes[d.m]
        pairs = pair_strict(d.t, psi, d.test.frequencies_hz, _hz(lam), min_mac=self.min_mac,
                            frequency_weight=CLUSTER_FREQUENCY_WEIGHT if self.clusters else None)
        if np.any(pairs < 0):
            return {"frequency": np.inf, "shape": np.inf}
        slots = model_slots(self.clusters, pairs, lam)
        r_l, r_p, _, _ = clustered_residuals(lam[slots], psi[:, slots], d.lam_t, d.t,
                                             d.s_lambda, d.s_phi, self.clusters)
        shape = float(np.sum(r_p**2)) if d.shapes_weighted else 0.0
        return {"frequency": float(np.sum(r_l**2)), "shape": shape}

    def describe(self) -> dict[str, str]:
        """``n_model_modes`` and whether the shape term is on."""
        return {"n_model_modes": str(self.n_model_modes),
                "shape_term": "on" if self.data.shapes_weighted else "off"}

    @classmethod
    def start_method(cls, test) -> str | None:
        """The constrained estimate (docs/DESIGN.md §4c) when σ_ω is given, with or without Eq. A2.

        With σ_ω alone the data are frequency-only, and the constrained estimator
        fits that density too (:func:`~bayesupdate.modalfit.data.modal_weights`).
        """
        both = (bool(test.sigma_omega) and test.expected_mac is not None
                and test.expected_mac < 1)
        return "constrained" if both or test.frequency_only else None


def _hz(lam: np.ndarray) -> np.ndarray:
    """Natural frequencies √λ / 2π, Hz, of eigenvalues λ, (rad/s)² (negative ones: 0)."""
    return np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi)
