"""Writing NASTRAN bulk data: an updated copy of a BDF, a Model as a BDF, the shipped ladder."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...fem.dofs import DOF_LABELS
from ...fem.model import Model
from .read import FIELDS, card_object, coerce_all, load_bdf, pynastran_call, quiet_bdf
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
    scales G too, as the model does).  The result is written by pyNastran in
    large-field format, INCLUDE files merged, atomically (temporary file and
    :func:`os.replace`).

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
    bdf, src, _ = load_bdf(src_path)
    specs = coerce_all(parameter_specs, src)
    names = {s.name for s in specs}
    unknown = sorted(set(model_parameters) - names)
    missing = sorted(names - set(model_parameters))
    if unknown or missing:
        raise InputError(f"{src}: parameter values {unknown} have no spec" if unknown else
                         f"{src}: no value for parameters {missing}")
    done: dict[tuple, str] = {}
    for spec in specs:
        value = float(model_parameters[spec.name])
        if not np.isfinite(value) or value <= 0:
            raise InputError(f"parameter {spec.name!r} = {value!r} must be a positive multiplier")
        card = card_object(bdf, spec, src)
        for attr, index in FIELDS[spec.card][spec.field][1]:
            key = (spec.card, spec.id, attr, index)
            if key in done:
                raise InputError(f"parameters {done[key]!r} and {spec.name!r} both scale "
                                 f"{attr} of {spec.card} {spec.id}")
            done[key] = spec.name
            current = getattr(card, attr)
            if index is None:
                setattr(card, attr, current * value)
            else:
                current[index] = current[index] * value
    _add_effects(bdf, src, list(added_effects))
    return _write_atomic(bdf, Path(out_path))


def _add_effects(bdf, src: Path, effects: list[Mapping[str, Any]]) -> None:
    ids = [*bdf.elements, *bdf.masses, *bdf.rigid_elements, *bdf.plotels, 0]
    eid, pid = max(ids), max([*bdf.properties, 0])
    keys = {"CONM2": {"node", "mass", "inertia"}, "CELAS2": {"node", "component", "k"},
            "CBUSH": {"nodes", "k"}}
    for effect in effects:
        card = str(effect.get("card", "")).upper()
        if card not in keys or set(effect) - keys[card] - {"card"}:
            raise InputError(f"added effect {dict(effect)!r}: use card CONM2 (node, mass, "
                             "inertia), CELAS2 (node, component, k) or CBUSH (nodes, k)")
        nodes = [int(n) for n in (effect["nodes"] if card == "CBUSH" else [effect["node"]])]
        for n in nodes:
            if n not in bdf.nodes:
                raise InputError(f"{src}: added {card} refers to unknown GRID {n}")
        eid += 1
        comment = "added by bayesupdate"
        if card == "CONM2":
            mass = _positive(effect["mass"], "CONM2 mass")
            i11, i22, i33 = (_positive(x, "CONM2 inertia", zero=True)
                             for x in effect.get("inertia", (0.0, 0.0, 0.0)))
            bdf.add_conm2(eid, nodes[0], mass, I=[i11, 0.0, i22, 0.0, 0.0, i33], comment=comment)
        elif card == "CELAS2":
            comp = int(effect["component"])
            if not 1 <= comp <= 6:
                raise InputError(f"added CELAS2: component {comp} must be 1..6")
            bdf.add_celas2(eid, _positive(effect["k"], "CELAS2 k"), [nodes[0], None], c1=comp,
                           comment=comment)
        else:
            k = [_positive(x, "CBUSH rate", zero=True) for x in effect["k"]]
            if len(k) != 6 or not any(x > 0 for x in k) or len(nodes) not in (1, 2):
                raise InputError("added CBUSH needs 1 or 2 nodes and six rates, one positive")
            if len(nodes) == 2 and not np.allclose(bdf.nodes[nodes[0]].get_position(),
                                                   bdf.nodes[nodes[1]].get_position()):
                raise InputError(f"added CBUSH: grids {nodes} are not coincident")
            pid += 1
            bdf.add_pbush(pid, k, [], [], comment=comment)
            bdf.add_cbush(eid, pid, nodes + [None] * (2 - len(nodes)), None, None, cid=0)


def _positive(value: Any, what: str, zero: bool = False) -> float:
    x = float(value)
    if not np.isfinite(x) or x < 0 or (x == 0 and not zero):
        raise InputError(f"{what} = {value!r} must be {'non-negative' if zero else 'positive'}")
    return x


def _write_atomic(bdf, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    os.close(fd)
    try:
        with pynastran_call(out, "cannot write the bulk data"):
            bdf.write_bdf(tmp, size=16, enddata=True)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return out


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
    from pyNastran.bdf.case_control_deck import CaseControlDeck

    bdf = quiet_bdf()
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
    bdf.sol = 103
    bdf.executive_control_lines = ["SOL 103", "CEND"]
    lines = [f"TITLE = {title or model.name}", "ECHO = NONE", "METHOD = 1"]
    if model.spcs:
        lines.append("SPC = 1")
    bdf.case_control_deck = CaseControlDeck(lines, log=bdf.log)
    return _write_atomic(bdf, path)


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
