"""Effects hidden in a truth model: ``simulate --hide KIND:LOCATION:VALUE``."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.dofs import DOF_LABELS
from ..fem.parametric import ParametricModel
from .effects import Candidate
from .kinds import JointSpring, MissingElement
from .matrices import (
    EffectError,
    _elements_at,
    _geometry,
    _is_joint,
    element_matrix,
    node_dof_matrix,
    place,
    translations,
)

__all__ = ["parse_hide"]


# ------------------------------------------------------------ hidden effects
_HIDE_SYNTAX = ("joint_spring:NODE|eELEMENT:DIR:FACTOR, added_mass:NODE:MASS, "
                "support_spring:NODE:DIR:K, stiffness_loss:[e]ELEMENT:FACTOR, "
                "missing_element:A-B:EA")
_HIDE_FIELDS = {"joint_spring": 4, "added_mass": 3, "support_spring": 4, "stiffness_loss": 3,
                "missing_element": 3}


def _number(text: str, spec: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"--hide {spec!r}: {what} {text!r} is not a number") from None
    if not np.isfinite(v) or v < 0:
        raise InputError(f"--hide {spec!r}: {what} must be finite and non-negative")
    return v


def _ident(text: str, spec: str, what: str) -> int:
    t = text.strip()
    t = t[1:] if t[:1].lower() == "e" else t
    if not t.lstrip("+-").isdigit():
        raise InputError(f"--hide {spec!r}: {what} {text!r} is not an integer id")
    return int(t)


def _direction(text: str, spec: str) -> str:
    from ..fem.dofs import label_index

    try:
        return DOF_LABELS[label_index(text)]
    except InputError:
        raise InputError(f"--hide {spec!r}: unknown direction {text!r}; use one of "
                         f"{', '.join(DOF_LABELS)}") from None


def _hidden_joint(model: ParametricModel, loc: str, label: str, spec: str) -> Candidate:
    geo = model.geometry
    if geo is None or not hasattr(geo, "elements"):
        raise InputError(f"--hide {spec!r}: a joint spring needs a model with elements")
    if loc.strip()[:1].lower() == "e":
        eid = _ident(loc, spec, "element")
        els = [geo.elements[eid]] if eid in geo.elements and _is_joint(geo.elements[eid]) else []
    else:
        node = _ident(loc, spec, "node")
        els = [e for e in _elements_at(geo, node) if _is_joint(e)]
    cands = [c for e in els for c in JointSpring().spring(model, geo, e.nodes[0], e, set())
             if c.dof == label]
    if len(cands) != 1:
        what = "no" if not cands else f"{len(cands)} ({', '.join(c.name for c in cands)}:)"
        raise InputError(f"--hide {spec!r}: {what} two-node joint spring with a {label} rate "
                         f"at {loc}")
    return cands[0]


def parse_hide(text: str, model: ParametricModel) -> tuple[sp.csr_matrix | None,
                                                        sp.csr_matrix | None, str]:
    """Build a hidden effect from ``KIND:LOCATION:VALUE`` for ``simulate``.

    Syntax (ids are the model's GRID and element ids — on a matrix case,
    without geometry, NODE is a 0-based DOF index and the effect acts on that
    DOF only; DIR is one of
    ``ux uy uz rx ry rz``, or an alias such as ``x``, ``tz`` or NASTRAN 1..6):

    ``joint_spring:NODE:DIR:FACTOR`` or ``joint_spring:eELEMENT:DIR:FACTOR``
        The DIR rate (in the joint's axes) of the two-node joint spring at NODE
        (or of the spring ELEMENT) becomes FACTOR × nominal (FACTOR ≥ 0):
        extra K = (FACTOR − 1) × that rate's nominal term.  E.g.
        ``joint_spring:1002:rz:0.1``; a node in two joints is ambiguous (use
        ``eELEMENT``).
    ``added_mass:NODE:MASS``
        MASS (model mass units, ≥ 0) on the free ux, uy, uz of NODE: extra M.
        E.g. ``added_mass:1006:1e-4``.
    ``support_spring:NODE:DIR:K``
        A spring of rate K (≥ 0) from DOF DIR of NODE to ground: extra K.
        E.g. ``support_spring:1005:uz:100``.
    ``stiffness_loss:ELEMENT:FACTOR`` (ELEMENT may be written ``eELEMENT``)
        The element's stiffness becomes FACTOR × nominal: extra K =
        (FACTOR − 1) K_e.
    ``missing_element:A-B:EA``
        A bar of axial stiffness EA (≥ 0) between nodes A and B: extra K.

    Parameters
    ----------
    text : str
    model : ParametricModel
        The truth model at nominal values (its geometry for element kinds).

    Returns
    -------
    extra_stiffness, extra_mass : csr_matrix (n_dof, n_dof) or None
        For :func:`bayesupdate.testdata.simulate`; add them up for several effects.
    description : str
        The hidden effect in words.

    Raises
    ------
    InputError
        On a malformed field, an unknown kind, id or direction.
    """
    spec = str(text).strip()
    parts = [x.strip() for x in spec.split(":")]
    kind = parts[0].lower()
    if kind not in _HIDE_FIELDS:
        raise InputError(f"--hide {spec!r}: unknown kind {parts[0]!r}; use {_HIDE_SYNTAX}")
    if len(parts) != _HIDE_FIELDS[kind]:
        raise InputError(f"--hide {spec!r}: expected {_HIDE_FIELDS[kind]} fields separated by "
                         f"':' ({_HIDE_SYNTAX})")
    try:
        if kind == "joint_spring":
            label = _direction(parts[2], spec)
            c = _hidden_joint(model, parts[1], label, spec)
            f = _number(parts[3], spec, "FACTOR")
            return ((f - 1.0) * c.dK).tocsr(), None, (
                f"the {label} rate of joint spring {c.element} (nodes {c.nodes[0]}-"
                f"{c.nodes[1]}) at {f:g} × nominal")
        if kind == "added_mass":
            node = _ident(parts[1], spec, "node")
            m = _number(parts[2], spec, "MASS")
            labs = translations(model, node)
            if not labs:
                raise InputError(f"--hide {spec!r}: {place(model, node)} has no free translational "
                                 "DOF")
            if model.geometry is None:
                where = f"DOF {node}"
            else:
                comps = ", ".join(str(DOF_LABELS.index(lab) + 1) for lab in labs)
                where = f"GRID {node} (components {comps})"
            return None, node_dof_matrix(model, node, labs, m), f"a mass of {m:g} at {where}"
        if kind == "support_spring":
            node = _ident(parts[1], spec, "node")
            label = _direction(parts[2], spec)
            k = _number(parts[3], spec, "K")
            where = (f"DOF {node}" if model.geometry is None else
                     f"GRID {node} component {DOF_LABELS.index(label) + 1} ({label})")
            return node_dof_matrix(model, node, (label,), k), None, (
                f"a support spring of {k:g} at {where}")
        if kind == "stiffness_loss":
            eid = _ident(parts[1], spec, "element")
            f = _number(parts[2], spec, "FACTOR")
            return ((f - 1.0) * element_matrix(model, eid)).tocsr(), None, (
                f"the stiffness of element {eid} at {f:g} × nominal")
        a_txt, sep, b_txt = parts[1].partition("-")
        if not sep:
            raise InputError(f"--hide {spec!r}: the LOCATION of a missing element is A-B")
        a, b = _ident(a_txt, spec, "node"), _ident(b_txt, spec, "node")
        ea = _number(parts[2], spec, "EA")
        geo = _geometry(model, "a missing element")
        if a not in geo.nodes or b not in geo.nodes or a == b:
            raise InputError(f"--hide {spec!r}: nodes {a} and {b} must be two distinct nodes")
        length = float(np.linalg.norm(geo.nodes[b] - geo.nodes[a]))
        cand = MissingElement().bar(model, geo, a, b, length, 1.0) if length > 0 else None
        if cand is None:
            raise InputError(f"--hide {spec!r}: no bar can join nodes {a} and {b}")
        return (ea * cand.dK).tocsr(), None, f"a bar of EA {ea:g} between nodes {a} and {b}"
    except EffectError as exc:
        raise InputError(f"--hide {spec!r}: {exc}") from None
