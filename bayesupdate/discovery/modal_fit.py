"""The robust modal fit of the discovery workflow: the data, the paired fit, the problem.

The pieces :mod:`bayesupdate.discovery.evidence` judges with (its docstring gives
the objective, the mixture cost c_u of an unmatched test mode and the speed
measures): :class:`ModalData` (the test modes with their A1/A2 variances and
c_u), :class:`RobustFit` (the paired, trimmed residuals at one p and their
Jacobian) and :class:`ModalProblem` (the model's modes at p, dense up to
:data:`DENSE_LIMIT` DOFs with the modal-expansion derivatives, sparse with
Nelson's beyond).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy import special

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import FewerModesError, ModalError, solve_modes
from ..modalfit import data as modal_data
from ..modalfit.derivatives import check_distinct, expansion_derivatives, nelson_derivatives
from ..modalfit.eigenfit import ModalFit
from ..modalfit.misfit import modal_jacobian, modal_residuals
from ..modalfit.pairing import pair_robust

__all__ = [
    "CLOSE_GAP",
    "DENSE_LIMIT",
    "OUTLIER_PROBABILITY",
    "PAIRING_WINDOW",
    "SCREEN_MAC",
    "ModalData",
    "ModalProblem",
    "RobustFit",
    "outlier_cost",
]

#: Largest model solved densely (full eigen-solution for the derivatives).
DENSE_LIMIT = 1500
#: Prior probability that a test mode has no counterpart in the model (the mixture).
OUTLIER_PROBABILITY = 0.01
#: Smallest MAC for which a test mode's residual informs the score test.
SCREEN_MAC = 0.5
#: Relative frequency gap below which two model modes count as close (score test).
CLOSE_GAP = 0.01
#: Model modes up to this multiple of the highest test frequency are pairing
#: candidates: a model may have modes the sensors hardly see between test modes.
PAIRING_WINDOW = 1.3


def dense_ok(model: ParametricModel) -> bool:
    """Dense modal expansion: a small model whose every DOF carries mass.

    The complete modal basis of the dense path needs M positive definite; massless
    DOFs (NASTRAN's lumped CBAR rotations) go to the sparse path, whose eigen-solution
    condenses them.  A positive diagonal is not enough: a CONM2 without inertia at an
    offset gives the rotations mass m e² on the diagonal, yet its 6 × 6 mass has rank
    3 (the massless stick of tests/io/test_nastran_reference.py), so M is tested by
    Cholesky.
    """
    if model.n_dof > DENSE_LIMIT:
        return False
    M = model.mass(dense=True)
    if float(np.diagonal(M).min()) <= 0.0:
        return False
    try:
        sla.cholesky(M, check_finite=False)
    except np.linalg.LinAlgError:
        return False
    return True


#: Relative rigid-body tolerance of :func:`bayesupdate.modal.solve_modes`.
RIGID_TOL = 1e-6


# ------------------------------------------------------------------ the data
class ModalData(modal_data.ModalData):
    """Test modes with their whitening weights and the cost of an unmatched mode.

    The fields of :class:`bayesupdate.modalfit.data.ModalData`, and ``c_u`` (the
    mixture's cost of each unmatched mode) and ``window_lambda`` (the pairing window).

    Parameters
    ----------
    test : TestModes
        With a noise model (``sigma_omega`` > 0, ``expected_mac`` < 1), or
        perfect data (then no mode is ever unmatched: c_u = ∞).
    outlier_probability : float
        ε of the mixture (module docstring).
    """

    def __init__(self, test: TestModes, outlier_probability: float = OUTLIER_PROBABILITY):
        super().__init__(test)
        self.c_u = outlier_cost(test, self.s_lambda, self.s_phi, outlier_probability)
        #: Model modes up to this eigenvalue are pairing candidates (besides the
        #: n_test + n_extra lowest): (PAIRING_WINDOW × highest test ω)².
        self.window_lambda = (PAIRING_WINDOW * float(np.max(test.omega))) ** 2


def outlier_cost(test: TestModes, s_lambda: np.ndarray, s_phi: np.ndarray,
                 eps: float = OUTLIER_PROBABILITY) -> np.ndarray:
    """c_u,i of the module docstring, shape (n_modes,) (∞ for perfect data)."""
    if test.perfect:
        return np.full(test.n_modes, np.inf)
    n = test.n_meas
    log_area = math.log(2.0) + 0.5 * n * math.log(math.pi) - special.gammaln(0.5 * n)
    span = 2.0 * float(np.max(test.eigenvalues))
    return (2.0 * math.log(span) + 2.0 * (log_area - math.log(2.0)) - 2.0 * math.log(eps)
            - np.log(2.0 * math.pi * s_lambda**2) - (n - 1) * np.log(2.0 * math.pi * s_phi**2))


def as_data(test: TestModes | ModalData) -> ModalData:
    return test if isinstance(test, ModalData) else ModalData(test)


# ------------------------------------------------------------------- the fit
@dataclass(kw_only=True)
class RobustFit(ModalFit):
    """Model modes paired with every test mode at one parameter vector.

    The fields of :class:`~bayesupdate.modalfit.eigenfit.ModalFit` (``pairing``
    −1 for a test mode without partner), and:

    Attributes
    ----------
    chi2 : ndarray, shape (n_test,)
        r_λ,i² + ‖r_φ,i‖² (∞ for a mode without partner).
    inlier : ndarray of bool, shape (n_test,)
        Paired (MAC ≥ :data:`SCREEN_MAC`) with χ²_i < c_u,i: inside the noise
        model.
    c_u : ndarray, shape (n_test,)
    jac, jac_in : ndarray, shape (n_test (1 + n_meas), n_p) or None
        ∂r/∂p over the paired modes (``jac``, the fit's guide) and over the
        inliers (``jac_in``, the evidence's curvature); other rows zero.
    basis : tuple or None
        (all eigenvalues, all shapes, index of each paired mode).
    """

    chi2: np.ndarray
    inlier: np.ndarray
    c_u: np.ndarray
    jac_in: np.ndarray | None = None
    basis: tuple | None = None

    @property
    def screen_rows(self) -> np.ndarray:
        """Test modes with a partner: paired with MAC ≥ :data:`SCREEN_MAC`."""
        return (self.pairing >= 0) & (self.mac >= SCREEN_MAC)

    @property
    def lost(self) -> list[int]:
        """0-based test modes without a partner of MAC ≥ :data:`SCREEN_MAC` (not screen rows)."""
        return [int(i) for i in np.flatnonzero(~self.screen_rows)]

    def _stack(self, mask: np.ndarray) -> np.ndarray:
        rl = np.where(mask, self.r_lambda, 0.0)
        rp = np.where(mask[None, :], self.r_phi, 0.0)
        return np.vstack([rl[None, :], rp]).T.ravel()

    @property
    def residual(self) -> np.ndarray:
        """Stacked residual of the modes with a partner, others zero (eigensens order)."""
        return self._stack(self.screen_rows)

    @property
    def residual_inlier(self) -> np.ndarray:
        """Stacked residual of the inliers."""
        return self._stack(self.inlier)

    @property
    def misfit(self) -> float:
        """The fit's guide: Σ χ²_i over the modes with a partner, c_u,i for the others.

        Continuous while a mode keeps its partner, so that a fit is pulled
        towards a large effect from far away (the mixture alone is flat there).
        """
        return float(np.sum(np.where(self.screen_rows, self.chi2, self.c_u)))

    @property
    def evidence_misfit(self) -> float:
        """The mixture: Σ_i min(χ²_i, c_u,i) (the evidence and the robust objective)."""
        return float(np.sum(np.where(self.screen_rows, np.minimum(self.chi2, self.c_u),
                                     self.c_u)))

    @property
    def statistic(self) -> float:
        """Σ over the inliers of χ²_i: the fit test's T."""
        return float(np.sum(self.chi2[self.inlier]))

    @property
    def residual_norms(self) -> np.ndarray:
        """χ²_i^½ per test mode."""
        return np.sqrt(self.chi2)

    @property
    def unmatched(self) -> list[int]:
        """0-based test modes outside the noise model (no partner, or χ²_i ≥ c_u,i)."""
        return [int(i) for i in np.flatnonzero(~self.inlier)]


def paired_fit(data: ModalData, p, lam: np.ndarray, shapes, phi_m: np.ndarray,
                n_candidates: int) -> RobustFit:
    """Pair every test mode with a model mode by MAC; per-mode χ², inliers (min with c_u)."""
    nc = min(n_candidates, lam.size)
    f_m = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi)
    pairing = pair_robust(data.t, phi_m[:, :nc], data.test.frequencies_hz, f_m[:nc])
    ok = pairing >= 0
    if nc > 0:
        a = np.where(ok[None, :], phi_m[:, np.maximum(pairing, 0)], data.t)
        lam_p = np.where(ok, lam[np.maximum(pairing, 0)], data.lam_t)
    else:
        a, lam_p = data.t, data.lam_t
    r_l, r_p, msf, mac = modal_residuals(lam_p, a, data.lam_t, data.t, data.s_lambda,
                                         data.s_phi)
    chi2 = np.where(ok, r_l**2 + np.sum(r_p**2, axis=0), np.inf)
    mac = np.where(ok, mac, 0.0)
    inlier = ok & (mac >= SCREEN_MAC) & (chi2 < data.c_u)
    return RobustFit(p=p, eigenvalues=lam, shapes=shapes, mac=mac, msf=msf, r_lambda=r_l,
                     r_phi=r_p, pairing=pairing, chi2=chi2, inlier=inlier, c_u=data.c_u)


class ModalProblem:
    """A model and the modal data: model modes, robust pairing, residuals, derivatives."""

    def __init__(self, model: ParametricModel, data: ModalData, n_extra_modes: int = 4):
        data.test.check_against(model.n_dof)
        self.model, self.data = model, data
        n_t = data.n_modes
        self.n = model.n_dof
        self.dense = dense_ok(model)
        self.n_candidates = n_t + int(n_extra_modes)
        self.n_solve = self.n_candidates + 1
        self.n_evaluations = 0
        self._derivs = None
        self._floor = None
        self._most: int | None = None  # fewer modes than this exist (massless DOFs)

    # ------------------------------------------------------------ eigen
    def _matrices(self, p):
        if self.dense:
            return self.model.stiffness(p, dense=True), self.model.mass(p, dense=True)
        return self.model.stiffness(p), self.model.mass(p)

    def _dense_modes(self, K, M, k: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Lowest k eigenpairs (k = n: all) and the count of rigid-body modes among them."""
        n = K.shape[0]
        k = min(k, n)
        try:
            if k >= n:
                lam, vec = sla.eigh(K, M, check_finite=False)
            else:
                lam, vec = sla.eigh(K, M, subset_by_index=[0, k - 1], check_finite=False)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ModalError(f"the eigen-solution failed ({exc}); M may not be positive "
                             "definite") from None
        if self._floor is None:
            kmax, mmax = float(np.abs(K).max()), float(np.abs(M).max())
            self._floor = math.sqrt(np.finfo(float).eps) * (
                kmax / mmax if kmax > 0 and mmax > 0 else 1.0)
        ref = lam[:min(lam.size, self.n_solve + 10)]
        thresh = RIGID_TOL * max(float(np.max(np.abs(ref))), self._floor)
        if lam[0] < -thresh:
            raise ModalError(f"K is not positive semi-definite: eigenvalue {lam[0]:.6g} < 0")
        n_rigid = int(np.count_nonzero(np.abs(ref) < thresh))
        return lam, vec, n_rigid

    def _flexible(self, p) -> tuple[np.ndarray, np.ndarray]:
        """The flexible modes up to the pairing window (at least ``n_solve``)."""
        K, M = self._matrices(p)
        self.n_evaluations += 1
        cut = self.data.window_lambda
        if self.dense:
            k = self.n_solve + 10
            while True:
                lam, vec, n_rigid = self._dense_modes(K, M, k)
                flex = lam[n_rigid:]
                if k >= self.n or (flex.size > self.n_solve and flex[-1] > cut):
                    break
                k = min(self.n, 2 * k)
            keep = max(self.n_solve, int(np.count_nonzero(flex <= cut)) + 1)
            return flex[:keep], vec[:, n_rigid:][:, :keep]
        if self._most is None:
            most, n_solve = self.n - 12, self.n_solve
        else:  # a count found by an earlier fit
            most = self._most
            n_solve = min(self.n_solve, most)
        done = None
        while True:
            try:
                sol = solve_modes(K, M, n_solve)
            except FewerModesError:
                if n_solve <= self.data.n_modes:
                    raise
                # massless DOFs: fewer modes than DOFs, a count M's pattern fixes for every p
                most = self._most = n_solve - 1
                if done is not None and done.eigenvalues.size >= most:
                    return done.eigenvalues, done.shapes
                n_solve -= 1
                continue
            if sol.eigenvalues[-1] > cut or n_solve >= most:
                return sol.eigenvalues, sol.shapes
            done = sol
            n_solve = min(2 * n_solve, most)

    def fit(self, p) -> RobustFit:
        """Model modes at ``p``, every test mode paired by MAC, per-mode χ² and inliers."""
        p = np.array(p, dtype=float)
        lam, shapes = self._flexible(p)
        nc = max(self.n_candidates, int(np.count_nonzero(lam <= self.data.window_lambda)))
        return paired_fit(self.data, p, lam, shapes, shapes[self.data.m], nc)

    # ------------------------------------------------------- derivatives
    def _parameter_derivatives(self, p):
        if self.model.is_affine and self._derivs is not None:
            return self._derivs
        d = (self.model.stiffness_derivatives(p), self.model.mass_derivatives(p))
        if self.model.is_affine:
            self._derivs = d
        return d

    def _full_basis(self, fit: RobustFit):
        """All eigenpairs at ``fit.p`` and the index of each paired mode among them."""
        if fit.basis is not None:
            return fit.basis
        K, M = self._matrices(fit.p)
        lam, vec, n_rigid = self._dense_modes(K, M, self.n)
        idx = np.where(fit.pairing >= 0, fit.pairing + n_rigid, -1)
        # the subset solution and the full one are the same modes (up to sign)
        fit.basis = (lam, vec, idx)
        return fit.basis

    def columns(self, fit: RobustFit, dK: Sequence, dM: Sequence,
                rows: np.ndarray | None = None) -> np.ndarray:
        """∂r/∂θ for matrices ∂K/∂θ, ∂M/∂θ, shape (n_test (1 + n_meas), len(dK)).

        ``rows`` (bool per test mode, default the screened modes) selects the
        test modes computed; the others' rows are zero.
        """
        data = self.data
        n_t, n_m, n_c = data.n_modes, data.m.size, len(dK)
        rows = fit.screen_rows if rows is None else rows
        out = np.zeros((n_t, 1 + n_m, n_c))
        if n_c == 0 or not np.any(rows):
            return out.reshape(n_t * (1 + n_m), n_c)
        SK = _stack(dK, self.n)
        SM = _stack(dM, self.n)
        if self.dense:
            lam_all, phi_all, idx = self._full_basis(fit)
            phi_m_all = phi_all[data.m]
        else:
            K, M = self._matrices(fit.p)
        for i in np.flatnonzero(rows):
            j = int(fit.pairing[i])
            if self.dense:
                g = int(idx[i])
                check_distinct(self.data.test.labels[i], g, lam_all)
                dlam, C = expansion_derivatives(lam_all, phi_all, g, SK, SM, n_c)
                da = phi_m_all @ C
                a = phi_m_all[:, g]
            else:
                check_distinct(self.data.test.labels[i], j, fit.eigenvalues)
                dlam, dphi = nelson_derivatives(K, M, float(fit.eigenvalues[j]),
                                                fit.shapes[:, j], list(_dense_list(dK, self.n)),
                                                list(_dense_list(dM, self.n)))
                da, a = dphi[data.m], fit.shapes[data.m, j]
            # the basis vector may differ in sign from the fit's: α a is invariant
            alpha = float(a @ data.t[:, i]) / float(a @ a)
            out[i] = modal_jacobian(a, da, dlam, alpha, data.t[:, i], data.s_lambda[i],
                                    data.s_phi[i])
        return out.reshape(n_t * (1 + n_m), n_c)

    def jacobian(self, fit: RobustFit) -> None:
        """Fill ``fit.jac`` (modes with a partner) and ``fit.jac_in`` (inliers)."""
        dK, dM = self._parameter_derivatives(fit.p)
        rows = fit.screen_rows | fit.inlier
        full = self.columns(fit, dK, dM, rows)
        n_m = self.data.m.size
        mask_in = np.repeat(fit.inlier, 1 + n_m)
        mask_sc = np.repeat(fit.screen_rows, 1 + n_m)
        fit.jac = np.where(mask_sc[:, None], full, 0.0)
        fit.jac_in = np.where(mask_in[:, None], full, 0.0)


def _stack(mats: Sequence, n: int):
    """Matrices (None for zero) stacked as one sparse (len·n, n) matrix, or None if all zero."""
    blocks = [sp.csr_matrix((n, n)) if m is None else sp.csr_matrix(m) for m in mats]
    if all(b.nnz == 0 for b in blocks):
        return None
    return sp.vstack(blocks, format="csr")


def _dense_list(mats: Sequence, n: int):
    for m in mats:
        yield sp.csr_matrix((n, n)) if m is None else m
