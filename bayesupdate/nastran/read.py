"""Reading NASTRAN bulk data through pyNastran (cards and semantics: :mod:`bayesupdate.nastran`).

The pyNastran edge (loading, quiet logging, one-line errors), the card tables
and the BDF → :class:`~bayesupdate.fem.model.Model` translation.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import warnings
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..fem.elements import Bar, Beam3D, LumpedMass, ScalarSpring, Spring6
from ..fem.elements.spring import SPRING_RATES
from ..fem.model import Model

__all__ = ["BulkParameter", "NastranDeck", "NastranSemanticsWarning", "read_bdf_deck",
           "read_bdf_model"]

_SUPPORTED = frozenset({
    "GRID", "CORD1R", "CORD1C", "CORD1S", "CORD2R", "CORD2C", "CORD2S", "CROD", "PROD",
    "CONROD", "CBAR", "PBAR", "CBEAM", "PBEAM", "BAROR", "BEAMOR", "MAT1", "CELAS1", "CELAS2",
    "PELAS", "CBUSH", "PBUSH", "CONM2", "RBE2", "SPC", "SPC1", "SPCADD", "PARAM", "ENDDATA",
})
# Cards with no effect on K and M in real eigenvalue analysis.
_IGNORED = frozenset({
    "EIGRL", "EIGR", "EIGC", "FREQ", "FREQ1", "FREQ2", "FREQ3", "FREQ4", "FREQ5", "TSTEP",
    "DLOAD", "RLOAD1", "RLOAD2", "TLOAD1", "TLOAD2", "DAREA", "DPHASE", "DELAY", "LOAD",
    "FORCE", "FORCE1", "FORCE2", "MOMENT", "MOMENT1", "MOMENT2", "GRAV", "ACCEL", "ACCEL1",
    "PLOAD", "PLOAD1", "PLOAD2", "PLOAD4", "SPCD", "TEMP", "TEMPD", "TABLED1", "TABLED2",
    "TABLED3", "TABLED4", "TABDMP1", "SUPORT", "SUPORT1", "PLOTEL", "ECHOON", "ECHOOFF",
})
_BEAM_FIELDS = {"A": ("A", "A"), "I1": ("I1", "i1"), "I2": ("I2", "i2"), "J": ("J", "j"),
                "NSM": ("nsm", "nsm")}
_ROD_FIELDS = {"A": ("A", "A"), "NSM": ("nsm", "nsm")}
# card -> field -> (Model property, pyNastran attribute(s) scaled on write; (attr, index))
_FIELDS: dict[str, dict[str, tuple[str, tuple]]] = {
    "PBAR": {f: (p, ((a, None),)) for f, (p, a) in _BEAM_FIELDS.items()},
    "PBEAM": {f: (p, ((a, None),)) for f, (p, a) in _BEAM_FIELDS.items()},
    "PROD": {f: (p, ((a, None),)) for f, (p, a) in _ROD_FIELDS.items()},
    "CONROD": {f: (p, ((a, None),)) for f, (p, a) in _ROD_FIELDS.items()},
    "MAT1": {"E": ("E", (("e", None), ("g", None))), "G": ("G", (("g", None),)),
             "RHO": ("rho", (("rho", None),))},
    "PBUSH": {f"K{i + 1}": (r, (("Ki", i),)) for i, r in enumerate(SPRING_RATES)},
    "PELAS": {"K": ("k", (("k", None),))},
    "CELAS2": {"K": ("k", (("k", None),))},
    "CONM2": {"M": ("m", (("mass", None),)), "I11": ("Ixx", (("I", 0),)),
              "I22": ("Iyy", (("I", 2),)), "I33": ("Izz", (("I", 5),))},
}
_ELEMENT_CARDS = {"CONROD", "CELAS2", "CONM2"}  # addressed by element id, not property
# Field numbers (1 = card name) of the parameter fields on each card's first line.
_FIELD_NUMBERS = {
    "PBAR": {4: "A", 5: "I1", 6: "I2", 7: "J", 8: "NSM"},
    "PBEAM": {4: "A", 5: "I1", 6: "I2", 8: "J", 9: "NSM"},
    "PROD": {4: "A", 7: "NSM"}, "CONROD": {6: "A", 9: "NSM"},
    "MAT1": {3: "E", 4: "G", 6: "RHO"}, "PBUSH": {i + 4: f"K{i + 1}" for i in range(6)},
    "PELAS": {3: "K"}, "CELAS2": {3: "K"}, "CONM2": {5: "M"},
}


class NastranSemanticsWarning(UserWarning):
    """Bulk data accepted although NASTRAN would compute something slightly different."""


@dataclass(frozen=True)
class BulkParameter:
    """A parameter on a bulk data field: ``field`` of card ``card`` number ``id``, times p.

    Parameters
    ----------
    name : str
        Parameter name.
    card : str
        ``PBAR``, ``PBEAM`` (A, I1, I2, J, NSM), ``PROD``, ``CONROD`` (A, NSM),
        ``MAT1`` (E, G, RHO), ``PBUSH`` (K1..K6), ``PELAS``, ``CELAS2`` (K) or
        ``CONM2`` (M, I11, I22, I33).
    id : int
        Property, material or element id.
    field : str or int
        Field name on that card, or its field number on the first line
        (``PBEAM`` 5 is I1, ``MAT1`` 3 is E, ``PBUSH`` 4..9 are K1..K6).
    prior_cov, initial, description
        As in :class:`~bayesupdate.fem.parametric.Parameter`.
    """

    name: str
    card: str
    id: int
    field: str | int
    prior_cov: float | None = None
    initial: float = 1.0
    description: str = ""

    @classmethod
    def coerce(cls, obj: Any) -> BulkParameter:
        """From a ``(name, card, id, field[, prior_cov])`` tuple, a dict or a BulkParameter."""
        try:
            if isinstance(obj, cls):
                spec = obj
            elif isinstance(obj, Mapping):
                spec = cls(str(obj["name"]), str(obj["card"]), int(obj["id"]), str(obj["field"]),
                           obj.get("prior_cov"), float(obj.get("initial", 1.0)),
                           str(obj.get("description", "")))
            else:
                spec = cls(str(obj[0]), str(obj[1]), int(obj[2]), str(obj[3]),
                           *(obj[4:5] if len(obj) > 4 else ()))
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise InputError(f"bulk data parameter {obj!r}: give name, card, id, field "
                             f"(and prior_cov) ({exc})") from None
        card, field = str(spec.card).strip().upper(), str(spec.field).strip().upper()
        if card not in _FIELDS:
            raise InputError(f"parameter {spec.name!r}: card {spec.card!r} has no parameter "
                             f"fields; use one of {', '.join(_FIELDS)}")
        if field.isdigit():
            numbers = _FIELD_NUMBERS[card]
            if int(field) not in numbers:
                raise InputError(f"parameter {spec.name!r}: field {field} of {card} is not a "
                                 "parameter field; use one of "
                                 + ", ".join(f"{k} ({v})" for k, v in numbers.items()))
            field = numbers[int(field)]
        if field not in _FIELDS[card]:
            raise InputError(f"parameter {spec.name!r}: {card} has no parameter field "
                             f"{spec.field!r}; use one of {', '.join(_FIELDS[card])}")
        try:
            cov = None if spec.prior_cov is None else float(spec.prior_cov)
            initial = float(spec.initial)
        except (TypeError, ValueError):
            raise InputError(f"parameter {spec.name!r}: prior_cov {spec.prior_cov!r} and "
                             f"initial {spec.initial!r} must be numbers") from None
        return cls(spec.name, card, int(spec.id), field, cov, initial, spec.description)


@dataclass(frozen=True)
class NastranDeck:
    """A BDF read into a model.

    Attributes
    ----------
    path : Path
    model : Model
    notes : tuple of str
        What was ignored or approximated, one sentence each.
    coupled_mass : bool
        PARAM,COUPMASS > 0 (consistent element mass) or not (lumped).
    wtmass : float
        PARAM,WTMASS applied to every mass.
    spc_sets : tuple of int
        SPC set ids applied (after SPCADD expansion).
    """

    path: Path
    model: Model
    notes: tuple[str, ...]
    coupled_mass: bool
    wtmass: float
    spc_sets: tuple[int, ...]


# ------------------------------------------------------------------ pyNastran edge
def _bdf_class():
    try:
        from pyNastran.bdf.bdf import BDF
    except ImportError as exc:  # a dependency, but say so plainly if it is missing
        raise InputError(f"reading NASTRAN bulk data needs pyNastran ({exc}); "
                         "install it with: pip install 'pyNastran>=1.4'") from None
    return BDF


def _quiet_bdf():
    """A pyNastran BDF with its log silenced (its errors arrive as exceptions)."""
    from cpylog import SimpleLogger

    log = SimpleLogger(level="critical", log_func=lambda typ, fname, line, msg: None)
    return _bdf_class()(log=log)


def _one_line(exc: BaseException) -> str:
    """The first informative line of a pyNastran exception."""
    lines = [ln.strip() for ln in str(exc).replace("\\n", "\n").splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("There are cross-reference errors")]
    text = lines[0] if lines else type(exc).__name__
    card = next((ln for ln in lines[1:3] if ln.startswith("card=")), "")
    text = re.sub(r"^(\w+Error): '", r"\1: ", f"{text} {card}".strip()).strip("'\"")
    return text if len(text) <= 240 else text[:237] + "..."


@contextlib.contextmanager
def _pynastran_call(path: Path, what: str):
    """Capture pyNastran's prints; turn its exceptions into one-line InputErrors."""
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            yield
    except InputError:
        raise
    except Exception as exc:  # pyNastran raises many types, from SyntaxError to KeyError
        raise InputError(f"{path}: {what}: {_one_line(exc)}") from None


def _load(path: str | os.PathLike):
    """Parse, check the card types and cross-reference a BDF."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    has_cend = re.search(r"^\s*CEND\b", text, re.I | re.M) is not None
    source: str | io.StringIO = str(path)
    begin = re.search(r"^[ \t]*BEGIN[ \t]+BULK.*$", text, re.I | re.M)
    if not has_cend and begin:
        # A bulk data fragment headed by BEGIN BULK: pyNastran reads it without that line.
        before = [ln for ln in text[:begin.start()].splitlines() if ln.strip()
                  and not ln.lstrip().startswith("$")]
        if before or re.search(r"^\s*INCLUDE", text, re.I | re.M):
            raise InputError(f"{path}: BEGIN BULK without CEND: give a complete deck "
                             "(executive control, CEND, case control, BEGIN BULK) or bulk "
                             "data only")
        source = io.StringIO(text[begin.end():].lstrip("\r\n"))
    bdf = _quiet_bdf()
    with _pynastran_call(path, "cannot read the bulk data"):
        bdf.read_bdf(source, xref=False, punch=not has_cend, validate=True)
    counts = Counter({k.upper(): v for k, v in bdf.card_count.items()})
    unsupported = {k: v for k, v in counts.items() if k not in _SUPPORTED | _IGNORED}
    if unsupported:
        listed = ", ".join(f"{k} ({v})" for k, v in sorted(unsupported.items()))
        raise InputError(f"{path}: unsupported bulk data cards: {listed}")
    with _pynastran_call(path, "cross-reference error"):
        bdf.cross_reference()
    return bdf, path, counts


# ------------------------------------------------------------------------ reading
def read_bdf_model(path: str | os.PathLike, *, parameters: Iterable[Any] | None = None,
                   shear: str = "warn") -> Model:
    """Read NASTRAN bulk data into a :class:`~bayesupdate.fem.model.Model`.

    Parameters
    ----------
    path : path-like
        A complete deck (executive control, CEND, case control, bulk data) or
        bulk data only.
    parameters : iterable, optional
        :class:`BulkParameter` or ``(name, card, id, field, prior_cov)`` tuples.
    shear : {"warn", "refuse", "neglect"}
        What to do when NASTRAN would add transverse shear flexibility (PBAR
        K1/K2 given, PBEAM K1/K2 not 0.0) that the Euler–Bernoulli beam lacks.

    Returns
    -------
    Model

    Raises
    ------
    InputError
        One line naming the file and the problem.
    """
    return read_bdf_deck(path, parameters=parameters, shear=shear).model


def read_bdf_deck(path: str | os.PathLike, *, parameters: Iterable[Any] | None = None,
                  shear: str = "warn") -> NastranDeck:
    """Read NASTRAN bulk data; the model with the notes of what was ignored.

    See :func:`read_bdf_model` for the arguments.

    Returns
    -------
    NastranDeck
    """
    if shear not in ("warn", "refuse", "neglect"):
        raise InputError(f"shear={shear!r}: use 'warn', 'refuse' or 'neglect'")
    bdf, path, counts = _load(path)
    reader = _Reader(bdf, path, counts)
    reader.build()
    if reader.shear_props:
        listed = ", ".join(reader.shear_props)
        msg = (f"{path}: {listed}: transverse shear flexibility (K1/K2) is neglected: the beam "
               "element is Euler-Bernoulli (write K1 = K2 = 0.0 to match exactly)")
        if shear == "refuse":
            raise InputError(msg)
        reader.notes.append(msg)
        if shear == "warn":
            warnings.warn(msg, NastranSemanticsWarning, stacklevel=3)
    for spec in _coerce_all(parameters or (), path):
        reader.add_parameter(spec)
    return NastranDeck(path, reader.model, tuple(reader.notes), reader.coupled, reader.wtmass,
                       reader.spc_sets)


class _Reader:
    """State of one BDF → Model translation; refusals are collected, then raised once."""

    def __init__(self, bdf, path: Path, counts: Counter) -> None:
        self.bdf, self.path, self.counts = bdf, path, counts
        self.model = Model(name=path.stem)
        self.problems: list[str] = []
        self.notes: list[str] = []
        self.shear_props: list[str] = []
        self.material_of: dict[int, int] = {}  # element id -> MAT1 id
        self.wtmass, self.coupled = 1.0, False
        self.spc_sets: tuple[int, ...] = ()
        self.extent = 1.0  # largest |coordinate|, the scale of "coincident"
        self.root: dict[int, tuple[int, set[str]]] = {}  # RBE2 dependent -> (independent, CM)

    def fail(self) -> None:
        if self.problems:
            more = f"; and {len(self.problems) - 4} more" if len(self.problems) > 4 else ""
            raise InputError(f"{self.path}: " + "; ".join(self.problems[:4]) + more)

    def guarded(self, where: str, func, *args) -> Any:
        try:
            return func(*args)
        except InputError as exc:
            self.problems.append(f"{where}: {exc}")
            return None

    def build(self) -> None:
        bdf = self.bdf
        self.params()
        ignored = sorted(k for k in self.counts if k in _IGNORED)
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
        for rbe in bdf.rigid_elements.values():
            for m in rbe.Gmi:
                self.root[int(m)] = (int(rbe.gn), set(str(rbe.cm)))
        for eid, rbe in sorted(bdf.rigid_elements.items()):
            self.guarded(f"RBE2 {eid}", self.rbe2, rbe)
        for eid, mass in sorted(bdf.masses.items()):
            self.guarded(f"CONM2 {eid}", self.conm2, mass)
        self.fail()
        if not self.model.elements:
            raise InputError(f"{self.path}: no elements in the bulk data")
        self.guarded("case control", self.spcs)
        self.fail()

    # ---------------------------------------------------------------- cards
    def params(self) -> None:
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
            else:
                others.append(key)
        if others:
            self.notes.append("ignored PARAMs: " + ", ".join(others))
        self.fail()

    def grid(self, nid: int, node) -> None:
        if node.type != "GRID":
            self.problems.append(f"{node.type} {nid} is not supported")
            return
        if node.cd not in (0, None):
            self.problems.append(f"GRID {nid}: displacement coordinate system CD = {node.cd} "
                                 "is not supported (DOFs must be in basic axes)")
        if node.seid not in (0, None):
            self.problems.append(f"GRID {nid}: superelement SEID = {node.seid} is not supported")
        xyz = np.asarray(node.get_position(), dtype=float)
        self.guarded(f"GRID {nid}", self.model.add_node, nid, *xyz)
        if node.ps:
            self.guarded(f"GRID {nid}", self.model.fix, nid, list(str(node.ps)))

    def position(self, nid: int) -> np.ndarray:
        return self.model.nodes[int(nid)]

    def material(self, mat, where: str) -> dict[str, float]:
        if mat.type != "MAT1":
            raise InputError(f"material {mat.type} {mat.mid} is not supported (MAT1 only)")
        return {"E": float(mat.e or 0.0), "G": float(mat.g or 0.0),
                "rho": float(mat.rho or 0.0) * self.wtmass}

    def rod(self, el) -> None:
        prop = el if el.type == "CONROD" else el.pid_ref
        if prop.type not in ("PROD", "CONROD"):
            raise InputError(f"property {prop.type} {prop.pid} is not supported for a CROD")
        if float(prop.j or 0.0) != 0.0:
            raise InputError(f"torsional constant J = {prop.j} is not supported (the bar "
                             "element has no torsion); leave J blank")
        mat = self.material(prop.mid_ref, el.type)
        props = {"E": mat["E"], "A": float(prop.A), "rho": mat["rho"],
                 "nsm": float(prop.nsm or 0.0) * self.wtmass}
        group = "CONROD" if el.type == "CONROD" else f"PROD {prop.pid}"
        self.model.add(Bar(el.eid, tuple(el.nodes), props, group=group, dim=3,
                           lumped=not self.coupled))
        self.material_of[el.eid] = prop.mid

    def beam(self, el) -> None:
        prop = el.pid_ref
        expected = "PBAR" if el.type == "CBAR" else "PBEAM"
        if prop.type != expected:
            raise InputError(f"property {prop.type} {prop.pid} is not supported ({expected} only)")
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
        section = self.section(prop)
        mat = self.material(prop.mid_ref, el.type)
        if section["I12"] != 0.0:
            raise InputError(f"{prop.type} {prop.pid}: product of inertia I12 is not supported")
        if mat["G"] <= 0.0:
            raise InputError(f"MAT1 {prop.mid}: shear modulus G is 0 (G and NU blank); give G "
                             "or NU")
        props = {"E": mat["E"], "G": mat["G"], "A": section["A"], "I1": section["I1"],
                 "I2": section["I2"], "J": section["J"], "rho": mat["rho"],
                 "nsm": section["NSM"] * self.wtmass}
        self.model.add(Beam3D(el.eid, tuple(el.nodes), props, group=f"{prop.type} {prop.pid}",
                              v=tuple(v), lumped=not self.coupled))
        self.material_of[el.eid] = prop.mid

    def section(self, prop) -> dict[str, float]:
        names = {"A": "A", "I1": "i1", "I2": "i2", "I12": "i12", "J": "j", "NSM": "nsm"}
        raw = {key: np.atleast_1d(np.asarray(getattr(prop, a), dtype=float))
               for key, a in names.items()}
        where = f"{prop.type} {prop.pid}"
        if any(np.ptp(x) != 0 for x in raw.values()):
            raise InputError(f"{where}: tapered sections are not supported")
        if prop.type == "PBAR":
            shear = any(0.0 < float(k) < 1e8 for k in (prop.k1, prop.k2))  # blank is 1e8
        else:
            extra = {f: getattr(prop, f) or 0.0 for f in ("nsia", "nsib", "cwa", "cwb", "m1a",
                                                          "m2a", "m1b", "m2b", "n1a", "n2a",
                                                          "n1b", "n2b")}
            given = sorted(f.upper() for f, x in extra.items() if x != 0.0)
            if given:
                raise InputError(f"{where}: fields {', '.join(given)} are not supported")
            shear = any(float(k) != 0.0 for k in (prop.k1, prop.k2))
        if shear and where not in self.shear_props:
            self.shear_props.append(where)
        return {key: float(x[0]) for key, x in raw.items()}

    def celas(self, el) -> None:
        k = float(el.pid_ref.k if el.type == "CELAS1" else el.k)
        ends = [(n, c) for n, c in zip(el.nodes, (el.c1, el.c2)) if n not in (None, 0)]
        if not ends:
            raise InputError("no grid")
        comps = {int(c or 0) for _, c in ends}
        if len(comps) > 1:
            raise InputError(f"components {el.c1} and {el.c2} differ; only a spring between "
                             "the same component of two grids is supported")
        comp = comps.pop()
        if not 1 <= comp <= 6:
            raise InputError(f"component {comp} is not a grid DOF 1..6 (scalar points are "
                             "not supported)")
        group = f"PELAS {el.pid}" if el.type == "CELAS1" else "CELAS2"
        self.model.add(ScalarSpring(el.eid, tuple(int(n) for n, _ in ends), {"k": k},
                                    group=group, label=str(comp)))

    def cbush(self, el) -> None:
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
        if any(v not in ("K", "B", "GE") for v in prop.vars):
            raise InputError(f"PBUSH {prop.pid}: only K, B and GE lines are supported")
        if "B" in prop.vars or "GE" in prop.vars:
            note = f"PBUSH {prop.pid}: damping B/GE ignored"
            if note not in self.notes:
                self.notes.append(note)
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
        gn = self.independent(int(rbe.gn))
        self.model.add_rigid_link(gn, [int(m) for m in rbe.Gmi], list(str(rbe.cm)))

    def conm2(self, mass) -> None:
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
        bdf = self.bdf
        present = sorted(set(bdf.spcs) | set(bdf.spcadds))
        cc = bdf.case_control_deck
        if cc is None or bdf.punch:  # bulk data only
            chosen = present
            if present:
                self.notes.append(f"no case control: every SPC set applied ({present})")
        else:
            ids = [k for k in cc.subcases if k > 0] or [0]
            picked = {int(cc.subcases[k].params["SPC"][0]) if "SPC" in cc.subcases[k].params
                      else None for k in ids}
            if len(picked) > 1:
                shown = ", ".join("none" if s is None else str(s) for s in sorted(
                    picked, key=lambda s: -1 if s is None else s))
                raise InputError(f"subcases select different SPC sets ({shown}); keep one "
                                 "boundary condition")
            sid = picked.pop()
            chosen = [] if sid is None else [sid]
            unused = [s for s in present if s != sid]
            if unused:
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
                    labels = list(str(comps or ""))
                    if not labels or "0" in labels:
                        raise InputError(f"{card.type} {sid}: component {comps!r} on node "
                                         f"{node} is not a grid DOF 1..6")
                    self.model.fix(int(node), labels)
        self.spc_sets = tuple(sorted(set(sets)))

    # ------------------------------------------------------------ parameters
    def add_parameter(self, spec: BulkParameter) -> None:
        prop, _ = _FIELDS[spec.card][spec.field]
        where = f"parameter {spec.name!r}"
        _card_object(self.bdf, spec, self.path)
        if spec.card == "MAT1":
            elements = tuple(sorted(e for e, m in self.material_of.items() if m == spec.id))
            if not elements:
                raise InputError(f"{self.path}: {where}: no element uses MAT1 {spec.id}")
            group = ""
        elif spec.card in _ELEMENT_CARDS:
            elements, group = (spec.id,), ""
        else:
            elements, group = (), f"{spec.card} {spec.id}"
        desc = spec.description or f"{spec.field} of {spec.card} {spec.id}"
        try:
            self.model.add_parameter(spec.name, prop, elements=elements, group=group,
                                     initial=spec.initial, prior_cov=spec.prior_cov,
                                     description=desc)
        except InputError as exc:
            raise InputError(f"{self.path}: {exc}") from None


def _card_object(bdf, spec: BulkParameter, path: Path):
    """The pyNastran card a parameter names (with a non-zero field), or an InputError."""
    store = {"MAT1": bdf.materials, "CONM2": bdf.masses}.get(
        spec.card, bdf.elements if spec.card in _ELEMENT_CARDS else bdf.properties)
    card = store.get(spec.id)
    if card is None or card.type != spec.card:
        found = f" (id {spec.id} is a {card.type})" if card is not None else ""
        raise InputError(f"{path}: parameter {spec.name!r} names {spec.card} {spec.id}, which "
                         f"is not in the bulk data{found}")
    attr, index = _FIELDS[spec.card][spec.field][1][0]
    value = getattr(card, attr)
    value = value if index is None else (list(value) + [None] * 6)[index]
    if value is None or not np.any(np.asarray(value, dtype=float) != 0.0):
        raise InputError(f"{path}: parameter {spec.name!r}: {spec.field} of {spec.card} "
                         f"{spec.id} is zero or blank, so a multiplier of it changes nothing")
    return card


def _coerce_all(specs: Iterable[Any], path: Path) -> list[BulkParameter]:
    try:
        return [BulkParameter.coerce(s) for s in specs]
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
