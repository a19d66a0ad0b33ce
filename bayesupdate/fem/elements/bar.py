"""Two-node axial bar (truss) element in 2D or 3D, optionally with torsion (CROD).

Reference: Cook, Malkus, Plesha & Witt, *Concepts and Applications of Finite
Element Analysis*, 4th ed., Sec. 2.4 (stiffness) and Sec. 11.3 (consistent and
lumped mass).  Axial stiffness ``EA/L``; consistent mass ``rho A L / 6 [2 1; 1 2]``
per translational direction (so that rigid translation carries the full mass),
lumped mass ``rho A L / 2`` at each node, plus ``nsm L / 2`` for a
non-structural mass per length.

Torsion (NASTRAN CROD/CONROD with J): ``GJ/L`` on the rotation about the bar
axis, ``GJ/L [e eᵀ, −e eᵀ; −e eᵀ, e eᵀ]`` on the rotations with e the unit axis;
the bar then has all six DOFs per node.  Like NASTRAN's CROD it carries no
torsional inertia (the mass is translational only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..dofs import DOF_LABELS, ModelError
from .base import Element, Term, check_positive, element_length, set_shear_modulus

__all__ = ["Bar"]

_TRANSLATIONS, _ROTATIONS = np.r_[0:3, 6:9], np.r_[3:6, 9:12]


def _embed(block: np.ndarray, where: np.ndarray) -> np.ndarray:
    """A (6, 6) block on the translations or rotations of a 12-DOF bar."""
    out = np.zeros((12, 12))
    out[np.ix_(where, where)] = block
    return out


@dataclass
class Bar(Element):
    """Axial bar between two nodes.

    Properties: ``E`` (modulus), ``A`` (area), ``rho`` (density, default 0),
    ``nsm`` (non-structural mass per length, default 0), and for torsion ``J``
    (torsional constant) with ``G`` (default ``E / (2 (1 + nu))``, ``nu``
    default 0.3).  ``dim`` 2 uses DOFs ``ux uy`` (a planar truss in the x–y
    plane), 3 uses ``ux uy uz``, and ``ux .. rz`` when ``J`` is given.
    ``lumped`` selects the lumped mass matrix.
    """

    dim: int = 3
    lumped: bool = False

    kind: ClassVar[str] = "bar"
    required: ClassVar[tuple[str, ...]] = ("E", "A")

    def __post_init__(self) -> None:
        torsion = "J" in self.props
        if torsion and self.dim != 3:
            raise ModelError(f"bar element {self.id}: torsion (J) needs dim=3")
        self.dofs = ("ux", "uy") if self.dim == 2 else DOF_LABELS if torsion else DOF_LABELS[:3]
        super().__post_init__()
        check_positive(self, "E", "A")
        check_positive(self, "rho", "nsm", allow_zero=True)
        if torsion:
            check_positive(self, "J")
            set_shear_modulus(self)

    def property_names(self) -> set[str]:
        """Properties named by this element's terms (``nu`` only sets the default G)."""
        return set(self.props) - {"nu"}

    def check(self, coords: np.ndarray) -> None:
        """A bar needs a non-zero length."""
        element_length(self, coords)

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """Stiffness terms ``(E, A)`` and ``(G, J)``; mass terms ``(rho, A)`` and ``(nsm,)``."""
        d = self.dim
        length = element_length(self, coords)
        e = (coords[1, :d] - coords[0, :d]) / length
        ee = np.outer(e, e)
        k = self.props["E"] * self.props["A"] / length * np.block([[ee, -ee], [-ee, ee]])
        eye = np.eye(d)
        if self.lumped:
            unit = 0.5 * length * np.block([[eye, 0 * eye], [0 * eye, eye]])
        else:
            unit = length / 6.0 * np.block([[2 * eye, eye], [eye, 2 * eye]])
        stiffness = [Term(("E", "A"), k)]
        if "J" in self.props:  # six DOFs per node: translations 0:3, 6:9; rotations 3:6, 9:12
            gj = self.props["G"] * self.props["J"] / length * np.block([[ee, -ee], [-ee, ee]])
            stiffness = [Term(("E", "A"), _embed(k, _TRANSLATIONS)),
                         Term(("G", "J"), _embed(gj, _ROTATIONS))]
            unit = _embed(unit, _TRANSLATIONS)
        mass = []
        rho, nsm = self.props.get("rho", 0.0), self.props.get("nsm", 0.0)
        if rho > 0:
            mass.append(Term(("rho", "A"), rho * self.props["A"] * unit))
        if nsm > 0:
            mass.append(Term(("nsm",), nsm * unit))
        return stiffness, mass
