"""Error localization from the dynamic residual (Sec. II.B, "zooming").

By Eq. 7, −R_i = (ΔK − λ_i ΔM) φ_i: the residual of the expanded test shapes is
largest at the DOFs next to the model error.  The indicators here sum the
squared whitened residuals R̂_i over the test modes, per DOF, per node (over
the node's DOFs) and per element (over the element's DOFs), each normalized
to sum to one.  Candidate parameters are ranked by the decrease in the
objective J that each would give alone: for parameter j, the one-parameter
Gauss–Newton step gives ΔJ_j = g_j² / (H_jj + Q_p,jj⁻¹) with g the gradient
of J/2 including the prior term and H the Gauss–Newton curvature of J/2; the
decrease of J itself is 2 ΔJ_j, which is what :func:`rank_parameters` returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.parametric import ParametricModel
from ..kernel.residual import KernelEvaluation

__all__ = ["Localization", "localize", "rank_parameters"]


@dataclass(frozen=True)
class Localization:
    """Residual indicators (each sums to one).

    Attributes
    ----------
    dof : ndarray, shape (n_dof,)
        Σ_i R̂_i² per DOF.
    node : dict of int to float
        Per node (sum over its DOFs).
    element : dict of int to float
        Per element (sum over its DOFs), if the model has element DOF maps.
    """

    dof: np.ndarray
    node: dict[int, float]
    element: dict[int, float]

    def top_nodes(self, k: int = 5) -> list[tuple[int, float]]:
        """The ``k`` nodes with the largest indicator, largest first."""
        return sorted(self.node.items(), key=lambda t: -t[1])[:k]

    def top_elements(self, k: int = 5) -> list[tuple[int, float]]:
        """The ``k`` elements with the largest indicator, largest first."""
        return sorted(self.element.items(), key=lambda t: -t[1])[:k]


def localize(model: ParametricModel, evaluation: KernelEvaluation, *,
             whitened: bool = True) -> Localization:
    """Residual indicators per DOF, node and element.

    Parameters
    ----------
    model : ParametricModel
    evaluation : KernelEvaluation
        The kernel at the parameters of interest (e.g. after an update).
    whitened : bool
        Use R̂ (residual over its standard deviation, Eq. 34) or R̄ (Eq. 31).

    Returns
    -------
    Localization
    """
    key = "r" if whitened else "residual"
    dof = np.sum([getattr(m, key) ** 2 for m in evaluation.modes], axis=0)
    total = float(dof.sum()) or 1.0
    dof = dof / total
    nodes = model.dofs.nodes()
    node: dict[int, float] = {}
    owner: dict[int, int] = {}
    for n, v in zip(nodes.tolist(), dof):
        if n < 0:  # the coordinates of a released joint count at its grid
            if n not in owner:
                from .effects import pseudo_owner

                found = pseudo_owner(model, n)
                owner[n] = n if found is None else found[1]
            n = owner[n]
        node[n] = node.get(n, 0.0) + float(v)
    element = {eid: float(dof[idx].sum()) for eid, idx in model.element_dofs.items()}
    return Localization(dof, node, element)


def rank_parameters(
    evaluation: KernelEvaluation, prior_precision: np.ndarray, p0: np.ndarray, names: list[str]
) -> list[tuple[str, float]]:
    """Rank parameters by the decrease of J each would give alone.

    Parameters
    ----------
    evaluation : KernelEvaluation
        With the Jacobian.
    prior_precision : ndarray, shape (n_p,)
        Diagonal of Q_p⁻¹.
    p0 : ndarray, shape (n_p,)
        Prior mean.
    names : list of str

    Returns
    -------
    list of (name, decrease of J)
        Largest first.
    """
    H = evaluation.hessian("gauss-newton")
    g = evaluation.gradient + prior_precision * (evaluation.p - p0)
    denom = np.diag(H) + prior_precision
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(denom > 0, 2.0 * g**2 / denom, 0.0)
    return sorted(zip(names, gain.tolist()), key=lambda t: -t[1])
