"""Reading NASTRAN bulk data (cards and semantics: :mod:`bayesupdate.io.nastran`).

Loading through the own reader (:mod:`.deck`), the parameter card tables and
the BDF → :class:`~bayesupdate.fem.model.Model` translation.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...fem.elements.spring import SPRING_RATES
from ...fem.model import Model
from .cards import IGNORED, SUPPORTED, CardReader
from .deck import BulkData, cross_reference, read_bulk

__all__ = ["BulkParameter", "NastranDeck", "NastranSemanticsWarning", "check_has_mass",
           "load_bdf", "read_bdf_deck", "read_bdf_model"]

_BEAM_FIELDS = {"A": ("A", "A"), "I1": ("I1", "i1"), "I2": ("I2", "i2"), "J": ("J", "j"),
                "NSM": ("nsm", "nsm")}
_ROD_FIELDS = {"A": ("A", "A"), "NSM": ("nsm", "nsm")}
# card -> field -> (Model property, entry attribute(s) scaled on write; (attr, index))
FIELDS: dict[str, dict[str, tuple[str, tuple]]] = {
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
    card : str
        ``PBAR``, ``PBEAM`` (A, I1, I2, J, NSM), ``PROD``, ``CONROD`` (A, NSM),
        ``MAT1`` (E, G, RHO), ``PBUSH`` (K1..K6), ``PELAS``, ``CELAS2`` (K) or
        ``CONM2`` (M, I11, I22, I33).
    id : int
        Property, material or element id.
    field : str or int
        Field name on that card, or its field number on the first line
        (``PBEAM`` 5 is I1, ``MAT1`` 3 is E, ``PBUSH`` 4..9 are K1..K6).
    name, prior_cov, initial, description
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
        if card not in FIELDS:
            raise InputError(f"parameter {spec.name!r}: card {spec.card!r} has no parameter "
                             f"fields; use one of {', '.join(FIELDS)}")
        if field.isdigit():
            numbers = _FIELD_NUMBERS[card]
            if int(field) not in numbers:
                raise InputError(f"parameter {spec.name!r}: field {field} of {card} is not a "
                                 "parameter field; use one of "
                                 + ", ".join(f"{k} ({v})" for k, v in numbers.items()))
            field = numbers[int(field)]
        if field not in FIELDS[card]:
            raise InputError(f"parameter {spec.name!r}: {card} has no parameter field "
                             f"{spec.field!r}; use one of {', '.join(FIELDS[card])}")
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


# ------------------------------------------------------------------ loading
def load_bdf(path: str | os.PathLike, *, keep_lines: bool = False,
             record: Callable[[str, str], bool] | None = None
             ) -> tuple[BulkData, Path, Counter]:
    """Read a deck with the own reader, refuse unsupported cards, resolve references.

    Parameters
    ----------
    path : path-like
    keep_lines, record
        As in :func:`~.deck.read_bulk` (for a copy of the deck with changed fields).

    Returns
    -------
    bulk : BulkData
    path : Path
    counts : Counter
        Card counts of the bulk data.

    Raises
    ------
    InputError
        One line naming the file (and the line and card where there is one).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    bulk = read_bulk(path, keep_lines=keep_lines, record=record)
    counts = Counter(bulk.card_count)
    unsupported = {k: v for k, v in counts.items() if k not in SUPPORTED | IGNORED}
    if unsupported:
        listed = ", ".join(f"{k} ({v})" for k, v in sorted(unsupported.items()))
        first = min(unsupported, key=lambda k: _line_number(bulk.first_seen[k]))
        raise InputError(f"{path}: unsupported bulk data cards: {listed} (the first at "
                         f"{bulk.first_seen[first]})")
    cross_reference(bulk)
    return bulk, path, counts


def _line_number(where: str) -> int:
    return int(where.rpartition(" line ")[2] or 0)


# ------------------------------------------------------------------------ reading
def read_bdf_model(path: str | os.PathLike, *, parameters: Iterable[Any] | None = None,
                   shear: str = "timoshenko") -> Model:
    """Read NASTRAN bulk data into a :class:`~bayesupdate.fem.model.Model`.

    Parameters
    ----------
    path : path-like
        A complete deck (executive control, CEND, case control, bulk data) or
        bulk data only.
    parameters : iterable, optional
        :class:`BulkParameter` or ``(name, card, id, field, prior_cov)`` tuples.
    shear : {"timoshenko", "neglect"}
        PBAR/PBEAM K1, K2 as NASTRAN means them (shear-flexible beams where
        they ask for it; the default), or Euler–Bernoulli beams throughout (for
        comparison; listed in the notes).

    Returns
    -------
    Model

    Raises
    ------
    InputError
        One line naming the file and the problem.
    """
    return read_bdf_deck(path, parameters=parameters, shear=shear).model


def check_has_mass(model, path: str | os.PathLike) -> None:
    """Refuse, naming the deck, a model in which no GRID has mass (no finite mode).

    Reading a deck without mass is legal (its stiffness can be used alone);
    the commands that solve its eigenproblem call this first.

    Parameters
    ----------
    model : ParametricModel
        The assembled model of the deck.
    path : path-like
        The deck (for the message).

    Raises
    ------
    InputError
        When M(p₀) is zero.
    """
    if not np.any(model.mass().diagonal() > 0.0):
        raise InputError(f"{path}: no GRID has mass (RHO is 0 or blank on every MAT1, and "
                         "there is no NSM, CONM2, CMASS or PMASS): the eigenproblem has no "
                         "finite mode; give RHO or masses")


def read_bdf_deck(path: str | os.PathLike, *, parameters: Iterable[Any] | None = None,
                  shear: str = "timoshenko") -> NastranDeck:
    """Read NASTRAN bulk data; the model with the notes of what was ignored.

    See :func:`read_bdf_model` for the arguments.

    Returns
    -------
    NastranDeck
    """
    if shear not in ("timoshenko", "neglect"):
        raise InputError(f"shear={shear!r}: use 'timoshenko' or 'neglect'")
    bdf, path, counts = load_bdf(path)
    reader = CardReader(bdf, path, counts, shear)
    reader.build()
    if shear == "neglect":
        reader.notes.append("shear flexibility neglected on request (shear='neglect'): "
                            "Euler-Bernoulli beams, K1/K2 ignored")
    for spec in coerce_all(parameters or (), path):
        _add_parameter(reader, spec)
    return NastranDeck(path, reader.model, tuple(reader.notes), reader.coupled, reader.wtmass,
                       reader.spc_sets)


def _add_parameter(reader: CardReader, spec: BulkParameter) -> None:
    """Declare a bulk data parameter on the model read (elements of its card)."""
    prop, _ = FIELDS[spec.card][spec.field]
    where = f"parameter {spec.name!r}"
    card_object(reader.bdf, spec, reader.path)
    if spec.card == "MAT1":
        elements = tuple(sorted(e for e, m in reader.material_of.items() if m == spec.id))
        if not elements:
            raise InputError(f"{reader.path}: {where}: no element uses MAT1 {spec.id}")
        group = ""
    elif spec.card in _ELEMENT_CARDS:
        elements, group = (spec.id,), ""
    else:
        elements, group = (), f"{spec.card} {spec.id}"
    desc = spec.description or f"{spec.field} of {spec.card} {spec.id}"
    try:
        reader.model.add_parameter(spec.name, prop, elements=elements, group=group,
                                 initial=spec.initial, prior_cov=spec.prior_cov,
                                 description=desc)
    except InputError as exc:
        raise InputError(f"{reader.path}: {exc}") from None



def card_object(bdf, spec: BulkParameter, path: Path):
    """The entry a parameter names (with a non-zero field), or an InputError."""
    store = {"MAT1": bdf.materials, "CONM2": bdf.masses}.get(
        spec.card, bdf.elements if spec.card in _ELEMENT_CARDS else bdf.properties)
    card = store.get(spec.id)
    if card is None or card.type != spec.card:
        found = f" (id {spec.id} is a {card.type})" if card is not None else ""
        raise InputError(f"{path}: parameter {spec.name!r} names {spec.card} {spec.id}, which "
                         f"is not in the bulk data{found}")
    attr, index = FIELDS[spec.card][spec.field][1][0]
    value = getattr(card, attr)
    value = value if index is None else (list(value) + [None] * 6)[index]
    if value is None or not np.any(np.asarray(value, dtype=float) != 0.0):
        raise InputError(f"{path}: parameter {spec.name!r}: {spec.field} of {spec.card} "
                         f"{spec.id} is zero or blank, so a multiplier of it changes nothing")
    return card


def coerce_all(specs: Iterable[Any], path: Path) -> list[BulkParameter]:
    try:
        return [BulkParameter.coerce(s) for s in specs]
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
