"""Beam section properties of PBAR, PBEAM and their cross-section forms PBARL, PBEAML.

:func:`beam_section` returns A, I1, I2, I12, J, NSM and the shear factors
(K1, K2) of a property card, in element axes (NASTRAN: y vertical in the
section figures, z horizontal; I1 = ∫y² dA bends in plane 1, I2 = ∫z² dA).

Shear factors (MSC QRG): PBAR K1/K2 blank means no transverse shear
flexibility (pyNastran stores blank as 1e8); PBEAM K1/K2 blank means 1.0
(Remark 12: "their default values of 1.0 approximate the effects of shear
deformation"); 0.0 means no shear flexibility on both cards.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["beam_section"]

#: pyNastran's value for a blank PBAR K1/K2 (infinite shear stiffness).
_PBAR_BLANK_K = 1e8


def _shear_factor(k: Any, blank_rigid: bool) -> float:
    """A K1/K2 field as a shear factor; 0 for no shear flexibility."""
    if k is None:
        return 0.0
    k = float(k)
    if blank_rigid and k >= _PBAR_BLANK_K:
        return 0.0
    if k < 0.0:
        raise InputError(f"shear factor {k:g} must be >= 0")
    return k


def beam_section(prop, reader) -> dict[str, Any]:
    """Section properties of a PBAR, PBEAM, PBARL or PBEAML (constant section).

    Parameters
    ----------
    prop : pyNastran property card
    reader : CardReader
        For notes.

    Returns
    -------
    dict
        ``A``, ``I1``, ``I2``, ``I12``, ``J``, ``NSM`` (floats) and ``K``
        (tuple of the two shear factors, 0 for none).

    Raises
    ------
    InputError
        Tapered sections, PBEAM fields with no counterpart here, unknown types.
    """
    where = f"{prop.type} {prop.pid}"
    if prop.type in ("PBARL", "PBEAML"):
        raise InputError(f"{where}: cross-section properties are not supported yet")
    names = {"A": "A", "I1": "i1", "I2": "i2", "I12": "i12", "J": "j", "NSM": "nsm"}
    raw = {key: np.atleast_1d(np.asarray(getattr(prop, a), dtype=float))
           for key, a in names.items()}
    if any(np.ptp(x) != 0 for x in raw.values()):
        raise InputError(f"{where}: tapered sections are not supported")
    out: dict[str, Any] = {key: float(x[0]) for key, x in raw.items()}
    if prop.type == "PBAR":
        out["K"] = tuple(_shear_factor(k, True) for k in (prop.k1, prop.k2))
    else:
        extra = {f: getattr(prop, f) or 0.0 for f in ("nsia", "nsib", "cwa", "cwb", "m1a",
                                                      "m2a", "m1b", "m2b", "n1a", "n2a",
                                                      "n1b", "n2b", "s1", "s2")}
        given = sorted(f.upper() for f, x in extra.items() if x != 0.0)
        if given:
            raise InputError(f"{where}: fields {', '.join(given)} are not supported")
        out["K"] = tuple(_shear_factor(k, False) for k in (prop.k1, prop.k2))
    return out
