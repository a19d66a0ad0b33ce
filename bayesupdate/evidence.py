"""The judge of the discovery workflow: the modal-data χ², its evidence, candidate scores.

:mod:`bayesupdate.discover` decides with the modal-data objective of
:mod:`bayesupdate.eigensens` (A1 on λ, A2 isotropic on the unit shapes, the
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
(:func:`bayesupdate.eigensens.nelson_derivatives`).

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

from .effects import Candidate
from .eigensens import (
    REPEATED_RTOL,
    EigensensitivityError,
    modal_jacobian,
    modal_residuals,
    modal_weights,
    nelson_derivatives,
)
from .fem.parametric import ParametricModel
from .modal.correlation import pair_modes
from .modal.eigen import ModalError, solve_modes
from .optimizer import inverse_or_nan, levenberg_marquardt
from .testdata.modes import TestModes
from .update import UpdateResult, prior_precision

__all__ = [
    "DENSE_LIMIT",
    "OUTLIER_PROBABILITY",
    "PAIRING_WINDOW",
    "CandidateScore",
    "FitTest",
    "ModalData",
    "ModalState",
    "RobustFit",
    "log_evidence",
    "modal_objective",
    "modal_state",
    "score_candidates",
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
        ``{name: candidate}`` (:class:`~bayesupdate.effects.Candidate`): for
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

    Equal to the objective of :func:`bayesupdate.eigensens.update_eigensensitivity`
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


# ------------------------------------------------------------- the scoring
@dataclass
class CandidateScore:
    """A scored candidate.

    Attributes
    ----------
    candidate : Candidate
    linear_gain : float
        Screening score: log-evidence gain of one Gauss–Newton step (score
        test), or of the lift screen for an unmatched mode, whichever is larger.
    step : float
        That step of the candidate parameter from its no-effect value.
    log_evidence_gain : float or None
        Laplace gain after the fit with the candidate (None if not refined,
        −inf if the fit failed or the candidate was disqualified).
    estimate, std : float
        The candidate parameter and its posterior std (NaN if not refined).
    state : ModalState or None
        The current model with the candidate, fitted.
    note : str
        Why a refinement failed or the candidate was disqualified.
    disqualified : bool
        The estimate left the kind's physical range.
    """

    candidate: Candidate
    linear_gain: float
    step: float = 0.0
    log_evidence_gain: float | None = None
    estimate: float = math.nan
    std: float = math.nan
    state: ModalState | None = None
    note: str = ""
    disqualified: bool = False
    lift_value: float | None = None
    magnitude: float = -math.inf
    secant_gain: float = -math.inf
    secant_value: float = math.nan

    @property
    def value(self) -> float:
        """Physical value of the estimate (multiplier, mass, stiffness, fixity ...)."""
        return self.candidate.value(self.estimate)

    @property
    def score(self) -> float:
        """The refined gain if there is one, else the screening score."""
        return self.linear_gain if self.log_evidence_gain is None else self.log_evidence_gain

    @property
    def qualified(self) -> bool:
        """Refined, within its bounds, with a finite gain."""
        return (self.log_evidence_gain is not None and not self.disqualified
                and np.isfinite(self.log_evidence_gain))


def _screen_mask(fit: RobustFit, data: ModalData) -> np.ndarray:
    """Rows of the stacked residual kept by the score test (close modes: eigenvalue only)."""
    n_t, n_m = data.n_modes, data.m.size
    keep = np.ones((n_t, 1 + n_m))
    f = np.sqrt(np.maximum(fit.eigenvalues, 0.0))
    for i, j in enumerate(fit.pairing):
        if j < 0:
            continue
        others = np.delete(f, j)
        if others.size and np.min(np.abs(others - f[j])) < CLOSE_GAP * f[j]:
            keep[i, 1:] = 0.0
    return keep.ravel()


def _screen(state: ModalState, candidates: Sequence[Candidate],
            problem: ModalProblem | None = None) -> list[CandidateScore]:
    """Score test of every candidate: Schur-complement Gauss–Newton gain at the current fit.

    The shape rows of a test mode whose model partner lies within
    :data:`CLOSE_GAP` (relative frequency) of another model mode are left
    out: there a tiny change rotates the pair, and those derivatives would
    swamp every candidate's column (the eigenvalue rows stay).
    """
    model, fit = state.model, state.fit
    data = state.data
    problem = problem or ModalProblem(model, data)
    if fit.jac is None:
        problem.jacobian(fit)
    keep = _screen_mask(fit, data)
    r, J = fit.residual * keep, fit.jac * keep[:, None]
    prec, _ = prior_precision(model)
    p = state.estimate
    A = J.T @ J + np.diag(prec)
    g = J.T @ r + prec * (p - model.initial)
    Jc = problem.columns(fit, [c.screen_dK for c in candidates],
                         [c.screen_dM for c in candidates]) * keep[:, None]
    try:
        Ainv_h = np.linalg.solve(A, J.T @ Jc)
        Ainv_g = np.linalg.solve(A, g)
    except np.linalg.LinAlgError:
        Ainv_h, Ainv_g = np.zeros((p.size, len(candidates))), np.zeros(p.size)
    hc = J.T @ Jc
    jj = np.einsum("ij,ij->j", Jc, Jc)
    jr = Jc.T @ r
    out = []
    for k, c in enumerate(candidates):
        gauss = c.gaussian_prior
        pc = 1.0 / c.prior_std**2 if gauss else 0.0
        s = float(jj[k] + pc - hc[:, k] @ Ainv_h[:, k])
        gt = float(jr[k] + pc * (c.screen_zero - c.initial) - hc[:, k] @ Ainv_g)
        if not (s > 0 and np.isfinite(s) and np.isfinite(gt)):
            out.append(CandidateScore(c, -math.inf, note="no sensitivity"))
            continue
        step = -gt / s
        mag = 0.5 * gt**2 / s
        if not c.screen_sign_ok(step):
            out.append(CandidateScore(c, -math.inf, step, note="would leave its bounds",
                                      magnitude=mag))
            continue
        if gauss:
            gain = 0.5 * gt**2 / s + 0.5 * math.log(pc / s) + c.log_prior_normalizer()
        else:  # a share prior: its density and its width (as for a release's compliance)
            gain = (0.5 * gt**2 / s - 0.5 * math.log(s + c.evidence_precision(step))
                    + c.screen_log_prior(step))
        out.append(CandidateScore(c, float(gain), float(step), magnitude=mag))
    return out


def _lift_screen(state: ModalState, candidates: Sequence[Candidate],
                 scores: list[CandidateScore]) -> None:
    """Score candidates on unmatched test modes near the model's rigid-body modes.

    A stiffness p ΔK added to a model with rigid-body modes Φ_R lifts them to
    the eigenpairs of p Φ_Rᵀ ΔK Φ_R (first order, Φ_Rᵀ M Φ_R = I).  For each
    unmatched test mode the lifted shape of largest MAC gives its predicted χ²
    (shape part; the value p puts it at the test frequency), and a gain
    ½ (c_u − χ²) when that is below c_u.  Updates ``scores`` in place.
    """
    fit, data, model = state.fit, state.data, state.model
    unmatched = fit.unmatched
    if not unmatched:
        return
    try:
        sol = solve_modes(model.stiffness(state.estimate), model.mass(state.estimate), 1)
    except ModalError:
        return
    R = sol.rigid_shapes
    if R.shape[1] == 0:
        return
    Rm = R[data.m]
    for k, c in enumerate(candidates):
        dK = c.screen_dK
        if dK is None or c.multiplier or dK.nnz == 0:
            continue
        A = R.T @ (dK @ R)
        A = 0.5 * (A + A.T)
        w, y = np.linalg.eigh(A)
        best = None
        for lam_c, v in zip(w, y.T):
            if lam_c <= 1e-12 * max(1.0, float(np.abs(w).max())):
                continue
            a = Rm @ v
            aa = float(a @ a)
            if aa <= 0:
                continue
            for i in unmatched:
                t = data.t[:, i]
                mac = float(a @ t) ** 2 / aa
                chi2 = (1.0 - mac) / data.s_phi[i] ** 2
                gain = 0.5 * (data.c_u[i] - chi2)
                value = data.lam_t[i] / lam_c
                if gain > 0 and (best is None or gain > best[0]):
                    best = (gain, value)
        if best is not None and best[0] > scores[k].linear_gain:
            scores[k] = CandidateScore(c, float(best[0]), float(best[1] - c.zero),
                                       note="lifts a rigid-body mode to an unmatched test mode",
                                       lift_value=float(best[1]),
                                       magnitude=max(scores[k].magnitude, float(best[0])))


class _Reanalysis:
    """Modes of K + ΔK, M + ΔM for local changes ΔK, ΔM, by Rayleigh–Ritz.

    The basis: the state's lowest modes (rigid-body modes included, so that a
    lifted one is seen) and the static corrections (K − σM)⁻¹ E at the DOFs
    the change touches (E: their unit vectors), M-orthonormalized against the
    modes — the classical modal-plus-residual-flexibility reanalysis, exact
    for a change of rank ≤ the corrections when every mode is kept, accurate
    to O((λ/λ_cut)²) otherwise.
    """

    def __init__(self, state: ModalState, n_extra_modes: int = 4, n_more: int = 16):
        model, data = state.model, state.data
        p = state.estimate
        self.data = data
        self.n_candidates = data.n_modes + n_extra_modes
        self.n_solve = self.n_candidates + 1
        self.dense = _dense_ok(model)
        n = model.n_dof
        if self.dense:
            K, M = model.stiffness(p, dense=True), model.mass(p, dense=True)
            lam, phi = sla.eigh(K, M, check_finite=False)
        else:
            K, M = model.stiffness(p).tocsc(), model.mass(p).tocsc()
            sol = solve_modes(K, M, min(self.n_solve + n_more, n - 7))
            lam = np.concatenate([np.zeros(sol.n_rigid), sol.eigenvalues])
            phi = np.hstack([sol.rigid_shapes, sol.shapes])
        ref = lam[:min(lam.size, self.n_solve + 10)]
        self.thresh = _RIGID_TOL * float(np.max(np.abs(ref)))
        n_rigid = int(np.count_nonzero(np.abs(ref) < self.thresh))
        self.cut = data.window_lambda
        n_win = int(np.count_nonzero(lam[n_rigid:] <= 1.3 * self.cut))
        m = min(lam.size, n_rigid + max(self.n_solve, n_win) + n_more)
        self.lam, self.phi = lam[:m], phi[:, :m]
        flex = lam[n_rigid:]
        sigma = -0.5 * float(flex[0]) if flex.size and flex[0] > 0 else -1.0
        self.K, self.M = K, M
        if self.dense:
            self.factor = sla.lu_factor(K - sigma * M, check_finite=False)
        else:
            from scipy.sparse.linalg import splu

            self.factor = splu((K - sigma * M).tocsc())

    def _solve(self, E: np.ndarray) -> np.ndarray:
        if self.dense:
            return sla.lu_solve(self.factor, E, check_finite=False)
        return self.factor.solve(E)

    def basis(self, rows: np.ndarray):
        """The reduced basis for changes on ``rows``: (V at the sensors, V at rows, K_r, n)."""
        n = self.K.shape[0]
        E = np.zeros((n, rows.size))
        E[rows, np.arange(rows.size)] = 1.0
        Y = self._solve(E)
        MY = self.M @ Y
        Y = Y - self.phi @ (self.phi.T @ MY)
        G = Y.T @ (self.M @ Y)
        G = 0.5 * (G + G.T)
        w, U = np.linalg.eigh(G)
        keep = w > 1e-12 * max(float(w.max()), 1e-300)
        Y = Y @ (U[:, keep] / np.sqrt(w[keep]))
        KY = self.K @ Y
        Kpy = self.phi.T @ KY
        Kyy = Y.T @ KY
        Kr = np.block([[np.diag(self.lam), Kpy], [Kpy.T, 0.5 * (Kyy + Kyy.T)]])
        V_m = np.hstack([self.phi[self.data.m], Y[self.data.m]])
        V_r = np.hstack([self.phi[rows], Y[rows]])
        return V_m, V_r, Kr

    def modes(self, V_m, V_r, Kr, dk: np.ndarray, dm: np.ndarray):
        """Flexible eigenvalues and sensor shapes of the changed model (None if it fails)."""
        Kc = Kr + V_r.T @ dk @ V_r
        Mc = np.eye(Kr.shape[0]) + V_r.T @ dm @ V_r
        try:
            lam, y = sla.eigh(0.5 * (Kc + Kc.T), 0.5 * (Mc + Mc.T), check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        ref = lam[:min(lam.size, self.n_solve + 10)]
        thresh = _RIGID_TOL * float(np.max(np.abs(ref)))
        if lam[0] < -thresh:
            return None
        flex = np.abs(lam) >= thresh
        lam_f = lam[flex]
        keep = max(self.n_solve, int(np.count_nonzero(lam_f <= self.cut)) + 1)
        return lam_f[:keep], V_m @ y[:, flex][:, :keep]

    def misfit(self, V_m, V_r, Kr, dk: np.ndarray, dm: np.ndarray) -> float:
        """Σ min(χ², c_u) of the changed model (the base parameters held)."""
        out = self.modes(V_m, V_r, Kr, dk, dm)
        if out is None:
            return math.inf
        nc = max(self.n_candidates, int(np.count_nonzero(out[0] <= self.cut)))
        fit = _paired_fit(self.data, None, out[0], None, out[1], nc)
        return fit.misfit

    def match(self, cand, V_m, V_r, Kr, modes: Sequence[int]) -> list[float]:
        """Values of an added quantity that put a model mode on each unmatched test mode.

        Along a log grid of the value (six decades about its prior scale) the
        model mode of largest MAC with the test mode (MAC ≥ 0.5) is followed;
        where its eigenvalue crosses the test eigenvalue, bisection finds the
        value.  An unmatched mode is matched only inside a few σ of its
        frequency, a basin a coarse search misses.
        """
        data = self.data
        top = 3 if cand.share_unit is None else 3 + math.log10(cand.share_unit)
        grid = cand.prior_std * np.logspace(-3, top, int(6 * (top + 3)) + 1)

        def track(v, i):
            _, dk, dm = cand.local_change(v)
            out = self.modes(V_m, V_r, Kr, dk, dm)
            if out is None:
                return None
            lam, a = out
            aa = np.sum(a**2, axis=0)
            mac = (data.t[:, i] @ a) ** 2 / np.where(aa > 0, aa, 1.0)
            k = int(np.argmax(mac))
            return (float(lam[k] - data.lam_t[i]), float(mac[k])) if mac[k] >= 0.5 else None

        found = []
        for i in modes:
            prev = None
            for v in grid:
                cur = track(v, i)
                if cur is not None and prev is not None and np.sign(cur[0]) != np.sign(prev[1][0]):
                    lo, hi, f_lo = prev[0], v, prev[1][0]
                    for _ in range(14):
                        mid = math.sqrt(lo * hi)
                        t = track(mid, i)
                        if t is None:
                            break
                        if np.sign(t[0]) == np.sign(f_lo):
                            lo, f_lo = mid, t[0]
                        else:
                            hi = mid
                    found.append(math.sqrt(lo * hi))
                    break
                prev = (v, cur) if cur is not None else None
        return found


def _secant_screen(state: ModalState, scores: list[CandidateScore],
                   base: float | None = None) -> dict[str, tuple]:
    """Reduced-basis (secant) screen: {name: (gain, best value)} for the scored candidates.

    Each candidate is evaluated at a few finite values (:meth:`Candidate.secant_values`)
    with the current parameters held: gain = ½ (J − J_c(v) − prior_c(v)) at
    the best v, no Occam term (a ranking, not the evidence).  Robust where the
    score test is not — close modes that mix, a strongly non-linear joint, a
    rigid-body mode lifted onto an unmatched test mode.  ``base`` is the
    misfit the gain is measured from (default the state's: another line's
    state is screened against the current model's misfit).
    """
    out: dict[str, tuple] = {}
    if not scores:
        return out
    try:
        re = _Reanalysis(state)
    except (ModalError, np.linalg.LinAlgError, ValueError, RuntimeError):
        return out
    base = state.fit.misfit if base is None else float(base)
    fit = state.fit
    lost = [i for i in fit.unmatched if fit.mac[i] < SCREEN_MAC]
    for s in scores:
        c = s.candidate
        try:
            rows = c.local_change(c.zero)[0]
            if rows.size == 0:
                continue
            V_m, V_r, Kr = re.basis(rows)
        except (np.linalg.LinAlgError, ValueError, IndexError):
            continue
        best = (-math.inf, math.nan)
        values = list(c.secant_values(s.step, s.lift_value))
        if lost and c.release is None and not c.multiplier:
            values += re.match(c, V_m, V_r, Kr, lost)
        for v in values:
            try:
                _, dk, dm = c.local_change(v)
            except np.linalg.LinAlgError:
                continue
            j = re.misfit(V_m, V_r, Kr, dk, dm)
            if not c.gaussian_prior:
                prior = -2.0 * c.evidence_term(v)
            else:
                prior = ((v - c.initial) / c.prior_std) ** 2
            g = 0.5 * (base - j - prior)
            if g > best[0]:
                best = (g, v)
        out[c.name] = best
    return out


def _refine(state: ModalState, score: CandidateScore, lines: Sequence, max_iter: int,
            tol: float, extra_values: Sequence[float] = ()) -> CandidateScore:
    """Fit the model with the candidate: a 1-D search of its value on each line, then LM."""
    c = score.candidate
    data = state.data
    try:
        new = c.attach(state.model)
    except Exception as exc:  # noqa: BLE001 - a candidate that cannot be built is skipped
        return CandidateScore(c, score.linear_gain, score.step, -math.inf, note=str(exc))
    values = list(c.trial_values(score.step, score.lift_value)) + [
        float(v) for v in extra_values if np.isfinite(v)]
    problem = ModalProblem(new, data)
    prec, _ = prior_precision(new)
    trials = []
    for li, base in enumerate(lines):
        for v in values:
            pp = np.append(base, v)
            try:
                f = problem.fit(pp)
            except (ModalError, np.linalg.LinAlgError):
                continue
            dp = pp - new.initial
            trials.append((f.misfit + float(dp @ (prec * dp)), li, pp))
    if not trials:
        return CandidateScore(c, score.linear_gain, score.step, -math.inf,
                              note="the model cannot be solved at any trial value")
    best = min(trials, key=lambda t: (t[0], t[1]))
    extras = dict(state.extras)
    extras[c.name] = c
    try:
        st = modal_state(new, data, best[2], alpha=state.test.alpha, max_iter=max_iter,
                         tol=tol, extras=extras)
    except (EigensensitivityError, ModalError, np.linalg.LinAlgError) as exc:
        return CandidateScore(c, score.linear_gain, score.step, -math.inf, note=str(exc))
    cov = st.result.covariance
    std = float(np.sqrt(cov[-1, -1])) if cov.size and np.isfinite(cov[-1, -1]) else math.nan
    est = float(st.estimate[-1])
    gain = float(st.log_evidence - state.log_evidence)
    why = c.out_of_bounds(est, std)
    return CandidateScore(c, score.linear_gain, score.step, gain, est, std, st,
                          note=why or "", disqualified=bool(why), lift_value=score.lift_value)


def _siblings(picks: Sequence[CandidateScore],
              ranked: Sequence[CandidateScore]) -> list[CandidateScore]:
    """The other component sets of every picked member-end release (and its whole joint).

    The score test linearizes a release at rigid; between the component sets
    of one member end (all rotations, one axis, translations) that ranking
    is a poor guide to the fitted one, so they are fitted together.
    """
    ends = {(s.candidate.element, s.candidate.node) for s in picks
            if s.candidate.release is not None}
    grids = {node for _, node in ends}
    if not ends:
        return []
    return [s for s in ranked if s.candidate.release is not None and (
        (s.candidate.element, s.candidate.node) in ends
        or (s.candidate.element is None and s.candidate.node in grids))]


def score_candidates(state: ModalState, test: TestModes | ModalData | None,
                     candidates: Sequence[Candidate], *, n_refine: int = 6, per_kind: int = 2,
                     max_iter: int = 15, tol: float = 1e-5, n_short: int = 60,
                     reset: Sequence[int] = (),
                     neutral: Mapping[int, float] | None = None) -> list[CandidateScore]:
    """Screen every candidate by its score test, then fit the best ``n_refine``.

    The score test is made at the current estimate and, when ``reset`` names
    parameters and one of them lies more than 2 prior standard deviations from
    its prior mean, also at the estimate with those reset to their prior mean
    (an estimate that absorbed a missing effect can be far from the truth, and
    a linearization there a poor guide); with unmatched test modes the lift
    screen adds its scores.  The best ``n_refine`` of each screen and the best
    ``per_kind`` of each kind in each screen are fitted (a strongly non-linear
    effect — a joint at a fraction of its rate — can rank low overall against
    the linear kinds, but first among its own kind), with every component set
    of each picked member-end release.  Each fit starts from the
    best of a 1-D search of the candidate's value on the same one or two
    lines, then runs Levenberg–Marquardt on all parameters.

    Parameters
    ----------
    state : ModalState
        The current model, fitted.
    test : TestModes or ModalData or None
        The data (default: the state's).
    candidates : sequence of Candidate
    n_refine, per_kind : int
    max_iter : int
        Iterations of each candidate's fit.
    tol : float
        Its convergence threshold on the relative step.
    reset : sequence of int
        Indices of the parameters reset to their prior mean for the second line.

    Returns
    -------
    list of CandidateScore
        The qualified fits first, by log-evidence gain, then the disqualified
        and failed fits, then the rest by screening score.
    """
    if not candidates:
        return []
    if state.data is None:
        state.data = _as_data(test)
    lines = [state.estimate]
    line_states = [state]
    first = _screen(state, list(candidates))
    _lift_screen(state, list(candidates), first)
    screens = [first]
    extra_lines = []
    if len(reset):
        idx = list(reset)
        p = state.estimate.copy()
        p[idx] = state.model.initial[idx]
        _, std = prior_precision(state.model)
        with np.errstate(invalid="ignore", divide="ignore"):
            far = np.abs(state.estimate[idx] - p[idx]) / std[idx]
        if np.any(far > 2.0) or np.any(~np.isfinite(std[idx]) & ~np.isclose(
                state.estimate[idx], p[idx], rtol=1e-3)):
            extra_lines.append(p)
    if neutral:
        p = state.estimate.copy()
        for j, v in neutral.items():
            p[int(j)] = float(v)
        extra_lines.append(p)
    for p in extra_lines:
        lines.append(p)
        try:
            other = modal_state(state.model, state.data, p, alpha=state.test.alpha,
                                max_iter=0, extras=state.extras)
        except (EigensensitivityError, ModalError, np.linalg.LinAlgError):
            continue
        line_states.append(other)
        sc = _screen(other, list(candidates))
        _lift_screen(other, list(candidates), sc)
        screens.append(sc)
    # shortlist: the largest score-test magnitudes (whatever the sign of the step),
    # the best of each kind, the lift picks and the siblings of picked releases
    short: dict[str, CandidateScore] = {}
    for sc in screens:
        by_mag = sorted(sc, key=lambda s: -s.magnitude)
        finite = [s for s in by_mag if np.isfinite(s.magnitude)]
        picks = finite[:n_short]
        for kind in dict.fromkeys(s.candidate.kind for s in finite):
            picks += [s for s in finite if s.candidate.kind == kind][:max(per_kind, 8)]
        picks += [s for s in finite if s.lift_value is not None][:max(per_kind, 4)]
        picks += _siblings(picks, finite)
        for s in picks:
            old = short.get(s.candidate.name)
            if old is None or s.linear_gain > old.linear_gain:
                short[s.candidate.name] = s
    for ls in line_states:
        secant = _secant_screen(ls, list(short.values()), state.fit.misfit)
        for name, (g, v) in secant.items():
            if g > short[name].secant_gain:
                short[name].secant_gain, short[name].secant_value = g, v
    ranked = sorted(short.values(), key=lambda s: (-s.secant_gain, -s.linear_gain))
    ranked = [s for s in ranked if np.isfinite(s.secant_gain) or np.isfinite(s.linear_gain)]
    chosen: dict[str, CandidateScore] = {}
    picks = ranked[:n_refine]
    for kind in dict.fromkeys(s.candidate.kind for s in ranked):
        picks += [s for s in ranked if s.candidate.kind == kind][:per_kind]
    for s in picks:
        chosen.setdefault(s.candidate.name, s)
    refined = []
    for s in chosen.values():
        r = _refine(state, s, lines, max_iter, tol, (s.secant_value,))
        r.magnitude, r.secant_gain, r.secant_value = s.magnitude, s.secant_gain, s.secant_value
        refined.append(r)
    refined.sort(key=lambda s: (not s.qualified,
                                -(s.log_evidence_gain if s.log_evidence_gain is not None
                                  and np.isfinite(s.log_evidence_gain) else -math.inf)))
    best_screen: dict[str, CandidateScore] = {}
    for sc in screens:
        for s in sc:
            old = best_screen.get(s.candidate.name)
            if old is None or s.linear_gain > old.linear_gain:
                best_screen[s.candidate.name] = s
    rest = sorted((s for n, s in best_screen.items() if n not in chosen),
                  key=lambda s: -s.linear_gain)
    return refined + rest
