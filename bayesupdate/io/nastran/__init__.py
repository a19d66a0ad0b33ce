"""NASTRAN bulk data in and out: a BDF as a :class:`~bayesupdate.fem.model.Model`.

bayesupdate's own reader parses the file (:mod:`.bulk`: free, small and large
field, continuations, ``INCLUDE``, executive and case control; :mod:`.entries`:
the cards below with the QRG defaults; :mod:`.deck`: cross-references), streaming
it line by line; :mod:`.cards` maps the cards onto the element layer and
refuses, in one line naming the file (and the line and card), whatever it cannot
represent exactly.  All coordinates are basic (``GRID`` CP may be any CORD1R/C/S
or CORD2R/C/S system; CD must be 0).  Written decks (:mod:`.write`) are the
engineer's own deck with the updated fields changed, or a new deck from a model.

Cards and their semantics (MSC/NX Quick Reference Guide):

* ``GRID`` with ``GRDSET`` defaults for blank CP, CD, PS, SEID (a blank field
  reads as 0, so an explicit 0 also takes the GRDSET value).
* ``CROD``/``PROD``, ``CONROD`` → :class:`~bayesupdate.fem.elements.Bar`; PROD
  J gives the torsion GJ/L; the mass is translational (no torsional inertia).
* ``CBAR``/``PBAR``, ``CBEAM``/``PBEAM`` (constant section) →
  :class:`~bayesupdate.fem.elements.Beam3D` with v from X1..X3 or from G0
  (``v = x(G0) - x(GA)``).  I1 bends in plane 1 (element x–y, about z), as in
  Beam3D.  ``PBARL``/``PBEAML`` for BAR, ROD, TUBE, I, BOX, CHAN, T, L
  (:mod:`.sections`).  I12 ≠ 0 (PBAR, or an L section) turns the section to its
  principal axes (exact for Euler–Bernoulli bending; K1/K2 then ignored, as
  NASTRAN does).  Refused: offsets WA/WB, pin flags, tapered PBEAM, warping,
  NSI, NSM or neutral-axis offsets.  Shear flexibility as NASTRAN means it:
  PBAR K1/K2 blank (or 0.0) is none, a value is the Timoshenko shear factor;
  PBEAM K1/K2 blank is 1.0 (QRG Remark 12), 0.0 none.  ``shear="neglect"``
  reads Euler–Bernoulli beams instead (noted).  A parameter may not scale I,
  A or G alone of a shear-flexible beam (Φ = 12EI/(kGAL²) is not linear in them).
* ``MAT1``: G blank → ``E / (2 (1 + NU))`` (the QRG rule; E and NU blank: G = 0);
  RHO.  A parameter on E scales G too (constant ν).
* ``CELAS1``/``PELAS``, ``CELAS2`` → :class:`~bayesupdate.fem.elements.ScalarSpring`
  between any component of one grid and any of another, or to ground;
  ``CMASS1``/``PMASS``, ``CMASS2`` → :class:`~bayesupdate.fem.elements.ScalarMass`
  (grounded, or the coupled [M −M; −M M]).  Scalar points are refused.
* ``CBUSH``/``PBUSH`` → :class:`~bayesupdate.fem.elements.Spring6`, stiffness K1..K6
  only, in the axes of CID (0 or a rectangular system); coincident grids or
  GB blank only.  Damping B/GE and stress recovery RCV are ignored (noted).
* ``CONM2`` → :class:`~bayesupdate.fem.elements.LumpedMass` with I11, I22,
  I33; CID 0 or −1; an offset puts the mass on a new node rigidly linked to
  G (exactly CONM2's offset mass matrix); I21, I31, I32 ≠ 0 are refused.
* ``RBE2`` → rigid link; ``RBE3`` → one linear constraint per REFC component:
  the weighted least-squares rigid fit of the independent grids (rotational
  weights × L_c², L_c their mean distance from the reference grid, MSC's
  default); UM refused.
* ``SPC``/``SPC1``/``SPCADD`` → constraints of the set that case control
  selects (``SPC = n``; none selected: free); a file with no case control
  (bulk data only) applies every SPC set.  ``GRID`` PS always applies.
* AUTOSPC (NASTRAN's default, unless PARAM,AUTOSPC,NO): DOFs without any
  stiffness are constrained (listed in the notes).
* ``PARAM,WTMASS`` multiplies every mass (density, NSM, CONM2, CMASS).
  Element mass is NASTRAN's: lumped unless ``PARAM,COUPMASS`` > 0.  Lumped
  CBAR and CBEAM carry (ρA + NSM) L/2 per end on the translations only, CBEAM
  adds the torsional inertia ρ(I1 + I2) L/2; CROD/CONROD translations.  The
  coupled CBAR mass is the cubic consistent translational mass without
  torsional inertia, CBEAM's adds ρ(I1 + I2) L/6 [2 1; 1 2]; CROD consistent.
  (With these, bayesupdate's stiffness reproduced MSC/NX eigenvalue tables to
  3e-7, docs/DESIGN.md §4d.)  The rotations without mass are handled exactly by
  :func:`bayesupdate.modal.solve_modes` (massless DOFs).
* Cards with no effect on K and M (eigen methods, loads, tables, SUPORT,
  PLOTEL, MDLPRM, USET/USET1, output PARAMs) are ignored and listed in the
  notes; any other card is refused in one error that lists all of them with
  counts.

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
