"""The NASTRAN writers of the element classes: a registry from element class to card writer.

:func:`~.write.write_model_bdf` writes each element with the writer of its
class (or of the nearest base class registered).  A writer is a function
``writer(deck, eid, element)`` that adds the element's cards to
``deck.bdf`` (a :class:`~.cardwriter.BulkWriter`, whose ``add_*`` methods take
pyNastran's arguments, and PBAR and PBEAM a :class:`~.cardwriter.BeamSection`),
numbering shared materials, properties and coordinate frames through
:class:`BdfDeck`.  A new element class is written by one function and one line::

    register_element_writer(MyElement, write_my_element)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputError
from ...fem.dofs import DOF_LABELS
from ...fem.elements import Bar, Beam3D, LumpedMass, ScalarMass, ScalarSpring, Spring6
from ...fem.elements.spring import SPRING_RATES
from .cardwriter import BeamSection

__all__ = ["BdfDeck", "ElementWriter", "register_element_writer", "element_writer"]


@dataclass
class BdfDeck:
    """A deck being written and the ids of its shared cards.

    Attributes
    ----------
    bdf : BulkWriter
    mats, props, coords : dict
        Material, property and CORD2R ids by their defining values (1, 2, ...).
    lumped : set of bool
        The mass forms of the beams and bars written (NASTRAN's COUPMASS is global).
    """

    bdf: Any
    mats: dict = field(default_factory=dict)
    props: dict = field(default_factory=dict)
    coords: dict = field(default_factory=dict)
    lumped: set = field(default_factory=set)

    def material(self, el) -> int:
        """The MAT1 id of an element's E, G, ν, ρ (G left blank when it follows from ν)."""
        p = el.props
        e, g, nu, rho = p["E"], p.get("G"), p.get("nu", 0.3), p.get("rho", 0.0)
        if g is not None and np.isclose(g, e / (2 * (1 + nu)), rtol=1e-14, atol=0):
            g = None
        key = (e, g, nu if g is None and "G" in p else None, rho)
        if key not in self.mats:
            self.mats[key] = len(self.mats) + 1
            self.bdf.add_mat1(self.mats[key], e, key[1], key[2], rho=rho)
        return self.mats[key]

    def property(self, key: tuple, add: Callable[[int], Any]) -> int:
        """The property id of ``key``; a new one is written by ``add(pid)``."""
        if key not in self.props:
            self.props[key] = len(self.props) + 1
            add(self.props[key])
        return self.props[key]

    def frame(self, axes: np.ndarray) -> int:
        """The CORD2R id of the rows of ``axes`` (x, y, z) in basic; 0 for the basic axes."""
        if np.allclose(axes, np.eye(3), rtol=0, atol=1e-15):
            return 0
        akey = tuple(np.round(axes, 15).ravel())
        if akey not in self.coords:
            self.coords[akey] = len(self.coords) + 1
            self.bdf.add_cord2r(self.coords[akey], [0.0, 0.0, 0.0],
                                [float(c) for c in axes[2]], [float(c) for c in axes[0]])
        return self.coords[akey]


ElementWriter = Callable[[BdfDeck, int, Any], None]
_WRITERS: dict[type, ElementWriter] = {}


def register_element_writer(cls: type, writer: ElementWriter) -> None:
    """Write elements of class ``cls`` (and of its subclasses without their own) by ``writer``."""
    _WRITERS[cls] = writer


def element_writer(el) -> ElementWriter | None:
    """The writer of an element's class or of its nearest registered base (None if none)."""
    for cls in type(el).__mro__:
        if cls in _WRITERS:
            return _WRITERS[cls]
    return None


# ------------------------------------------------------------ built-in writers
def write_beam3d(deck: BdfDeck, eid: int, el: Beam3D) -> None:
    """CBEAM/PBEAM with torsional inertia, else CBAR/PBAR (K blank = no shear flexibility)."""
    p = el.props
    deck.lumped.add(bool(el.lumped))
    mid = deck.material(el)
    if "Ip" in p:
        raise InputError(f"beam3d element {eid}: a given Ip has no PBEAM field")
    if el.lumped and el.lumped_rotations:
        raise InputError(f"beam3d element {eid}: the HRZ lumped rotary mass has no "
                         "NASTRAN counterpart (NASTRAN lumps translations only); "
                         "use lumped_rotations=False or the consistent mass")
    k1, k2 = el.shear
    bdf = deck.bdf
    section = BeamSection(area=p["A"], i1=p["I1"], i2=p["I2"], j=p["J"], nsm=p.get("nsm", 0.0))
    if el.torsional_inertia:  # CBEAM: torsional inertia in both mass forms
        key = ("PBEAM", el.group, mid, p["A"], p["I1"], p["I2"], p["J"], p.get("nsm", 0), k1, k2)
        pid = deck.property(key, lambda pid: bdf.add_pbeam(
            pid, mid, section, k1=k1, k2=k2, comment=f"group {el.group}"))
        bdf.add_cbeam(eid, pid, list(el.nodes), list(el.v), None)
    else:  # CBAR: no torsional inertia; K blank = no shear flexibility
        key = ("PBAR", el.group, mid, p["A"], p["I1"], p["I2"], p["J"], p.get("nsm", 0), k1, k2)
        pid = deck.property(key, lambda pid: bdf.add_pbar(
            pid, mid, section, k1=k1 or None, k2=k2 or None, comment=f"group {el.group}"))
        bdf.add_cbar(eid, pid, list(el.nodes), list(el.v), None)


def write_bar(deck: BdfDeck, eid: int, el: Bar) -> None:
    """CROD/PROD (J for the torsion), 3D bars only."""
    p = el.props
    deck.lumped.add(bool(el.lumped))
    mid = deck.material(el)
    if el.dim != 3:
        raise InputError(f"bar element {eid}: only 3D bars have a CROD")
    key = ("PROD", el.group, mid, p["A"], p.get("J", 0.0), p.get("nsm", 0.0))
    pid = deck.property(key, lambda pid: deck.bdf.add_prod(
        pid, mid, p["A"], j=p.get("J", 0.0), nsm=p.get("nsm", 0.0), comment=f"group {el.group}"))
    deck.bdf.add_crod(eid, pid, list(el.nodes))


def write_spring6(deck: BdfDeck, eid: int, el: Spring6) -> None:
    """CBUSH/PBUSH, in a CORD2R for non-basic spring axes."""
    rates = tuple(el.props.get(r, 0.0) for r in SPRING_RATES)
    pid = deck.property(("PBUSH", el.group, rates), lambda pid: deck.bdf.add_pbush(
        pid, list(rates), [], [], comment=f"group {el.group}"))
    cid = deck.frame(np.asarray(el.axes, dtype=float))
    deck.bdf.add_cbush(eid, pid, list(el.nodes) + [None] * (2 - len(el.nodes)), None, None,
                       cid=cid)


def write_scalar(deck: BdfDeck, eid: int, el: ScalarSpring | ScalarMass) -> None:
    """CELAS2 (a scalar spring) or CMASS2 (a scalar mass)."""
    comps = [DOF_LABELS.index(lab) + 1 for lab in el.labels] + [0]
    nodes = list(el.nodes) + [None] * (2 - len(el.nodes))
    spring = isinstance(el, ScalarSpring)
    add = deck.bdf.add_celas2 if spring else deck.bdf.add_cmass2
    add(eid, el.props["k" if spring else "m"], nodes, comps[0], comps[1])


def write_lumped_mass(deck: BdfDeck, eid: int, el: LumpedMass) -> None:
    """CONM2 with I11, I22, I33 (dim=3 masses only)."""
    p = el.props
    if el.dim != 3:
        raise InputError(f"lumped mass element {eid}: only dim=3 masses have a CONM2")
    inertia = [p.get("Ixx", 0.0), 0.0, p.get("Iyy", 0.0), 0.0, 0.0, p.get("Izz", 0.0)]
    deck.bdf.add_conm2(eid, el.nodes[0], p["m"], I=inertia)


register_element_writer(Beam3D, write_beam3d)
register_element_writer(Bar, write_bar)
register_element_writer(Spring6, write_spring6)
register_element_writer(ScalarSpring, write_scalar)
register_element_writer(ScalarMass, write_scalar)
register_element_writer(LumpedMass, write_lumped_mass)
