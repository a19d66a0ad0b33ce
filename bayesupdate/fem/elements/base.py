"""The element contract: property-scaled matrix terms in element coordinates.

An element returns its stiffness and mass as sums of *terms*.  Each term is a
matrix evaluated at the nominal property values together with the names of the
properties whose product it is linear in, for example the axial stiffness of a
bar, ``EA/L [[1, -1], [-1, 1]]``, is linear in ``E`` and in ``A``.  A parameter
that multiplies a property therefore multiplies every term that names it, and
the assembled K(p), M(p) and their exact derivatives follow from the product
rule without finite differences (:mod:`bayesupdate.fem.parametric`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..dofs import DOF_LABELS, ModelError

__all__ = ["Term", "Element", "check_positive", "element_length", "set_shear_modulus"]


@dataclass(frozen=True)
class Term:
    """One property-scaled contribution to an element matrix.

    Parameters
    ----------
    props : tuple of str
        Properties the matrix is linear in (each at most once).
    matrix : ndarray, shape (n_e, n_e)
        The contribution at nominal property values, in the element's DOF
        order (node-major, ``Element.dofs`` labels per node), global axes.
    """

    props: tuple[str, ...]
    matrix: np.ndarray


@dataclass
class Element:
    """Base class of all elements.

    Parameters
    ----------
    id : int
        Element id (unique within a model).
    nodes : tuple of int
        Node ids, in the element's order.
    props : dict of str to float
        Property values (units of the model: N, mm, s or any consistent set).
    group : str
        A name shared by elements that a parameter may address together.

    Notes
    -----
    Subclasses set ``kind`` and ``dofs`` (the labels used at every node, a
    subset of ``ux uy uz rx ry rz``) and implement :meth:`terms`.
    """

    id: int
    nodes: tuple[int, ...]
    props: dict[str, float] = field(default_factory=dict)
    group: str = ""

    kind: ClassVar[str] = "element"
    required: ClassVar[tuple[str, ...]] = ()
    dofs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.nodes = tuple(int(n) for n in self.nodes)
        self.props = {k: float(v) for k, v in self.props.items()}
        for label in self.dofs:
            if label not in DOF_LABELS:
                raise ModelError(f"element {self.id}: unknown DOF label {label!r}")
        missing = [p for p in self.required if p not in self.props]
        if missing:
            raise ModelError(f"{self.kind} element {self.id}: missing properties {missing}")

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """Stiffness and mass terms.

        Parameters
        ----------
        coords : ndarray, shape (n_nodes, 3)
            Coordinates of the element's nodes, in the order of ``nodes``.

        Returns
        -------
        stiffness, mass : list of Term
        """
        raise NotImplementedError

    def check(self, coords: np.ndarray) -> None:
        """Raise :class:`ModelError` if the element cannot be formed at ``coords``.

        :meth:`Model.add` calls it, so that bad geometry is reported where the
        element is added; by default it forms the terms.  Elements whose only
        geometric conditions are cheap to test (a non-zero length, an
        orientation vector off the axis) override it: forming a beam's
        terms twice was half the build of a 10^6-DOF grid.

        Parameters
        ----------
        coords : ndarray, shape (n_nodes, 3)
        """
        self.terms(coords)

    def property_names(self) -> set[str]:
        """Names of the properties that this element's terms can name."""
        return set(self.props)

    def nonlinear_properties(self) -> set[str]:
        """Properties the terms are not linear in (a parameter may not scale them).

        Empty for every element whose matrices are products of its properties;
        a shear-flexible beam's bending stiffness depends on I, A and G through
        Φ = 12 E I / (k G A L²).
        """
        return set()


def check_positive(element: Element, *names: str, allow_zero: bool = False) -> None:
    """Raise :class:`ModelError` if a property is not positive (or negative)."""
    for name in names:
        value = element.props.get(name, 0.0)
        if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            raise ModelError(
                f"{element.kind} element {element.id}: property {name} = {value!r} "
                f"must be {'non-negative' if allow_zero else 'positive'}"
            )


def set_shear_modulus(element: Element) -> None:
    """Give ``props["G"]`` its default ``E / (2 (1 + nu))`` (``nu`` default 0.3) and check it.

    A given ``G`` wins over ``nu``; ``G`` is stored in ``props`` so that terms name it.
    """
    p = element.props
    if "G" not in p:
        nu = p.get("nu", 0.3)
        if not -1.0 < nu < 0.5:
            raise ModelError(f"{element.kind} element {element.id}: Poisson ratio nu = {nu} "
                             "must lie in (-1, 0.5)")
        p["G"] = p["E"] / (2.0 * (1.0 + nu))
    check_positive(element, "G")


def element_length(element: Element, coords: np.ndarray) -> float:
    """Length of a two-node element, with a clear error when it is zero."""
    length = float(np.linalg.norm(coords[1] - coords[0]))
    if not np.isfinite(length) or length <= 1e-12 * max(1.0, float(np.abs(coords).max())):
        raise ModelError(
            f"{element.kind} element {element.id} between nodes {element.nodes[0]} and "
            f"{element.nodes[1]} has zero length"
        )
    return length
