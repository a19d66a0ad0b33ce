"""Line element properties and their material: PROD, PBAR, PBEAM, PBARL, PBEAML, MAT1.

PBEAM reads its stations as pyNastran does; PBARL/PBEAML read the DIMi of
their section type (:data:`PBARL_TYPES`) with the QRG defaults.
"""

from __future__ import annotations

from ..fields import REQUIRED, CardFields
from .base import Entry

__all__ = ["PBARL_TYPES", "PBEAML_TYPES", "Mat1", "Pbar", "Pbeam", "Prod", "SectionProperty"]


#: Number of DIMi of each PBARL / PBEAML section type (QRG PBARL, PBEAML figures).
PBARL_TYPES = {
    "ROD": 1, "TUBE": 2, "TUBE2": 2, "I": 6, "CHAN": 4, "T": 4, "BOX": 4, "BAR": 2,
    "CROSS": 4, "H": 4, "T1": 4, "I1": 4, "CHAN1": 4, "Z": 4, "CHAN2": 4, "T2": 4, "BOX1": 6,
    "HEXA": 3, "HAT": 4, "HAT1": 5, "DBOX": 10, "L": 4,
}
PBEAML_TYPES = dict(PBARL_TYPES)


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
