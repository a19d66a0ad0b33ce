"""Rigid elements and single-point constraints: RBE2, RBE3, SPC, SPC1 and SPCADD."""

from __future__ import annotations

from ..fields import CardFields
from .base import Entry

__all__ = ["Rbe2", "Rbe3", "Spc", "Spcadd"]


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
