"""The residual kernel: projection, residual, sensitivities, coupling, Q_i.

One implementation, used by the estimator, the covariance, the sampler and the
discovery workflow (docs/DESIGN.md §2).  For test mode i with eigenvalue
λ_i = ω_E,i² and the weighting W (Eq. 32):

* Z_i = K − λ_i M, whitened operator Ẑ_i = Q_i^{-1/2} W Z_i, partitioned into
  measured (m) and unmeasured (o) columns;
* projection (Eq. 12, Table 1 step 2b): φ_o = argmin ‖Ẑ_o φ_o + Ẑ_m φ_m‖²;
* residual R̂_i = Ẑ_i φ_i (whitened) and R̄_i = W Z_i φ_i (Eq. 31);
* sensitivities b̂_ij = Q^{-1/2} W (∂K/∂p_j − λ_i ∂M/∂p_j) φ_i (Eq. 16);
* coupling c_ij = Ẑ_oᵀ b̂_ij + (∂Ẑ_o/∂p_j)ᵀ R̂_i (Eq. 26, Table 1 step 2d) and
  d_i = (Ẑ_oᵀẐ_o)⁻¹ c_i (step 2e), reusing the projection's factorization;
* the exact Jacobian of the projected residual (variable projection):
  ∂R̂_i/∂p = B̂_i − Ẑ_o d_i;
* the residual variances Q_i (Eq. 34), predictor–corrector (Sec. IV): first
  from the measured partition only, then again after one projection, and the
  final projection is made with the corrected Q_i.

The test shapes are scaled to unit norm at the measured DOFs, so that with
perfect data (Q_i = I) the objective does not depend on their arbitrary scale
(with noise, Q_i scales with the shape and R̂ is scale-free anyway).  The
second term of Eq. 34 is taken as Q_ω² (W M φ)(W M φ)ᵀ, the variance that an
eigenvalue error gives the *weighted* residual; for W = I it is the paper's.

Two linear-algebra strategies give the same numbers: a dense one for small
models, and a sparse one built on the null space of Z_oᵀ.  Its basis is
V = Z⁻¹E_m (one sparse LU of the symmetric Z_i and n_m solves per mode), and
every least-squares problem of the kernel (projection, N⁻¹c, the Eq. 34
corrector) becomes a small dense system of size n_m, whatever W is.  The
normal matrix Ẑ_oᵀẐ_o, which squares the sparsity of Z (and is dense with
W = K⁺), is never formed.  On the dense path, evaluations without the
Jacobian can use the same null-space idea with the basis U = [I; −Z_oo⁻¹Z_om]
built from the blocks of Z_oo (:mod:`bayesupdate.kernel.condensed`, chosen by
``backend="auto"`` when the sensors cut Z_oo into small blocks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.covariance import frequency_covariance, shape_variance
from ..measured.modes import TestModes
from .condensed import CondensedFactor, CondensedPlan
from .dense import DenseStack as _DenseStack
from .sparse import ModeFactor as _ModeFactor
from .sparse import SparseStack as _SparseStack
from .weighting import WEIGHTINGS, Weight, make_weight

__all__ = ["ModeResidual", "KernelEvaluation", "ResidualProblem", "HESSIANS"]

HESSIANS = ("basic", "consistent", "gauss-newton")


@dataclass
class ModeResidual:
    """Kernel quantities of one test mode (shapes with n = n_dof, n_o unmeasured).

    Attributes
    ----------
    eigenvalue : float
        λ_i = ω_E,i², (rad/s)².
    phi : ndarray, shape (n,)
        Expanded shape [φ_m; φ_o] in model DOF order (φ_m of unit norm).
    q : ndarray, shape (n,)
        Residual variances, the diagonal of Q_i (Eq. 34); ones for perfect data.
    r : ndarray, shape (n,)
        Whitened residual R̂_i = Q_i^{-1/2} W Z_i φ_i.
    residual : ndarray, shape (n,)
        Generalized residual R̄_i = W Z_i φ_i (Eq. 31), unwhitened.
    B, jac : ndarray, shape (n, n_p)
        Whitened sensitivities B̂_i (Eq. 16) and the exact Jacobian B̂_i − Ẑ_o d_i.
    c, d, E : ndarray, shape (n_o, n_p)
        Coupling c_i (Eq. 26), d_i = (Ẑ_oᵀẐ_o)⁻¹ c_i, E_i = [(∂Ẑ_o/∂p_j)ᵀ R̂_i].
    logdet_N : float or None
        log det(Ẑ_oᵀẐ_o) when requested (the φ_o-marginal likelihood).
    """

    eigenvalue: float
    phi: np.ndarray
    q: np.ndarray
    r: np.ndarray
    residual: np.ndarray
    B: np.ndarray | None = None
    jac: np.ndarray | None = None
    c: np.ndarray | None = None
    d: np.ndarray | None = None
    E: np.ndarray | None = None
    logdet_N: float | None = None

    @property
    def misfit(self) -> float:
        """R̂_iᵀ R̂_i."""
        return float(self.r @ self.r)


@dataclass
class KernelEvaluation:
    """The kernel at one parameter vector.

    Attributes
    ----------
    p : ndarray, shape (n_p,)
    modes : list of ModeResidual
    """

    p: np.ndarray
    modes: list[ModeResidual]

    @property
    def misfit(self) -> float:
        """Σ_i R̂_iᵀ R̂_i (the data part of Eq. 34's J)."""
        return float(sum(m.misfit for m in self.modes))

    @property
    def gradient(self) -> np.ndarray:
        """G = Σ_i B̂_iᵀ R̂_i (Eq. 18, Table 1 step 2f): half the gradient of the misfit.

        Because Ẑ_oᵀ R̂_i = 0 at the projection, this equals Σ jac_iᵀ R̂_i.
        """
        return np.sum([m.B.T @ m.r for m in self.modes], axis=0)

    def hessian(self, kind: str = "gauss-newton", beta: float = 1.0) -> np.ndarray:
        """Curvature of the misfit (half of its second derivative).

        Parameters
        ----------
        kind : {"basic", "consistent", "gauss-newton"}
            ``basic``: G = Σ B̂ᵀB̂ (Eq. 18).  ``consistent``: Ḡ = Σ (B̂ᵀB̂ − β cᵀd)
            (Eqs. 28, 35); at β = 1 the full Newton Hessian of the misfit with
            Q_i held fixed (affine K, M).  ``gauss-newton``: Σ jacᵀjac, positive
            semidefinite and exact at zero residual.
        beta : float
            β of Eq. 35 (``consistent`` only).

        Returns
        -------
        ndarray, shape (n_p, n_p)
        """
        if kind not in HESSIANS:
            raise ValueError(f"unknown curvature {kind!r}; use one of {', '.join(HESSIANS)}")
        n_p = self.p.size
        H = np.zeros((n_p, n_p))
        for m in self.modes:
            if kind == "basic":
                H += m.B.T @ m.B
            elif kind == "consistent":
                cd = m.c.T @ m.d
                H += m.B.T @ m.B - beta * 0.5 * (cd + cd.T)
            else:
                H += m.jac.T @ m.jac
        return 0.5 * (H + H.T)


# -------------------------------------------------------------------- problem
class ResidualProblem:
    """A model, a set of test modes and a weighting: the kernel's state.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
        Measured DOFs must be indices into ``model``'s DOFs.
    weighting : str
        One of ``identity``, ``flexibility`` (W = K⁺ held at ``weight_at``),
        ``flexibility-updated`` (K⁺ of K(p) at every evaluation) or
        ``mass-flexibility`` (M^½K⁺, held).
    backend : {"auto", "dense", "condensed", "sparse"}
        Linear algebra strategy; ``auto`` is dense up to ``dense_max`` DOFs,
        with the condensed projection (:mod:`bayesupdate.kernel.condensed`, systems of
        the measured size from the Schur complement of Z_oo) for evaluations
        without the Jacobian.  ``dense`` keeps the normal-equation projection
        throughout; ``condensed`` is ``auto`` on the dense path.
    q_floor : float
        Residual variances below ``q_floor × max(q)`` are raised to it (the
        predictor of Sec. IV is zero at DOFs far from every sensor).
    weight_at : ndarray, optional
        Parameters at which a held W is built (default: the model's initial).
    """

    def __init__(
        self,
        model: ParametricModel,
        test: TestModes,
        *,
        weighting: str = "identity",
        backend: str = "auto",
        dense_max: int = 400,
        q_floor: float = 1e-6,
        weight_at: np.ndarray | None = None,
    ):
        if weighting not in WEIGHTINGS:
            raise ValueError(f"unknown weighting {weighting!r}; use one of {', '.join(WEIGHTINGS)}")
        if backend not in ("auto", "dense", "condensed", "sparse"):
            raise ValueError(f"unknown backend {backend!r}")
        test.check_against(model.n_dof)
        self.model, self.test, self.weighting = model, test, weighting
        self.dense = backend in ("dense", "condensed") or (backend == "auto"
                                                           and model.n_dof <= dense_max)
        self.backend = backend
        self._condensed_plan: CondensedPlan | None = None
        self.q_floor = float(q_floor)
        n = model.n_dof
        self.m = np.asarray(test.dofs, dtype=int)
        mask = np.ones(n, dtype=bool)
        mask[self.m] = False
        self.o = np.flatnonzero(mask)
        self.perm = np.concatenate([self.m, self.o])
        phi_m = test.shapes / np.linalg.norm(test.shapes, axis=0)
        self.phi_m = phi_m
        self.lam = test.eigenvalues
        self.q_lambda = (frequency_covariance(test.omega, test.sigma_omega)
                         if test.sigma_omega else np.zeros(test.n_modes))
        self.s2_phi = (shape_variance(phi_m, test.expected_mac)
                       if test.expected_mac is not None else np.zeros(test.n_modes))
        self._weight: Weight | None = None
        self._weight_p: np.ndarray | None = None
        self._weight_at = model.check_p(weight_at)
        self._rigid: np.ndarray | None = None

    # ------------------------------------------------------------- helpers
    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return self.model.n_params

    @property
    def weight_at(self) -> np.ndarray:
        """The parameters a held W is formed at (the model's initial values by default)."""
        return self._weight_at

    @property
    def weight_point(self) -> np.ndarray | None:
        """The parameters the cached W was formed at (None before the first evaluation)."""
        return self._weight_p

    @property
    def rigid_modes(self) -> np.ndarray | None:
        """The rigid-body modes Φ_r, shape (n_dof, n_r), once a weighting has needed them."""
        return self._rigid

    #: Caches that depend on the model and W only (keyed on the parameters W was
    #: built at or on W itself), shared by :meth:`with_test`.
    _DATA_FREE_CACHES = ("_weight", "_weight_p", "_rigid", "_wterms", "_wterms_of")

    def with_test(self, test: TestModes) -> ResidualProblem:
        """The same model and W for other test data at the same measured DOFs.

        Building W = K⁺ (a rigid-body eigen-solution and a factorization) costs
        more than an evaluation of the kernel on small models; it does not
        depend on the test data, so the new problem takes over this one's caches
        that depend on the model and W only (valid for every weighting: they
        are keyed on the parameters W was built at or on W itself).  Everything
        that depends on the data is computed afresh by the constructor.  The
        backend is this problem's resolved one (``"dense"`` or ``"sparse"``).

        Parameters
        ----------
        test : TestModes
            Same measured DOFs as ``self.test``.

        Returns
        -------
        ResidualProblem
        """
        if not np.array_equal(test.dofs, self.test.dofs):
            raise ValueError("with_test: the test data must have the same measured DOFs")
        new = ResidualProblem(self.model, test, weighting=self.weighting,
                              backend="dense" if self.dense else "sparse",
                              q_floor=self.q_floor, weight_at=self._weight_at)
        for name in self._DATA_FREE_CACHES:
            if name in vars(self):
                setattr(new, name, getattr(self, name))
        return new

    def weight(self, p: np.ndarray) -> Weight:
        """The weighting operator for an evaluation at ``p`` (cached)."""
        at = p if self.weighting == "flexibility-updated" else self._weight_at
        if self._weight is None or not np.array_equal(at, self._weight_p):
            if self.weighting == "identity":
                self._weight = Weight("identity", self.model.n_dof)
            else:
                K = self.model.stiffness(at)
                M = self.model.mass(at)
                if self._rigid is None:  # rigid-body modes do not depend on p
                    from .weighting import rigid_body_modes

                    self._rigid = rigid_body_modes(K, M)
                self._weight = make_weight(self.weighting, K, M, dense=self.dense,
                                           rigid=self._rigid)
            self._weight_p = np.array(at, copy=True)
        return self._weight

    # ------------------------------------------------------------ evaluate
    def evaluate(
        self,
        p=None,
        *,
        jacobian: bool = True,
        q_fixed: list[np.ndarray] | None = None,
        logdet: bool = False,
    ) -> KernelEvaluation:
        """Run the kernel at ``p`` for every test mode.

        Parameters
        ----------
        p : array_like, shape (n_p,), optional
            Parameters (default: the model's initial values).
        jacobian : bool
            Also compute B̂, c, d, E and the Jacobian (needed by the estimator).
        q_fixed : list of ndarray (n_dof,), optional
            Use these residual variances instead of computing Eq. 34 (for
            example Q_i held at the MAP in sampling).
        logdet : bool
            Also compute log det(Ẑ_oᵀẐ_o) per mode (``ModeResidual.logdet_N``).

        Returns
        -------
        KernelEvaluation
        """
        p = self.model.check_p(p)
        w = self.weight(p)
        dense = self.dense
        m, o, lam = self.m, self.o, self.lam
        k, n = lam.size, self.model.n_dof
        cf = self._condensed(p, w) if dense and not jacobian else None
        if cf is not None:
            M, make = None, cf.stack  # W M: cf.WM, formed only if Eq. 34 needs it
            weighted_measured_columns = cf.weighted_measured_columns
        elif dense:
            WK, WM = self.weighted_dense(w, p)
            M = WM  # only W M enters the Eq. 34 variances
            WZ = WK[None] - lam[:, None, None] * WM[None]
            split = (WZ[:, :, m], WZ[:, :, o])

            def make(q):
                return _DenseStack(WZ, q, m, o, split)

            def weighted_measured_columns():
                return split[0]
        else:
            M, factors, (WKm, WMm) = self._sparse_factors(p, w)

            def make(q):
                return _SparseStack(factors, q)

            def weighted_measured_columns():
                # W Z_m = W K E_m − λ_i W M E_m: W applied to 2 n_m columns, not k n_m
                return WKm[None] - lam[:, None, None] * WMm[None]

        if q_fixed is not None:
            q = np.array([np.asarray(qi, dtype=float) for qi in q_fixed])
            if q.shape != (k, n):
                raise ValueError(f"q_fixed must hold {k} arrays of length {n}")
        elif self.test.perfect:
            q = np.ones((k, n))
        else:
            q = self._residual_variance(M if cf is None else cf.WM, w if not dense else None,
                                        make, weighted_measured_columns)
        proj = make(q)
        x, y = proj.project(self.phi_m.T[:, :, None])
        phi = np.zeros((k, n))
        phi[:, m], phi[:, o] = self.phi_m.T, x[:, :, 0]
        residual = y[:, :, 0]
        sq = np.sqrt(q)
        r = residual / sq
        logdets = proj.logdet_N() if logdet else [None] * k
        modes = [ModeResidual(float(lam[i]), phi[i], q[i], r[i], residual[i],
                              logdet_N=None if logdets[i] is None else float(logdets[i]))
                 for i in range(k)]
        if jacobian:
            self._jacobian(modes, proj, w, p, phi, r, sq)
        return KernelEvaluation(p, modes)

    def _sparse_factors(self, p: np.ndarray, w: Weight):
        """M(p), the per-mode :class:`_ModeFactor` and (W K E_m, W M E_m) at ``p`` (sparse path).

        The factors (one LU of Z_i and the null-space basis V per mode) do not
        depend on Q_i, so they are kept for the last ``p``: the estimator
        evaluates a trial point with Q_i held and then again, at the accepted
        point, with Q_i recomputed and the Jacobian, and the second call reuses
        them.  W K E_m and W M E_m (for the Eq. 34 predictor) are kept with them.
        """
        cached = getattr(self, "_factor_cache", None)
        if cached is not None and cached[1] is w and np.array_equal(cached[0], p):
            return cached[2:]
        self._factor_cache = None  # free the old factors before making new ones
        K = self.model.stiffness(p).tocsc()
        M = self.model.mass(p).tocsc()
        factors = [_ModeFactor((K - li * M).tocsc(), w, self.m, self.o) for li in self.lam]
        wm = (w.apply(K[:, self.m].toarray()), w.apply(M[:, self.m].toarray()))
        self._factor_cache = (np.array(p, copy=True), w, M, factors, wm)
        return M, factors, wm

    def _residual_variance(self, M, w: Weight | None, make,
                           weighted_measured_columns) -> np.ndarray:
        """Eq. 34 predictor–corrector: from φ_m only, then after one projection.

        ``M`` is the mass matrix and ``w`` the weight, or (dense path) ``M`` is
        already W M and ``w`` is None.
        """
        m, o, n = self.m, self.o, self.model.n_dof
        k = self.lam.size
        s2, ql = self.s2_phi[:, None], self.q_lambda[:, None]

        def wm(v):
            return np.asarray(M @ v) if w is None else w.apply(np.asarray(M @ v))

        def wm_measured(v):
            return np.asarray(M[:, m] @ v) if w is None else w.apply(np.asarray(M[:, m] @ v))

        # W Z_m (k, n, n_m), or already its row sums of squares Σ_j (W Z_m)²_rj (k, n)
        WZm = weighted_measured_columns()
        WMphi = wm_measured(self.phi_m).T                      # (k, n)
        WZm_sq = WZm if WZm.ndim == 2 else np.einsum("kij,kij->ki", WZm, WZm)
        q0 = self._floor(s2 * WZm_sq + ql * WMphi**2)
        # corrector: P_i = [I; P_o] from the predictor's projection
        eye = np.broadcast_to(np.eye(m.size), (k, m.size, m.size))
        proj0 = make(q0)
        _, WZP = proj0.project(eye, need_x=False, identity=True)
        x, _ = proj0.project(self.phi_m.T[:, :, None])
        phi = np.zeros((n, k))
        phi[m] = self.phi_m
        phi[o] = x[:, :, 0].T
        WMphi = wm(phi).T
        return self._floor(s2 * np.einsum("kij,kij->ki", WZP, WZP) + ql * WMphi**2)

    def uses_condensed(self, p: np.ndarray) -> bool:
        """True when an evaluation at ``p`` without the Jacobian takes the condensed path."""
        return self._condensed(p, self.weight(p)) is not None

    def _condensed(self, p: np.ndarray, w: Weight) -> CondensedFactor | None:
        """The condensed kernel's factor at ``p``, or None where it does not apply.

        It applies on the dense path when some DOFs are unmeasured, always with
        ``backend="condensed"`` and with ``auto`` when the sensors cut Z_oo into
        blocks of at most a quarter of the unmeasured DOFs (then it is faster:
        the ladder frame's largest block has 12 of 192 DOFs; the planar truss's
        Z_oo is one 37-DOF block, as large as the normal matrix).  The Jacobian
        keeps the normal-equation projector.
        """
        if self.backend not in ("auto", "condensed") or self.o.size == 0 or self.m.size == 0:
            return None
        if self._condensed_plan is None:
            self._condensed_plan = CondensedPlan(self.model, self.m, self.o, self.lam.size)
        plan = self._condensed_plan
        if self.backend == "auto" and 4 * plan.max_block > self.o.size:
            return None
        return CondensedFactor(plan, self, w, p)

    def weighted_dense(self, w: Weight, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W K(p) and W M(p) as dense arrays, from W applied once to every term.

        K and M are polynomials in p with fixed term matrices, so with W held
        the products W K_k, W M_k are computed once and recombined per call.
        """
        if self.weighting == "flexibility-updated" or w.is_identity:
            K = self.model.stiffness(p, dense=True)
            M = self.model.mass(p, dense=True)
            return w.apply(K), w.apply(M)
        if getattr(self, "_wterms_of", None) is not w:
            self._wterms = {
                tag: [(key, w.apply(mat.toarray())) for key, mat in terms.items()]
                for tag, terms in (("K", self.model.stiffness_terms),
                                   ("M", self.model.mass_terms))}
            self._wterms_of = w
        coef = self.model.coefficient
        out = []
        for tag in ("K", "M"):
            acc = np.zeros((self.model.n_dof, self.model.n_dof))
            for key, mat in self._wterms[tag]:
                acc += coef(key, p) * mat
            out.append(acc)
        return out[0], out[1]

    def _floor(self, q: np.ndarray) -> np.ndarray:
        """Raise each mode's variances to at least ``q_floor`` times its largest."""
        top = np.max(q, axis=1, keepdims=True)
        if np.all(top > 0) and np.all(np.isfinite(top)):
            return np.maximum(q, self.q_floor * top)
        ok = np.isfinite(top) & (top > 0)
        return np.where(ok, np.maximum(q, self.q_floor * np.where(ok, top, 1.0)), 1.0)

    def _jacobian(self, modes, proj, w: Weight, p, phi, r, sq) -> None:
        """B̂, E, c = Ẑ_oᵀB̂ + E, d = N⁻¹c and the Jacobian B̂ − Ẑ_o d, all modes at once."""
        dense = self.dense
        dK = self.model.stiffness_derivatives(p, dense=dense)
        dM = self.model.mass_derivatives(p, dense=dense)
        lam, o = self.lam, self.o
        n_p = self.n_params

        def dZ_times(V):  # V (n, k) -> (k, n, n_p): (∂K_j − λ_i ∂M_j) v_i
            if n_p == 0:
                return np.zeros((V.shape[1], V.shape[0], 0))
            out = np.stack([np.asarray(dK[j] @ V) - lam * np.asarray(dM[j] @ V)
                            for j in range(n_p)])            # (n_p, n, k)
            return np.transpose(out, (2, 1, 0))

        dZphi = dZ_times(phi.T)                               # (k, n, n_p)
        B = _apply_stack(w, dZphi) / sq[:, :, None]
        s = _apply_stack(w, (r / sq)[:, :, None], transpose=True)[:, :, 0]   # (k, n)
        E = dZ_times(s.T)[:, o, :]
        c = proj.AoT_mul(B) + E
        d = proj.solve_N(c)
        jac = B - proj.Ao_mul(d) if o.size else B
        for i, mode in enumerate(modes):
            mode.B, mode.E, mode.c, mode.d, mode.jac = B[i], E[i], c[i], d[i], jac[i]


def _apply_stack(w: Weight, V: np.ndarray, transpose: bool = False) -> np.ndarray:
    """W (or Wᵀ) applied to every block of a stack V of shape (k, n, c)."""
    if w.is_identity:
        return V
    if w.dense is not None:
        return np.matmul(w.dense.T if transpose else w.dense, V)
    k, n, c = V.shape
    flat = np.transpose(V, (1, 0, 2)).reshape(n, k * c)
    out = w.apply_T(flat) if transpose else w.apply(flat)
    return np.transpose(out.reshape(n, k, c), (1, 0, 2))
