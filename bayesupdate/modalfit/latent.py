"""Latent model modes that track the test modes: the default estimator's modal-data fit.

For every test mode i a latent eigenpair (λ̃_i, χ_i) of the model, held on
(K(p) − λ̃_i M(p)) χ_i = 0, χ_iᵀ M(p) χ_i = 1 by Newton steps on the bordered
matrix (:mod:`bayesupdate.modalfit.bordered`) and continued from one parameter
vector to the next by its implicit-function derivatives; clusters of close modes
are latent subspaces (:mod:`bayesupdate.modalfit.clusters`).  The misfit is
:func:`~bayesupdate.modalfit.misfit.clustered_residuals`, the same as the
eigen-solution fit's.  The estimator and the account of the method are in
:mod:`bayesupdate.estimate.constrained`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import ModalError, solve_modes
from ..modal.factor import factor_definite
from .bordered import CONSTRAINT_TOL, ModeSolver, bordered, newton_on_constraint
from .clusters import (
    Cluster,
    chosen_ritz,
    cluster_derivatives,
    cluster_jacobian,
    find_clusters,
    find_twin,
    newton_on_cluster,
    profiled_by_mode,
    subspace_cosine,
)
from .data import ModalData, ModalDataError
from .misfit import ModalResiduals, clustered_residuals, modal_jacobian
from .pairing import pair_start
from .shared import SHARED_MIN_DOF, SharedFactor, newton_together

__all__ = ["LatentError", "LatentFit", "LatentProblem"]

#: Newton steps allowed on the constraint at a trial point (and at the start).
MAX_NEWTON = 8
MAX_NEWTON_START = 30
#: Block inverse-iteration sweeps that expand the test shapes for the start.
START_SWEEPS = 3
#: Block inverse-iteration sweeps that sharpen the shared factor's extra vectors at the
#: start (one more at every Jacobian: ``SharedFactor.refine_extra``).
EXTRA_SWEEPS = 3
#: Relative residual of the inverse-iteration solves that look for a lone mode's twin.
TWIN_RTOL = 1e-6
#: Relative residual of the derivative solves during the iteration, and at the estimate.
DERIVATIVE_RTOL = 1e-6
FINAL_RTOL = 1e-10
#: Largest constraint backward error of an accepted latent mode (a stalled Newton
#: iteration ends at the floor of the arithmetic, a few times 1e-16).
ACCEPT_TOL = 1e-9



class LatentError(ModalDataError):
    """Latent modes that cannot be started or tracked (one clear message)."""


@dataclass
class LatentFit(ModalResiduals):
    """Latent model modes tracking the test modes at one parameter vector.

    The fields of :class:`~bayesupdate.modalfit.misfit.ModalResiduals`
    (``eigenvalues``, ``shapes``: the latent λ̃_i and mass-normalized χ_i, one
    per test mode), and:

    Attributes
    ----------
    constraint : ndarray, shape (n_test,)
        Relative constraint residual of each latent mode.
    dlam : ndarray, shape (n_test, n_p)
        ∂λ̃_i/∂p_j (filled by the Jacobian, for accepted fits).
    dshapes : ndarray, shape (n_test, n_dof, n_p)
        ∂χ_i/∂p_j.
    jac : ndarray, shape (n_test (1 + n_meas), n_p)
        ∂r/∂p of :attr:`residual`.
    """

    constraint: np.ndarray
    dlam: np.ndarray | None = field(repr=False, default=None)
    dshapes: np.ndarray | None = field(repr=False, default=None)
    jac: np.ndarray | None = field(repr=False, default=None)
    #: Data degrees of freedom each mode's shape fit takes beyond one scale factor
    #: (``clusters.profiled_by_mode``), shape (n_test,); None: none.
    profiled_by_mode: np.ndarray | None = None

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Latent natural frequencies √λ̃ / 2π, Hz, shape (n_test,)."""
        return np.sqrt(np.maximum(self.eigenvalues, 0.0)) / (2.0 * np.pi)


def _mass_mac(M, x: np.ndarray, y: np.ndarray) -> float:
    My = np.asarray(M @ y).ravel()
    xy = float(x @ My)
    return xy * xy / (float(x @ np.asarray(M @ x).ravel()) * float(y @ My))


class LatentProblem:
    """A model, test modes and their weights: latent modes, residuals and their Jacobian.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
        With both of A1/A2, σ_ω alone (frequency-only), or neither (perfect data).
    close_modes : bool
        Fit clusters of close or repeated modes as subspaces.
    shared_factor : bool or None
        Let the lone modes share one sparse factor (:mod:`bayesupdate.modalfit.shared`)
        instead of one LU each; ``None``: from :data:`~bayesupdate.modalfit.shared.SHARED_MIN_DOF`
        DOFs up.

    Raises
    ------
    LatentError
        Test data without usable weights (:func:`~bayesupdate.modalfit.data.modal_weights`).
    """

    def __init__(self, model: ParametricModel, test: TestModes, close_modes: bool = True,
                 shared_factor: bool | None = None):
        test.check_against(model.n_dof)
        self.close_modes = close_modes
        self.model, self.test = model, test
        try:
            self.data = ModalData(test)
        except ModalDataError as exc:
            raise LatentError(
                f"{exc}; or use a residual estimator (method='gauss-newton')") from None
        d = self.data
        self.m, self.lam_t, self.t, self.s_lambda, self.s_phi, self.weights = (
            d.m, d.lam_t, d.t, d.s_lambda, d.s_phi, d.weights)
        self._factorizations = [0]
        if shared_factor is None:
            shared_factor = model.n_dof >= SHARED_MIN_DOF
        #: The factor the lone modes share (None: one LU per mode).
        self.shared = (SharedFactor(self._factorizations, 0.5 * float(self.lam_t.min()))
                       if shared_factor else None)
        # one sparsity pattern for every lone mode's bordered matrix
        self._ordering: list = [None]
        self.solvers = [self._lone_solver() for _ in range(test.n_modes)]
        #: Clusters of close test modes fitted as subspaces (set at the start, then fixed).
        self.clusters: list[Cluster] = []
        self._in_cluster = np.zeros(test.n_modes, dtype=bool)
        self.n_newton = 0
        self.start = ""
        #: (∂λ̃/∂p, ∂χ/∂p) of the last Jacobian: where the next one's solves start.
        self._derivatives = (np.zeros((0, 0)), None)

    def set_clusters(self, lam_partner: np.ndarray, lam_free: np.ndarray) -> np.ndarray:
        """Find the clusters of close test modes (and of close start partners); fix them.

        A cluster's latent modes get solvers of their own bordered pattern
        (n_dof + k, one ordering per k).  Clusters of as many latent modes as
        measured DOFs are not formed (their subspace would fit any shape).

        Parameters
        ----------
        lam_partner : ndarray, shape (n_test,)
            Start eigenvalue of each test mode's partner.
        lam_free : ndarray
            Start eigenvalues of the candidate modes partnering no test mode.

        Returns
        -------
        ndarray of int
            Indices into ``lam_free`` of the extra latent modes (unmeasured twins).
        """
        n_t = self.test.n_modes
        if not self.close_modes:
            return np.array([], dtype=int)
        clusters, extra = find_clusters(self.lam_t, self.data.noise, lam_partner, lam_free)
        keep = [c for c in clusters if c.slots.size < self.m.size]
        kept_extra = sorted(int(s) - n_t for c in keep for s in c.slots if s >= n_t)
        renumber = {n_t + q: n_t + r for r, q in enumerate(kept_extra)}
        self.clusters = [Cluster(c.tests, np.array([renumber.get(int(s), int(s))
                                                    for s in c.slots]))
                         for c in keep]
        n_slots = n_t + len(kept_extra)
        self._in_cluster = np.zeros(n_slots, dtype=bool)
        # lone modes get single-mode solvers again (an earlier start may have clustered them)
        self.solvers = [s if s.ordering is self._ordering else self._lone_solver()
                        for s in self.solvers[:n_t]] + [None] * len(kept_extra)
        orderings: dict[int, list] = {}
        for c in self.clusters:
            ordering = orderings.setdefault(c.slots.size, [None])
            for i in c.slots:
                self.solvers[i] = ModeSolver(self._factorizations, ordering)
                self._in_cluster[i] = True
        return extra[kept_extra] if len(kept_extra) else np.array([], dtype=int)

    def _lone_solver(self) -> ModeSolver:
        return ModeSolver(self._factorizations, self._ordering, self.shared)

    @property
    def n_slots(self) -> int:
        """Latent modes: one per test mode, and the clusters' extra ones."""
        return len(self.solvers)

    @property
    def profiled_by_mode(self) -> np.ndarray:
        """Data degrees of freedom each mode's shape fit takes (``clusters.profiled_by_mode``)."""
        return profiled_by_mode(self.clusters, self.test.n_modes, self.data.shapes_weighted)

    @property
    def n_factorizations(self) -> int:
        """Sparse LUs of bordered matrices made so far."""
        return self._factorizations[0]

    # ----------------------------------------------------------------- start
    def start_fit(self, p: np.ndarray) -> LatentFit:
        """Latent modes at ``p`` from the test shapes (block inverse iteration, Ritz, Newton).

        The test shapes, zero at the unmeasured DOFs, X₀ = [φ_m; 0], are
        expanded by :data:`START_SWEEPS` sweeps of inverse iteration with one
        shift below the lowest test eigenvalue, X_k = (K − σM)⁻¹ M X_{k−1}
        (one sparse LU for all modes); the Rayleigh–Ritz pairs of K and M on
        span[X_1, …] are matched to the test modes by MAC at the sensors, and
        Newton steps on the constraint polish each one.
        """
        K, M = self.model.stiffness(p), self.model.mass(p)
        n, n_t = self.model.n_dof, self.test.n_modes
        X = np.zeros((n, n_t))
        X[self.m] = self.test.shapes
        sigma = 0.5 * float(self.lam_t.min())
        blocks = []
        try:
            lu = factor_definite(K - sigma * M)
            self._factorizations[0] += 1
            if self.shared is not None:
                self.shared.set_factor(lu, p)
            for _ in range(START_SWEEPS):
                X = lu.solve(np.asfortranarray(M @ X))
                X /= np.maximum(np.linalg.norm(X, axis=0), 1e-300)
                blocks.append(X)
            fit = self._ritz_start(p, K, M, np.hstack(blocks))
        except (RuntimeError, np.linalg.LinAlgError):
            fit = None
        reason = self._start_problem(fit, M)
        self.start = "Ritz vectors of inverse iteration from the test shapes"
        if reason:
            fit = self._eigen_start(p, K, M)
            self.start = f"eigen-solution paired by MAC ({reason} from the test shapes)"
        fit = self._with_twins(fit, K, M)
        try:
            self.jacobian(fit)
        except RuntimeError:
            raise LatentError(
                "the latent modes cannot be started: a model eigenvalue is repeated (its "
                "bordered matrix is singular); drop one of the repeated test modes") from None
        return fit

    def _with_twins(self, fit: LatentFit, K, M) -> LatentFit:
        """``fit`` with each lone test mode whose model eigenvalue is repeated made a cluster.

        A test of one mode of a repeated (or near-repeated, :data:`clusters.CLOSE_REL`)
        pair: the model's twin (:func:`~bayesupdate.modalfit.clusters.find_twin`,
        from the mode's own factor) joins it as an extra latent mode, so that the
        test shape is fitted to the pair's plane.  Unchanged where no lone mode has
        a twin, or where the enlarged fit fails.
        """
        n_t = self.test.n_modes
        if not self.close_modes:
            return fit
        lone = np.flatnonzero(~self._in_cluster[:n_t])
        found: dict[int, tuple | None] = {}
        for i in lone:  # modes with a factor of their own
            if self.solvers[i].lu is not None:
                found[int(i)] = find_twin(K, M, fit.eigenvalues[i], fit.shapes[:, i],
                                          self.solvers[i].lu)[0]
        rest = [int(i) for i in lone if int(i) not in found]
        if rest and self.shared is not None:  # the others: one block by the shared factor
            shared = _SharedSolve(self.shared, K, M, fit, rest)
            try:
                found.update(zip(rest, find_twin(K, M, fit.eigenvalues[rest],
                                                 fit.shapes[:, rest], shared)))
            except RuntimeError:  # the shared factor did not solve them: no twin looked for
                pass
        twins = [(i, *found[i]) for i in sorted(found) if found[i] is not None]
        if not twins or len(self.solvers) + len(twins) > self.m.size + n_t:
            return fit
        saved = (list(self.clusters), list(self.solvers), self._in_cluster.copy())
        ordering: list = [None]
        lam0, chi0 = [fit.eigenvalues], [fit.shapes]
        for i, mu, x in twins:
            slot = len(self.solvers)
            self.clusters.append(Cluster(np.array([i]), np.array([i, slot])))
            self.solvers[i] = ModeSolver(self._factorizations, ordering)
            self.solvers.append(ModeSolver(self._factorizations, ordering))
            lam0.append(np.array([mu]))
            chi0.append(x[:, None])
        self._in_cluster = np.zeros(len(self.solvers), dtype=bool)
        for c in self.clusters:
            self._in_cluster[c.slots] = True
        out = self._fit(fit.p, K, M, np.concatenate(lam0), np.hstack(chi0), MAX_NEWTON_START)
        if out is None:
            self.clusters, self.solvers, self._in_cluster = saved
            return fit
        return out

    def _ritz_start(self, p, K, M, basis: np.ndarray) -> LatentFit | None:
        Q, _ = np.linalg.qr(basis)
        Kr = Q.T @ (K @ Q)
        Mr = Q.T @ (M @ Q)
        theta, V = sla.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
        keep = theta > 0.0
        theta, V = theta[keep], V[:, keep]
        if theta.size < self.test.n_modes:
            return None
        shapes = Q @ V  # M-normalized: Vᵀ Mr V = I
        pairing = pair_start(self.t, shapes[self.m], self.test.frequencies_hz,
                        np.sqrt(theta) / (2 * np.pi))
        free = np.setdiff1d(np.arange(theta.size), pairing)
        slots = np.concatenate([pairing, free[self.set_clusters(theta[pairing], theta[free])]])
        if self.shared is not None:  # the lowest Ritz vectors no latent mode takes, sharpened
            self.shared.extra = shapes[:, np.setdiff1d(free, slots)[:self.test.n_modes]]
            self.shared.refine_extra(K, M, shapes[:, slots], EXTRA_SWEEPS)
        return self._fit(p, K, M, theta[slots], shapes[:, slots], MAX_NEWTON_START)

    def _start_problem(self, fit: LatentFit | None, M) -> str:
        if fit is None:
            return "Newton on the constraint did not converge"
        if np.any(fit.mac < 0.5):
            return f"latent MAC {fit.mac.min():.2f} below 0.5"
        if _duplicates(fit, M):
            return "two latent modes reached one eigenpair"
        return ""

    def _eigen_start(self, p: np.ndarray, K, M) -> LatentFit:
        n_t = self.test.n_modes
        n_solve = min(n_t + 4, self.model.n_dof - 1)
        try:
            sol = solve_modes(K, M, n_solve)
        except ModalError as exc:
            raise LatentError(f"cannot start the latent modes: {exc}") from None
        nc = min(n_solve, sol.eigenvalues.size)
        if nc < n_t:
            raise LatentError(
                f"the model has {nc} flexible modes, fewer than the {n_t} test modes")
        pairing = pair_start(self.t, sol.shapes[self.m, :nc], self.test.frequencies_hz,
                        sol.frequencies_hz[:nc])
        free = np.setdiff1d(np.arange(sol.eigenvalues.size), pairing)
        lam = sol.eigenvalues
        slots = np.concatenate([pairing, free[self.set_clusters(lam[pairing], lam[free])]])
        fit = self._fit(p, K, M, lam[slots], sol.shapes[:, slots], MAX_NEWTON_START)
        if fit is None:
            raise LatentError(
                "the latent modes cannot be started: a paired model eigenvalue is repeated "
                "(its bordered matrix is singular); drop one of the repeated test modes")
        return fit

    # ------------------------------------------------------------ evaluation
    def fit(self, p: np.ndarray, base: LatentFit) -> LatentFit | None:
        """Latent modes at ``p`` continued from ``base`` (``None``: not tracked there)."""
        dp = p - base.p
        lam = base.eigenvalues + base.dlam @ dp
        chi = base.shapes + np.einsum("inp,p->ni", base.dshapes, dp)
        K, M = self.model.stiffness(p), self.model.mass(p)
        fit = self._fit(p, K, M, lam, chi, MAX_NEWTON)
        if fit is None:
            return None
        for i in np.flatnonzero(~self._in_cluster):
            if _mass_mac(M, fit.shapes[:, i], chi[:, i]) < 0.9:
                return None  # the Newton correction landed on another mode
        for c in self.clusters:  # a cluster may rotate inside; its subspace must stay
            if subspace_cosine(M, fit.shapes[:, c.slots], chi[:, c.slots]) ** 2 < 0.9:
                return None
        if _duplicates(fit, M):
            return None
        return fit

    def _fit(self, p, K, M, lam0, chi0, max_steps: int,
             tol: float = CONSTRAINT_TOL, refactor: bool = True) -> LatentFit | None:
        n_s = self.n_slots
        lam = np.empty(n_s)
        chi = np.empty((self.model.n_dof, n_s))
        rel = np.empty(n_s)
        if self.shared is not None:
            self.shared.set_basis(K, M, chi0, p)
        for c in self.clusters:
            s = c.slots
            try:
                mu, X, rel[s], steps = newton_on_cluster(
                    K, M, lam0[s], chi0[:, s].copy(), max_steps, [self.solvers[i] for i in s],
                    tol, refactor)
            except (RuntimeError, np.linalg.LinAlgError):
                for i in s:
                    self.solvers[i].lu = None
                return None
            self.n_newton += steps
            if (not (np.all(np.isfinite(mu)) and np.all(np.isfinite(X)))
                    or rel[s].max() > ACCEPT_TOL):
                return None
            lam[s], chi[:, s] = mu, X
        lone = np.flatnonzero(~self._in_cluster)
        if self.shared is not None and lone.size:  # all lone modes' steps in one block
            lam0, chi0 = np.array(lam0, dtype=float), np.array(chi0, dtype=float)
            lam0[lone], chi0[:, lone], rel[lone], steps = newton_together(
                K, M, lam0[lone], chi0[:, lone], max_steps, self.shared, tol)
            self.n_newton += steps
        for i in lone:
            if self.shared is not None and rel[i] <= ACCEPT_TOL:
                lam[i], chi[:, i] = lam0[i], chi0[:, i]
                continue
            try:
                li, ci, _, rel[i], steps = newton_on_constraint(
                    K, M, float(lam0[i]), chi0[:, i].copy(), max_steps, self.solvers[i], tol,
                    refactor)
            except RuntimeError:  # SuperLU: exactly singular (a repeated eigenvalue)
                self.solvers[i].lu = None
                return None
            self.n_newton += steps
            if not (np.isfinite(li) and np.all(np.isfinite(ci))) or rel[i] > ACCEPT_TOL:
                return None
            lam[i], chi[:, i] = li, ci
        r_lambda, r_phi, msf, mac = clustered_residuals(
            lam, chi[self.m], self.lam_t, self.t, self.s_lambda, self.s_phi, self.clusters)
        return LatentFit(p=np.array(p, dtype=float), eigenvalues=lam, shapes=chi, mac=mac,
                         msf=msf, r_lambda=r_lambda, r_phi=r_phi, constraint=rel,
                         profiled_by_mode=self.profiled_by_mode)

    def polished(self, fit: LatentFit) -> LatentFit:
        """``fit`` with its latent modes Newton-polished to the floor of the arithmetic.

        The iteration accepts a constraint backward error of :data:`CONSTRAINT_TOL`;
        relative to a low mode's eigenvalue that can be 1e-9 on a stiff model, enough
        to move J by 1e-8.  The reported estimate gets the modes as exact as they can be,
        with the factors the iteration left (no new LU: on 10^5 DOFs a new factor per mode
        here cost a third of the estimator's time).
        """
        K, M = self.model.stiffness(fit.p), self.model.mass(fit.p)
        out = self._fit(fit.p, K, M, fit.eigenvalues, fit.shapes, MAX_NEWTON, tol=0.0,
                        refactor=False)
        if out is None or np.any(out.constraint > np.maximum(fit.constraint, ACCEPT_TOL)):
            return fit
        return out

    def jacobian(self, fit: LatentFit, rtol: float = DERIVATIVE_RTOL) -> None:
        """Fill ``fit.dlam``, ``fit.dshapes`` and ``fit.jac`` (an accepted fit only).

        ``rtol`` is the relative residual of the derivative solves: loose
        during the iteration (Gauss–Newton needs no more), tight for the
        final covariance.

        Implicit-function derivatives of the latent modes,
        A [∂χ/∂p_j; ∂λ̃/∂p_j] = [−(∂K_j − λ̃ ∂M_j)χ; ½ χᵀ∂M_jχ], then
        :func:`~bayesupdate.modalfit.misfit.modal_jacobian`.

        Raises
        ------
        RuntimeError
            SuperLU: a bordered matrix is exactly singular (repeated eigenvalue).
        """
        if fit.jac is not None:
            return
        p = fit.p
        n, n_t, n_m, n_p = self.model.n_dof, self.test.n_modes, self.m.size, self.model.n_params
        n_s = self.n_slots
        K, M = self.model.stiffness(p), self.model.mass(p)
        dK = self.model.stiffness_derivatives(p)
        dM = self.model.mass_derivatives(p)
        fit.dlam = np.zeros((n_s, n_p))
        fit.dshapes = np.zeros((n_s, n, n_p))
        previous = self._derivatives if self._derivatives[0].shape == fit.dlam.shape else None
        if self.shared is not None:
            self.shared.refine_extra(K, M, fit.shapes, 1)
            self.shared.set_basis(K, M, fit.shapes, p)
        jac = np.zeros((n_t, 1 + n_m, n_p))
        for c in self.clusters:
            s, tt = c.slots, c.tests
            X = fit.shapes[:, s]
            fit.dlam[s], fit.dshapes[s] = cluster_derivatives(
                K, M, dK, dM, fit.eigenvalues[s], X, [self.solvers[i] for i in s], rtol)
            chosen = chosen_ritz(fit.eigenvalues[s], self.lam_t[tt], self.s_lambda[tt])
            jac[tt] = cluster_jacobian(X[self.m], fit.dshapes[s][:, self.m],
                                       fit.dlam[s][chosen], self.t[:, tt], self.s_lambda[tt],
                                       self.s_phi[tt])
        lone = np.flatnonzero(~self._in_cluster)
        solved = (self._lone_derivatives(K, M, dK, dM, fit, lone, previous, rtol)
                  if self.shared is not None and n_p and lone.size else False)
        for i in lone:
            li, ci = float(fit.eigenvalues[i]), fit.shapes[:, i]
            if n_p and not solved:
                dMc = [np.asarray(dM[j] @ ci).ravel() for j in range(n_p)]
                top = np.column_stack([-(np.asarray(dK[j] @ ci).ravel() - li * dMc[j])
                                       for j in range(n_p)])
                bottom = np.array([0.5 * float(ci @ dMc[j]) for j in range(n_p)])
                Mci = np.asarray(M @ ci).ravel()
                A = bordered(K, M, li, Mci)
                x0 = None if previous is None else np.vstack([previous[1][i], previous[0][i]])
                x = self.solvers[i].solve(A, np.vstack([top, bottom]), rtol, mode=(li, ci, Mci),
                                          x0=x0)
                fit.dshapes[i], fit.dlam[i] = x[:n], x[n]
            jac[i] = modal_jacobian(fit.shapes[self.m, i], fit.dshapes[i][self.m], fit.dlam[i],
                                    fit.msf[i], self.t[:, i], self.s_lambda[i], self.s_phi[i])
        fit.jac = jac.reshape(n_t * (1 + n_m), n_p)
        self._derivatives = (fit.dlam, fit.dshapes)

    def _lone_derivatives(self, K, M, dK, dM, fit: LatentFit, lone: np.ndarray, previous,
                          rtol: float) -> bool:
        """∂λ̃/∂p, ∂χ/∂p of the lone modes in one block solve by the shared factor.

        Fills ``fit.dlam[lone]``, ``fit.dshapes[lone]``; False (nothing filled) where
        the shared factor does not solve them.
        """
        n, n_p = self.model.n_dof, self.model.n_params
        X, lam = fit.shapes[:, lone], fit.eigenvalues[lone]
        MX = np.asarray(M @ X)
        B = np.empty((n + 1, lone.size * n_p))
        for j in range(n_p):
            dMX = np.asarray(dM[j] @ X)
            B[:n, j::n_p] = -(np.asarray(dK[j] @ X) - dMX * lam)
            B[n, j::n_p] = 0.5 * np.einsum("ij,ij->j", X, dMX)
        x0 = None
        if previous is not None:
            x0 = np.vstack([previous[1][lone].transpose(0, 2, 1).reshape(-1, n).T,
                            previous[0][lone].reshape(1, -1)])
        out = self.shared.solve_block(self.shared.block(K, M, lam, X, MX), B,
                                      np.repeat(np.arange(lone.size), n_p), rtol, x0)
        if out is None:
            return False
        fit.dshapes[lone] = out[:n].T.reshape(lone.size, n_p, n).transpose(0, 2, 1)
        fit.dlam[lone] = out[n].reshape(lone.size, n_p)
        return True


class _SharedSolve:
    """``find_twin``'s solves for several lone modes, by the shared factor in one block."""

    def __init__(self, shared: SharedFactor, K, M, fit: LatentFit, modes: list[int]):
        X, lam = fit.shapes[:, modes], fit.eigenvalues[modes]
        shared.set_basis(K, M, fit.shapes, fit.p)
        self.shared, self.block = shared, shared.block(K, M, lam, X, np.asarray(M @ X))

    def solve(self, B: np.ndarray) -> np.ndarray:
        out = self.shared.solve_block(self.block, B, np.arange(B.shape[1]), TWIN_RTOL)
        if out is None:
            raise RuntimeError("the shared factor does not solve these bordered matrices")
        return out


def _duplicates(fit: LatentFit, M) -> bool:
    lam = fit.eigenvalues
    for i in range(lam.size):
        for k in range(i + 1, lam.size):
            if (abs(lam[i] - lam[k]) <= 1e-8 * max(abs(lam[i]), 1e-300)
                    and _mass_mac(M, fit.shapes[:, i], fit.shapes[:, k]) > 0.99):
                return True
    return False


