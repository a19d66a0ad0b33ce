"""NASTRAN bulk data in and out: a BDF as a :class:`~bayesupdate.fem.model.Model`.

pyNastran (1.4) parses the file; this module maps the cards it supports onto
the element layer and refuses, in one line naming the file, whatever it cannot
represent exactly.  All coordinates are basic (``GRID`` CP may be any
coordinate system pyNastran resolves; CD must be 0).

Cards and their semantics (MSC/NX Quick Reference Guide):

* ``CROD``/``PROD``, ``CONROD`` → :class:`~bayesupdate.fem.elements.Bar`;
  torsion (J ≠ 0) is refused.
* ``CBAR``/``PBAR``, ``CBEAM``/``PBEAM`` (constant section) →
  :class:`~bayesupdate.fem.elements.Beam3D` with v from X1..X3 or from G0
  (``v = x(G0) - x(GA)``).  I1 bends in plane 1 (element x–y, about z), as in
  Beam3D.  Refused: offsets WA/WB, pin flags, I12 ≠ 0, tapered PBEAM, warping,
  NSI, NSM or neutral-axis offsets.  Beam3D is Euler–Bernoulli: PBAR K1/K2
  blank (or 0.0) means no shear flexibility in NASTRAN too; PBEAM K1/K2
  default to 1.0, i.e. NASTRAN adds shear flexibility.  Such properties are
  accepted, listed in the notes and, with ``shear="warn"`` (default), in one
  :class:`NastranSemanticsWarning`; ``shear="refuse"`` raises instead.  Write
  K1 = K2 = 0.0 for an exact match.
* ``MAT1``: G blank → ``E / (2 (1 + NU))`` (pyNastran applies the QRG rule);
  RHO.  A parameter on E scales G too (constant ν).
* ``CELAS1``/``PELAS``, ``CELAS2`` → :class:`~bayesupdate.fem.elements.ScalarSpring`
  (the same component at both grids, or one grid to ground).
* ``CBUSH``/``PBUSH`` → :class:`~bayesupdate.fem.elements.Spring6`, stiffness K1..K6
  only, in the axes of CID (0 or a rectangular system); coincident grids or
  GB blank only (a CBUSH between separate grids couples its rates through the
  offset).  Damping B/GE is ignored (listed in the notes).
* ``CONM2`` → :class:`~bayesupdate.fem.elements.LumpedMass` with I11, I22,
  I33; CID 0 or −1; an offset puts the mass on a new node rigidly linked to
  G (exactly CONM2's offset mass matrix); I21, I31, I32 ≠ 0 are refused.
* ``RBE2`` → rigid link; ``SPC``/``SPC1``/``SPCADD`` → constraints of the set
  that case control selects (``SPC = n``; none selected: free); a file with
  no case control (bulk data only) applies every SPC set.  ``GRID`` PS always
  applies.
* ``PARAM,WTMASS`` multiplies every mass (density, NSM and CONM2).
  ``PARAM,COUPMASS`` > 0 selects the coupled mass of CROD, CBAR, CBEAM: the
  elements' consistent mass (cubic translational, torsional inertia from
  ``rho (I1 + I2)``, no bending rotary inertia; not compared term by term with
  a NASTRAN run).  Otherwise the mass is lumped, NASTRAN's default: the
  diagonal of the consistent mass scaled to the element mass (``m L/2`` per
  translation, HRZ rotary inertia), as Autodesk Nastran documents its
  diagonal mass; other NASTRANs may lump translations only, so COUPMASS,1 is
  the exact match.
* Cards with no effect on K and M (eigen methods, loads, tables, SUPORT,
  PLOTEL, other PARAMs) are ignored and listed in the notes; any other card
  is refused in one error that lists all of them with counts.

Element groups are the property (``"PBEAM 10"``, ``"PBUSH 2"``); CONROD,
CELAS2 and CONM2 are addressed by element id.  Parameters for bulk data name a
card field (:class:`BulkParameter`).
"""

from .read import (
    BulkParameter,
    NastranDeck,
    NastranSemanticsWarning,
    read_bdf_deck,
    read_bdf_model,
)
from .write import (
    LADDER_BDF_PARAMETERS,
    ladder_bdf_path,
    write_ladder_bdf,
    write_model_bdf,
    write_updated_bdf,
)

__all__ = [
    "BulkParameter", "NastranDeck", "NastranSemanticsWarning", "LADDER_BDF_PARAMETERS",
    "ladder_bdf_path", "read_bdf_deck", "read_bdf_model", "write_updated_bdf",
    "write_model_bdf", "write_ladder_bdf",
]
