"""Line elements: CROD, CONROD, CBAR and CBEAM with their BAROR/BEAMOR defaults.

Their properties are in :mod:`.properties`.
"""

from __future__ import annotations

import numpy as np

from ..fields import CardFields
from .base import Entry

__all__ = ["BarOrientation", "Conrod", "Crod", "LineElement"]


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
