"""Concentrated masses: a point mass with inertia (CONM2-like) and a scalar mass (CMASS).

The mass matrix is diagonal in global axes: ``m`` on each translational DOF and
``Ixx``, ``Iyy``, ``Izz`` on ``rx``, ``ry``, ``rz``.  An offset mass is modelled
with a rigid link from the structure to a node that carries the mass
(:meth:`bayesupdate.fem.model.Model.add_rigid_link`); a full CONM2 inertia tensor
and offsets are not supported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..dofs import ModelError
from .base import Element, Term, check_positive
from .spring import ScalarElement

__all__ = ["LumpedMass", "ScalarMass"]

_INERTIA = {"Ixx": "rx", "Iyy": "ry", "Izz": "rz"}


@dataclass
class LumpedMass(Element):
    """Point mass and optional principal rotary inertias at one node.

    Properties: ``m`` (mass, e.g. tonnes in N–mm–s units), optional ``Ixx``,
    ``Iyy``, ``Izz`` (rotary inertia about global axes, t·mm²).

    Parameters
    ----------
    dim : int
        Translational DOFs carrying ``m``: 3 gives ``ux uy uz``, 2 gives
        ``ux uy`` (planar; only ``Izz`` allowed), 1 gives ``ux`` (a chain model;
        no inertia allowed).

    Notes
    -----
    DOFs: the translations of ``dim`` followed by the rotation of each inertia
    given (``rx`` for ``Ixx`` ...), so rotary DOFs exist only when an inertia is
    given.  Mass terms ``("m",)`` and ``("Ixx",)``, ``("Iyy",)``, ``("Izz",)``;
    no stiffness.
    """

    dim: int = 3

    kind: ClassVar[str] = "lumped mass"
    required: ClassVar[tuple[str, ...]] = ("m",)

    def __post_init__(self) -> None:
        if self.dim not in (1, 2, 3):
            raise ModelError(f"lumped mass element {self.id}: dim must be 1, 2 or 3")
        unknown = sorted(set(self.props) - {"m", *_INERTIA})
        if unknown:
            raise ModelError(f"lumped mass element {self.id}: unknown properties {unknown}; "
                             "use m, Ixx, Iyy, Izz")
        allowed = {3: set(_INERTIA), 2: {"Izz"}, 1: set()}[self.dim]
        refused = sorted(set(self.props) & set(_INERTIA) - allowed)
        if refused:
            raise ModelError(f"lumped mass element {self.id}: inertia {refused} is not "
                             f"available with dim={self.dim}")
        rotary = tuple(lab for name, lab in _INERTIA.items() if name in self.props)
        self.dofs = ("ux", "uy", "uz")[: self.dim] + rotary
        super().__post_init__()
        if len(self.nodes) != 1:
            raise ModelError(f"lumped mass element {self.id} needs 1 node, got {len(self.nodes)}")
        check_positive(self, "m", *(n for n in _INERTIA if n in self.props), allow_zero=True)
        if not any(v > 0 for v in self.props.values()):
            raise ModelError(f"lumped mass element {self.id}: mass and inertias are all zero")

    def property_names(self) -> set[str]:
        """``m`` and the inertias given."""
        return set(self.props)

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """No stiffness; mass terms ``("m",)`` and one per inertia given.

        Parameters
        ----------
        coords : ndarray, shape (1, 3)
            Node coordinates (unused).

        Returns
        -------
        stiffness, mass : list of Term
            Diagonal matrices of shape ``(n_labels, n_labels)``.
        """
        n = len(self.dofs)
        mass = []
        diag = np.zeros(n)
        diag[: self.dim] = self.props["m"]
        if self.props["m"] > 0:
            mass.append(Term(("m",), np.diag(diag)))
        for name, lab in _INERTIA.items():
            if self.props.get(name, 0.0) > 0:
                diag = np.zeros(n)
                diag[self.dofs.index(lab)] = self.props[name]
                mass.append(Term((name,), np.diag(diag)))
        return [], mass


@dataclass
class ScalarMass(ScalarElement):
    """Scalar mass ``m`` on one DOF of a node, or between one DOF each of two nodes.

    NASTRAN CMASS1/CMASS2: grounded, ``[m]`` on the DOF; between two terminals,
    ``m (e_a − e_b)(e_a − e_b)ᵀ`` (MSC QRG, CMASS1 Remark 7: M on the diagonal, −M
    off it).  Property ``m``; term ``("m",)``; no stiffness.  ``label`` as for
    :class:`~bayesupdate.fem.elements.spring.ScalarElement`.
    """

    kind: ClassVar[str] = "scalar mass"
    required: ClassVar[tuple[str, ...]] = ("m",)
    is_mass: ClassVar[bool] = True
