"""Model modes from an eigen-solution, paired with the test modes: the eigen-solution fit.

At every evaluation n_test + ``n_extra_modes`` model modes (and one more, to check
the gap above the highest) are solved with :func:`~bayesupdate.modal.solve_modes`
(sparse shift-invert Lanczos on large models) and paired with the test modes by the
strict rule (:func:`~bayesupdate.modalfit.pairing.pair_strict`); clusters of close
modes are found at the first fit and fitted as subspaces
(:mod:`bayesupdate.modalfit.clusters`).  The misfit is
:func:`~bayesupdate.modalfit.misfit.clustered_residuals`; the Jacobian comes from
Nelson's derivatives (:mod:`bayesupdate.modalfit.derivatives`) or, inside a cluster,
from the cluster's bordered solves.  The eigensensitivity estimator
(:mod:`bayesupdate.estimate.eigensens`) iterates on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import solve_modes
from ..modal.factor import fill_reducing_ordering
from .bordered import ModeSolver
from .clusters import (
    CLUSTER_FREQUENCY_WEIGHT,
    chosen_ritz,
    cluster_derivatives,
    cluster_jacobian,
    model_clusters,
    model_slots,
    profiled_by_mode,
)
from .data import ModalData, ModalDataError
from .derivatives import check_distinct, nelson_derivatives
from .misfit import ModalResiduals, clustered_residuals, modal_jacobian
from .pairing import pair_strict

__all__ = ["EigenProblem", "ModalFit"]


@dataclass
class ModalFit(ModalResiduals):
    """Model modes paired with the test modes at one parameter vector.

    The fields of :class:`ModalResiduals`, and:

    Attributes
    ----------
    pairing : ndarray of int, shape (n_test,)
        0-based model mode paired with each test mode.
    jac : ndarray, shape (n_test (1 + n_meas), n_p) or None
        ∂r/∂p of :attr:`residual`, once computed.
    """

    pairing: np.ndarray
    jac: np.ndarray | None = None
    #: Model mode of each latent slot (the partners, then the clusters' twins).
    slots: np.ndarray | None = None
    #: Data degrees of freedom each mode's shape fit takes beyond one scale factor
    #: (``clusters.profiled_by_mode``), shape (n_test,); None: none.
    profiled_by_mode: np.ndarray | None = None



class EigenProblem:
    """A model, test modes and their weights: model modes, pairing, residuals, Jacobian."""

    def __init__(self, model: ParametricModel, test: TestModes, n_extra_modes: int,
                 close_modes: bool = True):
        test.check_against(model.n_dof)
        self.close_modes = close_modes
        #: Clusters of close test modes (fixed at the first fit) and each one's extra modes.
        self.clusters: list | None = None
        if n_extra_modes < 0:
            raise ValueError(f"n_extra_modes must be >= 0, got {n_extra_modes}")
        self.model, self.test = model, test
        self.data = d = ModalData(test)
        self.m, self.lam_t, self.t, self.s_lambda, self.s_phi, self.weights = (
            d.m, d.lam_t, d.t, d.s_lambda, d.s_phi, d.weights)
        n_t = test.n_modes
        self.n_candidates = n_t + int(n_extra_modes)
        self.n_solve = self.n_candidates + 1  # one more to check the gap above the highest
        n_flex = model.n_dof
        M = model.mass()
        # DOFs with a zero row of M: massless, no mode (a lower bound of n_massless)
        zero_rows = int(np.count_nonzero(abs(M).sum(axis=1) == 0))
        if self.n_solve > model.n_dof - 6 - zero_rows:  # count its modes once
            sol = solve_modes(model.stiffness(), M, 1)
            n_flex = model.n_dof - sol.n_rigid - sol.n_massless
        self.n_solve = min(self.n_solve, n_flex)
        self.n_candidates = min(self.n_candidates, self.n_solve)
        if self.n_candidates < n_t:
            raise ModalDataError(
                f"the model has {n_flex} flexible modes, fewer than the {n_t} test modes")
        self.n_eigensolutions = 0
        self.n_factorizations = 0
        #: Nested dissection of K − λM's pattern for Nelson's LUs on shell-like models
        #: (``False``: not 2-D-like, COLAMD; ``None``: not yet looked at).
        self._ordering: np.ndarray | bool | None = None

    def fit(self, p: np.ndarray) -> ModalFit:
        """Model modes at ``p``, paired to the test modes by MAC, and the residuals."""
        K, M = self.model.stiffness(p), self.model.mass(p)
        sol = solve_modes(K, M, self.n_solve)
        self.n_eigensolutions += 1
        lam, shapes = sol.eigenvalues, sol.shapes
        nc = self.n_candidates
        phi_m = shapes[self.m]
        f_t = self.test.frequencies_hz
        pairing = pair_strict(self.t, phi_m[:, :nc], f_t, sol.frequencies_hz[:nc],
                              frequency_weight=CLUSTER_FREQUENCY_WEIGHT if self.clusters else None)
        if np.any(pairing < 0):
            raise ModalDataError("a test mode found no model partner")
        slots = self._slots(pairing, lam[:nc])
        r_lambda, r_phi, msf, mac = clustered_residuals(
            lam[slots], phi_m[:, slots], self.lam_t, self.t, self.s_lambda, self.s_phi,
            self.clusters)
        return ModalFit(p=np.array(p, dtype=float), eigenvalues=lam, shapes=shapes, mac=mac,
                        msf=msf, r_lambda=r_lambda, r_phi=r_phi, pairing=slots[:pairing.size],
                        slots=slots, profiled_by_mode=profiled_by_mode(
                            self.clusters, self.test.n_modes, self.data.shapes_weighted))

    def _slots(self, pairing: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Model mode of each latent slot (:func:`~bayesupdate.modalfit.clusters.model_slots`).

        The clusters are found at the first fit and kept.
        """
        if self.clusters is None:
            self.clusters = (model_clusters(self.lam_t, self.data.noise, pairing, lam, self.m.size)
                             if self.close_modes else [])
        return model_slots(self.clusters, pairing, lam)

    def jacobian(self, fit: ModalFit) -> None:
        """Fill ``fit.jac`` (Fox–Kapoor, Nelson and the MSF derivative)."""
        p = fit.p
        K, M = self.model.stiffness(p), self.model.mass(p)
        dK = self.model.stiffness_derivatives(p)
        dM = self.model.mass_derivatives(p)
        lam = fit.eigenvalues
        n_t, n_m, n_p = self.test.n_modes, self.m.size, self.model.n_params
        jac = np.zeros((n_t, 1 + n_m, n_p))
        in_cluster = np.zeros(n_t, dtype=bool)
        for c in self.clusters or ():
            modes = fit.slots[c.slots]
            modes = modes[np.argsort(lam[modes], kind="stable")]
            X = fit.shapes[:, modes]
            counter = [0]
            solvers = [ModeSolver(counter) for _ in modes]
            dmu, dX = cluster_derivatives(K, M, dK, dM, lam[modes], X, solvers, 1e-10)
            self.n_factorizations += counter[0]
            tt = c.tests
            chosen = chosen_ritz(lam[modes], self.lam_t[tt], self.s_lambda[tt])
            jac[tt] = cluster_jacobian(X[self.m], dX[:, self.m], dmu[chosen], self.t[:, tt],
                                       self.s_lambda[tt], self.s_phi[tt])
            in_cluster[tt] = True
        if self._ordering is None:
            q = fill_reducing_ordering(K + M)
            self._ordering = False if q is None else q
        ordering = None if self._ordering is False else self._ordering
        for i, j in enumerate(fit.pairing):
            if in_cluster[i]:
                continue
            check_distinct(self.test.labels[i], int(j), lam)
            dlam, dphi = nelson_derivatives(K, M, float(lam[j]), fit.shapes[:, j], dK, dM,
                                            ordering)
            self.n_factorizations += 1
            jac[i] = modal_jacobian(fit.shapes[self.m, j], dphi[self.m], dlam, fit.msf[i],
                                    self.t[:, i], self.s_lambda[i], self.s_phi[i])
        fit.jac = jac.reshape(n_t * (1 + n_m), n_p)
