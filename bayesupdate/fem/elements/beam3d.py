"""Two-node space-frame beam with St Venant torsion, optionally shear-flexible (12 DOFs).

Reference: Przemieniecki, *Theory of Matrix Structural Analysis*, Ch. 5
(stiffness of a beam element in space, Eq. 5.115 with the shear-deformation
parameter Φ) and Ch. 11 (consistent mass of a beam element in space, without
the rotary-inertia correction of the bending rotations); Cook, Malkus, Plesha &
Witt, 4th ed., Sec. 11.3 (HRZ lumping).

Element axes follow NASTRAN CBEAM: local x runs from node A to node B; an
orientation vector ``v`` (global axes) defines plane 1 (local x–y):
``z = x × v / |x × v|``, ``y = z × x``.  ``I1`` is the second moment of area for
bending in plane 1 (about local z), ``I2`` for bending in plane 2 (local x–z,
about local y), ``J`` the torsional constant.

Local DOFs per node ``(u, v, w, theta_x, theta_y, theta_z)``; plane 1 uses
``(v, theta_z)`` with ``theta_z = dv/dx``, plane 2 ``(w, theta_y)`` with
``theta_y = -dw/dx`` (hence the sign flips of the coupling terms).

Shear flexibility (Timoshenko): with shear factors ``k1``, ``k2`` (NASTRAN's
PBAR/PBEAM K1, K2: shear stiffness k A G), plane i has
Φ_i = 12 E I_i / (k_i G A L²) and the bending stiffness
E I / ((1 + Φ) L³) [12 6L −12 6L; 6L (4+Φ)L² −6L (2−Φ)L²; ...], exact for a
Timoshenko beam loaded at its ends (Przemieniecki Eq. 5.115); ``k = 0`` means no
shear flexibility (Φ = 0, Euler–Bernoulli).  Φ depends on E/G, I, A: the
bending terms stay linear in E (a parameter on E scales G too) but not in I, A
or G alone, so a shear-flexible beam refuses parameters on those
(:meth:`Element.nonlinear_properties`).  The mass is the Euler–Bernoulli one in
both cases.

Terms: stiffness ``("E","A")`` axial ``EA/L``, ``("G","J")`` torsion ``GJ/L``,
``("E","I1")`` and ``("E","I2")`` bending; mass ``("rho","A")`` and ``("nsm",)``
(translational: axial ``L/6 [2 1; 1 2]`` and transverse ``L/420 [156 22L 54 -13L;
...]`` in both planes, the consistent mass with its rotational coupling terms;
lumped, ``L/2`` per translation and, with ``lumped_rotations``, the HRZ
``L^3/78`` per bending rotation), and torsional inertia ``rho Ip L/6 [2 1; 1 2]``
(lumped ``rho Ip L/2``) as ``("rho","I1")`` + ``("rho","I2")`` when ``Ip`` is
not given (``Ip = I1 + I2``, so that parameters on I1 and I2 scale it exactly)
or ``("rho","Ip")`` when it is; ``torsional_inertia=False`` leaves it out.

NASTRAN's conventions (MSC/NX): lumped CBAR = ``lumped=True,
lumped_rotations=False, torsional_inertia=False``; lumped CBEAM = the same with
``torsional_inertia=True``; coupled (PARAM,COUPMASS,1) CBAR =
``torsional_inertia=False``, CBEAM = ``torsional_inertia=True``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..dofs import ModelError
from .base import Element, Term, check_positive, element_length, set_shear_modulus
from .beam2d import embed, hermite_mass, hermite_stiffness, rod_mass, rod_stiffness

__all__ = ["Beam3D", "beam_axes"]

_AXIAL, _TORSION = [0, 6], [3, 9]
_PLANE1, _PLANE2 = [1, 5, 7, 11], [2, 4, 8, 10]
_FLIP = np.diag([1.0, -1.0, 1.0, -1.0])  # theta_y = -dw/dx in plane 2


def beam_axes(coords: np.ndarray, v: np.ndarray, what: str = "beam") -> np.ndarray:
    """Rotation matrix whose rows are the element axes x, y, z in global coordinates.

    Parameters
    ----------
    coords : ndarray, shape (2, 3)
        End node coordinates (length already checked non-zero).
    v : ndarray, shape (3,)
        Orientation vector in global axes; it lies in local plane x–y.
    what : str
        Words naming the element in the error message.

    Returns
    -------
    ndarray, shape (3, 3)
        ``R`` with ``x_local = R @ x_global``.

    Raises
    ------
    ModelError
        If ``v`` is (nearly) parallel to the beam axis.
    """
    x = coords[1] - coords[0]
    x = x / np.linalg.norm(x)
    v = np.asarray(v, dtype=float)
    z = _cross(x, v)  # np.cross costs ~20 us a call; this runs once per element
    nz = np.linalg.norm(z)
    if nz <= 1e-8 * np.linalg.norm(v):
        raise ModelError(
            f"{what}: orientation vector v = {v.tolist()} is parallel to the beam axis "
            f"{np.round(x, 6).tolist()}; give a v that defines plane 1"
        )
    z = z / nz
    return np.array([x, _cross(z, x), z])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors, shape ``(3,)``."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@dataclass
class Beam3D(Element):
    """Space-frame beam between two nodes (CBAR/CBEAM-like, no offsets).

    Properties: ``E``, ``G`` (default ``E / (2 (1 + nu))`` with ``nu`` default 0.3,
    stored in ``props`` so that terms name ``G``; a given ``G`` wins over ``nu``),
    ``A``, ``I1`` (plane 1, about local z), ``I2`` (plane 2, about local y), ``J``
    (torsional constant), ``rho`` (density, default 0), ``nsm`` (mass per
    length, default 0), optional ``Ip`` (polar moment for torsional inertia;
    default ``I1 + I2``).  Units: any consistent set (N, mm, t, s).

    Parameters
    ----------
    v : sequence of 3 float
        Orientation vector in global axes (required; see the module docstring).
    lumped : bool
        Lumped mass: ``m L/2`` per translation, ``rho Ip L/2`` per torsional
        rotation and, with ``lumped_rotations``, ``m L^3/78`` per bending rotation
        (HRZ).  Otherwise the consistent mass.
    lumped_rotations : bool
        With ``lumped``: the HRZ bending-rotation terms (False: translations only,
        NASTRAN's lumped CBAR/CBEAM).
    torsional_inertia : bool
        Include the torsional inertia ``rho Ip`` (False: NASTRAN's CBAR).
    shear : tuple of 2 float
        Shear factors ``(k1, k2)`` of planes 1 and 2 (shear stiffness k A G);
        0 means no shear flexibility (Euler–Bernoulli).
    """

    v: tuple[float, ...] | None = None
    lumped: bool = False
    lumped_rotations: bool = True
    torsional_inertia: bool = True
    shear: tuple[float, float] = (0.0, 0.0)

    kind: ClassVar[str] = "beam3d"
    required: ClassVar[tuple[str, ...]] = ("E", "A", "I1", "I2", "J")

    def __post_init__(self) -> None:
        self.dofs = ("ux", "uy", "uz", "rx", "ry", "rz")
        super().__post_init__()
        if len(self.nodes) != 2:
            raise ModelError(f"beam3d element {self.id} needs 2 nodes, got {len(self.nodes)}")
        if self.v is None:
            raise ModelError(f"beam3d element {self.id} needs an orientation vector v")
        v = np.asarray(self.v, dtype=float).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v):
            raise ModelError(f"beam3d element {self.id}: orientation vector v = {self.v!r} "
                             "must be three finite numbers, not all zero")
        self.v = tuple(v.tolist())
        check_positive(self, "E", "A", "I1", "I2", "J")
        set_shear_modulus(self)
        if "Ip" in self.props:
            check_positive(self, "Ip")
        check_positive(self, "rho", "nsm", allow_zero=True)
        shear = tuple(float(k) for k in self.shear)
        if len(shear) != 2 or not all(np.isfinite(k) and k >= 0.0 for k in shear):
            raise ModelError(f"beam3d element {self.id}: shear factors {self.shear!r} must be "
                             "two numbers >= 0 (0: no shear flexibility)")
        self.shear = shear  # type: ignore[assignment]

    def property_names(self) -> set[str]:
        """Properties named by this element's terms (``nu`` only sets the default G)."""
        names = {"E", "G", "A", "I1", "I2", "J", "rho", "nsm"}
        return names | {"Ip"} if "Ip" in self.props else names

    def nonlinear_properties(self) -> set[str]:
        """I, A and G of a shear-flexible plane: Φ makes the bending stiffness nonlinear in them."""
        k1, k2 = self.shear
        out = set()
        if k1 > 0.0:
            out |= {"I1", "A", "G"}
        if k2 > 0.0:
            out |= {"I2", "A", "G"}
        return out

    def shear_parameters(self, length: float) -> tuple[float, float]:
        """Φ_1, Φ_2 = 12 E I_i / (k_i G A L²) (0 without shear flexibility)."""
        p = self.props
        return tuple(12.0 * p["E"] * p[i] / (k * p["G"] * p["A"] * length**2) if k > 0.0
                     else 0.0 for i, k in zip(("I1", "I2"), self.shear))  # type: ignore[return-value]

    def check(self, coords: np.ndarray) -> None:
        """A non-zero length, and an orientation vector off the beam axis."""
        element_length(self, coords)
        beam_axes(coords, np.asarray(self.v), f"beam3d element {self.id}")

    def terms(self, coords: np.ndarray) -> tuple[list[Term], list[Term]]:
        """Stiffness and mass terms in global axes.

        Parameters
        ----------
        coords : ndarray, shape (2, 3)
            Node coordinates.

        Returns
        -------
        stiffness, mass : list of Term
            Matrices of shape ``(12, 12)`` on ``(ux1 .. rz1, ux2 .. rz2)``.
        """
        length = element_length(self, coords)
        rot = beam_axes(coords, np.asarray(self.v), f"beam3d element {self.id}")
        lam = np.zeros((12, 12))  # local = lam @ global
        for b in range(0, 12, 3):
            lam[b:b + 3, b:b + 3] = rot

        def glob(local: np.ndarray) -> np.ndarray:
            return lam.T @ local @ lam

        p = self.props
        phi1, phi2 = self.shear_parameters(length)
        h1, h2 = hermite_stiffness(length, phi1), hermite_stiffness(length, phi2)
        stiffness = [
            Term(("E", "A"), glob(embed(rod_stiffness(length), _AXIAL, 12)) * p["E"] * p["A"]),
            Term(("G", "J"), glob(embed(rod_stiffness(length), _TORSION, 12)) * p["G"] * p["J"]),
            Term(("E", "I1"), glob(embed(h1, _PLANE1, 12)) * p["E"] * p["I1"]),
            Term(("E", "I2"), glob(embed(_FLIP @ h2 @ _FLIP, _PLANE2, 12)) * p["E"] * p["I2"]),
        ]

        hm = hermite_mass(length, self.lumped, rotations=self.lumped_rotations)
        translational = glob(embed(rod_mass(length, self.lumped), _AXIAL, 12)
                             + embed(hm, _PLANE1, 12) + embed(_FLIP @ hm @ _FLIP, _PLANE2, 12))
        torsional = glob(embed(rod_mass(length, self.lumped), _TORSION, 12))
        rho, nsm = p.get("rho", 0.0), p.get("nsm", 0.0)
        mass = []
        if rho > 0:
            mass.append(Term(("rho", "A"), translational * rho * p["A"]))
            if self.torsional_inertia and "Ip" in p:
                mass.append(Term(("rho", "Ip"), torsional * rho * p["Ip"]))
            elif self.torsional_inertia:
                mass.append(Term(("rho", "I1"), torsional * rho * p["I1"]))
                mass.append(Term(("rho", "I2"), torsional * rho * p["I2"]))
        if nsm > 0:
            mass.append(Term(("nsm",), translational * nsm))
        return stiffness, mass
