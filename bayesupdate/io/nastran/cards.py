"""The BDF → :class:`~bayesupdate.fem.model.Model` translation, card by card.

The semantics of each card are listed in :mod:`bayesupdate.io.nastran`; this
module holds the card tables and :class:`CardReader`, which collects every
refusal of a deck and raises them together, naming the file.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...fem.dofs import DOF_LABELS
from ...fem.elements import Bar, Beam3D, LumpedMass, ScalarMass, ScalarSpring, Spring6
from ...fem.elements.beam3d import beam_axes
from ...fem.elements.spring import SPRING_RATES
from ...fem.model import Model
from .sections import beam_section

__all__ = ["IGNORED", "SUPPORTED", "CardReader"]

SUPPORTED = frozenset({
    "GRID", "GRDSET", "CORD1R", "CORD1C", "CORD1S", "CORD2R", "CORD2C", "CORD2S", "CROD",
    "PROD", "CONROD", "CBAR", "PBAR", "PBARL", "CBEAM", "PBEAM", "PBEAML", "BAROR", "BEAMOR",
    "MAT1", "CELAS1", "CELAS2", "PELAS", "CMASS1", "CMASS2", "PMASS", "CBUSH", "PBUSH",
    "CONM2", "RBE2", "RBE3", "SPC", "SPC1", "SPCADD", "PARAM", "ENDDATA",
})
#: Cards with no effect on K and M in real eigenvalue analysis.  USET/USET1 only name
#: DOF sets for output or DMAP; MDLPRM sets model options none of which changes the
#: element matrices read here (its PBARL section option is noted by the PBARL reader).
IGNORED = frozenset({
    "EIGRL", "EIGR", "EIGC", "FREQ", "FREQ1", "FREQ2", "FREQ3", "FREQ4", "FREQ5", "TSTEP",
    "DLOAD", "RLOAD1", "RLOAD2", "TLOAD1", "TLOAD2", "DAREA", "DPHASE", "DELAY", "LOAD",
    "FORCE", "FORCE1", "FORCE2", "MOMENT", "MOMENT1", "MOMENT2", "GRAV", "ACCEL", "ACCEL1",
    "PLOAD", "PLOAD1", "PLOAD2", "PLOAD4", "SPCD", "TEMP", "TEMPD", "TABLED1", "TABLED2",
    "TABLED3", "TABLED4", "TABDMP1", "SUPORT", "SUPORT1", "PLOTEL", "ECHOON", "ECHOOFF",
    "MDLPRM", "USET", "USET1",
})
#: PARAMs with no effect on K and M of SOL 103 (output and solution controls), noted.
_OUTPUT_PARAMS = frozenset({"POST", "PRTMAXIM", "GRDPNT", "OGEOM", "AUTOSKIP", "NOCOMPS",
                            "MAXRATIO", "BAILOUT", "K6ROT", "SNORM", "LGDISP"})


def _components(value: Any) -> list[str]:
    """NASTRAN component digits ``"123"`` as a list; empty for blank."""
    return [c for c in str(value or "") if c.strip()]


def _set_id(value: Any) -> int:
    """The set id of a case control ``SPC = n``."""
    try:
        return int(value)
    except (TypeError, ValueError):
        raise InputError(f"SPC = {value}: give the id of an SPC set (an integer)") from None


class CardReader:
    """State of one BDF → Model translation; refusals are collected, then raised once.

    Parameters
    ----------
    bdf : BulkData
        Read and cross-referenced (:func:`~.deck.read_bulk`; a pyNastran ``BDF``,
        which has the same attributes, reads the same).
    path : Path
        The deck (for messages).
    counts : Counter
        Card counts of the deck.
    shear : {"timoshenko", "neglect"}
        PBAR/PBEAM K1, K2 as NASTRAN means them (default), or Euler–Bernoulli beams.
    """

    def __init__(self, bdf, path: Path, counts: Counter, shear: str = "timoshenko") -> None:
        self.bdf, self.path, self.counts, self.shear = bdf, path, counts, shear
        self.model = Model(name=path.stem)
        self.problems: list[str] = []
        self._repeats: dict[str, list] = {}  # problem text -> [index, first where, repeats]
        self.notes: list[str] = []
        self.material_of: dict[int, int] = {}  # element id -> MAT1 id
        self.wtmass, self.coupled, self.autospc = 1.0, False, True
        self.spc_sets: tuple[int, ...] = ()
        self.extent = 1.0  # largest |coordinate|, the scale of "coincident"
        self.root: dict[int, tuple[int, set[str]]] = {}  # RBE2 dependent -> (independent, CM)
        self.shear_flexible: list[str] = []

    def fail(self) -> None:
        """Raise the problems collected so far as one InputError naming the file."""
        if self.problems:
            more = f"; and {len(self.problems) - 4} more" if len(self.problems) > 4 else ""
            raise InputError(f"{self.path}: " + "; ".join(self.problems[:4]) + more)

    def guarded(self, where: str, func, *args) -> Any:
        """Call ``func``; an InputError becomes a problem of ``where``.

        The same problem met again (one bad MAT1 under many elements) is
        counted on its first line, not repeated.
        """
        try:
            return func(*args)
        except InputError as exc:
            text = str(exc)
            seen = self._repeats.get(text)
            if seen is None:
                self._repeats[text] = [len(self.problems), where, 0]
                self.problems.append(f"{where}: {text}")
            else:
                seen[2] += 1
                self.problems[seen[0]] = f"{seen[1]} (and {seen[2]} more): {text}"
            return None

    def note_once(self, text: str) -> None:
        """Add a note unless it is there already."""
        if text not in self.notes:
            self.notes.append(text)

    def build(self) -> None:
        """Translate the whole deck into ``self.model``."""
        bdf = self.bdf
        self.params()
        ignored = sorted(k for k in self.counts if k in IGNORED)
        if ignored:
            self.notes.append("ignored (no effect on K and M): "
                              + ", ".join(f"{k} ({self.counts[k]})" for k in ignored))
        for nid, node in sorted(bdf.nodes.items()):
            self.grid(nid, node)
        self.fail()
        self.extent = max((float(np.abs(x).max()) for x in self.model.nodes.values()),
                          default=1.0)
        handlers = {"CROD": self.rod, "CONROD": self.rod, "CBAR": self.beam, "CBEAM": self.beam,
                    "CELAS1": self.celas, "CELAS2": self.celas, "CBUSH": self.cbush}
        for eid, el in sorted(bdf.elements.items()):
            self.guarded(f"{el.type} {eid}", handlers[el.type], el)
        self.fail()
        rbe2 = {eid: r for eid, r in bdf.rigid_elements.items() if r.type == "RBE2"}
        for rbe in rbe2.values():
            for m in rbe.Gmi:
                self.root[int(m)] = (int(rbe.gn), set(str(rbe.cm)))
        for eid, rbe in sorted(bdf.rigid_elements.items()):
            handler = self.rbe2 if rbe.type == "RBE2" else self.rbe3
            self.guarded(f"{rbe.type} {eid}", handler, rbe)
        for eid, mass in sorted(bdf.masses.items()):
            handler = self.conm2 if mass.type == "CONM2" else self.cmass
            self.guarded(f"{mass.type} {eid}", handler, mass)
        self.fail()
        if not self.model.elements:
            raise InputError(f"{self.path}: no elements in the bulk data")
        self.guarded("case control", self.spcs)
        self.fail()
        if self.autospc:
            self.guarded("AUTOSPC", self.auto_spc)
            self.fail()
        self.guarded("massless DOFs", self.check_massless)
        self.fail()
        if self.shear_flexible:
            self.notes.append("transverse shear flexibility (Timoshenko beam) from K1/K2 of "
                              + ", ".join(self.shear_flexible))

    # ---------------------------------------------------------------- cards
    def params(self) -> None:
        """PARAM,WTMASS, COUPMASS and AUTOSPC; the others are noted as ignored."""
        others = []
        for key, card in sorted(self.bdf.params.items()):
            value = card.values[0] if card.values else None
            if key == "WTMASS":
                if not isinstance(value, (int, float)) or not value > 0:
                    self.problems.append(f"PARAM,WTMASS = {value!r} must be a positive number")
                else:
                    self.wtmass = float(value)
            elif key == "COUPMASS":
                self.coupled = (value > 0 if isinstance(value, (int, float))
                                else str(value).upper() in ("YES", "ON"))
            elif key == "AUTOSPC":
                self.autospc = str(value).upper() not in ("NO", "0")
            else:
                others.append(key)
        if others:
            unknown = [k for k in others if k not in _OUTPUT_PARAMS]
            extra = (" (not known to leave K and M unchanged: check them)" if unknown else "")
            self.notes.append("ignored PARAMs: " + ", ".join(others) + extra)
        self.fail()

    def grid(self, nid: int, node) -> None:
        """GRID (with GRDSET defaults for blank CP, CD, PS, SEID): a node and its PS."""
        if node.type != "GRID":
            self.problems.append(f"{node.type} {nid} is not supported")
            return
        grdset = self.bdf.grdset
        if grdset is not None:
            # a blank field reads as 0 ('' for PS); QRG GRDSET: blank GRID fields
            # take the GRDSET values (an explicit 0 cannot be told from blank).
            if not node.cp and grdset.cp:
                node.cp = int(grdset.cp)
                node.cp_ref = self.bdf.Coord(node.cp)
            if not node.cd and grdset.cd:
                node.cd = int(grdset.cd)
            if not node.ps and grdset.ps:
                node.ps = str(grdset.ps)
            if not node.seid and grdset.seid:
                node.seid = int(grdset.seid)
        if node.cd not in (0, None):
            self.problems.append(f"GRID {nid}: displacement coordinate system CD = {node.cd} "
                                 "is not supported (DOFs must be in basic axes)")
        if node.seid not in (0, None):
            self.problems.append(f"GRID {nid}: superelement SEID = {node.seid} is not supported")
        xyz = np.asarray(node.get_position(), dtype=float)
        self.guarded(f"GRID {nid}", self.model.add_node, nid, *xyz)
        if node.ps:
            self.guarded(f"GRID {nid}", self.model.fix, nid, _components(node.ps))

    def position(self, nid: int) -> np.ndarray:
        """Basic coordinates of a grid."""
        return self.model.nodes[int(nid)]

    def material(self, mat) -> dict[str, float]:
        """E, G (E/(2(1+ν)) when blank, QRG MAT1) and ρ·WTMASS of a MAT1."""
        if mat.type != "MAT1":
            raise InputError(f"material {mat.type} {mat.mid} is not supported (MAT1 only)")
        e, g = float(mat.e or 0.0), float(mat.g or 0.0)
        if not e > 0.0:
            raise InputError(f"MAT1 {mat.mid}: Young's modulus E = {e:g} must be positive")
        if g < 0.0:
            nu = "" if mat.nu is None else f" (from NU = {float(mat.nu):g})"
            raise InputError(f"MAT1 {mat.mid}: shear modulus G = {g:g}{nu} must be positive")
        if float(mat.rho or 0.0) < 0.0:
            raise InputError(f"MAT1 {mat.mid}: density RHO = {float(mat.rho):g} is negative")
        return {"E": e, "G": g, "rho": float(mat.rho or 0.0) * self.wtmass}

    def rod(self, el) -> None:
        """CROD/PROD, CONROD: a bar with NASTRAN's translational mass and torsion J."""
        prop = el if el.type == "CONROD" else el.pid_ref
        if prop.type not in ("PROD", "CONROD"):
            raise InputError(f"property {prop.type} {prop.pid} is not supported for a CROD")
        mat = self.material(prop.mid_ref)
        props = {"E": mat["E"], "A": float(prop.A), "rho": mat["rho"],
                 "nsm": float(prop.nsm or 0.0) * self.wtmass}
        j = float(prop.j or 0.0)
        if j != 0.0:
            if mat["G"] <= 0.0:
                raise InputError(f"MAT1 {prop.mid}: shear modulus G is 0 (G and NU blank) but "
                                 f"J = {j:g} asks for torsion; give G or NU")
            props.update(J=j, G=mat["G"])
        group = "CONROD" if el.type == "CONROD" else f"PROD {prop.pid}"
        self.model.add(Bar(el.eid, tuple(el.nodes), props, group=group, dim=3,
                           lumped=not self.coupled))
        self.material_of[el.eid] = prop.mid

    def beam(self, el) -> None:
        """CBAR/CBEAM with PBAR(L)/PBEAM(L): NASTRAN's mass convention and shear factors."""
        prop = el.pid_ref
        expected = ("PBAR", "PBARL") if el.type == "CBAR" else ("PBEAM", "PBEAML")
        if prop.type not in expected:
            raise InputError(f"property {prop.type} {prop.pid} is not supported "
                             f"({' or '.join(expected)} only)")
        if np.any(np.asarray(el.wa, dtype=float) != 0) or np.any(np.asarray(el.wb, dtype=float)):
            raise InputError("offsets WA/WB are not supported; set them to zero and model "
                             "the offset with an RBE2")
        if str(el.pa or "0") != "0" or str(el.pb or "0") != "0":
            raise InputError(f"pin flags PA = {el.pa}, PB = {el.pb} are not supported")
        if el.type == "CBEAM" and (el.sa or el.sb):
            raise InputError("warping scalar points SA/SB are not supported")
        if el.g0 is not None:
            v = self.position(el.g0) - self.position(el.nodes[0])
        else:
            v = np.asarray(el.x, dtype=float)
        section = beam_section(prop, self)
        mat = self.material(prop.mid_ref)
        if section["I12"] != 0.0:
            v = self.principal_axes(section, el, v)
        if mat["G"] <= 0.0:
            raise InputError(f"MAT1 {prop.mid}: shear modulus G is 0 (G and NU blank); give G "
                             "or NU")
        shear = section["K"] if self.shear == "timoshenko" else (0.0, 0.0)
        where = f"{prop.type} {prop.pid}"
        if any(shear) and where not in self.shear_flexible:
            self.shear_flexible.append(where)
        props = {"E": mat["E"], "G": mat["G"], "A": section["A"], "I1": section["I1"],
                 "I2": section["I2"], "J": section["J"], "rho": mat["rho"],
                 "nsm": section["NSM"] * self.wtmass}
        # MSC/NX: lumped CBAR and CBEAM translations only, (rho A + NSM) L/2 per end;
        # CBEAM adds torsional inertia, CBAR (lumped or coupled) has none.
        self.model.add(Beam3D(el.eid, tuple(el.nodes), props, group=where, v=tuple(v),
                              lumped=not self.coupled, lumped_rotations=False,
                              torsional_inertia=el.type == "CBEAM", shear=shear))
        self.material_of[el.eid] = prop.mid

    def principal_axes(self, section: dict, el, v: np.ndarray) -> np.ndarray:
        """Turn a section with I12 ≠ 0 to its principal axes; the new orientation vector.

        The bending energy E/2 (I1 v''² + 2 I12 v'' w'' + I2 w''²) (ε = −y v'' − z w'')
        is diagonal in axes turned by α about x, tan 2α = 2 I12 / (I1 − I2): y' = cos α
        y + sin α z, I1' = c² I1 + 2 s c I12 + s² I2, I2' = s² I1 − 2 s c I12 + c² I2,
        exact for Euler–Bernoulli bending (the mass is unchanged: I1' + I2' = I1 + I2).
        NASTRAN ignores K1, K2 when I12 ≠ 0 (PBAR Remark 5); so does this.
        """
        i1, i2, i12 = section["I1"], section["I2"], section["I12"]
        alpha = 0.5 * np.arctan2(2 * i12, i1 - i2)
        c, s = np.cos(alpha), np.sin(alpha)
        section["I1"] = c * c * i1 + 2 * s * c * i12 + s * s * i2
        section["I2"] = s * s * i1 - 2 * s * c * i12 + c * c * i2
        section["I12"] = 0.0
        if any(section["K"]):
            self.note_once(f"{el.pid_ref.type} {el.pid}: K1/K2 ignored (I12 is not 0, as in "
                           "NASTRAN)")
        section["K"] = (0.0, 0.0)
        axes = beam_axes(self.model.coords(el.nodes), v, f"{el.type} {el.eid}")
        return c * axes[1] + s * axes[2]

    def _terminals(self, el, what: str) -> tuple[tuple[int, ...], tuple[str, ...]]:
        """The grids and components of a scalar element (CELAS, CMASS), grounded ends dropped."""
        ends = [(int(n), int(c or 0)) for n, c in zip(el.nodes, (el.c1, el.c2))
                if n not in (None, 0)]
        if not ends:
            raise InputError("no grid")
        for n, c in ends:
            if n in self.bdf.spoints or not 1 <= c <= 6:
                raise InputError(f"{what} on point {n} component {c}: scalar points are not "
                                 "supported (grid components 1..6 only)")
        return tuple(n for n, _ in ends), tuple(DOF_LABELS[c - 1] for _, c in ends)

    def celas(self, el) -> None:
        """CELAS1/PELAS, CELAS2: a scalar spring between two grid components or to ground."""
        k = float(el.pid_ref.k if el.type == "CELAS1" else el.k)
        if el.type == "CELAS1" and float(el.pid_ref.ge or 0.0):
            self.note_once(f"PELAS {el.pid}: damping GE ignored")
        nodes, labels = self._terminals(el, "spring")
        group = f"PELAS {el.pid}" if el.type == "CELAS1" else "CELAS2"
        self.model.add(ScalarSpring(el.eid, nodes, {"k": k}, group=group, label=labels))

    def cmass(self, el) -> None:
        """CMASS1/PMASS, CMASS2: a scalar mass (times WTMASS) on a grid component, or coupled."""
        if el.type not in ("CMASS1", "CMASS2"):
            raise InputError(f"{el.type} is not supported (CONM2, CMASS1, CMASS2 only)")
        m = float(el.pid_ref.mass if el.type == "CMASS1" else el.mass) * self.wtmass
        nodes, labels = self._terminals(el, "mass")
        group = f"PMASS {el.pid}" if el.type == "CMASS1" else "CMASS2"
        self.model.add(ScalarMass(el.eid, nodes, {"m": m}, group=group, label=labels))

    def cbush(self, el) -> None:
        """CBUSH/PBUSH: a six-component spring (coincident grids or grounded)."""
        prop = el.pid_ref
        if prop.type != "PBUSH":
            raise InputError(f"property {prop.type} {prop.pid} is not supported (PBUSH only)")
        nodes = tuple(int(n) for n in el.nodes if n not in (None, 0))
        if len(nodes) == 2:
            gap = float(np.linalg.norm(self.position(nodes[1]) - self.position(nodes[0])))
            if gap > 1e-6 * max(1.0, self.extent):
                raise InputError(f"grids {nodes[0]} and {nodes[1]} are {gap:g} apart: only "
                                 "coincident grids (or GB blank) are supported")
        if el.cid is None:
            raise InputError("CID is blank: a coincident or grounded CBUSH needs CID (0 for "
                             "basic axes)")
        if el.cid == 0:
            axes = np.eye(3)
        elif el.cid_ref.type in ("CORD2R", "CORD1R"):
            axes = np.asarray(el.cid_ref.beta(), dtype=float)
        else:
            raise InputError(f"CID {el.cid} is a {el.cid_ref.type}: only rectangular systems "
                             "are supported")
        if prop.mass not in (None, 0.0):
            raise InputError(f"PBUSH {prop.pid}: mass M is not supported; use a CONM2")
        if any(v not in ("K", "B", "GE", "RCV") for v in prop.vars):
            raise InputError(f"PBUSH {prop.pid}: only K, B, GE and RCV lines are supported")
        for line, what in (("B", "damping B"), ("GE", "damping GE"),
                           ("RCV", "stress recovery RCV")):
            if line in prop.vars:
                self.note_once(f"PBUSH {prop.pid}: {what} ignored")
        ki = (list(prop.Ki) if "K" in prop.vars else []) + [None] * 6
        rates = {r: float(k) for r, k in zip(SPRING_RATES, ki) if k not in (None, 0.0)}
        if not rates:
            raise InputError(f"PBUSH {prop.pid} has no stiffness K1..K6")
        self.model.add(Spring6(el.eid, nodes, rates, group=f"PBUSH {prop.pid}", axes=axes))

    def independent(self, node: int) -> int:
        """Follow complete (CM = 123456) RBE2 dependencies to the root node."""
        seen = {node}
        while node in self.root and self.root[node][1] == set("123456"):
            node = self.root[node][0]
            if node in seen:
                raise InputError(f"RBE2 dependencies form a loop through node {node}")
            seen.add(node)
        return node

    def rbe2(self, rbe) -> None:
        """RBE2: dependent grids follow the independent one rigidly in CM."""
        gn = self.independent(int(rbe.gn))
        self.model.add_rigid_link(gn, [int(m) for m in rbe.Gmi], _components(rbe.cm))

    def rbe3(self, rbe) -> None:
        """RBE3: the reference grid's REFC follow the weighted least-squares rigid fit.

        With reference point x_r and independent grids i (weight w_i, components
        C_i), the reference motion q = (t, θ) minimizes Σ_i (S_i q − u_i)ᵀ W_i
        (S_i q − u_i) over the components C_i, S_i = [[I, −[r_i×]], [0, I]],
        r_i = x_i − x_r: q = (Σ S_iᵀ W_i S_i)⁻¹ Σ S_iᵀ W_i u_i.  As MSC Nastran
        does by default, rotational components are weighted by w_i L_c², L_c the
        mean distance of the independent grids from the reference grid.
        """
        if rbe.Gmi:
            raise InputError("UM (m-set) grids are not supported; leave UM blank")
        ref = int(rbe.refgrid)
        refc = _components(rbe.refc)
        xr = self.position(ref)
        groups = [(float(w), _components(c), [int(g) for g in gs])
                  for w, c, gs in zip(rbe.weights, rbe.comps, rbe.Gijs)]
        grids = [g for _, _, gs in groups for g in gs]
        if ref in grids:
            raise InputError(f"reference grid {ref} is also an independent grid")
        lc = float(np.mean([np.linalg.norm(self.position(g) - xr) for g in grids]))
        lc2 = lc * lc if lc > 0.0 else 1.0
        rows: list[np.ndarray] = []  # one row of S per independent component
        cols: list[tuple[int, str]] = []
        weights: list[float] = []
        for w, comps, gs in groups:
            for g in gs:
                r = self.position(g) - xr
                S = np.zeros((6, 6))
                S[:3, :3] = S[3:, 3:] = np.eye(3)
                S[:3, 3:] = -np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]],
                                       [-r[1], r[0], 0.0]])
                for c in comps:
                    a = int(c) - 1
                    rows.append(S[a])
                    cols.append((g, DOF_LABELS[a]))
                    weights.append(w * (lc2 if a >= 3 else 1.0))
        S = np.array(rows)
        W = np.array(weights)
        normal = S.T @ (W[:, None] * S)
        ev = np.linalg.eigvalsh(normal)
        if ev[0] <= 1e-10 * ev[-1]:
            raise InputError(f"the independent grids and components do not determine the "
                             f"motion of reference grid {ref} (collinear or too few)")
        G = np.linalg.solve(normal, S.T * W)  # (6, n_ind): q = G u
        for c in refc:
            a = int(c) - 1
            terms = [(dof, float(coef)) for dof, coef in zip(cols, G[a])
                     if abs(coef) > 1e-14 * np.abs(G[a]).max()]
            self.model.add_constraint((ref, DOF_LABELS[a]), terms)

    def conm2(self, mass) -> None:
        """CONM2: point mass with I11, I22, I33 (times WTMASS); an offset through a rigid link."""
        if mass.cid not in (0, -1, None):
            raise InputError(f"CID = {mass.cid} is not supported (0 or -1 only)")
        g = int(mass.nid)
        x = np.asarray(mass.X, dtype=float)
        offset = x - self.position(g) if mass.cid == -1 else x
        inertia = np.asarray(mass.I, dtype=float)  # I11, I21, I22, I31, I32, I33
        if np.any(inertia[[1, 3, 4]] != 0.0):
            raise InputError("products of inertia I21, I31, I32 are not supported")
        props = {"m": float(mass.mass) * self.wtmass}
        for name, value in zip(("Ixx", "Iyy", "Izz"), inertia[[0, 2, 5]]):
            if value != 0.0:
                props[name] = float(value) * self.wtmass
        node = g
        if np.any(offset != 0.0):
            node = max(self.model.nodes) + 1
            self.model.add_node(node, *(self.position(g) + offset))
            self.model.add_rigid_link(self.independent(g), [node])
            self.notes.append(f"CONM2 {mass.eid}: offset {offset.tolist()} applied through node "
                              f"{node}, rigidly linked to GRID {g}")
        self.model.add(LumpedMass(mass.eid, (node,), props, group="CONM2"))

    def spcs(self) -> None:
        """The SPC set case control selects (every set for bulk data only)."""
        bdf = self.bdf
        present = sorted(set(bdf.spcs) | set(bdf.spcadds))
        cc = bdf.case_control_deck
        if cc is None or bdf.punch:  # bulk data only
            chosen = present
            if present:
                self.notes.append(f"no case control: every SPC set applied ({present})")
        else:
            ids = [k for k in cc.subcases if k > 0] or [0]
            picked = {_set_id(cc.subcases[k].params["SPC"][0]) if "SPC" in cc.subcases[k].params
                      else None for k in ids}
            if len(picked) > 1:
                shown = ", ".join("none" if s is None else str(s) for s in sorted(
                    picked, key=lambda s: -1 if s is None else s))
                raise InputError(f"subcases select different SPC sets ({shown}); keep one "
                                 "boundary condition")
            sid = picked.pop()
            chosen = [] if sid is None else [sid]
            unused = [s for s in present if s != sid]
            if unused and sid is None:
                self.notes.append(
                    f"SPC sets {unused} not selected by case control: not applied — "
                    "WARNING: no boundary condition is applied and the model is free "
                    "(rigid-body modes), as in NASTRAN; put 'SPC = "
                    f"{unused[0]}' in case control (after CEND) to apply it")
            elif unused:
                self.notes.append(f"SPC sets {unused} not selected by case control: not applied")
        sets = []
        for sid in chosen:
            if sid in bdf.spcadds:
                sets += [int(s) for card in bdf.spcadds[sid] for s in card.sets]
            elif sid in bdf.spcs:
                sets.append(sid)
            else:
                raise InputError(f"SPC = {sid} selects a set that is not in the bulk data")
        for sid in sets:
            if sid not in bdf.spcs:
                raise InputError(f"SPCADD refers to SPC set {sid}, which is not in the bulk data")
            for card in bdf.spcs[sid]:
                if card.type == "SPC1":
                    pairs = [(n, card.components) for n in card.nodes]
                else:
                    pairs = list(zip(card.nodes, card.components))
                for node, comps in pairs:
                    labels = _components(comps)
                    if not labels or "0" in labels:
                        raise InputError(f"{card.type} {sid}: component {comps!r} on node "
                                         f"{node} is not a grid DOF 1..6")
                    self.model.fix(int(node), labels)
        self.spc_sets = tuple(sorted(set(sets)))

    def check_massless(self) -> None:
        """Refuse a grid whose massless components have a singular stiffness, by name.

        Massless DOFs are legal (the eigen-solution condenses them), but a motion
        with neither mass nor stiffness has no eigenvalue; NASTRAN's AUTOSPC
        removes such motions only along coordinate axes (as :meth:`auto_spc`
        does), so an oblique one (torsion-only rods meeting at an angle) is
        refused here, naming the grid and its components.
        """
        pm = self.model.assemble()
        K, M = pm.stiffness(), pm.mass()
        massless = np.flatnonzero(M.diagonal() == 0.0)
        by_node: dict[int, list[int]] = {}
        for k in massless:
            by_node.setdefault(pm.dofs.pair(int(k))[0], []).append(int(k))
        for node, idx in sorted(by_node.items()):
            if len(idx) < 2:
                continue  # a single DOF: AUTOSPC has removed it if it had no stiffness
            block = K[idx][:, idx].toarray()
            w, v = np.linalg.eigh(0.5 * (block + block.T))
            if w[0] > 1e-10 * max(w[-1], 0.0):
                continue
            labels = [pm.dofs.pair(k)[1] for k in idx]
            comps = "".join(str(DOF_LABELS.index(lab) + 1) for lab in labels)
            direction = ", ".join(f"{lab} {c:.3g}" for lab, c in zip(labels, v[:, 0])
                                  if abs(c) > 1e-9)
            raise InputError(f"GRID {node}: components {comps} have no mass and no stiffness "
                             f"along ({direction}), a direction that is not a coordinate axis "
                             "(AUTOSPC cannot remove it); give it stiffness or mass, or "
                             "constrain it")

    def auto_spc(self) -> None:
        """NASTRAN's PARAM,AUTOSPC,YES (the SOL 103 default): constrain DOFs without stiffness.

        A free DOF whose diagonal of K is zero has no stiffness at all (K is
        semi-definite, so its whole row is zero); NASTRAN's grid point singularity
        processing constrains it, and so does this.  Singular directions that are
        not coordinate axes are left to the eigen-solution, which refuses them.
        """
        pm = self.model.assemble()
        diag = pm.stiffness().diagonal()
        loose = [pm.dofs.pair(k) for k in np.flatnonzero(diag == 0.0)]
        if not loose:
            return
        by_node: dict[int, list[str]] = {}
        for node, label in loose:
            by_node.setdefault(node, []).append(label)
        for node, labels in by_node.items():
            self.model.fix(node, labels)
        listed = ", ".join(
            f"GRID {n} {''.join(str(DOF_LABELS.index(lab) + 1) for lab in labs)}"
            for n, labs in sorted(by_node.items())[:6])
        more = f" and {len(by_node) - 6} more grids" if len(by_node) > 6 else ""
        self.notes.append(f"AUTOSPC (NASTRAN's default): {len(loose)} DOFs without stiffness "
                          f"constrained: {listed}{more}")
