"""The moves of the Laplace-informed sampling scheme and the Laplace approximation at a mode.

:class:`GaussianMove` proposes x + L ξ with L Lᵀ = (2.38²/d) Σ_z (Roberts, Gelman
and Gilks), :class:`SnookerMove` is emcee's DE snooker move, and
:func:`laplace_at_mode` refines a start to the mode of a density and returns its
inverse Hessian there; :func:`~bayesupdate.sampling.sample.sample` drives them.
"""

from __future__ import annotations

import warnings

import emcee
import numpy as np

from ..estimate.options import MAX_ITER

__all__ = ["LAPLACE_WEIGHTS", "MIXTURE_WEIGHT", "GaussianMove", "MixtureMove", "SnookerMove",
           "basin_of", "laplace_at_mode", "laplace_moves"]

#: Weight of the independence move between basins (:class:`MixtureMove`) beside the others.
MIXTURE_WEIGHT = 0.2

#: Weights of the ``"laplace"`` scheme: GaussianMove, DEMove, snooker (module docstring).
LAPLACE_WEIGHTS = (0.5, 0.4, 0.1)
#: The Roberts–Gelman–Gilks scale of a Gaussian random-walk proposal, 2.38²/d.
_RGG = 2.38**2


class _GaussianProposal:
    """x* = x + L ξ with an independent ξ ~ N(0, I) for every walker (symmetric)."""

    def __init__(self, cov: np.ndarray):
        self.chol = cholesky_factor(np.asarray(cov, dtype=float), "the proposal covariance")

    def __call__(self, x0, random):
        return x0 + random.randn(*x0.shape) @ self.chol.T, np.zeros(len(x0))


class GaussianMove(emcee.moves.MHMove):
    """A Metropolis move with a Gaussian proposal N(x, Σ), drawn for each walker separately.

    emcee 3.1.6's ``GaussianMove`` with a full covariance matrix draws ONE
    displacement per step and adds it to every walker (``multivariate_normal``
    without a size): each walker is still a valid Metropolis chain, but the
    walkers move together, so the draws of one step are correlated and an ESS
    or R̂ that takes the walkers as independent chains is wrong (measured: KS
    p-values of 1e-4 on correct marginals, against 0.1–0.5 with this move).

    Parameters
    ----------
    cov : ndarray, shape (d, d)
        Σ, positive definite.
    """

    def __init__(self, cov: np.ndarray):
        cov = np.asarray(cov, dtype=float)
        super().__init__(_GaussianProposal(cov), ndim=cov.shape[0])


class SnookerMove(emcee.moves.DESnookerMove):
    """emcee's DESnookerMove with the snooker update of ter Braak & Vrugt (2008) corrected.

    emcee 3.1.6 (the newest release) divides x − z by √‖x − z‖ instead of
    ‖x − z‖ and uses ½ (d − 1) instead of (d − 1) in the acceptance factor; its
    chains converge to the wrong distribution (measured on a 6-D Gaussian with
    24 walkers × 20,000 steps: every variance 27–33 % low; 62 % low in 2-D).
    Here the update projects on the unit vector e = (x − z)/‖x − z‖,
    x* = x + γ e eᵀ(z₁ − z₂), accepted with the factor (‖x* − z‖/‖x − z‖)^(d − 1)
    (the fix emcee merged after that release); tested in
    ``tests/sampling/test_sample_moves.py``.
    """

    def get_proposal(self, s, c, random):
        """Snooker proposals for the walkers ``s`` from the complementary sets ``c``."""
        n_s, n_c, ndim = len(s), [len(x) for x in c], s.shape[1]
        q = np.empty_like(s)
        log_factor = np.zeros(n_s)
        for i in range(n_s):
            w = np.array([c[j][random.randint(n_c[j])] for j in range(3)])
            random.shuffle(w)
            z, z1, z2 = w
            delta = s[i] - z
            norm = np.linalg.norm(delta)
            if not norm > 0:
                q[i] = s[i]
                continue
            e = delta / norm
            q[i] = s[i] + e * self.gammas * (e @ z1 - e @ z2)
            log_factor[i] = (ndim - 1.0) * (np.log(np.linalg.norm(q[i] - z)) - np.log(norm))
        return q, log_factor


class _MixtureProposal:
    """x* ~ Σ_b w_b N(μ_b, Σ_b), independent of x; log factor log q(x) − log q(x*)."""

    def __init__(self, means, covs, weights):
        self.means = [np.asarray(m, dtype=float) for m in means]
        self.chols = [cholesky_factor(np.asarray(c, dtype=float), "a basin covariance")
                      for c in covs]
        w = np.asarray(weights, dtype=float)
        self.weights = w / w.sum()

    def log_q(self, x: np.ndarray) -> np.ndarray:
        d = x.shape[1]
        out = []
        for m, L, w in zip(self.means, self.chols, self.weights):
            u = np.linalg.solve(L, (x - m).T)
            out.append(np.log(w) - 0.5 * np.sum(u * u, axis=0) - np.sum(np.log(np.diag(L)))
                       - 0.5 * d * np.log(2 * np.pi))
        return np.logaddexp.reduce(np.array(out), axis=0)

    def __call__(self, x0, random):
        n, d = x0.shape
        pick = random.choice(len(self.means), size=n, p=self.weights)
        new = np.empty_like(x0)
        for i, b in enumerate(pick):
            new[i] = self.means[b] + self.chols[b] @ random.randn(d)
        return new, self.log_q(x0) - self.log_q(new)


class MixtureMove(emcee.moves.MHMove):
    """An independence Metropolis–Hastings move from a mixture of the basins' Laplace Gaussians.

    q(x*) = Σ_b w_b N(x*; μ_b, Σ_b) with the basins found by the global search
    (:mod:`bayesupdate.estimate.search`) and their Laplace evidence weights; accepted
    with min(1, π(x*) q(x) / (π(x) q(x*))), so it leaves π invariant whatever the
    weights, and lets a walker cross between basins that the local moves cannot.

    Parameters
    ----------
    means : sequence of ndarray, shape (d,)
    covs : sequence of ndarray, shape (d, d)
    weights : sequence of float
    """

    def __init__(self, means, covs, weights):
        super().__init__(_MixtureProposal(means, covs, weights), ndim=len(means[0]))


def basin_of(x: np.ndarray, means, covs) -> np.ndarray:
    """The nearest basin (Mahalanobis distance in its own covariance) of every row of ``x``.

    Parameters
    ----------
    x : ndarray, shape (n, d)
    means, covs : sequences of the basins' means (d,) and covariances (d, d)

    Returns
    -------
    ndarray of int, shape (n,)
    """
    dist = []
    for m, c in zip(means, covs):
        L = cholesky_factor(np.asarray(c, dtype=float), "a basin covariance")
        u = np.linalg.solve(L, (np.asarray(x, dtype=float) - m).T)
        dist.append(np.sum(u * u, axis=0) + 2.0 * np.sum(np.log(np.diag(L))))
    return np.argmin(np.array(dist), axis=0)


def laplace_moves(cov_z: np.ndarray, weights=LAPLACE_WEIGHTS) -> list:
    """The ``"laplace"`` moves: GaussianMove((2.38²/d) Σ_z), DEMove, a snooker move.

    The Gaussian and snooker moves are emcee's, corrected (:class:`GaussianMove`,
    :class:`SnookerMove`).

    Parameters
    ----------
    cov_z : ndarray, shape (d, d)
        The Laplace covariance in the sampled coordinates.
    weights : (float, float, float)
        Weights of the three moves (zero weights are left out).

    Returns
    -------
    list of (emcee move, weight)
    """
    cov_z = np.asarray(cov_z, dtype=float)
    d = cov_z.shape[0]
    made = [GaussianMove(_RGG / d * 0.5 * (cov_z + cov_z.T)),
            emcee.moves.DEMove(), SnookerMove()]
    return [(m, float(w)) for m, w in zip(made, weights) if w > 0]


def cholesky_factor(cov: np.ndarray, what: str) -> np.ndarray:
    try:
        return np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        raise ValueError(f"{what} is not positive definite") from None


def _fd_hessian(f, u0: np.ndarray, f0: float, h: float) -> np.ndarray:
    """Central finite-difference Hessian of f at u0 (2 d² evaluations)."""
    d = u0.size
    H = np.empty((d, d))
    E = np.eye(d) * h
    for i in range(d):
        H[i, i] = (f(u0 + E[i]) - 2.0 * f0 + f(u0 - E[i])) / h**2
        for j in range(i):
            H[i, j] = H[j, i] = (f(u0 + E[i] + E[j]) - f(u0 + E[i] - E[j])
                                 - f(u0 - E[i] + E[j]) + f(u0 - E[i] - E[j])) / (4 * h * h)
    return H


def laplace_at_mode(logdensity, start: np.ndarray, cov: np.ndarray, *, step: float = 0.1,
                    max_iter: int = MAX_ITER) -> tuple[np.ndarray, np.ndarray, dict]:
    """The Laplace approximation of ``logdensity``: its mode and inverse Hessian there.

    The mode is found by BFGS (finite-difference gradients) from ``start`` in
    the coordinates u whitened by ``cov`` (z = start + L u, L Lᵀ = cov), the
    Hessian by central differences of step ``step`` in u, twice: the second
    time in the coordinates whitened by the first estimate, so that the step
    is ``step`` posterior standard deviations whatever ``cov`` was.

    Parameters
    ----------
    logdensity : callable
        z (d,) → log density (−inf outside the support).
    start : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
        A guess of the covariance (e.g. another density's Laplace covariance).
    step : float
        Finite-difference step in posterior standard deviations.
    max_iter : int
        BFGS iterations.

    Returns
    -------
    mode : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
        The inverse Hessian of −log density at the mode; ``cov`` (the guess)
        when the Hessian is not positive definite there.
    info : dict
        ``evaluations``, ``success`` (BFGS), ``hessian`` (``"finite differences"``
        or why the guess was kept), ``shift`` (of the mode from ``start`` in
        the guess's standard deviations, Mahalanobis).
    """
    from scipy import optimize

    start = np.asarray(start, dtype=float)
    cov = np.asarray(cov, dtype=float)
    L = cholesky_factor(cov, "the start covariance")
    count = [0]

    def f(u):
        count[0] += 1
        v = float(logdensity(start + L @ u))
        return -v if np.isfinite(v) else 1e300

    f_start = f(np.zeros(start.size))
    if f_start >= 1e300:
        raise ValueError("the log density is -inf at the start of the mode search")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        opt = optimize.minimize(f, np.zeros(start.size), method="BFGS",
                                options={"gtol": 1e-4, "eps": 1e-5, "maxiter": max_iter})
    u = opt.x if opt.fun <= f_start else np.zeros(start.size)
    mode = start + L @ u
    info = {"success": bool(opt.success), "shift": float(np.linalg.norm(u))}
    f0 = f(u)
    H1 = _fd_hessian(f, u, f0, step)
    try:
        C1 = np.linalg.inv(H1)
        L2 = L @ np.linalg.cholesky(0.5 * (C1 + C1.T))
    except np.linalg.LinAlgError:
        info.update(evaluations=count[0], hessian="not positive definite at the mode: the "
                    "start covariance is kept")
        return mode, cov, info

    def g(v):
        return f(u + np.linalg.solve(L, L2 @ v))

    H2 = _fd_hessian(g, np.zeros(start.size), f0, step)
    try:
        C2 = np.linalg.inv(H2)
        np.linalg.cholesky(0.5 * (C2 + C2.T))
    except np.linalg.LinAlgError:
        out = L2 @ L2.T
        info.update(evaluations=count[0], hessian="finite differences (first pass only: the "
                    "second was not positive definite)")
        return mode, 0.5 * (out + out.T), info
    out = L2 @ C2 @ L2.T
    info.update(evaluations=count[0], hessian="finite differences")
    return mode, 0.5 * (out + out.T), info
