"""The bulk data entries bayesupdate reads, as small plain objects.

Each class reads its fields from a :class:`~.fields.CardFields` with the QRG
defaults (the attribute names are pyNastran's, which :mod:`.cards` was written
against, so the translation reads either).  Field numbers below count the card
name as 0.  Every entry keeps ``where`` (``file line N``) for messages.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .coords import Coord
from .fields import REQUIRED, CardFields

__all__ = ["ENTRY_READERS", "PBARL_TYPES", "PBEAML_TYPES", "Entry"]

#: Number of DIMi of each PBARL / PBEAML section type (QRG PBARL, PBEAML figures).
PBARL_TYPES = {
    "ROD": 1, "TUBE": 2, "TUBE2": 2, "I": 6, "CHAN": 4, "T": 4, "BOX": 4, "BAR": 2,
    "CROSS": 4, "H": 4, "T1": 4, "I1": 4, "CHAN1": 4, "Z": 4, "CHAN2": 4, "T2": 4, "BOX1": 6,
    "HEXA": 3, "HAT": 4, "HAT1": 5, "DBOX": 10, "L": 4,
}
PBEAML_TYPES = dict(PBARL_TYPES)


class Entry:
    """A bulk data entry: its ``type`` (card name) and ``where`` it was read."""

    __slots__ = ("type", "where")

    def __init__(self, type: str, where: str) -> None:
        self.type, self.where = type, where

    def __repr__(self) -> str:
        keys = [k for cls in type(self).__mro__ for k in getattr(cls, "__slots__", ())
                if not k.endswith("_ref") and k != "where"]
        return f"{type(self).__name__}(" + ", ".join(
            f"{k}={getattr(self, k, None)!r}" for k in keys) + ")"


class Grid(Entry):
    """GRID ID CP X1 X2 X3 CD PS SEID."""

    __slots__ = ("nid", "cp", "xyz", "cd", "ps", "seid", "cp_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("GRID", f.raw.where())
        self.nid = f.int(1, "ID")
        self.cp = f.int(2, "CP", 0)
        self.xyz = (f.real(3, "X1", 0.0), f.real(4, "X2", 0.0), f.real(5, "X3", 0.0))
        self.cd = f.int(6, "CD", 0)
        self.ps = f.components(7, "PS", "")
        self.seid = f.int(8, "SEID", 0)
        f.no_more(9)
        self.cp_ref: Coord | None = None

    def get_position(self) -> np.ndarray:
        """Basic coordinates (3,)."""
        if self.cp == 0 or self.cp_ref is None:
            return np.array(self.xyz, dtype=float)
        return self.cp_ref.transform_node_to_global(self.xyz)


class Grdset(Entry):
    """GRDSET (blank) CP (3 blank) CD PS SEID: defaults of blank GRID fields."""

    __slots__ = ("cp", "cd", "ps", "seid")

    def __init__(self, f: CardFields) -> None:
        super().__init__("GRDSET", f.raw.where())
        self.cp = f.int(2, "CP", 0)
        self.cd = f.int(6, "CD", 0)
        self.ps = f.components(7, "PS", "")
        self.seid = f.int(8, "SEID", 0)
        f.no_more(9)


def _cord2(f: CardFields) -> list[Coord]:
    cid = f.int(1, "CID")
    rid = f.int(2, "RID", 0)
    points = np.array([[f.real(i + 3 * k, n + str(i - 2), 0.0) for i in (3, 4, 5)]
                       for k, n in enumerate("ABC")])
    f.no_more(12)
    return [Coord(f.raw.name, cid, rid=rid, points=points, where=f.raw.where())]


def _cord1(f: CardFields) -> list[Coord]:
    out = []
    for k in (0, 4):
        if k and not f.text(5):
            break
        cid = f.int(1 + k, "CID")
        grids = tuple(f.int(2 + k + i, f"G{i + 1}") for i in range(3))
        out.append(Coord(f.raw.name, cid, grids=grids, where=f.raw.where()))
    f.no_more(9)
    return out


class Crod(Entry):
    """CROD EID PID(=EID) G1 G2."""

    __slots__ = ("eid", "pid", "nodes", "pid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("CROD", f.raw.where())
        self.eid = f.int(1, "EID")
        self.pid = f.int(2, "PID", self.eid)
        self.nodes = [f.int(3, "G1"), f.int(4, "G2")]
        f.no_more(5)
        self.pid_ref = None


class Prod(Entry):
    """PROD PID MID A J C NSM."""

    __slots__ = ("pid", "mid", "A", "j", "c", "nsm", "mid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PROD", f.raw.where())
        self.pid = f.int(1, "PID")
        self.mid = f.int(2, "MID")
        self.A = f.real(3, "A")
        self.j = f.real(4, "J", 0.0)
        self.c = f.real(5, "C", 0.0)
        self.nsm = f.real(6, "NSM", 0.0)
        f.no_more(7)
        self.mid_ref = None


class Conrod(Entry):
    """CONROD EID G1 G2 MID A J C NSM."""

    __slots__ = ("eid", "nodes", "mid", "A", "j", "c", "nsm", "mid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("CONROD", f.raw.where())
        self.eid = f.int(1, "EID")
        self.nodes = [f.int(2, "G1"), f.int(3, "G2")]
        self.mid = f.int(4, "MID")
        self.A = f.real(5, "A", 0.0)
        self.j = f.real(6, "J", 0.0)
        self.c = f.real(7, "C", 0.0)
        self.nsm = f.real(8, "NSM", 0.0)
        f.no_more(9)
        self.mid_ref = None

    @property
    def pid(self) -> int:
        """CONROD is its own property; its id is the element id."""
        return self.eid


class BarOrientation(Entry):
    """BAROR / BEAMOR (blank) PID (2 blank) X1/G0 X2 X3 OFFT: CBAR/CBEAM defaults."""

    __slots__ = ("pid", "g0", "x", "offt")

    def __init__(self, f: CardFields) -> None:
        super().__init__(f.raw.name, f.raw.where())
        self.pid = f.int(2, "PID", None)
        first = f.number(5, "X1/G0", None)
        self.g0 = first if isinstance(first, int) else None
        self.x = None
        if isinstance(first, float):
            self.x = (first, f.real(6, "X2", 0.0), f.real(7, "X3", 0.0))
        self.offt = f.text(8).upper() or "GGG"
        f.no_more(9)


class LineElement(Entry):
    """CBAR / CBEAM EID PID GA GB X1/G0 X2 X3 OFFT; PA PB W1A W2A W3A W1B W2B W3B (; SA SB)."""

    __slots__ = ("eid", "pid", "nodes", "x", "g0", "offt", "pa", "pb", "wa", "wb", "sa", "sb",
                 "pid_ref")

    def __init__(self, f: CardFields, orientation: BarOrientation | None) -> None:
        super().__init__(f.raw.name, f.raw.where())
        self.eid = f.int(1, "EID")
        pid, x1, x23, offt = self.eid, 0.0, (0.0, 0.0), "GGG"
        if orientation is not None:
            if orientation.pid is not None:
                pid = orientation.pid
            if orientation.x is not None:
                x1, x23 = orientation.x[0], orientation.x[1:]
            elif orientation.g0 is not None:
                x1 = orientation.g0
            offt = orientation.offt
        self.pid = f.int(2, "PID", pid)
        self.nodes = [f.int(3, "GA"), f.int(4, "GB")]
        first = f.number(5, "X1/G0", x1)
        if isinstance(first, int):
            self.g0, self.x = first, None
        else:
            self.g0 = None
            self.x = np.array([first, f.real(6, "X2", x23[0]), f.real(7, "X3", x23[1])])
            if not np.any(self.x != 0.0):
                raise f.error("the orientation vector X1, X2, X3 is zero or blank (and G0 "
                              "blank): give X or G0")
        self.offt = f.text(8).upper() or offt
        self.pa = f.int(9, "PA", 0)
        self.pb = f.int(10, "PB", 0)
        self.wa = np.array([f.real(i, n, 0.0) for i, n in ((11, "W1A"), (12, "W2A"),
                                                           (13, "W3A"))])
        self.wb = np.array([f.real(i, n, 0.0) for i, n in ((14, "W1B"), (15, "W2B"),
                                                           (16, "W3B"))])
        if self.type == "CBEAM":
            self.sa = f.int(17, "SA", 0)
            self.sb = f.int(18, "SB", 0)
            f.no_more(19)
        else:
            self.sa = self.sb = 0
            f.no_more(17)
        self.pid_ref = None


class Pbar(Entry):
    """PBAR PID MID A I1 I2 J NSM; C1 C2 D1 D2 E1 E2 F1 F2; K1 K2 I12.

    K1, K2 blank are stored as 1e8 (pyNastran's "infinite"); None when A is 0
    or I12 is not 0 (then NASTRAN ignores them).
    """

    __slots__ = ("pid", "mid", "A", "i1", "i2", "j", "nsm", "k1", "k2", "i12", "mid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PBAR", f.raw.where())
        self.pid = f.int(1, "PID")
        self.mid = f.int(2, "MID")
        self.A = f.real(3, "A", 0.0)
        self.i1 = f.real(4, "I1", 0.0)
        self.i2 = f.real(5, "I2", 0.0)
        self.j = f.real(6, "J", 0.0)
        self.nsm = f.real(7, "NSM", 0.0)
        for i in range(9, 17):
            f.real(i, "stress point C1..F2", 0.0)
        self.i12 = f.real(19, "I12", 0.0)
        if self.A == 0.0:
            for i, name in ((17, "K1"), (18, "K2")):
                if f.text(i):
                    raise f.error(f"{name} must be blank when A is 0")
            self.k1 = self.k2 = None
        elif self.i12 != 0.0:
            f.real(17, "K1", None)
            f.real(18, "K2", None)
            self.k1 = self.k2 = None
        else:
            self.k1 = f.real(17, "K1", 1e8)
            self.k2 = f.real(18, "K2", 1e8)
        f.no_more(20)
        self.mid_ref = None


class Pbeam(Entry):
    """PBEAM: end A, optional stations (SO X/XB ...), then the K1 K2 ... lines.

    As pyNastran reads it: a second line of reals (or blank) is the stress
    points of end A; each further line starting with YES, YESA or NO is a
    station (YES followed by its stress points); blank fields of a station at
    X/XB = 1.0 take end A's values; the last two lines are K1 K2 S1 S2 NSI(A)
    NSI(B) CW(A) CW(B) and M1(A) M2(A) M1(B) M2(B) N1(A) N2(A) N1(B) N2(B).
    Section values are lists, one per station.
    """

    __slots__ = ("pid", "mid", "so", "xxb", "A", "i1", "i2", "i12", "j", "nsm", "k1", "k2",
                 "s1", "s2", "nsia", "nsib", "cwa", "cwb", "m1a", "m2a", "m1b", "m2b", "n1a",
                 "n2a", "n1b", "n2b", "stations_at", "mid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PBEAM", f.raw.where())
        self.pid = f.int(1, "PID")
        self.mid = f.int(2, "MID")
        end_a = [f.real(3, "A")] + [f.real(i, n, 0.0) for i, n in
                                    ((4, "I1"), (5, "I2"), (6, "I12"), (7, "J"), (8, "NSM"))]
        if end_a[0] < 0 or end_a[1] < 0 or end_a[2] < 0 or end_a[4] < 0:
            raise f.error("A, I1, I2 and J must be >= 0")
        if end_a[1] * end_a[2] - end_a[3] ** 2 <= 0.0:
            raise f.error(f"I1 I2 - I12^2 = {end_a[1] * end_a[2] - end_a[3] ** 2:g} must be "
                          "> 0 at end A")
        stations = [end_a]
        self.stations_at: list[int] = []  # field of each station's SO (for a copy)
        self.so, self.xxb = ["YES"], [0.0]
        i = 9
        if isinstance(f.value(9), str):
            if f.value(9) not in ("YES", "YESA", "NO"):
                raise f.error(f"field 10 = {f.text(9)!r} must be YES, YESA or NO, or the "
                              "stress points C1 .. F2 of end A")
            self.so = ["NO"]
        else:
            for k in range(9, 17):
                f.real(k, "stress point", 0.0)
            i = 17
        for _ in range(10):
            head = f.value(i)
            if not isinstance(head, str):
                break
            if head not in ("YES", "YESA", "NO"):
                raise f.error(f"field {i + 1} = {f.text(i)!r} must be YES, YESA or NO, or K1")
            xxb = f.real(i + 1, "X/XB")
            names = ("A", "I1", "I2", "I12", "J", "NSM")
            values = [f.real(i + 2 + k, n, end_a[k] if xxb == 1.0 else None)
                      for k, n in enumerate(names)]
            self.so.append(head)
            self.xxb.append(xxb)
            self.stations_at.append(i)
            stations.append(values)
            if head == "YES":
                for k in range(i + 8, i + 16):
                    f.real(k, "stress point", 0.0)
                i += 16
            else:
                i += 8
        self.A, self.i1, self.i2, self.i12, self.j, self.nsm = (list(v) for v in
                                                                zip(*stations))
        self.k1 = f.real(i, "K1", 1.0)
        self.k2 = f.real(i + 1, "K2", 1.0)
        self.s1 = f.real(i + 2, "S1", 0.0)
        self.s2 = f.real(i + 3, "S2", 0.0)
        self.nsia = f.real(i + 4, "NSI(A)", 0.0)
        self.nsib = f.real(i + 5, "NSI(B)", self.nsia)
        self.cwa = f.real(i + 6, "CW(A)", 0.0)
        self.cwb = f.real(i + 7, "CW(B)", self.cwa)
        self.m1a = f.real(i + 8, "M1(A)", 0.0)
        self.m2a = f.real(i + 9, "M2(A)", 0.0)
        self.m1b = f.real(i + 10, "M1(B)", self.m1a)
        self.m2b = f.real(i + 11, "M2(B)", self.m2a)
        self.n1a = f.real(i + 12, "N1(A)", 0.0)
        self.n2a = f.real(i + 13, "N2(A)", 0.0)
        self.n1b = f.real(i + 14, "N1(B)", self.n1a)
        self.n2b = f.real(i + 15, "N2(B)", self.n2a)
        if len(f) > i + 16:
            raise f.error(f"{len(f) - 1} fields, more than the layout read has "
                          f"({i + 15}); the line after the stations must start with K1")
        self.mid_ref = None


class SectionProperty(Entry):
    """PBARL / PBEAML PID MID GROUP(=MSCBML0) TYPE; DIM1 .. DIMn NSM (PBEAML: per station)."""

    __slots__ = ("pid", "mid", "group", "beam_type", "dim", "nsm", "xxb", "so", "mid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__(f.raw.name, f.raw.where())
        self.pid = f.int(1, "PID")
        self.mid = f.int(2, "MID")
        self.group = f.text(3).upper() or "MSCBML0"
        self.beam_type = f.string(4, "TYPE")
        types = PBARL_TYPES if self.type == "PBARL" else PBEAML_TYPES
        if self.beam_type not in types:
            raise f.error(f"section TYPE {self.beam_type} is not a {self.type} type "
                          f"({', '.join(sorted(types))})")
        ndim = types[self.beam_type]
        if self.type == "PBARL":
            self.dim = self._dims(f, 9, ndim, None)
            self.nsm = f.real(9 + ndim, "NSM", 0.0)
            self.xxb, self.so = [0.0], ["YES"]
            f.no_more(10 + ndim)
        else:
            self.dim, self.nsm, self.xxb, self.so = [], [], [], []
            i, n, xxb = 9, 0, 0.0
            while i < len(f):
                so = "YES"
                if n > 0:
                    so = f.text(i).upper() or "YES"
                    xxb = f.real(i + 1, "X/XB", 1.0)
                    i += 2
                dims = self._dims(f, i, ndim, self.dim[0] if xxb == 1.0 and n else None)
                self.dim.append(dims)
                self.nsm.append(f.real(i + ndim, "NSM", 0.0))
                self.so.append(so)
                self.xxb.append(xxb)
                i += ndim + 1
                n += 1
        self.mid_ref = None

    def _dims(self, f: CardFields, start: int, ndim: int, defaults) -> list[float]:
        dims: list[float] = []
        for k in range(ndim):
            default = defaults[k] if defaults is not None else None
            if self.beam_type == "DBOX" and k in (4, 5, 6, 7):
                default = dims[3]
            elif self.beam_type == "DBOX" and k in (8, 9):
                default = dims[5]
            dims.append(f.real(start + k, f"DIM{k + 1}",
                               REQUIRED if default is None else default))
        return dims


class Mat1(Entry):
    """MAT1 MID E G NU RHO A TREF GE; ST SC SS MCSID, with E, G, NU completed (QRG Remark)."""

    __slots__ = ("mid", "e", "g", "nu", "rho", "a", "tref", "ge")

    def __init__(self, f: CardFields) -> None:
        super().__init__("MAT1", f.raw.where())
        self.mid = f.int(1, "MID")
        e, g, nu = f.real(2, "E", None), f.real(3, "G", None), f.real(4, "NU", None)
        if e is None and g is None:
            raise f.error("E and G are both blank")
        if e is not None and g is not None and nu is not None:
            pass
        elif e is not None and nu is not None:
            g = e / 2.0 / (1 + nu)
        elif g is not None and nu is not None:
            e = 2 * (1 + nu) * g
        elif g is not None and e is not None:
            nu = e / (2 * g) - 1.0
        elif g is None and nu is None:
            g, nu = 0.0, 0.0
        else:
            e, nu = 0.0, 0.0
        self.e, self.g, self.nu = e, g, nu
        self.rho = f.real(5, "RHO", 0.0)
        self.a = f.real(6, "A", 0.0)
        self.tref = f.real(7, "TREF", 0.0)
        self.ge = f.real(8, "GE", 0.0)
        for i, name in ((9, "ST"), (10, "SC"), (11, "SS")):
            f.real(i, name, 0.0)
        f.int(12, "MCSID", 0)
        f.no_more(13)


class Scalar(Entry):
    """CELAS1/CMASS1 EID PID(=EID) G1 C1 G2 C2; CELAS2 EID K G1 C1 G2 C2 GE S; CMASS2 EID M ..."""

    __slots__ = ("eid", "pid", "k", "mass", "ge", "s", "nodes", "c1", "c2", "pid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__(f.raw.name, f.raw.where())
        self.eid = f.int(1, "EID")
        self.pid = self.k = self.mass = None
        self.ge = self.s = 0.0
        kind = self.type
        if kind in ("CELAS1", "CMASS1"):
            self.pid = f.int(2, "PID", self.eid)
        elif kind == "CELAS2":
            self.k = f.real(2, "K")
        else:
            self.mass = f.real(2, "M", 0.0)
        spring = kind.startswith("CELAS")
        g1 = f.int(3, "G1") if kind == "CELAS1" or kind == "CMASS1" else f.int(
            3, "G1", 0 if spring else None)
        self.nodes = [g or None for g in (g1, f.int(5, "G2", None))]  # 0: grounded
        self.c1 = f.int(4, "C1", 0 if spring else None)
        self.c2 = f.int(6, "C2", 0 if spring else None)
        if kind == "CELAS2":
            self.ge = f.real(7, "GE", 0.0)
            self.s = f.real(8, "S", 0.0)
            f.no_more(9)
        else:
            f.no_more(7)
        self.pid_ref = None


class Pelas(Entry):
    """PELAS PID K GE S (twice a card)."""

    __slots__ = ("pid", "k", "ge", "s")

    def __init__(self, f: CardFields, offset: int) -> None:
        super().__init__("PELAS", f.raw.where())
        self.pid = f.int(1 + offset, "PID")
        self.k = f.real(2 + offset, "K")
        self.ge = f.real(3 + offset, "GE", 0.0)
        self.s = f.real(4 + offset, "S", 0.0)


class Pmass(Entry):
    """PMASS PID M (four times a card)."""

    __slots__ = ("pid", "mass")

    def __init__(self, f: CardFields, offset: int) -> None:
        super().__init__("PMASS", f.raw.where())
        self.pid = f.int(1 + offset, "PID")
        self.mass = f.real(2 + offset, "M", 0.0)


class Cbush(Entry):
    """CBUSH EID PID(=EID) GA GB GO/X1 X2 X3 CID; S OCID S1 S2 S3."""

    __slots__ = ("eid", "pid", "nodes", "g0", "x", "cid", "s", "ocid", "si", "pid_ref",
                 "cid_ref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("CBUSH", f.raw.where())
        self.eid = f.int(1, "EID")
        self.pid = f.int(2, "PID", self.eid)
        self.nodes = [f.int(3, "GA"), f.int(4, "GB", None)]
        self.cid = f.int(8, "CID", None)
        first = f.number(5, "GO/X1", None)
        self.g0 = first if isinstance(first, int) else None
        self.x = [None, None, None]
        if isinstance(first, float):
            self.x = [first, f.real(6, "X2", 0.0), f.real(7, "X3", 0.0)]
        self.s = f.real(9, "S", 0.5)
        self.ocid = f.int(10, "OCID", -1)
        self.si = [f.real(i, f"S{i - 10}", None) for i in (11, 12, 13)]
        f.no_more(14)
        self.pid_ref = self.cid_ref = None


class Pbush(Entry):
    """PBUSH PID then lines K K1..K6, B B1..B6, GE GE1..GE6, RCV SA ST EA ET, M M, T ..."""

    __slots__ = ("pid", "vars", "Ki", "Bi", "GEi", "rcv", "mass", "k_at")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PBUSH", f.raw.where())
        self.pid = f.int(1, "PID")
        self.vars: list[str] = []
        self.Ki: list = []
        self.Bi: list = []
        self.GEi: list = []
        self.rcv = [None] * 4
        self.mass = None
        self.k_at = None  # field of the K line's name (for a copy)
        i = 2
        while i < len(f):
            name = f.string(i, "line name")
            if name in ("K", "B", "GE"):
                values = [f.real(i + k, f"{name}{k}", None) for k in range(1, 7)]
                setattr(self, {"K": "Ki", "B": "Bi", "GE": "GEi"}[name], values)
                if name == "K":
                    self.k_at = i
                self.vars.append(name)
            elif name == "RCV":
                self.rcv = [f.real(i + k, "RCV", None) for k in range(1, 5)]
                if any(v is not None for v in self.rcv):
                    self.vars.append("RCV")
            elif name == "M":
                self.mass = f.real(i + 1, "M", 0.0)
                if self.mass:
                    self.vars.append("M")
            elif name == "T":
                values = [f.real(i + k, "T", None) for k in range(1, 4)]
                if any(v is not None for v in values):
                    self.vars.append("T")
            else:
                raise f.error(f"line {name!r} is not K, B, GE, RCV, M or T")
            i += 8


class Conm2(Entry):
    """CONM2 EID G CID(=0) M X1 X2 X3; I11 I21 I22 I31 I32 I33."""

    __slots__ = ("eid", "nid", "cid", "mass", "X", "I")

    def __init__(self, f: CardFields) -> None:
        super().__init__("CONM2", f.raw.where())
        self.eid = f.int(1, "EID")
        self.nid = f.int(2, "G")
        self.cid = f.int(3, "CID", 0)
        self.mass = f.real(4, "M", 0.0)
        self.X = np.array([f.real(i, f"X{i - 4}", 0.0) for i in (5, 6, 7)])
        names = ("I11", "I21", "I22", "I31", "I32", "I33")
        self.I = np.array([f.real(9 + k, n, 0.0) for k, n in enumerate(names)])
        f.no_more(15)


class Rbe2(Entry):
    """RBE2 EID GN CM GM1 GM2 ... (ALPHA (TREF))."""

    __slots__ = ("eid", "gn", "cm", "Gmi", "alpha", "tref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("RBE2", f.raw.where())
        self.eid = f.int(1, "EID")
        self.gn = f.int(2, "GN")
        self.cm = f.components(3, "CM", "")
        n, self.alpha, self.tref = 0, 0.0, 0.0
        last = f.number(len(f) - 1, "GM/ALPHA/TREF")
        if isinstance(last, float):
            before = f.number(len(f) - 2, "GM/ALPHA", 0.0)
            if isinstance(before, float):
                n, self.alpha, self.tref = 2, before, last
            else:
                n, self.alpha = 1, last
        self.Gmi = [f.int(i, f"GM{i - 3}") for i in range(4, len(f) - n)]


class Rbe3(Entry):
    """RBE3 EID (blank) REFGRID REFC WT1 C1 G1,1 ... ("UM" GM1 CM1 ...) ("ALPHA" alpha tref)."""

    __slots__ = ("eid", "refgrid", "refc", "weights", "comps", "Gijs", "Gmi", "Cmi", "alpha",
                 "tref")

    def __init__(self, f: CardFields) -> None:
        super().__init__("RBE3", f.raw.where())
        self.eid = f.int(1, "EID")
        if f.text(2):
            raise f.error(f"field 3 = {f.text(2)!r} must be blank")
        self.refgrid = f.int(3, "REFGRID")
        self.refc = f.components(4, "REFC", "")
        upper = [t.upper() for t in f.fields]
        end = len(f)
        alpha = upper.index("ALPHA", 5) if "ALPHA" in upper[5:] else None
        um = upper.index("UM", 5) if "UM" in upper[5:] else None
        stop_um = alpha if alpha is not None else end
        stop_wt = um if um is not None else stop_um
        self.weights, self.comps, self.Gijs = [], [], []
        i = 5
        while i < stop_wt:
            wt = f.real(i, f"WT{len(self.weights) + 1}", None)
            if wt is None:
                i += 1
                continue
            comp = f.components(i + 1, f"C{len(self.weights) + 1}")
            i += 2
            grids = []
            while i < stop_wt:
                value = f.number(i, "G", None)
                if isinstance(value, float):
                    break
                i += 1
                if value is None:
                    break
                grids.append(value)
            if not grids:
                raise f.error(f"weight {wt:g} has no grids")
            self.weights.append(wt)
            self.comps.append(comp)
            self.Gijs.append(grids)
        self.Gmi, self.Cmi = [], []
        if um is not None:
            for j in range(um + 1, stop_um, 2):
                gm = f.int(j, "GM", None)
                if gm is not None:
                    self.Gmi.append(gm)
                    self.Cmi.append(f.components(j + 1, "CM"))
        self.alpha = self.tref = 0.0
        if alpha is not None:
            self.alpha = f.real(alpha + 1, "ALPHA", 0.0)
            self.tref = f.real(alpha + 2, "TREF", 0.0)


class Spc(Entry):
    """SPC SID G1 C1 D1 G2 C2 D2 or SPC1 SID C G1 G2 ... (THRU)."""

    __slots__ = ("conid", "nodes", "components", "enforced")

    def __init__(self, f: CardFields) -> None:
        super().__init__(f.raw.name, f.raw.where())
        self.conid = f.int(1, "SID")
        if self.type == "SPC1":
            self.components = f.components(2, "C")
            self.nodes = f.grids(3, "G")
            if not self.nodes:
                raise f.error("no grids")
            self.enforced = None
        else:
            self.nodes, self.components, self.enforced = [], [], []
            for k in (2, 5):
                if k == 5 and not any(f.text(i) for i in (5, 6, 7)):
                    break
                self.nodes.append(f.int(k, "G"))
                self.components.append(f.components(k + 1, "C", "0"))
                self.enforced.append(f.real(k + 2, "D", 0.0))
            f.no_more(8)


class Spcadd(Entry):
    """SPCADD SID S1 S2 ... (THRU)."""

    __slots__ = ("conid", "sets")

    def __init__(self, f: CardFields) -> None:
        super().__init__("SPCADD", f.raw.where())
        self.conid = f.int(1, "SID")
        self.sets = f.grids(2, "S")


class Param(Entry):
    """PARAM N V1 V2: ``key`` and ``values`` (int, float, upper-case text or None)."""

    __slots__ = ("key", "values")

    def __init__(self, f: CardFields) -> None:
        super().__init__("PARAM", f.raw.where())
        self.key = f.string(1, "N")
        self.values = [f.value(i) for i in range(2, max(len(f), 3))]


def _pelas(f: CardFields) -> list[Pelas]:
    return [Pelas(f, k) for k in (0, 4) if k == 0 or f.text(1 + k)]


def _pmass(f: CardFields) -> list[Pmass]:
    return [Pmass(f, k) for k in (0, 2, 4, 6) if k == 0 or f.text(1 + k)]


#: card name -> (store, reader).  The store is the BulkData attribute the entries go
#: to; a reader returns one entry or a list.  BAROR/BEAMOR, GRDSET are singletons.
ENTRY_READERS: dict[str, tuple[str, Callable[[CardFields], Any]]] = {
    "GRID": ("nodes", Grid),
    "GRDSET": ("grdset", Grdset),
    **{f"CORD2{k}": ("coords", _cord2) for k in "RCS"},
    **{f"CORD1{k}": ("coords", _cord1) for k in "RCS"},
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
    "PELAS": ("properties", _pelas),
    "PBUSH": ("properties", Pbush),
    "PMASS": ("properties_mass", _pmass),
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
