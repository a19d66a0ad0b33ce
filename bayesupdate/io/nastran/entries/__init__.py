"""The bulk data entries bayesupdate reads, as small plain objects.

Each class reads its fields from a
:class:`~bayesupdate.io.nastran.fields.CardFields` with the QRG defaults (the
attribute names are pyNastran's, which :mod:`bayesupdate.io.nastran.cards` was
written against, so the translation reads either).  Field numbers below count
the card name as 0.  Every entry keeps ``where`` (``file line N``) for messages.

One module per kind of entry: :mod:`.grids` (GRID, GRDSET, CORD*), :mod:`.lines`
(CROD, CONROD, CBAR, CBEAM, BAROR, BEAMOR), :mod:`.properties` (PROD, PBAR,
PBEAM, PBARL, PBEAML, MAT1), :mod:`.scalars` (CELAS*, PELAS, CMASS*, PMASS,
CBUSH, PBUSH, CONM2), :mod:`.constraints` (RBE2, RBE3, SPC, SPC1, SPCADD) and
:mod:`.param` (PARAM), on the base :class:`Entry` (:mod:`.base`).
:data:`ENTRY_READERS` maps each card name to its reader.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..fields import CardFields
from .base import Entry
from .constraints import Rbe2, Rbe3, Spc, Spcadd
from .grids import Grdset, Grid, read_cord1, read_cord2
from .lines import BarOrientation, Conrod, Crod, LineElement
from .param import Param
from .properties import PBARL_TYPES, PBEAML_TYPES, Mat1, Pbar, Pbeam, Prod, SectionProperty
from .scalars import Cbush, Conm2, Pbush, Scalar, read_pelas, read_pmass

__all__ = ["ENTRY_READERS", "PBARL_TYPES", "PBEAML_TYPES", "Entry"]


#: card name -> (store, reader).  The store is the BulkData attribute the entries go
#: to; a reader returns one entry or a list.  BAROR/BEAMOR, GRDSET are singletons.
ENTRY_READERS: dict[str, tuple[str, Callable[[CardFields], Any]]] = {
    "GRID": ("nodes", Grid),
    "GRDSET": ("grdset", Grdset),
    **{f"CORD2{k}": ("coords", read_cord2) for k in "RCS"},
    **{f"CORD1{k}": ("coords", read_cord1) for k in "RCS"},
    "CROD": ("elements", Crod),
    "CONROD": ("elements", Conrod),
    "CBAR": ("elements", LineElement),  # with BAROR/BEAMOR defaults (read by .deck)
    "CBEAM": ("elements", LineElement),
    "CELAS1": ("elements", Scalar),
    "CELAS2": ("elements", Scalar),
    "CBUSH": ("elements", Cbush),
    "CMASS1": ("masses", Scalar),
    "CMASS2": ("masses", Scalar),
    "CONM2": ("masses", Conm2),
    "PROD": ("properties", Prod),
    "PBAR": ("properties", Pbar),
    "PBEAM": ("properties", Pbeam),
    "PBARL": ("properties", SectionProperty),
    "PBEAML": ("properties", SectionProperty),
    "PELAS": ("properties", read_pelas),
    "PBUSH": ("properties", Pbush),
    "PMASS": ("properties_mass", read_pmass),
    "MAT1": ("materials", Mat1),
    "RBE2": ("rigid_elements", Rbe2),
    "RBE3": ("rigid_elements", Rbe3),
    "SPC": ("spcs", Spc),
    "SPC1": ("spcs", Spc),
    "SPCADD": ("spcadds", Spcadd),
    "PARAM": ("params", Param),
    "BAROR": ("baror", BarOrientation),
    "BEAMOR": ("beamor", BarOrientation),
}
