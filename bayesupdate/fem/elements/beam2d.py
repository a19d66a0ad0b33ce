"""Two-node planar Euler–Bernoulli beam (frame) element in the x–y plane.

References: Cook, Malkus, Plesha & Witt, *Concepts and Applications of Finite
Element Analysis*, 4th ed., Sec. 2.4 (beam stiffness) and Sec. 11.3
(consistent mass and HRZ lumping); Przemieniecki, *Theory
of Matrix Structural Analysis*, Ch. 5 and Ch. 11.

In element axes, node DOFs ``(u, v, theta)`` with ``theta = dv/dx``:

* axial stiffness ``EA/L [1 -1; -1 1]`` on ``u``;
* bending stiffness ``EI/L^3 [12 6L -12 6L; 6L 4L^2 -6L 2L^2; ...]`` on ``(v, theta)``;
* consistent mass ``m L/6 [2 1; 1 2]`` on ``u`` and
  ``m L/420 [156 22L 54 -13L; 22L 4L^2 13L -3L^2; ...]`` on ``(v, theta)``,
  with ``m = rho A`` (term ``("rho", "A")``) or ``m = nsm`` (term ``("nsm",)``);
  rotary inertia of the section is neglected (Euler–Bernoulli);
* lumped (HRZ) mass ``m L/2`` per translation and ``m L^3/78`` per rotation
  (Cook et al., Sec. 11.3: the consistent diagonal scaled to the element mass).

The helpers :func:`hermite_stiffness`, :func:`hermite_mass` and friends are
shared with :mod:`bayesupdate.fem.elements.beam3d`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import numpy as np

from ..dofs import ModelError
from .base import Element, Term, check_positive, element_length

__all__ = ["Beam2D", "hermite_stiffness", "hermite_mass", "rod_stiffness", "rod_mass"]


def hermite_stiffness(length: float, phi: float = 0.0) -> np.ndarray:
    """Bending stiffness of a beam for ``EI = 1``, cubic Hermite or shear-flexible.

    Parameters
    ----------
    length : float
        Element length L.
    phi : float
        Shear-deformation parameter Φ = 12 E I / (k G A L²); 0 is the
        Euler–Bernoulli (cubic Hermite) beam.  With Φ > 0 the matrix is the
        Timoshenko beam's, exact for end loads (Przemieniecki, *Theory of Matrix
        Structural Analysis*, Eq. 5.115).

    Returns
    -------
    ndarray, shape (4, 4)
        On ``(v1, theta1, v2, theta2)`` with ``theta = dv/dx``; units 1/L^3.
    """
    L, f = length, phi
    return np.array([
        [12.0, 6 * L, -12.0, 6 * L],
        [6 * L, (4 + f) * L * L, -6 * L, (2 - f) * L * L],
        [-12.0, -6 * L, 12.0, -6 * L],
        [6 * L, (2 - f) * L * L, -6 * L, (4 + f) * L * L],
    ]) / (L**3 * (1.0 + f))


def hermite_mass(length: float, lumped: bool = False, *, rotations: bool = True) -> np.ndarray:
    """Translational mass of a cubic Hermite beam for mass per length 1.

    Parameters
    ----------
    length : float
        Element length L.
    lumped : bool
        Lumped diagonal ``[L/2, L^3/78, L/2, L^3/78]`` (HRZ) instead of consistent.
    rotations : bool
        With ``lumped``: keep the HRZ ``L^3/78`` on the rotations (False: ``[L/2,
        0, L/2, 0]``, translations only, as NASTRAN lumps a CBAR).

    Returns
    -------
    ndarray, shape (4, 4)
        On ``(v1, theta1, v2, theta2)`` with ``theta = dv/dx``.
    """
    L = length
    if lumped:
        r = L**3 / 78 if rotations else 0.0
        return np.diag([L / 2, r, L / 2, r])
    return L / 420.0 * np.array([
        [156.0, 22 * L, 54.0, -13 * L],
        [22 * L, 4 * L * L, 13 * L, -3 * L * L],
        [54.0, 13 * L, 156.0, -22 * L],
        [-13 * L, -3 * L * L, -22 * L, 4 * L * L],
    ])


def rod_stiffness(length: float) -> np.ndarray:
    """Axial (or torsional) stiffness ``1/L [1 -1; -1 1]``, shape ``(2, 2)``."""
    return np.array([[1.0, -1.0], [-1.0, 1.0]]) / length


def rod_mass(length: float, lumped: bool = False) -> np.ndarray:
    """Axial (or torsional) mass for unit density per length, shape ``(2, 2)``.

    Consistent ``L/6 [2 1; 1 2]`` or lumped ``L/2 I``.
    """
    if lumped:
        return 0.5 * length * np.eye(2)
    return length / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])


@lru_cache(maxsize=64)
def _ix(positions: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    return np.ix_(positions, positions)


def embed(block: np.ndarray, positions: list[int], size: int) -> np.ndarray:
    """Place a small matrix at the given rows/columns of a zero ``(size, size)`` matrix."""
    out = np.zeros((size, size))
    out[_ix(tuple(positions))] = block
    return out


@dataclass
class Beam2D(Element):
    """Planar Euler–Bernoulli beam between two nodes in the x–y plane.

    Properties: ``E`` (modulus, N/mm^2 or Pa), ``A`` (area), ``I`` (second
    moment of area for bending in the x–y plane, about z), ``rho`` (density,
    default 0), ``nsm`` (non-structural mass per length, default 0).  DOFs
    ``ux uy rz`` per node.  ``lumped`` selects the HRZ lumped mass.

    Terms: stiffness ``("E", "A")`` and ``("E", "I")``; mass ``("rho", "A")``
    and ``("nsm",)``.
    """

    lumped: bool = False

    kind: ClassVar[str] = "beam2d"
    required: ClassVar[tuple[str, ...]] = ("E", "A", "I")

    def __post_init__(self) -> None:
        self.dofs = ("ux", "uy", "rz")
        super().__post_init__()
        if len(self.nodes) != 2:
            raise ModelError(f"beam2d element {self.id} needs 2 nodes, got {len(self.nodes)}")
        check_positive(self, "E", "A", "I")
        check_positive(self, "rho", "nsm", allow_zero=True)

    def property_names(self) -> set[str]:
        """Properties named by this element's terms."""
        return {"E", "A", "I", "rho", "nsm"}

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """Stiffness terms ``(E, A)``, ``(E, I)``; mass terms ``(rho, A)``, ``(nsm,)``.

        Parameters
        ----------
        coords : ndarray, shape (2, 3)
            Node coordinates; both nodes must lie in one plane z = const.

        Returns
        -------
        stiffness, mass : list of Term
            Matrices of shape ``(6, 6)`` on ``(ux1, uy1, rz1, ux2, uy2, rz2)``.
        """
        length = element_length(self, coords)
        if abs(coords[1, 2] - coords[0, 2]) > 1e-9 * length:
            raise ModelError(
                f"beam2d element {self.id} between nodes {self.nodes[0]} and {self.nodes[1]} "
                "is not parallel to the x-y plane; use Beam3D"
            )
        c, s = (coords[1, :2] - coords[0, :2]) / length
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        lam = np.kron(np.eye(2), rot)  # local = lam @ global

        axial, bend = [0, 3], [1, 2, 4, 5]
        p = self.props
        k_ax = embed(rod_stiffness(length), axial, 6) * p["E"] * p["A"]
        k_bd = embed(hermite_stiffness(length), bend, 6) * p["E"] * p["I"]
        unit = embed(rod_mass(length, self.lumped), axial, 6) + embed(
            hermite_mass(length, self.lumped), bend, 6)

        def glob(local: np.ndarray) -> np.ndarray:
            return lam.T @ local @ lam

        stiffness = [Term(("E", "A"), glob(k_ax)), Term(("E", "I"), glob(k_bd))]
        mass = []
        rho, nsm = p.get("rho", 0.0), p.get("nsm", 0.0)
        if rho > 0:
            mass.append(Term(("rho", "A"), glob(unit) * rho * p["A"]))
        if nsm > 0:
            mass.append(Term(("nsm",), glob(unit) * nsm))
        return stiffness, mass
