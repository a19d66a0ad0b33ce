"""Right-preconditioned GMRES for the bordered systems of the latent modes.

Used with a mode's own older factor (:class:`~bayesupdate.modalfit.bordered.ModeSolver`)
and with the factor all lone modes share (:mod:`bayesupdate.modalfit.shared`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["gmres", "gmres_columns"]


def gmres(A, F, b: np.ndarray, x0: np.ndarray, rtol: float, max_it: int,
          floor: float = 0.0) -> tuple[np.ndarray, int] | None:
    """Right-preconditioned GMRES (Saad 2003, Alg. 9.5) for A x = b from ``x0``, M⁻¹ = ``F``.

    Returns ``(x, iterations)`` with ‖b − A x‖ ≤ rtol ‖b‖ (the true residual,
    checked), or ``None`` after ``max_it`` iterations.  Where the true residual
    stalls above ``rtol`` (the arithmetic's floor: the recurrence's estimate goes
    on falling below it) an x with ‖b − A x‖ ≤ ``floor`` ‖b‖ is returned too.
    """
    bnorm = max(float(np.linalg.norm(b)), 1e-300)
    r = b - A @ x0
    beta = float(np.linalg.norm(r))
    if beta <= rtol * bnorm:
        return x0, 0
    V = np.zeros((max_it + 1, b.size))  # rows: contiguous basis vectors
    Z = np.zeros((max_it, b.size))
    H = np.zeros((max_it + 1, max_it))
    V[0] = r / beta
    e1 = np.zeros(max_it + 1)
    e1[0] = beta
    for k in range(max_it):
        Z[k] = F.solve(V[k])
        w = A @ Z[k]
        for _ in range(2):  # classical Gram-Schmidt, twice (it is enough)
            h = V[:k + 1] @ w
            H[:k + 1, k] += h
            w = w - h @ V[:k + 1]
        H[k + 1, k] = float(np.linalg.norm(w))
        y = np.linalg.lstsq(H[:k + 2, :k + 1], e1[:k + 2], rcond=None)[0]
        estimate = float(np.linalg.norm(e1[:k + 2] - H[:k + 2, :k + 1] @ y))
        if not np.isfinite(estimate):
            return None
        last = k + 1 == max_it
        if estimate <= 0.5 * rtol * bnorm or H[k + 1, k] <= 1e-14 * beta or last:
            x = x0 + y @ Z[:k + 1]
            true = float(np.linalg.norm(b - A @ x))
            if true <= max(rtol, floor) * bnorm:
                return x, k + 1
            return None
        V[k + 1] = w / H[k + 1, k]
    return None


def gmres_columns(apply, precondition, B: np.ndarray, X0: np.ndarray, rtol: float,
                  max_it: int, floor: float = 0.0) -> tuple[np.ndarray, int] | None:
    """:func:`gmres` on the columns of B at once: one Krylov space per column, in lockstep.

    Column j solves its own system A_j x_j = b_j, preconditioned by its own
    P_j; the columns share each application of the preconditioner, so that
    one that ends in a sparse triangular solve reads its factor once for all
    columns (on a 10^4-DOF factor 16 columns cost 5 single ones).  Converged
    columns leave the block.  The preconditioned directions are not stored:
    x = x₀ + P⁻¹(V y) costs one more block application and halves the memory.

    Parameters
    ----------
    apply, precondition : callable ``(Z, cols) -> ndarray``
        A_j z_j and P_j⁻¹ z_j for the columns z_j of Z, shape (n, len(cols)),
        j = ``cols``.
    B, X0 : ndarray, shape (n, k)
    rtol, max_it, floor
        As :func:`gmres`, for every column.

    Returns
    -------
    (X, iterations) or None
        ``iterations``: the most any column took; ``None`` if a column fails.
    """
    n, k = B.shape
    X = np.array(X0, dtype=float, copy=True)
    bnorm = np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    R = B - apply(X, np.arange(k))
    beta = np.linalg.norm(R, axis=0)
    active = np.flatnonzero(beta > rtol * bnorm)
    if not active.size:
        return X, 0
    c = active.size
    V = np.zeros((c, max_it + 1, n))  # per column: rows of contiguous basis vectors
    V[:, 0] = (R[:, active] / beta[active]).T
    H = np.zeros((c, max_it + 1, max_it))
    done = np.zeros(c, dtype=bool)
    ys: list = [None] * c
    steps = np.zeros(c, dtype=int)
    for it in range(max_it):
        live = np.flatnonzero(~done)
        cols = active[live]
        W = apply(precondition(np.ascontiguousarray(V[live, it].T), cols), cols)
        for q, col in enumerate(live):
            w, Vc = W[:, q], V[col, :it + 1]
            for _ in range(2):  # classical Gram-Schmidt, twice
                h = Vc @ w
                H[col, :it + 1, it] += h
                w = w - h @ Vc
            H[col, it + 1, it] = norm = float(np.linalg.norm(w))
            e1 = np.zeros(it + 2)
            e1[0] = beta[active[col]]
            Hc = H[col, :it + 2, :it + 1]
            y = np.linalg.lstsq(Hc, e1, rcond=None)[0]
            estimate = float(np.linalg.norm(e1 - Hc @ y))
            if not np.isfinite(estimate):
                return None
            if (estimate <= 0.5 * rtol * bnorm[active[col]]
                    or norm <= 1e-14 * beta[active[col]] or it + 1 == max_it):
                done[col], ys[col], steps[col] = True, y, it + 1
            else:
                V[col, it + 1] = w / norm
        if done.all():
            break
    # x = x0 + P⁻¹ (V y), one block application for all columns
    U = np.column_stack([ys[q] @ V[q, :steps[q]] for q in range(c)])
    cols = active
    X[:, cols] += precondition(U, cols)
    true = np.linalg.norm(B[:, cols] - apply(X[:, cols], cols), axis=0)
    if np.any(true > np.maximum(rtol, floor) * bnorm[cols]):
        return None
    return X, int(steps.max())
