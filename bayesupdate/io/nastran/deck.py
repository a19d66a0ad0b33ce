"""A NASTRAN deck read into stores of entries, cross-referenced (the own bulk data reader).

:func:`read_bulk` streams the file (:mod:`.bulk`), reads each supported card
into an entry (:mod:`.entries`), counts every card, and then resolves the
references: coordinate systems to basic, elements to properties and grids,
properties to materials.  Every problem is a one-line :class:`InputError`
naming the file, the line and the card.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...errors import InputError
from .bulk import CaseControl, RawCard, RawDeck, read_raw_deck
from .coords import Coord
from .entries import ENTRY_READERS, Entry, LineElement
from .fields import CardFields

__all__ = ["BulkData", "read_bulk"]

_KEYS = {"nodes": "nid", "coords": "cid", "elements": "eid", "masses": "eid",
         "rigid_elements": "eid", "properties": "pid", "properties_mass": "pid",
         "materials": "mid", "params": "key"}
_PROPERTY_OF = {"CROD": "PROD", "CBAR": "PBAR or PBARL", "CBEAM": "PBEAM or PBEAML",
                "CELAS1": "PELAS", "CBUSH": "PBUSH", "CMASS1": "PMASS"}


class BulkData:
    """The entries of a deck by kind and id (attribute names as pyNastran's ``BDF``).

    Attributes
    ----------
    path : Path
    nodes, coords, elements, masses, rigid_elements, properties, properties_mass, materials
        Entries by id (``coords`` has the basic system 0).
    spcs, spcadds : dict of int to list
        SPC/SPC1 and SPCADD entries by set id.
    params : dict of str to Param
    grdset, baror, beamor : Entry or None
    card_count : Counter
        Every card of the bulk data by name, supported or not.
    first_seen : dict of str to str
        Where each card name was first met (``file line N``).
    case_control_deck : CaseControl or None
    punch : bool
        True for a file of bulk data only (no executive and case control).
    recorded : list of RawCard
        Raw cards kept with their field positions (for a copy with changed fields).
    raw : RawDeck
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.nodes: dict[int, Any] = {}
        self.coords: dict[int, Coord] = {0: Coord.basic()}
        self.elements: dict[int, Any] = {}
        self.masses: dict[int, Any] = {}
        self.rigid_elements: dict[int, Any] = {}
        self.properties: dict[int, Any] = {}
        self.properties_mass: dict[int, Any] = {}
        self.materials: dict[int, Any] = {}
        self.spcs: dict[int, list] = {}
        self.spcadds: dict[int, list] = {}
        self.params: dict[str, Any] = {}
        self.grdset = self.baror = self.beamor = None
        self.spoints: set[int] = set()
        self.plotels: dict[int, Any] = {}
        self.card_count: Counter = Counter()
        self.first_seen: dict[str, str] = {}
        self.case_control_deck: CaseControl | None = None
        self.punch = True
        self.recorded: list[RawCard] = []
        self.raw = RawDeck()

    def Coord(self, cid: int) -> Coord:  # noqa: N802 - pyNastran's name, which cards.py uses
        """The coordinate system ``cid`` (resolved), or an InputError."""
        try:
            return self.coords[int(cid)]
        except KeyError:
            raise InputError(f"{self.path}: coordinate system {cid} is not in the bulk "
                             "data") from None

    # ------------------------------------------------------------ adding
    def add(self, store: str, entry: Entry) -> None:
        """Put an entry into its store; a different entry with the same id is refused."""
        if store in ("spcs", "spcadds"):
            getattr(self, store).setdefault(entry.conid, []).append(entry)
            return
        if store in ("grdset", "baror", "beamor"):
            old = getattr(self, store)
            if old is not None and repr(old) != repr(entry):
                raise InputError(f"{entry.where}: a second {entry.type}, different from the "
                                 f"one at {_short(old.where, entry.where)}")
            setattr(self, store, entry)
            return
        table = getattr(self, store)
        key = getattr(entry, _KEYS[store])
        old = table.get(key)
        if old is None:
            table[key] = entry
        elif repr(old) != repr(entry):
            what = {"params": f"PARAM {key}", "coords": f"coordinate system {key}"}.get(
                store, f"{entry.type} {key}")
            raise InputError(f"{entry.where}: duplicate {what}: {old.type} {key} is already "
                             f"defined at {_short(old.where, entry.where)}, with other values")


def _short(where: str, other: str) -> str:
    """``line N`` when ``where`` is in the same file as ``other``, else the whole."""
    file, _, line = where.rpartition(" line ")
    return f"line {line}" if other.startswith(file + " line ") else where


def read_bulk(path: str | Path, *, keep_lines: bool = False,
              record: Callable[[str, str], bool] | None = None) -> BulkData:
    """Read a deck's bulk data (and the case control's SPC selection) into entries.

    Unsupported cards are counted (``card_count``), not read; the caller
    decides what to do with them.  References are resolved by
    :func:`cross_reference`.

    Parameters
    ----------
    path : path-like
    keep_lines : bool
        Keep the deck's physical lines (``raw.lines``), for a copy.
    record : callable, optional
        ``record(name, id_text) -> bool``: raw cards to keep with their field
        positions in ``recorded`` (with ``keep_lines``).

    Returns
    -------
    BulkData

    Raises
    ------
    InputError
        A card that cannot be read: one line naming file, line and card.
    """
    path = Path(path)
    bulk = BulkData(path)
    raw, cards = read_raw_deck(path, keep_lines=keep_lines, spans_for=record)
    bulk.raw = raw
    deferred: list[CardFields] = []
    card, last = next(cards, None), None
    while card is not None:
        following = next(cards, None)
        try:
            _read_card(bulk, card, deferred)
        except InputError as exc:
            if following is None and not raw.enddata:
                raise InputError(f"{exc} (the file ends there without ENDDATA: is it cut "
                                 "short?)") from None
            raise
        card, last = following, card
    if last is not None and not raw.enddata:
        _check_last_card(bulk, last)
    for fields in deferred:  # CBAR/CBEAM with blank fields that BAROR/BEAMOR may set
        bulk.add("elements", LineElement(fields, bulk.baror if fields.raw.name == "CBAR"
                                         else bulk.beamor))
    bulk.case_control_deck = raw.case_control
    bulk.punch = raw.case_control is None
    return bulk


def _read_card(bulk: BulkData, card: RawCard, deferred: list[CardFields]) -> None:
    name = card.name
    bulk.card_count[name] += 1
    bulk.first_seen.setdefault(name, card.where())
    if card.spans is not None:
        bulk.recorded.append(card)
    reader = ENTRY_READERS.get(name)
    if reader is None:
        return
    store, make = reader
    fields = CardFields(card)
    if name in ("CBAR", "CBEAM") and not all(fields.text(i) for i in (2, 5)):
        deferred.append(fields)  # PID or X/G0 blank: BAROR/BEAMOR may come later
        return
    made = make(fields) if name not in ("CBAR", "CBEAM") else LineElement(fields, None)
    for entry in made if isinstance(made, list) else [made]:
        bulk.add(store, entry)


def _check_last_card(bulk: BulkData, last: RawCard) -> None:
    """A deck without ENDDATA whose last card is unknown: most likely cut mid-card."""
    from .cards import IGNORED, SUPPORTED

    if last.name not in SUPPORTED | IGNORED and bulk.card_count[last.name] == 1:
        raise InputError(f"{last.where()}: the last card {last.name!r} is not a known card "
                         "and the file ends there without ENDDATA: the file looks cut short "
                         "mid-card")


# ------------------------------------------------------------------ references
class _Problems:
    """Missing references, collected and raised as one line."""

    def __init__(self, path: Path) -> None:
        self.path, self.items = path, []

    def add(self, entry: Entry, label: str, text: str) -> None:
        self.items.append(f"{entry.where}: {label} {text}")

    def raise_any(self) -> None:
        if self.items:
            more = f"; and {len(self.items) - 3} more" if len(self.items) > 3 else ""
            raise InputError("; ".join(self.items[:3]) + more)


def cross_reference(bulk: BulkData) -> None:
    """Resolve coordinate systems and set the ``*_ref`` links; refuse missing references.

    Raises
    ------
    InputError
        ``file line N: CBEAM 3 refers to property 10 (PBEAM or PBEAML), which is
        not in the bulk data`` (the first three, and a count of the others).
    """
    problems = _Problems(bulk.path)
    nodes = bulk.nodes
    _resolve_coords(bulk)

    def grid(entry, label, nid, what="GRID") -> None:
        if nid not in nodes:
            problems.add(entry, label, f"refers to {what} {nid}, which is not in the bulk data")

    for nid, node in nodes.items():
        node.cp_ref = bulk.coords.get(node.cp)
        if node.cp_ref is None:
            problems.add(node, f"GRID {nid}", f"refers to coordinate system CP = {node.cp}, "
                         "which is not in the bulk data")
    if bulk.grdset is not None and bulk.grdset.cp not in bulk.coords:
        problems.add(bulk.grdset, "GRDSET", f"refers to coordinate system CP = "
                     f"{bulk.grdset.cp}, which is not in the bulk data")
    for eid, el in bulk.elements.items():
        label = f"{el.type} {eid}"
        if el.type != "CONROD" and el.type != "CELAS2":
            el.pid_ref = bulk.properties.get(el.pid)
            if el.pid_ref is None:
                problems.add(el, label, f"refers to property {el.pid} ({_PROPERTY_OF[el.type]}),"
                             " which is not in the bulk data")
        for n in el.nodes:
            if n not in (None, 0) or el.type in ("CROD", "CONROD", "CBAR", "CBEAM"):
                grid(el, label, n)
        if getattr(el, "g0", None) is not None and el.type in ("CBAR", "CBEAM", "CBUSH"):
            grid(el, label, el.g0, "G0 GRID")
        if el.type == "CBUSH" and el.cid is not None:
            el.cid_ref = bulk.coords.get(el.cid)
            if el.cid_ref is None:
                problems.add(el, label, f"refers to coordinate system CID = {el.cid}, which is "
                             "not in the bulk data")
        if el.type == "CONROD":
            _material(bulk, el, label, problems)
    for pid, prop in bulk.properties.items():
        if hasattr(prop, "mid_ref"):
            _material(bulk, prop, f"{prop.type} {pid}", problems)
    for eid, mass in bulk.masses.items():
        label = f"{mass.type} {eid}"
        if mass.type == "CONM2":
            grid(mass, label, mass.nid)
            continue
        if mass.type == "CMASS1":
            mass.pid_ref = bulk.properties_mass.get(mass.pid)
            if mass.pid_ref is None:
                problems.add(mass, label, f"refers to property {mass.pid} (PMASS), which is not "
                             "in the bulk data")
        for n in mass.nodes:
            if n not in (None, 0):
                grid(mass, label, n)
    for eid, rbe in bulk.rigid_elements.items():
        label = f"{rbe.type} {eid}"
        if rbe.type == "RBE2":
            for n in (rbe.gn, *rbe.Gmi):
                grid(rbe, label, n)
        else:
            for n in (rbe.refgrid, *(g for gs in rbe.Gijs for g in gs), *rbe.Gmi):
                grid(rbe, label, n)
    for sid, cards in bulk.spcs.items():
        for card in cards:
            for n in card.nodes:
                grid(card, f"{card.type} {sid}", n)
    problems.raise_any()


def _material(bulk: BulkData, entry, label: str, problems: _Problems) -> None:
    entry.mid_ref = bulk.materials.get(entry.mid)
    if entry.mid_ref is None:
        problems.add(entry, label, f"refers to material {entry.mid}, which is not in the bulk "
                     "data")


def _resolve_coords(bulk: BulkData) -> None:
    """Origin and axes in basic of every coordinate system (in dependency order)."""
    state: dict[int, str] = {0: "done"}

    def resolve(cid: int, chain: tuple[int, ...]) -> Coord:
        coord = bulk.coords.get(cid)
        if coord is None:
            user = bulk.coords[chain[-1]]
            raise InputError(f"{user.where}: {user.type} {user.cid} refers to coordinate "
                             f"system {cid}, which is not in the bulk data")
        if state.get(cid) == "done":
            return coord
        if cid in chain:
            raise InputError(f"{coord.where}: {coord.type} {cid}: coordinate systems refer "
                             f"to each other in a loop ({' -> '.join(map(str, chain))} -> {cid})")
        chain = (*chain, cid)
        if coord.points is not None:
            rid = resolve(coord.rid, chain)
            a, b, c = (rid.transform_node_to_global(p) for p in coord.points)
        else:
            pts = []
            for g in coord.grids:
                node = bulk.nodes.get(g)
                if node is None:
                    raise InputError(f"{coord.where}: {coord.type} {cid} refers to GRID {g}, "
                                     "which is not in the bulk data")
                node.cp_ref = resolve(node.cp, chain)
                pts.append(node.get_position())
            a, b, c = pts
        coord.set_from_points(a, b, c)
        state[cid] = "done"
        return coord

    for cid in list(bulk.coords):
        resolve(cid, ())
