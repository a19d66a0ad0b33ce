"""Writing NASTRAN bulk data: an updated copy of a BDF, a Model as a BDF, the shipped ladder."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...fem.dofs import DOF_LABELS
from ...fem.model import Model
from .cardwriter import BulkWriter, card_lines, write_text_atomic
from .patch import parameter_fields, patch_card
from .read import FIELDS, card_object, coerce_all, load_bdf
from .writers import BdfDeck, element_writer

__all__ = ["LADDER_BDF_PARAMETERS", "ladder_bdf_path", "write_ladder_bdf", "write_model_bdf",
           "write_updated_bdf"]

# The shipped ladder BDF's parameters: the built-in ladder-frame's Table 3 set.
LADDER_BDF_PARAMETERS: tuple[tuple[str, str, int, str, float], ...] = (
    ("K_ux", "PBUSH", 2, "K1", 1.0), ("K_uy", "PBUSH", 2, "K2", 1.0),
    ("K_uz", "PBUSH", 2, "K3", 1.0), ("K_thx", "PBUSH", 2, "K4", 1.0),
    ("K_thy", "PBUSH", 2, "K5", 1.0), ("K_thz", "PBUSH", 2, "K6", 1.0),
    ("I1", "PBEAM", 1, "I1", 0.03), ("I2", "PBEAM", 1, "I2", 0.03), ("J", "PBEAM", 1, "J", 0.03),
)


# ------------------------------------------------------------------------ writing
def write_updated_bdf(src_path: str | os.PathLike, out_path: str | os.PathLike,
                      model_parameters: Mapping[str, float], parameter_specs: Iterable[Any],
                      added_effects: Iterable[Mapping[str, Any]] = ()) -> Path:
    """Write a copy of a BDF with updated property values and added effects.

    Each parameter's card field becomes ``p × nominal`` (a MAT1 E parameter
    scales a given G too, as the model does; a G that follows from E and NU
    follows).  The copy is the engineer's own deck (:mod:`.patch`): INCLUDE
    files inlined, every line and comment kept, a changed field in its card's
    format when the new value fits it exactly, else that card rewritten in
    large field; added effects go before ENDDATA.  Written atomically
    (temporary file and :func:`os.replace`), with the ordinary file mode.

    Parameters
    ----------
    src_path, out_path : path-like
        The bulk data read and the file written.
    model_parameters : mapping of str to float
        Parameter values (multipliers, > 0) by name.
    parameter_specs : iterable
        The :class:`BulkParameter` specs (or tuples) the names refer to.
    added_effects : iterable of dict
        ``{"card": "CONM2", "node": n, "mass": m}`` (optional ``"inertia":
        (I11, I22, I33)``), ``{"card": "CELAS2", "node": n, "component": 1..6,
        "k": k}`` (to ground) or ``{"card": "CBUSH", "nodes": (a, b), "k": [6
        rates]}`` (coincident grids, basic axes; ``(a,)`` to ground).

    Returns
    -------
    Path
        ``out_path``.
    """
    src = Path(src_path)
    specs = coerce_all(parameter_specs, src)
    names = {s.name for s in specs}
    unknown = sorted(set(model_parameters) - names)
    missing = sorted(names - set(model_parameters))
    if unknown or missing:
        raise InputError(f"{src}: parameter values {unknown} have no spec" if unknown else
                         f"{src}: no value for parameters {missing}")
    wanted = {s.card for s in specs}
    bulk, src, _ = load_bdf(src, keep_lines=True, record=lambda name, _: name in wanted)
    raws = {}
    for raw in bulk.recorded:
        for offset in ((0, 4) if raw.name == "PELAS" else (0,)):
            if len(raw.fields) > 1 + offset and raw.fields[1 + offset]:
                raws[(raw.name, int(raw.fields[1 + offset]))] = (raw, offset)
    done: dict[tuple, str] = {}
    changes: dict[int, tuple[Any, dict[int, float]]] = {}
    for spec in specs:
        value = float(model_parameters[spec.name])
        if not np.isfinite(value) or value <= 0:
            raise InputError(f"parameter {spec.name!r} = {value!r} must be a positive multiplier")
        entry = card_object(bulk, spec, src)
        for attr, index in FIELDS[spec.card][spec.field][1]:
            key = (spec.card, spec.id, attr, index)
            if key in done:
                raise InputError(f"parameters {done[key]!r} and {spec.name!r} both scale "
                                 f"{attr} of {spec.card} {spec.id}")
            done[key] = spec.name
        raw, offset = raws[(spec.card, spec.id)]
        fields = changes.setdefault(id(raw), (raw, {}))[1]
        for i, nominal in parameter_fields(spec.card, spec.field, entry, raw, offset):
            fields[i] = float(nominal) * value
    lines: list[str | None] = list(bulk.raw.lines or [])
    for raw, fields in changes.values():
        patch_card(lines, raw, fields)
    added = _effect_cards(bulk, src, list(added_effects))
    at = bulk.raw.enddata_line if bulk.raw.enddata_line is not None else len(lines)
    lines[at:at] = added
    shown = ", ".join(f"{k}={float(v):.6g}" for k, v in sorted(model_parameters.items()))
    header = [f"$ bayesupdate: updated copy of {src.name}" + (f" ({shown})" if shown else "")]
    text = "\n".join(header + [line for line in lines if line is not None]) + "\n"
    return write_text_atomic(Path(out_path), text)


def _effect_cards(bulk, src: Path, effects: list[Mapping[str, Any]]) -> list[str]:
    """The cards of the added effects (large field), each after a comment."""
    ids = [*bulk.elements, *bulk.masses, *bulk.rigid_elements, *bulk.plotels, 0]
    eid, pid = max(ids), max([*bulk.properties, *bulk.properties_mass, 0])
    keys = {"CONM2": {"node", "mass", "inertia"}, "CELAS2": {"node", "component", "k"},
            "CBUSH": {"nodes", "k"}}
    out: list[str] = []
    for effect in effects:
        card = str(effect.get("card", "")).upper()
        if card not in keys or set(effect) - keys[card] - {"card"}:
            raise InputError(f"added effect {dict(effect)!r}: use card CONM2 (node, mass, "
                             "inertia), CELAS2 (node, component, k) or CBUSH (nodes, k)")
        nodes = [int(n) for n in (effect["nodes"] if card == "CBUSH" else [effect["node"]])]
        for n in nodes:
            if n not in bulk.nodes:
                raise InputError(f"{src}: added {card} refers to unknown GRID {n}")
        eid += 1
        out.append("$ added by bayesupdate")
        if card == "CONM2":
            mass = _positive(effect["mass"], "CONM2 mass")
            i11, i22, i33 = (_positive(x, "CONM2 inertia", zero=True)
                             for x in effect.get("inertia", (0.0, 0.0, 0.0)))
            out += card_lines(["CONM2", eid, nodes[0], None, mass, None, None, None, None,
                               i11 or None, None, i22 or None, None, None, i33 or None],
                              large=True)
        elif card == "CELAS2":
            comp = int(effect["component"])
            if not 1 <= comp <= 6:
                raise InputError(f"added CELAS2: component {comp} must be 1..6")
            out += card_lines(["CELAS2", eid, _positive(effect["k"], "CELAS2 k"), nodes[0],
                               comp], large=True)
        else:
            k = [_positive(x, "CBUSH rate", zero=True) for x in effect["k"]]
            if len(k) != 6 or not any(x > 0 for x in k) or len(nodes) not in (1, 2):
                raise InputError("added CBUSH needs 1 or 2 nodes and six rates, one positive")
            if len(nodes) == 2 and not np.allclose(bulk.nodes[nodes[0]].get_position(),
                                                   bulk.nodes[nodes[1]].get_position()):
                raise InputError(f"added CBUSH: grids {nodes} are not coincident")
            pid += 1
            out += card_lines(["PBUSH", pid, "K", *k], large=True)
            out += card_lines(["CBUSH", eid, pid, *nodes, *[None] * (2 - len(nodes)), None,
                               None, None, 0], large=True)
    return out


def _positive(value: Any, what: str, zero: bool = False) -> float:
    x = float(value)
    if not np.isfinite(x) or x < 0 or (x == 0 and not zero):
        raise InputError(f"{what} = {value!r} must be {'non-negative' if zero else 'positive'}")
    return x


def write_model_bdf(model: Model, path: str | os.PathLike, *, title: str = "",
                    modes: int = 20) -> Path:
    """Write a Model of Beam3D, Bar, Spring6, ScalarSpring and LumpedMass as a BDF.

    Each element is written by the writer registered for its class
    (:mod:`.writers`, :func:`~.writers.register_element_writer`).

    A SOL 103 deck: MAT1 per material (G blank when it follows from ν),
    PBEAM/CBEAM for a Beam3D with torsional inertia, PBAR/CBAR without (K1, K2
    its shear factors), PROD/CROD (with J for torsion) per element group and
    section, PBUSH per group and rates with a CORD2R for non-basic spring
    axes, CELAS2, CMASS2, CONM2, RBE2, SPC1 set 1 selected in case control, and
    PARAM,COUPMASS,1 when the element mass is consistent.  A lumped Beam3D with
    HRZ rotary mass (NASTRAN has none) and linear constraints are refused.

    Parameters
    ----------
    model : Model
    path : path-like
    title : str
        Case control TITLE.
    modes : int
        EIGRL number of roots.

    Returns
    -------
    Path
    """
    bdf = BulkWriter()
    path = Path(path)
    deck = BdfDeck(bdf)
    for nid, xyz in sorted(model.nodes.items()):
        bdf.add_grid(nid, [float(c) for c in xyz])
    for eid, el in sorted(model.elements.items()):
        writer = element_writer(el)
        if writer is None:
            raise InputError(f"{el.kind} element {eid} has no NASTRAN card in this writer")
        writer(deck, eid, el)
    lumped = deck.lumped
    if len(lumped) > 1:
        raise InputError("elements mix lumped and consistent mass; NASTRAN's COUPMASS is global")
    if model.constraints:
        raise InputError("linear constraints (RBE3) are not written; this writer has RBE2 only")
    next_eid = max(model.elements, default=0)
    for k, link in enumerate(model.rigid_links, start=1):
        cm = "".join(str(DOF_LABELS.index(lab) + 1) for lab in link.labels)
        bdf.add_rbe2(next_eid + k, link.independent, cm, list(link.dependents))
    for node, labels in sorted(model.spcs.items()):
        bdf.add_spc1(1, "".join(sorted(str(DOF_LABELS.index(lab) + 1) for lab in labels)),
                     [node])
    if lumped == {False}:
        bdf.add_param("COUPMASS", [1])
    bdf.add_eigrl(1, nd=int(modes))
    lines = [f"TITLE = {title or model.name}", "ECHO = NONE", "METHOD = 1"]
    if model.spcs:
        lines.append("SPC = 1")
    return bdf.write(path, ["SOL 103"], lines)


def write_ladder_bdf(path: str | os.PathLike) -> Path:
    """Write the built-in ``ladder-frame`` as a BDF (the shipped ``data/ladder.bdf``).

    CBEAM/PBEAM 1/MAT1 1 for the tubes, CBUSH/PBUSH 2 with two CORD2R joint
    frames for the welds, CONM2 for the accelerometers, free–free, COUPMASS,1.
    Read back with :data:`LADDER_BDF_PARAMETERS` it gives the built-in K(p), M(p).

    Returns
    -------
    Path
    """
    from ...fem.examples import example

    return write_model_bdf(example("ladder-frame"), path,
                           title="bayesupdate ladder-frame (Alvin 1997, Sec. V.B)")


def ladder_bdf_path() -> Path:
    """Path of the shipped ``bayesupdate/data/ladder.bdf``."""
    return Path(__file__).parents[2] / "data" / "ladder.bdf"
