"""Close and repeated modes fitted as one subspace (docs/DESIGN.md §4c, close modes).

Towers, chimneys and symmetric frames have bending modes in near-repeated
pairs.  Inside such a pair the individual eigenvectors are not a property of
the structure but of its last 0.01 % of asymmetry: a tiny change of the
parameters rotates them inside their plane, and at an exact repeat they are
any basis of it.  Fitting each test mode to "its" model mode then makes the
objective non-smooth (the partners trade places), and an eigenvector
derivative divides by the gap λ_a − λ_b (a bordered matrix per mode that is
singular at a repeat).

A *cluster* is a set of test modes whose frequencies are closer than their
noise allows to tell apart, or than :data:`CLOSE_REL` (relative), or whose
model partners are.  Its k test modes are fitted to a k-dimensional invariant
subspace of the model, X (n_dof × k, Xᵀ M X = I, Xᵀ K X = diag μ, μ ascending),
by a misfit invariant to any basis of that subspace:

* eigenvalues: the sorted μ against the sorted test eigenvalues,
  r_λ,(r) = (μ_r − λ_E,(r)) / s_λ,(r) — which is
  min over orthogonal Q of ‖diag μ − Q diag λ_E Qᵀ‖ for equal weights (von
  Neumann's trace inequality), so no pairing inside the cluster is needed;
* shapes: each unit test shape against its projection onto span X at the
  sensors, r_φ,i = −(I − P) t_i / s_φ,i with P the orthogonal projector on
  span X_m.  The modal scale factor of a single mode becomes k profiled
  coefficients; ‖(I − P) t‖² = 1 − (the subspace MAC of t), the cosine² of
  the angle between t and the subspace.  For k = 1 both reduce to the
  single-mode residuals of :func:`~bayesupdate.modalfit.misfit.modal_residuals`.

Derivatives never divide by a gap inside the cluster.  With the cluster's
whole basis as border,

    A_r = [[K − μ_r M,  −M X],
           [−Xᵀ M,       0  ]]   (n_dof + k),

is non-singular for every μ_r of the cluster, also at an exact repeat (the
cluster is deflated), and one solve per member and parameter gives

    A_r [∂x_r; z] = [−(∂K − μ_r ∂M) x_r;  ½ (Xᵀ ∂M X)_{:,r}],

the derivative of x_r in the gauge of no rotation inside the cluster; and
∂μ_r = x_rᵀ (∂K − μ_r ∂M) x_r (the first-order change of the Ritz values,
exact where they are distinct, one-sided at a crossing, where the sorted μ
has a kink of measure zero).  The latent modes themselves are corrected by
the same matrices, A_r [δx_r; z] = [−(K − μ_r M) x_r; ½ (I − Xᵀ M X)_{:,r}], and
a Rayleigh–Ritz step on span[X + δX] (a block Rayleigh-quotient iteration).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import scipy.linalg as sla

from .bordered import CONSTRAINT_TOL, FLOOR, ModeSolver, bordered, relative_constraint

__all__ = ["CLOSE_REL", "CLUSTER_FREQUENCY_WEIGHT", "NOISE_SIGMAS", "Cluster", "chosen_ritz",
           "cluster_derivatives", "cluster_jacobian", "cluster_residuals", "find_clusters",
           "find_twin", "model_clusters", "model_slots", "newton_on_cluster", "profiled_by_mode",
           "rayleigh_ritz", "subspace_cosine"]

#: Test modes (or their model partners) closer than this relative frequency form a cluster.
CLOSE_REL = 1e-3
#: … and test modes whose eigenvalues differ by less than this many combined noise σ.
NOISE_SIGMAS = 3.0
#: Frequency weight of the MAC pairing once clusters are known
#: (:func:`~bayesupdate.modal.correlation.pair_modes`): the MACs of a repeated pair's
#: modes are those of an arbitrary basis, and alone they paired a tower's first
#: bending pair with its third.
CLUSTER_FREQUENCY_WEIGHT = 1.0


@dataclass(frozen=True)
class Cluster:
    """Test modes fitted together to one subspace of latent model modes.

    Attributes
    ----------
    tests : ndarray of int, shape (k_t,)
        The test modes, ascending in test eigenvalue.
    slots : ndarray of int, shape (k,)
        The latent modes spanning the subspace (k ≥ k_t): the tests' own
        partners, then model modes without a test partner (the unmeasured twin
        of a measured mode of a repeated pair).
    """

    tests: np.ndarray
    slots: np.ndarray

    @property
    def size(self) -> int:
        """Number of test modes."""
        return int(self.tests.size)


def find_clusters(lam_t: np.ndarray, s_lambda: np.ndarray | None = None,
                  lam_partner: np.ndarray | None = None, lam_free: np.ndarray | None = None,
                  close: float = CLOSE_REL, sigmas: float = NOISE_SIGMAS
                  ) -> tuple[list[Cluster], np.ndarray]:
    """Clusters of close test modes, and the unpartnered model modes that join them.

    Test modes i and j (neighbours in test eigenvalue) are joined when
    |λ_E,i − λ_E,j| ≤ ``sigmas`` (s_λ,i² + s_λ,j²)^½ (closer than their noise),
    or their frequencies differ by at most ``close`` relative, or so do their
    model partners' (``lam_partner``); chains join.  A model mode without a test
    partner (``lam_free``) whose frequency is within ``close`` of a partner's
    joins that partner's cluster as an extra latent mode (the unmeasured twin of
    a repeated pair); a test mode with such a twin is a cluster of its own.

    Parameters
    ----------
    lam_t : ndarray, shape (n_test,)
        Test eigenvalues, (rad/s)².
    s_lambda : ndarray, shape (n_test,), optional
        Their standard deviations (Eq. A1); ``None``: no noise criterion
        (perfect data).
    lam_partner : ndarray, shape (n_test,), optional
        The eigenvalue of each test mode's model partner.
    lam_free : ndarray, shape (n_free,), optional
        Eigenvalues of model modes that partner no test mode.
    close : float
        Relative frequency gap.
    sigmas : float

    Returns
    -------
    clusters : list of Cluster
        Extra slots numbered from n_test on, in the order of ``extra``.
    extra : ndarray of int
        Indices into ``lam_free`` of the model modes taken as extra slots.
    """
    lam_t = np.asarray(lam_t, dtype=float)
    n = lam_t.size

    def near(x: float, y: float) -> bool:  # eigenvalues: relative frequency gap
        return abs(np.sqrt(max(x, 0.0)) - np.sqrt(max(y, 0.0))) <= close * np.sqrt(
            max(x, y, 1e-300))

    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def join(i: int, j: int) -> None:
        parent[root(i)] = root(j)

    order = np.argsort(lam_t, kind="stable")
    for a, b in zip(order[:-1], order[1:]):
        noise = (s_lambda is not None and np.all(np.isfinite(s_lambda[[a, b]]))
                 and abs(lam_t[b] - lam_t[a]) <= sigmas * np.hypot(s_lambda[a], s_lambda[b]))
        if noise or near(lam_t[a], lam_t[b]):
            join(int(a), int(b))
    twins: dict[int, list[int]] = {}
    if lam_partner is not None:
        lp = np.asarray(lam_partner, dtype=float)
        po = np.argsort(lp, kind="stable")
        for a, b in zip(po[:-1], po[1:]):
            if near(lp[a], lp[b]):
                join(int(a), int(b))
        for f, lf in enumerate(np.asarray(lam_free if lam_free is not None else [], float)):
            near_tests = [i for i in range(n) if near(lp[i], lf)]
            if near_tests:
                twins.setdefault(root(near_tests[0]), []).append(f)
    groups: dict[int, list[int]] = {}
    for i in order:
        groups.setdefault(root(int(i)), []).append(int(i))
    clusters, extra = [], []
    for r, members in groups.items():
        free = twins.get(r, [])
        if len(members) < 2 and not free:
            continue
        slots = members + [n + len(extra) + q for q in range(len(free))]
        extra += free
        clusters.append(Cluster(np.array(members, dtype=int), np.array(slots, dtype=int)))
    return clusters, np.array(extra, dtype=int)


def model_clusters(lam_t: np.ndarray, s_lambda: np.ndarray | None, pairing: np.ndarray,
                   lam: np.ndarray, max_slots: int) -> list[Cluster]:
    """The clusters of an eigen-solution fit: :func:`find_clusters` on partners and the rest.

    Clusters of ``max_slots`` latent modes or more are dropped; the extra slots
    of those kept are renumbered from n_test on, in cluster order (as
    :func:`model_slots` fills them).

    Parameters
    ----------
    lam_t : ndarray, shape (n_test,)
    s_lambda : ndarray, shape (n_test,) or None
    pairing : ndarray of int, shape (n_test,)
        Model partner of each test mode.
    lam : ndarray, shape (n_model,)
        The model eigenvalues solved.
    max_slots : int
        Usually the number of measured DOFs.

    Returns
    -------
    list of Cluster
    """
    n_t = pairing.size
    free = np.setdiff1d(np.arange(lam.size), pairing)
    found, _ = find_clusters(lam_t, s_lambda, lam[pairing], lam[free])
    out, next_slot = [], n_t
    for c in found:
        if c.slots.size >= max_slots:
            continue
        n_x = int(np.count_nonzero(c.slots >= n_t))
        out.append(Cluster(c.tests, np.concatenate(
            [c.tests, np.arange(next_slot, next_slot + n_x)])))
        next_slot += n_x
    return out


def model_slots(clusters: Sequence[Cluster], pairing: np.ndarray,
                lam: np.ndarray) -> np.ndarray:
    """Model mode of each latent slot: the partners (ascending inside clusters), then twins.

    A cluster's extra slots are the unpartnered modes nearest its partners' mean
    eigenvalue.

    Parameters
    ----------
    clusters : sequence of Cluster
        From :func:`model_clusters`.
    pairing : ndarray of int, shape (n_test,)
    lam : ndarray, shape (n_model,)

    Returns
    -------
    ndarray of int, shape (n_slots,)
    """
    n_t = pairing.size
    slots = np.array(pairing, copy=True)
    extra: list[int] = []
    for c in clusters:
        partners = slots[c.tests]
        slots[c.tests] = partners[np.argsort(lam[partners], kind="stable")]
        n_x = int(np.count_nonzero(c.slots >= n_t))
        if n_x:
            taken = set(slots.tolist()) | set(extra)
            free = np.array([j for j in range(lam.size) if j not in taken], dtype=int)
            centre = float(np.mean(lam[partners]))
            extra += free[np.argsort(np.abs(lam[free] - centre))[:n_x]].tolist()
    return np.concatenate([slots, np.array(extra, dtype=int)])


def profiled_by_mode(clusters: Sequence[Cluster], n_test: int,
                     shapes_weighted: bool) -> np.ndarray:
    """Data degrees of freedom each test mode's shape fit takes beyond one scale factor.

    A member of a cluster of k latent modes has its test shape fitted by k
    coefficients instead of one: k − 1 more (none when the shapes carry no weight).

    Returns
    -------
    ndarray of int, shape (n_test,)
    """
    out = np.zeros(n_test, dtype=int)
    if shapes_weighted:
        for c in clusters:
            out[c.tests] = c.slots.size - 1
    return out


def chosen_ritz(mu: np.ndarray, lam_t: np.ndarray, s_lambda: np.ndarray) -> np.ndarray:
    """The order-preserving choice of k_t of the k ascending Ritz values nearest the tests.

    Minimizes Σ ((μ_(r) − λ_E,(r)) / s_λ,(r))² over increasing index choices
    (all of them when k = k_t).

    Returns
    -------
    ndarray of int, shape (k_t,)
    """
    k, k_t = mu.size, lam_t.size
    if k == k_t:
        return np.arange(k)
    best, choice = np.inf, None
    for c in combinations(range(k), k_t):
        idx = np.array(c)
        cost = float(np.sum(((mu[idx] - lam_t) / s_lambda) ** 2))
        if cost < best:
            best, choice = cost, idx
    return choice


def cluster_residuals(mu: np.ndarray, a: np.ndarray, lam_t: np.ndarray, t: np.ndarray,
                      s_lambda: np.ndarray, s_phi: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Whitened residuals of one cluster (module docstring), members in test-eigenvalue order.

    Parameters
    ----------
    mu : ndarray, shape (k,)
        The model's eigenvalues of the cluster's subspace, ascending, (rad/s)².
    a : ndarray, shape (n_meas, k)
        The corresponding basis at the measured DOFs.
    lam_t : ndarray, shape (k_t,)
        The members' test eigenvalues, ascending (k_t ≤ k).
    t : ndarray, shape (n_meas, k_t)
        Their unit test shapes.
    s_lambda, s_phi : ndarray, shape (k_t,)

    Returns
    -------
    r_lambda : ndarray, shape (k_t,)
    r_phi : ndarray, shape (n_meas, k_t)
    msf : ndarray, shape (k_t,)
        The modal scale factor of each member against its Ritz vector (for display).
    mac : ndarray, shape (k_t,)
        The subspace MAC ‖P t_i‖² (cos² of the angle between t_i and span a).
    chosen : ndarray of int, shape (k_t,)
        The Ritz value fitted to each member (:func:`chosen_ritz`).
    """
    chosen = chosen_ritz(mu, lam_t, s_lambda)
    Q, _ = np.linalg.qr(a)
    proj = Q @ (Q.T @ t)
    own = a[:, chosen]
    msf = np.sum(own * t, axis=0) / np.maximum(np.sum(own**2, axis=0), 1e-300)
    mac = np.sum(proj * t, axis=0)
    return (mu[chosen] - lam_t) / s_lambda, (proj - t) / s_phi, msf, mac, chosen


def cluster_jacobian(a: np.ndarray, da: np.ndarray, dmu: np.ndarray, t: np.ndarray,
                     s_lambda: np.ndarray, s_phi: np.ndarray) -> np.ndarray:
    """∂[r_λ; r_φ]/∂p of a cluster's members (:func:`cluster_residuals`).

    With A = a and A⁺ = (AᵀA)⁻¹Aᵀ, ∂P = (I − P) ∂A A⁺ + (A⁺)ᵀ ∂Aᵀ (I − P), and
    ∂r_φ,i = ∂P t_i / s_φ,i; ∂r_λ,r = ∂μ_r / s_λ,r.

    Parameters
    ----------
    a : ndarray, shape (n_meas, k)
    da : ndarray, shape (k, n_meas, n_p)
        ∂a[:, r]/∂p.
    dmu : ndarray, shape (k_t, n_p)
        Derivatives of the chosen Ritz values.
    t : ndarray, shape (n_meas, k_t)
    s_lambda, s_phi : ndarray, shape (k_t,)

    Returns
    -------
    ndarray, shape (k_t, 1 + n_meas, n_p)
    """
    k, n_m, n_p = da.shape
    k_t = t.shape[1]
    pinv = np.linalg.pinv(a)  # (k, n_meas)
    P = a @ pinv
    out = np.zeros((k_t, 1 + n_m, n_p))
    out[:, 0, :] = dmu / s_lambda[:, None]
    if not np.all(np.isfinite(s_phi)):
        return out  # frequency-only: the shapes carry no weight
    I_P = np.eye(n_m) - P
    coef = pinv @ t  # (k, k_t): A⁺ t_i
    res_t = I_P @ t  # (n_meas, k_t)
    for j in range(n_p):
        dA = da[:, :, j].T  # (n_meas, k)
        dP_t = I_P @ (dA @ coef) + pinv.T @ (dA.T @ res_t)
        out[:, 1:, j] = (dP_t / s_phi).T
    return out


def rayleigh_ritz(K, M, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ritz pairs of (K, M) on span X: ascending μ and an M-orthonormal basis.

    Parameters
    ----------
    K, M : sparse matrix, shape (n_dof, n_dof)
    X : ndarray, shape (n_dof, k)

    Returns
    -------
    mu : ndarray, shape (k,)
    X : ndarray, shape (n_dof, k)
        Xᵀ M X = I, Xᵀ K X = diag μ.

    Raises
    ------
    numpy.linalg.LinAlgError
        X is rank-deficient in the M inner product.
    """
    MX = np.asarray(M @ X)
    KX = np.asarray(K @ X)
    Mr = X.T @ MX
    Kr = X.T @ KX
    mu, V = sla.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    return mu, X @ V


def subspace_cosine(M, X: np.ndarray, Y: np.ndarray) -> float:
    """Smallest cosine of the principal angles between span X and span Y (M inner product)."""
    def orth(Z):
        G = Z.T @ np.asarray(M @ Z)
        L = np.linalg.cholesky(0.5 * (G + G.T))
        return np.linalg.solve(L, Z.T).T
    try:
        Xo, Yo = orth(X), orth(Y)
    except np.linalg.LinAlgError:
        return 0.0
    s = np.linalg.svd(Xo.T @ np.asarray(M @ Yo), compute_uv=False)
    return float(np.min(s))


def find_twin(K, M, lam, chi: np.ndarray, lu, close: float = CLOSE_REL,
              sweeps: int = 3) -> list[tuple[float, np.ndarray] | None]:
    """The model mode nearest each (λ_k, χ_k) other than χ_k itself, if within ``close``.

    Inverse iteration with the modes' bordered matrices
    A_k = [[K − λ_k M, −Mχ_k], [−χ_kᵀM, 0]]: solving A_k [y; z] = [M x; 0] keeps y
    M-orthogonal to χ_k, so the sweeps converge to the eigenvector whose
    eigenvalue is nearest λ_k among the others — at once for the twin of a
    repeated pair, which no single-mode fit can tell from χ_k.

    Parameters
    ----------
    K, M : sparse matrix
    lam : float or ndarray, shape (k,)
        The latent eigenvalues, (rad/s)².
    chi : ndarray, shape (n_dof,) or (n_dof, k)
        The latent modes (mass-normalized).
    lu : object with ``solve``
        Solves A_k for column k of an (n_dof + 1, k) block: a factor of the one
        mode's bordered matrix (k = 1), or the shared factor's block solve
        (:meth:`~bayesupdate.modalfit.shared.SharedFactor.solve_block`).
    close : float
        Relative frequency within which a neighbour counts as a twin.
    sweeps : int

    Returns
    -------
    list, one per mode, of (mu, x) or None
        The twin's Rayleigh quotient and mass-normalized vector.
    """
    chi = chi.reshape(chi.shape[0], -1)
    lam = np.atleast_1d(np.asarray(lam, dtype=float))
    n, k = chi.shape
    Mchi = np.asarray(M @ chi)
    x = np.random.default_rng(0).standard_normal((n, k))
    for _ in range(sweeps):
        x = x - chi * np.einsum("ij,ij->j", Mchi, x)
        rhs = np.vstack([np.asarray(M @ x), np.zeros((1, k))])
        y = np.asarray(lu.solve(rhs)).reshape(n + 1, k)[:n]
        norm = np.linalg.norm(y, axis=0)
        if not np.all(np.isfinite(norm)) or np.any(norm == 0.0):
            return [None] * k
        x = y / norm
    x = x - chi * np.einsum("ij,ij->j", Mchi, x)
    xMx = np.einsum("ij,ij->j", x, np.asarray(M @ x))
    mu = np.einsum("ij,ij->j", x, np.asarray(K @ x)) / xMx
    found: list[tuple[float, np.ndarray] | None] = []
    for q in range(k):
        far = abs(np.sqrt(max(mu[q], 0.0)) - np.sqrt(max(lam[q], 0.0))) > (
            close * np.sqrt(max(lam[q], 1e-300)))
        found.append(None if far else (float(mu[q]), x[:, q] / np.sqrt(xMx[q])))
    return found


def newton_on_cluster(K, M, mu: np.ndarray, X: np.ndarray, max_steps: int,
                      solvers: Sequence[ModeSolver], tol: float = CONSTRAINT_TOL,
                      refactor: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Correct a cluster's latent subspace until every Ritz pair satisfies the constraint.

    From a Rayleigh–Ritz step on span X, each step solves, per member r,
    A_r [δx_r; z] = [−(K − μ_r M) x_r; 0] (module docstring) and repeats the
    Rayleigh–Ritz step on span[X + δX].

    Parameters
    ----------
    K, M : sparse matrix
    mu : ndarray, shape (k,)
        Unused beyond its size (the Ritz step recomputes it); kept for symmetry.
    X : ndarray, shape (n_dof, k)
        Start basis.
    max_steps : int
    solvers : sequence of ModeSolver, length k
        One per member (each keeps its factor of A_r).
    tol : float
        Backward error accepted (:func:`~bayesupdate.modalfit.bordered.relative_constraint`).
    refactor : bool
        ``False``: only the existing factors serve.

    Returns
    -------
    mu : ndarray, shape (k,)
    X : ndarray, shape (n_dof, k)
    constraint : ndarray, shape (k,)
        Backward error of each Ritz pair.
    steps : int

    Raises
    ------
    numpy.linalg.LinAlgError
        The basis collapsed (rank-deficient).
    RuntimeError
        SuperLU: a bordered matrix is exactly singular (an eigenvalue outside
        the cluster coincides with one inside).
    """
    n, k = X.shape
    mu, X = rayleigh_ritz(K, M, X)
    steps = 0
    prev = np.inf
    while True:
        rel = np.empty(k)
        res = np.empty((n, k))
        for r in range(k):
            rel[r], res[:, r], _ = relative_constraint(K, M, float(mu[r]), X[:, r])
        worst = float(rel.max())
        if worst < tol or steps >= max_steps or worst > 0.5 * prev:
            return mu, X, rel, steps
        prev = worst
        MX = np.asarray(M @ X)
        dX = np.zeros_like(X)
        for r in range(k):
            A = bordered(K, M, float(mu[r]), MX)
            d = solvers[r].solve(A, -np.concatenate([res[:, r], np.zeros(k)]),
                                 max(1e-3 * min(1.0, rel[r]), FLOOR), refactor)
            if d is None:
                return mu, X, rel, steps
            dX[:, r] = d[:n]
        mu, X = rayleigh_ritz(K, M, X + dX)
        steps += 1


def cluster_derivatives(K, M, dK: Sequence, dM: Sequence, mu: np.ndarray, X: np.ndarray,
                        solvers: Sequence[ModeSolver], rtol: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """∂μ_r/∂p and ∂x_r/∂p of a cluster's Ritz pairs (module docstring).

    Parameters
    ----------
    K, M : sparse matrix
    dK, dM : sequence of sparse matrix, length n_p
    mu : ndarray, shape (k,)
    X : ndarray, shape (n_dof, k)
        Converged Ritz basis.
    solvers : sequence of ModeSolver, length k
    rtol : float
        Relative residual of the solves.

    Returns
    -------
    dmu : ndarray, shape (k, n_p)
    dX : ndarray, shape (k, n_dof, n_p)

    Raises
    ------
    RuntimeError
        SuperLU: a bordered matrix is exactly singular.
    """
    n, k = X.shape
    n_p = len(dK)
    dmu = np.zeros((k, n_p))
    dX = np.zeros((k, n, n_p))
    if not n_p:
        return dmu, dX
    MX = np.asarray(M @ X)
    dMX = [np.asarray(dM[j] @ X) for j in range(n_p)]
    dKX = [np.asarray(dK[j] @ X) for j in range(n_p)]
    for r in range(k):
        top = np.column_stack([-(dKX[j][:, r] - mu[r] * dMX[j][:, r]) for j in range(n_p)])
        bottom = np.column_stack([0.5 * (X.T @ dMX[j][:, r]) for j in range(n_p)])
        dmu[r] = -(X[:, r] @ top)
        A = bordered(K, M, float(mu[r]), MX)
        x = solvers[r].solve(A, np.vstack([top, bottom]), rtol)
        dX[r] = x[:n]
    return dmu, dX
