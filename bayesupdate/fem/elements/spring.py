"""Spring elements: a six-component spring (CBUSH-like) and a scalar spring (CELAS-like).

:class:`Spring6` joins two nodes, or one node to ground, with independent
translational and rotational rates along the axes of an orthonormal frame
(global axes by default).  Per direction ``d`` with unit vector ``e_d`` (a row of
``axes``) the 3×3 block is ``k_d e_d e_d^T`` in the translational or the
rotational partition, and the two-node matrix is ``[B -B; -B B]`` (one node to
ground: ``B``).  The spring does not couple translations to rotations: it acts
as if its two nodes coincided (the usual welded-joint model with coincident
grids); between separated nodes a rigid rotation of the pair strains its
translational rates.

:class:`ScalarSpring` is a rate ``k`` between one DOF of one node and one DOF
of another node (the same component or not), or to ground (NASTRAN
CELAS1/CELAS2): ``k (e_a − e_b)(e_a − e_b)ᵀ``.  :func:`scalar_pair` places such
a two-terminal matrix; :class:`~bayesupdate.fem.elements.mass.ScalarMass` uses it
for CMASS1/CMASS2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..dofs import DOF_LABELS, ModelError, label_index
from .base import Element, Term, check_positive

__all__ = ["Spring6", "ScalarElement", "ScalarSpring", "SPRING_RATES", "scalar_dofs",
           "scalar_pair"]

SPRING_RATES: tuple[str, ...] = ("k_ux", "k_uy", "k_uz", "k_rx", "k_ry", "k_rz")


def scalar_dofs(element, labels: str | Sequence[str], kind: str) -> tuple[tuple[str, ...],
                                                                         tuple[str, ...]]:
    """Per-terminal labels and the element's DOF labels (their union, in ``ux .. rz`` order).

    Parameters
    ----------
    element : Element
        The scalar element (for its id and node count in messages).
    labels : str or sequence of str
        One label for every terminal, or one per terminal.
    kind : str
        The element kind, for messages.
    """
    given = (labels,) if isinstance(labels, str) else tuple(labels)
    canon = tuple(DOF_LABELS[label_index(x)] for x in given)
    n = len(element.nodes)
    if n not in (1, 2):
        raise ModelError(f"{kind} element {element.id} needs 1 or 2 nodes, got {n}")
    if len(canon) == 1:
        canon = canon * n
    if len(canon) != n:
        raise ModelError(f"{kind} element {element.id}: {len(canon)} labels for {n} nodes")
    if n == 2 and element.nodes[0] == element.nodes[1] and canon[0] == canon[1]:
        raise ModelError(f"{kind} element {element.id} joins DOF {canon[0]} of node "
                         f"{element.nodes[0]} to itself")
    union = tuple(lab for lab in DOF_LABELS if lab in canon)
    return canon, union


def scalar_pair(value: float, labels: tuple[str, ...], dofs: tuple[str, ...]) -> np.ndarray:
    """``value (e_a − e_b)(e_a − e_b)ᵀ`` (two terminals) or ``value e_a e_aᵀ`` (grounded).

    Rows follow the element's DOF order: node-major, ``dofs`` at every node.
    """
    n = len(dofs) * len(labels)
    e = np.zeros(n)
    for t, lab in enumerate(labels):
        e[t * len(dofs) + dofs.index(lab)] += 1.0 if t == 0 else -1.0
    return value * np.outer(e, e)


def _two_node(block: np.ndarray, n_nodes: int) -> np.ndarray:
    """``[B -B; -B B]`` for two nodes, ``B`` for a grounded spring."""
    if n_nodes == 1:
        return block
    return np.block([[block, -block], [-block, block]])


@dataclass
class Spring6(Element):
    """Six-component spring between two nodes (``nodes=(a, b)``) or to ground (``(a,)``).

    Properties: any non-empty subset of ``k_ux k_uy k_uz`` (N/mm) and ``k_rx
    k_ry k_rz`` (N·mm/rad), rates along the spring axes; absent rates are 0.

    Parameters
    ----------
    axes : array_like, shape (3, 3), optional
        Rows are the spring's local x, y, z directions in global coordinates
        (orthonormal); identity by default.

    Notes
    -----
    DOFs: all six labels ``ux .. rz`` at each node when any rotational rate is
    given, otherwise only ``ux uy uz`` (so that a translational spring does not
    create rotational DOFs without stiffness or mass).  One stiffness term per
    given rate, named ``("k_ux",)`` and so on; no mass.
    """

    axes: np.ndarray | None = None

    kind: ClassVar[str] = "spring6"

    def __post_init__(self) -> None:
        given = [k for k in SPRING_RATES if k in self.props]
        unknown = sorted(set(self.props) - set(SPRING_RATES))
        if unknown:
            raise ModelError(f"spring6 element {self.id}: unknown properties {unknown}; "
                             f"use {', '.join(SPRING_RATES)}")
        if not given:
            raise ModelError(f"spring6 element {self.id}: give at least one of "
                             f"{', '.join(SPRING_RATES)}")
        rotational = any(k in self.props for k in SPRING_RATES[3:])
        self.dofs = DOF_LABELS if rotational else DOF_LABELS[:3]
        super().__post_init__()
        if len(self.nodes) not in (1, 2):
            raise ModelError(f"spring6 element {self.id} needs 1 or 2 nodes, got {len(self.nodes)}")
        if len(self.nodes) == 2 and self.nodes[0] == self.nodes[1]:
            raise ModelError(f"spring6 element {self.id} joins node {self.nodes[0]} to itself")
        check_positive(self, *given, allow_zero=True)
        if not any(self.props[k] > 0 for k in given):
            raise ModelError(f"spring6 element {self.id}: all rates are zero")
        axes = np.eye(3) if self.axes is None else np.asarray(self.axes, dtype=float)
        if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-8):
            raise ModelError(f"spring6 element {self.id}: axes must be a 3x3 orthonormal matrix "
                             "(rows = local x, y, z in global coordinates)")
        self.axes = axes

    def property_names(self) -> set[str]:
        """The rates given to this spring."""
        return {k for k in SPRING_RATES if k in self.props}

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """One stiffness term per given rate; no mass.

        Parameters
        ----------
        coords : ndarray, shape (n_nodes, 3)
            Node coordinates (unused: the spring has no geometry).

        Returns
        -------
        stiffness, mass : list of Term
            Matrices of shape ``(n_nodes * n_labels, n_nodes * n_labels)``.
        """
        n_lab = len(self.dofs)
        stiffness = []
        for d, name in enumerate(SPRING_RATES):
            if name not in self.props:
                continue
            e = self.axes[d % 3]
            block = np.zeros((n_lab, n_lab))
            off = 3 * (d // 3)
            block[off:off + 3, off:off + 3] = self.props[name] * np.outer(e, e)
            stiffness.append(Term((name,), _two_node(block, len(self.nodes))))
        return stiffness, []


@dataclass
class ScalarElement(Element):
    """Base of the scalar (two-terminal) elements: one DOF at each of one or two nodes.

    Parameters
    ----------
    label : str or tuple of str
        The DOF label (``ux .. rz``, or NASTRAN component 1..6) at every node, or
        one per node ``(label_a, label_b)`` (NASTRAN C1, C2, which may differ).
    """

    label: str | tuple[str, ...] = "ux"
    #: True when the one property is a mass (a term of M), False for a stiffness (of K).
    is_mass: ClassVar[bool] = False

    def __post_init__(self) -> None:
        self.nodes = tuple(int(n) for n in self.nodes)
        labels, self.dofs = scalar_dofs(self, self.label, self.kind)
        self.label = labels[0] if len(set(labels)) == 1 else labels
        super().__post_init__()
        check_positive(self, *self.required)

    @property
    def labels(self) -> tuple[str, ...]:
        """The label at each node."""
        return (self.label,) * len(self.nodes) if isinstance(self.label, str) else self.label

    def property_names(self) -> set[str]:
        """The one property (``k`` or ``m``)."""
        return set(self.required)

    def matrix(self) -> np.ndarray:
        """``value (e_a − e_b)(e_a − e_b)ᵀ`` (or ``[value]`` grounded) on the element's DOFs."""
        return scalar_pair(self.props[self.required[0]], self.labels, self.dofs)

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """The one term (``("k",)`` or ``("m",)``), in M for a mass, in K otherwise.

        Parameters
        ----------
        coords : ndarray, shape (n_nodes, 3)
            Node coordinates (unused).

        Returns
        -------
        stiffness, mass : list of Term
            Matrices of shape ``(n_nodes * n_labels, n_nodes * n_labels)``.
        """
        term = [Term((self.required[0],), self.matrix())]
        return ([], term) if self.is_mass else (term, [])


@dataclass
class ScalarSpring(ScalarElement):
    """Scalar spring ``k`` between one DOF of each of two nodes, or from one node to ground.

    Properties: ``k`` (N/mm for a translation, N·mm/rad for a rotation).

    Notes
    -----
    Term ``("k",)``, matrix ``k (e_a − e_b)(e_a − e_b)ᵀ`` on the labels used
    (their union at every node, so that a spring between ``ux`` of one node and
    ``uz`` of another gives both nodes ``ux`` and ``uz``), or ``[k]`` to ground.
    A parameter on ``k`` also scales the six rates of any :class:`Spring6` in
    its element set (the model's ``k`` alias).
    """

    kind: ClassVar[str] = "scalar spring"
    required: ClassVar[tuple[str, ...]] = ("k",)
