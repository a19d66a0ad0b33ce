"""Springs and masses: CELAS1/2, PELAS, CMASS1/2, PMASS, CBUSH, PBUSH and CONM2.

PELAS and PMASS hold several properties a card; their readers
(:func:`read_pelas`, :func:`read_pmass`) return a list.
"""

from __future__ import annotations

import numpy as np

from ..fields import CardFields
from .base import Entry

__all__ = ["Cbush", "Conm2", "Pbush", "Pelas", "Pmass", "Scalar", "read_pelas", "read_pmass"]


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


def read_pelas(f: CardFields) -> list[Pelas]:
    """The one or two PELAS properties of a card."""
    return [Pelas(f, k) for k in (0, 4) if k == 0 or f.text(1 + k)]


def read_pmass(f: CardFields) -> list[Pmass]:
    """The one to four PMASS properties of a card."""
    return [Pmass(f, k) for k in (0, 2, 4, 6) if k == 0 or f.text(1 + k)]
