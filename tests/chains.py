"""Spring-mass chains for the modal tests (independent of bayesupdate.fem on purpose)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def chain_stiffness(n: int, k: float = 1.0, *, fixed: bool) -> sp.csr_matrix:
    """Stiffness of a chain of n DOFs with springs k between neighbours, shape (n, n).

    fixed=True: a spring k also from the ground to DOF 0, the last DOF free
    (n springs).  fixed=False: free-free, n - 1 springs.
    """
    main = np.full(n, 2.0 * k)
    main[-1] = k
    if not fixed:
        main[0] = k
    off = np.full(n - 1, -k)
    return sp.diags([main, off, off], [0, 1, -1], format="csr")
