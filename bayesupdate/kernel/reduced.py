"""Updating on a reduced model instead of projecting (Sec. IV.B).

The paper's LADDER stages statically reduced the model to the 96 sensor DOFs
(no projection), and later to the sensors plus a few more DOFs (projection on
those).  :func:`reduce_for_update` builds such a reduced
:class:`~bayesupdate.fem.parametric.ParametricModel`: the transformation T of a
Guyan or Craig–Bampton reduction is computed once, at the given parameters,
and held; every parameter term is reduced with it, K_k ↦ Tᵀ K_k T, so the
reduced K(p), M(p) and their derivatives stay exact for the held basis.

Reduced coordinates are the kept physical DOFs (same labels as in the full
model) followed by generalized coordinates, labelled ``(-k, "ux")`` for the
k-th fixed-interface mode.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.dofs import DofMap
from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.reduction import craig_bampton, guyan

__all__ = ["reduce_for_update"]


def reduce_for_update(
    model: ParametricModel,
    test: TestModes,
    *,
    method: str = "guyan",
    extra_dofs: Sequence[int] = (),
    n_modes: int = 0,
    at: np.ndarray | None = None,
) -> tuple[ParametricModel, TestModes]:
    """Reduce a model to the measured DOFs (plus extras) for updating.

    Parameters
    ----------
    model : ParametricModel
    test : TestModes
        Its measured DOFs are kept.
    method : {"guyan", "craig-bampton"}
    extra_dofs : sequence of int
        Further kept DOFs (global indices); these are projected, not measured.
    n_modes : int
        Fixed-interface modes for Craig–Bampton (generalized DOFs, projected).
    at : ndarray, optional
        Parameters where T is computed (default: initial).

    Returns
    -------
    reduced_model : ParametricModel
        Dense-sized sparse terms of size ``n_kept + n_modes``.
    reduced_test : TestModes
        The same test with DOF indices into the reduced model.
    """
    if method not in ("guyan", "craig-bampton"):
        raise InputError(f"unknown reduction {method!r}; use guyan or craig-bampton")
    p = model.check_p(at)
    extra = [int(k) for k in extra_dofs if int(k) not in set(test.dofs.tolist())]
    kept = np.concatenate([test.dofs, np.array(extra, dtype=int)])
    K, M = model.stiffness(p), model.mass(p)
    if method == "guyan" or n_modes == 0:
        red = guyan(K, M, kept)
    else:
        red = craig_bampton(K, M, kept, n_modes)
    T = sp.csr_matrix(red.T) if not sp.issparse(red.T) else red.T.tocsr()
    Tt = T.T.tocsr()

    def reduce_terms(terms):
        return {key: sp.csr_matrix(Tt @ mat @ T) for key, mat in terms.items()}

    labels = [model.dofs.pair(int(k)) for k in red.kept]
    labels += [(-(k + 1), "ux") for k in range(red.n_generalized)]
    reduced = ParametricModel(
        DofMap(tuple(labels)), model.parameters, reduce_terms(model.stiffness_terms),
        reduce_terms(model.mass_terms), name=f"{model.name} ({method})",
    )
    position = {int(k): i for i, k in enumerate(red.kept)}
    new_test = TestModes(test.frequencies_hz, test.shapes,
                         np.array([position[int(k)] for k in test.dofs]),
                         sigma_omega=test.sigma_omega, expected_mac=test.expected_mac,
                         labels=test.labels, meta=dict(test.meta))
    return reduced, new_test
