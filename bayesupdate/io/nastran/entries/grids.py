"""Grid points and coordinate systems: GRID, GRDSET, CORD1R/C/S and CORD2R/C/S."""

from __future__ import annotations

import numpy as np

from ..coords import Coord
from ..fields import CardFields
from .base import Entry

__all__ = ["Grdset", "Grid", "read_cord1", "read_cord2"]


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


def read_cord2(f: CardFields) -> list[Coord]:
    """CORD2R/C/S CID RID A1 A2 A3 B1 B2 B3; C1 C2 C3: one system by three points."""
    cid = f.int(1, "CID")
    rid = f.int(2, "RID", 0)
    points = np.array([[f.real(i + 3 * k, n + str(i - 2), 0.0) for i in (3, 4, 5)]
                       for k, n in enumerate("ABC")])
    f.no_more(12)
    return [Coord(f.raw.name, cid, rid=rid, points=points, where=f.raw.where())]


def read_cord1(f: CardFields) -> list[Coord]:
    """CORD1R/C/S CIDA G1A G2A G3A CIDB G1B G2B G3B: one or two systems by three grids."""
    out = []
    for k in (0, 4):
        if k and not f.text(5):
            break
        cid = f.int(1 + k, "CID")
        grids = tuple(f.int(2 + k + i, f"G{i + 1}") for i in range(3))
        out.append(Coord(f.raw.name, cid, grids=grids, where=f.raw.where()))
    f.no_more(9)
    return out
