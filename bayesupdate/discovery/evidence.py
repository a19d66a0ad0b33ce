"""The judge of the discovery workflow: the modal-data χ², its evidence, candidate scores.

:mod:`bayesupdate.discovery.discover` decides with the modal-data objective of
:mod:`bayesupdate.estimate.eigensens` (A1 on λ, A2 isotropic on the unit shapes, the
modal scale factor profiled; the objective whose maximum the default
``constrained`` estimator shares), made robust to test modes the model
cannot produce:

    J(p) = Σ_i min(χ²_i(p), c_u,i) + (p − p₀)ᵀQ_p⁻¹(p − p₀),
    χ²_i = (λ_i(p) − λ_E,i)²/q_λ,i + ‖α_i φ_a,i(p) − φ̂_E,i‖²/σ_φ,i².

**Unmatched modes.**  The min is a two-component mixture, taken literally:
test mode i is either a noisy image of its MAC partner (the Gaussian of the
Appendix) or a mode the model has no counterpart for, with probability
ε = :data:`OUTLIER_PROBABILITY` and an uninformative density — its eigenvalue
uniform on [0, 2 max λ_E], its unit shape direction uniform on the sphere.
Equating the two densities gives the cost of an unmatched mode,

    c_u,i = 2 log(2 max λ_E) + 2 log(A_N/2) − 2 log ε − log(2π q_λ,i)
            − (N_m − 1) log(2π σ_φ,i²),

A_N = 2π^{N/2}/Γ(N/2) the area of the unit sphere in N_m dimensions (a shape
and its negative are one direction; the profiled scale removes one of the
N_m shape directions).  On the LADDER (96 sensors, E[MAC] = 0.999) c_u ≈ 800
against a noise-only χ²_i ≈ 97 ± 14: only a mode far outside the noise model
is unmatched.  Every model is judged on the same data — a mode no model
explains costs each of them c_u — so a candidate gains from such a mode only
by pairing it inside the noise, and candidates that leave it unmatched are
compared on the rest without the ties a huge mispaired residual produces.
The fit is the trimmed least squares of that mixture: residual rows of the
unmatched modes are zero, and the set is re-decided at every evaluation.

**Fit test.**  The data part T of J over the paired modes at its maximum is χ²
with ν = n_paired N_m − tr((DᵀD + Q_p⁻¹)⁻¹DᵀD) degrees of freedom to first
order (:func:`modal_state`, :class:`FitTest`); the test fails when p < α or
any test mode is unmatched.

**Evidence.**  Laplace (:func:`log_evidence`),

    log Z ≈ −½ J_min − ½ log det(DᵀD + Q_p⁻¹) + ½ log det Q_p⁻¹ + Σ_j log c_j
            + Σ_k [log π_k(θ̂_k) + ½ log 2π],

D = ∂r/∂p the Jacobian of the paired residuals, c_j the normalizer of a
Gaussian prior truncated to the parameter's physical range (log 2 for the
half-normal of an added quantity, ≈ log 2 for a loss on (0, 1] with its mean
at 1), and the last sum over parameters with a non-Gaussian prior density π_k
(a joint release's fixity, uniform on (0, 1]).

**Speed.**  Models up to :data:`DENSE_LIMIT` DOFs are solved densely: the
objective from the lowest modes (LAPACK, subset by index), the Jacobian from
one full eigen-solution and the exact modal expansion of the eigenvector
derivatives (Fox and Kapoor 1968; with every mode kept, it equals Nelson's
result), for the parameters and for thousands of candidates at once — the
candidates' ∂K φ are sparse, so their columns cost a sparse product each.
Larger models use :func:`bayesupdate.modal.solve_modes` and Nelson's method
(:func:`bayesupdate.estimate.eigensens.nelson_derivatives`).

**Scores** (:func:`score_candidates`): a score test (the Schur-complement
Gauss–Newton gain of each candidate over the paired modes), a rigid-body
*lift* screen for unmatched test modes (the mode a candidate's stiffness
lifts out of the model's rigid-body subspace, its MAC with the unmatched test
mode and the value that puts it at the test frequency), then a fit of the
best ones (a 1-D search of the candidate's value, then Levenberg–Marquardt on
every parameter) and their log-evidence gain over the current model.  A
candidate whose estimate leaves its physical range — a stiffness loss above
nominal, a release that wants to be rigid — is disqualified: the data ask for
a different effect.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy import special, stats

from ..estimate.eigensens import (
    REPEATED_RTOL,
    EigensensitivityError,
    modal_jacobian,
    modal_residuals,
    modal_weights,
    nelson_derivatives,
)
from ..estimate.optimizer import inverse_or_nan, levenberg_marquardt
from ..estimate.update import UpdateResult, prior_precision
from ..fem.parametric import ParametricModel
from ..modal.correlation import pair_modes
from ..modal.eigen import ModalError, solve_modes
from ..testdata.modes import TestModes

__all__ = [
    "DENSE_LIMIT",
    "OUTLIER_PROBABILITY",
    "PAIRING_WINDOW",
    "FitTest",
    "ModalData",
    "ModalState",
    "RobustFit",
    "log_evidence",
    "modal_objective",
    "modal_state",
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
def _dense_ok(model: ParametricModel) -> bool:
    """Dense modal expansion: a small model whose every DOF carries mass.

    The complete modal basis of the dense path needs M positive definite; massless
    DOFs (NASTRAN's lumped CBAR rotations) go to the sparse path, whose eigen-solution
    condenses them.  A positive diagonal is not enough: a CONM2 without inertia at an
    offset gives the rotations mass m e² on the diagonal, yet its 6 × 6 mass has rank
    3 (the massless stick of tests/test_nastran_reference.py), so M is tested by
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
_RIGID_TOL = 1e-6
#: Bounds of a refinement's starting value (multipliers; additive in prior stds).
_START_MULT = (0.05, 0.98)
_START_ADD = 5.0


# ------------------------------------------------------------------ the data
class ModalData:
    """Test modes with their whitening weights and the cost of an unmatched mode.

    Parameters
    ----------
    test : TestModes
        With a noise model (``sigma_omega`` > 0, ``expected_mac`` < 1), or
        perfect data (then no mode is ever unmatched: c_u = ∞).
    outlier_probability : float
        ε of the mixture (module docstring).
    """

    def __init__(self, test: TestModes, outlier_probability: float = OUTLIER_PROBABILITY):
        self.test = test
        self.t, self.s_lambda, self.s_phi, self.weights = modal_weights(test)
        self.m = np.asarray(test.dofs, dtype=int)
        self.lam_t = test.eigenvalues
        self.c_u = outlier_cost(test, self.s_lambda, self.s_phi, outlier_probability)
        #: Model modes up to this eigenvalue are pairing candidates (besides the
        #: n_test + n_extra lowest): (PAIRING_WINDOW × highest test ω)².
        self.window_lambda = (PAIRING_WINDOW * float(np.max(test.omega))) ** 2

    @property
    def n_modes(self) -> int:
        """Number of test modes."""
        return self.test.n_modes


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


def _as_data(test: TestModes | ModalData) -> ModalData:
    return test if isinstance(test, ModalData) else ModalData(test)


# ------------------------------------------------------------------- the fit
@dataclass
class RobustFit:
    """Model modes paired with every test mode at one parameter vector.

    Attributes
    ----------
    p : ndarray, shape (n_p,)
    eigenvalues : ndarray, shape (n_model,)
        Flexible eigenvalues computed, ascending.
    shapes : ndarray, shape (n_dof, n_model)
        Their mass-normalized shapes.
    pairing : ndarray of int, shape (n_test,)
        Model mode paired with each test mode by MAC (−1: none).
    mac, msf : ndarray, shape (n_test,)
    r_lambda : ndarray, shape (n_test,)
    r_phi : ndarray, shape (n_meas, n_test)
    chi2 : ndarray, shape (n_test,)
        r_λ,i² + ‖r_φ,i‖² (∞ for a mode without partner).
    inlier : ndarray of bool, shape (n_test,)
        Paired (MAC ≥ :data:`SCREEN_MAC`) with χ²_i < c_u,i: inside the noise
        model.
    c_u : ndarray, shape (n_test,)
    jac, jac_in : ndarray, shape (n_test (1 + n_meas), n_p) or None
        ∂r/∂p over the paired modes (``jac``, the fit's guide) and over the
        inliers (``jac_in``, the evidence's curvature); other rows zero.
    """

    p: np.ndarray
    eigenvalues: np.ndarray
    shapes: np.ndarray
    pairing: np.ndarray
    mac: np.ndarray
    msf: np.ndarray
    r_lambda: np.ndarray
    r_phi: np.ndarray
    chi2: np.ndarray
    inlier: np.ndarray
    c_u: np.ndarray
    jac: np.ndarray | None = None
    jac_in: np.ndarray | None = None
    basis: tuple | None = None  # (all eigenvalues, all shapes, index of each paired mode)

    @property
    def screen_rows(self) -> np.ndarray:
        """Test modes with a partner: paired with MAC ≥ :data:`SCREEN_MAC`."""
        return (self.pairing >= 0) & (self.mac >= SCREEN_MAC)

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


def _paired_fit(data: ModalData, p, lam: np.ndarray, shapes, phi_m: np.ndarray,
                n_candidates: int) -> RobustFit:
    """Pair every test mode with a model mode by MAC; per-mode χ², inliers (min with c_u)."""
    n_t = data.n_modes
    nc = min(n_candidates, lam.size)
    f_m = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi)
    pairing = np.full(n_t, -1)
    if nc >= n_t:
        pairing = pair_modes(data.t, phi_m[:, :nc], data.test.frequencies_hz, f_m[:nc])
    elif nc > 0:  # fewer model modes than test modes: pair what can be paired
        from scipy.optimize import linear_sum_assignment

        a = phi_m[:, :nc]
        mm = (data.t.T @ a) ** 2 / np.sum(a**2, axis=0)[None, :]
        r, c = linear_sum_assignment(-mm)
        pairing[r] = c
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
    return RobustFit(p, lam, shapes, pairing, mac, msf, r_l, r_p, chi2, inlier, data.c_u)


class ModalProblem:
    """A model and the modal data: model modes, robust pairing, residuals, derivatives."""

    def __init__(self, model: ParametricModel, data: ModalData, n_extra_modes: int = 4):
        data.test.check_against(model.n_dof)
        self.model, self.data = model, data
        n_t = data.n_modes
        self.n = model.n_dof
        self.dense = _dense_ok(model)
        self.n_candidates = n_t + int(n_extra_modes)
        self.n_solve = self.n_candidates + 1
        self.n_evaluations = 0
        self._derivs = None
        self._floor = None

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
        thresh = _RIGID_TOL * max(float(np.max(np.abs(ref))), self._floor)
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
        n_solve = self.n_solve
        while True:
            try:
                sol = solve_modes(K, M, n_solve)
            except ModalError:
                if n_solve <= self.data.n_modes:
                    raise
                n_solve -= 1
                continue
            if sol.eigenvalues[-1] > cut or n_solve >= self.n - 12:
                return sol.eigenvalues, sol.shapes
            n_solve = min(2 * n_solve, self.n - 12)

    def fit(self, p) -> RobustFit:
        """Model modes at ``p``, every test mode paired by MAC, per-mode χ² and inliers."""
        p = np.array(p, dtype=float)
        lam, shapes = self._flexible(p)
        nc = max(self.n_candidates, int(np.count_nonzero(lam <= self.data.window_lambda)))
        return _paired_fit(self.data, p, lam, shapes, shapes[self.data.m], nc)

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

    def _check_distinct(self, i: int, j: int, lam: np.ndarray) -> None:
        for k in (j - 1, j + 1):
            if 0 <= k < lam.size and abs(lam[k] - lam[j]) <= REPEATED_RTOL * abs(lam[j]):
                raise EigensensitivityError(
                    f"test mode {self.data.test.labels[i]} is paired with a model mode whose "
                    f"eigenvalue is repeated (relative gap "
                    f"{abs(lam[k] - lam[j]) / abs(lam[j]):.2g} < {REPEATED_RTOL:g}); the "
                    "eigenvector derivative needs distinct eigenvalues: drop one of these "
                    "test modes or break the symmetry")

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
                self._check_distinct(i, g, lam_all)
                lam_i, phi = float(lam_all[g]), phi_all[:, g]
                Fk = (SK @ phi).reshape(n_c, self.n) if SK is not None else None
                Fm = (SM @ phi).reshape(n_c, self.n) if SM is not None else None
                G = np.zeros((self.n, n_c))
                if Fk is not None:
                    G += phi_all.T @ Fk.T
                if Fm is not None:
                    G -= lam_i * (phi_all.T @ Fm.T)
                dlam = G[g].copy()
                denom = lam_i - lam_all
                denom[g] = np.inf
                C = G / denom[:, None]
                C[g] = -0.5 * (Fm @ phi) if Fm is not None else 0.0
                da = phi_m_all @ C
                a = phi[data.m]
            else:
                self._check_distinct(i, j, fit.eigenvalues)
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


# ---------------------------------------------------------- the modal judge
@dataclass(frozen=True)
class FitTest:
    """The "is anything missing?" test: the modal χ² at its maximum.

    Attributes
    ----------
    statistic : float
        T, the data part of the objective over the paired test modes.
    dof : float
        ν = n_paired N_m − tr((DᵀD + Q_p⁻¹)⁻¹DᵀD).
    pvalue : float
        P(χ²_ν ≥ T).
    alpha : float
        Level: something is missing when p < alpha or a test mode is an outlier.
    outliers : tuple of int
        0-based test modes outside the noise model (χ²_i ≥ c_u,i: no partner,
        or a partner too far for the noise model).
    """

    statistic: float
    dof: float
    pvalue: float
    alpha: float
    outliers: tuple[int, ...] = ()

    @property
    def passed(self) -> bool:
        """True when nothing is missing at level ``alpha``."""
        return self.pvalue >= self.alpha and not self.outliers


@dataclass
class ModalState:
    """A model fitted to the modal data: estimate, fit, test and evidence.

    Attributes
    ----------
    model : ParametricModel
    result : UpdateResult
        ``method="eigensensitivity"`` (the modal objective, robust to unmatched
        modes), with ``extra["fit"]`` the :class:`RobustFit` at the estimate.
    test : FitTest
    log_evidence : float
    extras : dict
        ``{parameter name: candidate}``: the added effects, whose priors enter
        the evidence (:func:`log_evidence`).
    data : ModalData
    """

    model: ParametricModel
    result: UpdateResult
    test: FitTest
    log_evidence: float
    extras: dict = field(default_factory=dict)
    data: ModalData | None = None

    @property
    def estimate(self) -> np.ndarray:
        """The parameters, shape (n_p,)."""
        return self.result.estimate

    @property
    def fit(self) -> RobustFit:
        """The :class:`RobustFit` at the estimate."""
        return self.result.extra["fit"]


def _curvature(model: ParametricModel, fit: RobustFit) -> tuple[np.ndarray, np.ndarray]:
    """The Laplace curvature DᵀD over the modes with a partner, and the prior precision.

    Over the modes with a partner rather than the inliers only: a model whose
    modes are all outside the noise model (a large missing effect) keeps a
    finite evidence for parameters without a prior.
    """
    prec, _ = prior_precision(model)
    return fit.jac.T @ fit.jac, prec


def log_evidence(model: ParametricModel, result: UpdateResult,
                 extras: Mapping[str, object] | None = None) -> float:
    """Laplace log evidence of a modal fit (module docstring), up to a data constant.

    Parameters
    ----------
    model : ParametricModel
    result : UpdateResult
        With ``extra["fit"]`` (a :class:`RobustFit` with its Jacobian).
    extras : dict, optional
        ``{name: candidate}`` (:class:`~bayesupdate.discovery.effects.Candidate`): for
        these parameters ``candidate.evidence_term(value)`` replaces the
        default truncation normalizer (a half-normal's log 2 for a positive
        parameter) — for a share prior it is the log prior density plus
        ½ log 2π — and ``candidate.evidence_precision(value)`` adds the
        prior's width to the curvature.  Other parameters without a prior get
        a flat, improper prior (equal in models that share them).

    Returns
    -------
    float
        −inf when the curvature is not positive definite.
    """
    extras = dict(extras or {})
    H, prec = _curvature(model, result.extra["fit"])
    _, std = prior_precision(model)
    width = np.array([float(extras[q.name].evidence_precision(float(v))) if q.name in extras
                      else 0.0 for q, v in zip(model.parameters, result.estimate)])
    try:
        L = np.linalg.cholesky(H + np.diag(prec + width))
    except np.linalg.LinAlgError:
        return -math.inf
    const = 0.0
    for q, s, pr, v in zip(model.parameters, std, prec, result.estimate):
        if pr > 0:
            const += 0.5 * math.log(pr)
        if q.name in extras:
            const += float(extras[q.name].evidence_term(float(v)))
        elif pr > 0 and q.positive:
            const += float(-stats.norm.logcdf(q.initial / s))
    return float(-0.5 * result.objective - np.sum(np.log(np.diag(L))) + const)


def modal_state(model: ParametricModel, test: TestModes | ModalData,
                start: np.ndarray | None = None, *, alpha: float = 0.01, max_iter: int = 20,
                n_extra_modes: int = 4, tol: float = 1e-6,
                extras: Mapping[str, object] | None = None) -> ModalState:
    """Fit the modal data from ``start`` and test the fit (module docstring).

    Parameters
    ----------
    model : ParametricModel
    test : TestModes or ModalData
        With ``sigma_omega`` > 0 and ``expected_mac`` < 1.
    start : ndarray, shape (n_p,), optional
        Starting point (default the prior mean), e.g. the residual estimate.
    alpha : float
    max_iter : int
    n_extra_modes : int
        Model modes beyond the test's, for the MAC pairing.
    tol : float
        Convergence threshold on the relative parameter step.
    extras : dict, optional
        The added effects by parameter name, for their priors (:func:`log_evidence`).

    Returns
    -------
    ModalState
    """
    data = _as_data(test)
    problem = ModalProblem(model, data, n_extra_modes)
    prec, prior_std = prior_precision(model)
    p0 = model.initial
    positive = np.array([q.positive for q in model.parameters], dtype=bool)
    p = p0.copy() if start is None else model.check_p(start).copy()
    fit = problem.fit(p)
    problem.jacobian(fit)

    def trial_fit(pp, base):
        try:
            return problem.fit(pp)
        except (ModalError, np.linalg.LinAlgError):
            return None

    if model.n_params and max_iter > 0:
        opt = levenberg_marquardt(fit, trial_fit, problem.jacobian, precision=prec, p0=p0,
                                  positive=positive, max_iter=max_iter, tol=tol)
        fit, p = opt.fit, opt.p
        converged, reason, it, history = opt.converged, opt.reason, opt.iterations, opt.history
    else:
        converged, reason, it, history = True, "no iteration", 0, []
    dp = p - p0
    guide = fit.misfit + float(dp @ (prec * dp))
    J = fit.evidence_misfit + float(dp @ (prec * dp))
    Hd = fit.jac_in.T @ fit.jac_in
    H = Hd + np.diag(prec)
    cov = inverse_or_nan(H) if model.n_params else np.zeros((0, 0))
    result = UpdateResult(
        names=model.names, initial=p0, estimate=p, prior_std=prior_std, covariance=cov,
        covariance_gn=cov.copy(), converged=converged, reason=reason, iterations=it,
        method="eigensensitivity", weighting="n/a", beta=None, history=history,
        objective=float(J), misfit=fit.evidence_misfit, residual_norms=fit.residual_norms,
        evaluation=None, covariance_note="Gauss-Newton (Laplace) covariance of the paired modes",
        extra={"fit": fit, "pairing": fit.pairing.copy(), "mac": fit.mac.copy(),
               "outliers": fit.unmatched, "guide_objective": float(guide),
               "eigensolutions": problem.n_evaluations})
    try:
        hat = float(np.trace(np.linalg.solve(H, Hd))) if model.n_params else 0.0
    except np.linalg.LinAlgError:
        hat = float(model.n_params)
    n_in = int(np.count_nonzero(fit.inlier))
    dof = max(n_in * data.test.n_meas - hat, 1.0)
    t = FitTest(fit.statistic, float(dof), float(stats.chi2.sf(fit.statistic, dof)), alpha,
                tuple(fit.unmatched))
    extras = dict(extras or {})
    return ModalState(model, result, t, log_evidence(model, result, extras), extras, data)


def modal_objective(model: ParametricModel, test: TestModes | ModalData, p: np.ndarray,
                    n_extra_modes: int = 4) -> float:
    """The robust modal objective J at ``p`` (χ² with unmatched modes at c_u, + prior).

    Equal to the objective of :func:`bayesupdate.estimate.eigensens.update_eigensensitivity`
    when every test mode is paired inside the noise model; ``inf`` when the
    eigen-solution fails.
    """
    data = _as_data(test)
    try:
        fit = ModalProblem(model, data, n_extra_modes).fit(p)
    except (ModalError, np.linalg.LinAlgError):
        return math.inf
    prec, _ = prior_precision(model)
    dp = np.asarray(p, dtype=float) - model.initial
    return fit.evidence_misfit + float(dp @ (prec * dp))
