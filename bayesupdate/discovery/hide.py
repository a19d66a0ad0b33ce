"""Effects hidden in a truth model: ``simulate --hide KIND:LOCATION:VALUE``.

Each kind of :data:`~.effects.EFFECTS` with a ``hide_syntax`` parses its own
fields (:meth:`~.effects.EffectKind.hide`, with the field readers here), so a
kind registered from outside can be hidden as well.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.dofs import DOF_LABELS
from ..fem.parametric import ParametricModel
from .effects import EFFECTS
from .matrices import EffectError

__all__ = ["parse_hide", "hide_syntax", "field_number", "field_id", "field_direction"]


def hide_syntax() -> str:
    """The ``--hide`` syntax of every registered kind that can be hidden, comma-separated."""
    return ", ".join(k.hide_syntax for k in EFFECTS.values() if k.hide_syntax)


def field_number(text: str, what: str) -> float:
    """A finite, non-negative number field; EffectError naming ``what`` otherwise."""
    try:
        v = float(text)
    except ValueError:
        raise EffectError(f"{what} {text!r} is not a number") from None
    if not np.isfinite(v) or v < 0:
        raise EffectError(f"{what} must be finite and non-negative")
    return v


def field_id(text: str, what: str) -> int:
    """An integer id field, optionally written ``eID``; EffectError otherwise."""
    t = text.strip()
    t = t[1:] if t[:1].lower() == "e" else t
    if not t.lstrip("+-").isdigit():
        raise EffectError(f"{what} {text!r} is not an integer id")
    return int(t)


def field_direction(text: str) -> str:
    """A DOF label (``ux`` ... ``rz``, or an alias such as ``x``, ``tz``, 1..6)."""
    from ..fem.dofs import label_index

    try:
        return DOF_LABELS[label_index(text)]
    except InputError:
        raise EffectError(f"unknown direction {text!r}; use one of "
                          f"{', '.join(DOF_LABELS)}") from None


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

    Any other registered kind with a ``hide_syntax`` (its
    :meth:`~.effects.EffectKind.hide` reads the fields).

    Parameters
    ----------
    text : str
    model : ParametricModel
        The truth model at nominal values (its geometry for element kinds).

    Returns
    -------
    extra_stiffness, extra_mass : csr_matrix (n_dof, n_dof) or None
        For :func:`bayesupdate.measured.simulate`; add them up for several effects.
    description : str
        The hidden effect in words.

    Raises
    ------
    InputError
        On a malformed field, an unknown kind, id or direction.
    """
    spec = str(text).strip()
    parts = [x.strip() for x in spec.split(":")]
    kind = EFFECTS.get(parts[0].lower())
    if kind is None or not kind.hide_syntax:
        raise InputError(f"--hide {spec!r}: unknown kind {parts[0]!r}; use {hide_syntax()}")
    n_fields = kind.hide_syntax.count(":") + 1
    if len(parts) != n_fields:
        raise InputError(f"--hide {spec!r}: expected {n_fields} fields separated by "
                         f"':' ({hide_syntax()})")
    try:
        return kind.hide(model, parts[1:])
    except EffectError as exc:
        raise InputError(f"--hide {spec!r}: {exc}") from None
