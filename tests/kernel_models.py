"""Small models shared by the kernel and estimator tests (built from Bar only)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from bayesupdate.fem import Bar, Model
from bayesupdate.measured import TestModes


def small_truss(free: bool = True, bays: int = 4, lumped: bool = False) -> Model:
    """A planar Warren-like truss of ``bays`` bays, 2 moduli parameters."""
    m = Model("small-truss")
    n = bays + 1
    for i in range(n):
        m.add_node(i + 1, float(i), 0.0)
        m.add_node(100 + i + 1, float(i), 1.0)
    eid = 1
    props = {"E": 1.0e3, "A": 1.0, "rho": 1.0}
    for i in range(n - 1):
        for a, b, grp in ((i + 1, i + 2, "bottom"), (101 + i, 102 + i, "top"),
                          (i + 1, 102 + i, "diag")):
            m.add(Bar(eid, (a, b), dict(props), group=grp, dim=2, lumped=lumped))
            eid += 1
    for i in range(n):
        m.add(Bar(eid, (i + 1, 101 + i), dict(props), group="vert", dim=2, lumped=lumped))
        eid += 1
    if not free:
        m.fix(1, ["ux", "uy"])
        m.fix(101, ["ux"])
    m.add_parameter("E_bottom", "E", group="bottom")
    m.add_parameter("E_diag", "E", group="diag")
    return m


def exact_modes(pm, p, n_modes, dofs, skip_rigid=True):
    """Dense eigen-solution: the first flexible modes at measured DOFs."""
    K, M = pm.stiffness(p, dense=True), pm.mass(p, dense=True)
    lam, phi = sla.eigh(K, M)
    keep = lam > 1e-6 * lam.max() if skip_rigid else np.ones(lam.size, bool)
    lam, phi = lam[keep][:n_modes], phi[:, keep][:, :n_modes]
    return TestModes(np.sqrt(lam) / (2 * np.pi), phi[dofs], dofs)
