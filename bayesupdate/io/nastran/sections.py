"""Beam section properties of PBAR, PBEAM and their cross-section forms PBARL, PBEAML.

:func:`beam_section` returns A, I1, I2, I12, J, NSM and the shear factors
(K1, K2) of a property card, in element axes (NASTRAN: y vertical in the
section figures, z horizontal; I1 = ∫y² dA bends in plane 1, I2 = ∫z² dA,
I12 = ∫yz dA, all about the centroid).

PBARL/PBEAML (GROUP MSCBML0) for the types BAR, ROD, TUBE, I, BOX, CHAN, T,
L, with DIMi as in the QRG figures (DIM1 a width along z, DIM2 a height along
y): A, I1, I2 and I12 are those of the exact composite of rectangles (circles
for ROD, TUBE), which is what the beam library's formulas give; J is the
library's: exact for ROD and TUBE, Roark's rectangle a c³ (1/3 − 0.21 (c/a)(1
− c⁴/(12 a⁴))) for BAR, Bredt's single cell 2 t1 t2 (b − t2)² (h − t1)² /
(b t2 + h t1 − t2² − t1²) for BOX, and Σ b t³/3 over the wall centre lines for
I, CHAN, T, L (NX Nastran Element Library Reference, PBARL section properties).
No shear factors are derived (K1 = K2 = 0: Euler–Bernoulli).  MSC Nastran
2021 and later compute J, K1 and K2 by a finite element section analysis
unless ``MDLPRM,TWBRBML,1``; every deck with PBARL/PBEAML says so in its notes.

Shear factors (MSC QRG): PBAR K1/K2 blank means no transverse shear
flexibility (the reader stores blank as 1e8, as pyNastran does); PBEAM K1/K2 blank means 1.0
(Remark 12: "their default values of 1.0 approximate the effects of shear
deformation"); 0.0 means no shear flexibility on both cards.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...errors import InputError

__all__ = ["SECTION_TYPES", "beam_section", "section_properties"]

#: The reader's value for a blank PBAR K1/K2 (infinite shear stiffness).
_PBAR_BLANK_K = 1e8
#: PBARL/PBEAML section types and their number of DIMi.
SECTION_TYPES = {"ROD": 1, "TUBE": 2, "BAR": 2, "BOX": 4, "I": 6, "CHAN": 4, "T": 4, "L": 4}


def _rectangles(parts: list[tuple[float, float, float, float]]) -> tuple[float, ...]:
    """A, I1 = ∫(y − ȳ)², I2 = ∫(z − z̄)², I12 = ∫(y − ȳ)(z − z̄) of rectangles.

    Each part is (width along z, height along y, centre z, centre y).
    """
    A = sum(w * h for w, h, _, _ in parts)
    yc = sum(w * h * y for w, h, _, y in parts) / A
    zc = sum(w * h * z for w, h, z, _ in parts) / A
    i1 = sum(w * h**3 / 12 + w * h * (y - yc) ** 2 for w, h, _, y in parts)
    i2 = sum(h * w**3 / 12 + w * h * (z - zc) ** 2 for w, h, z, _ in parts)
    i12 = sum(w * h * (y - yc) * (z - zc) for w, h, z, y in parts)
    return A, i1, i2, i12


def section_properties(kind: str, dims: list[float]) -> tuple[float, float, float, float, float]:
    """A, I1, I2, I12, J of a PBARL/PBEAML section (see the module docstring).

    Raises
    ------
    InputError
        An unknown type, a wrong number of dimensions, or dimensions that do not
        make the shape (a wall thicker than the section).
    """
    if kind not in SECTION_TYPES:
        raise InputError(f"section type {kind} is not supported (one of "
                         f"{', '.join(SECTION_TYPES)})")
    if len(dims) != SECTION_TYPES[kind] or not all(np.isfinite(d) and d > 0 for d in dims):
        raise InputError(f"section {kind} needs {SECTION_TYPES[kind]} positive dimensions, "
                         f"got {dims}")
    if kind == "ROD":
        (r,) = dims
        i = np.pi * r**4 / 4
        return np.pi * r * r, i, i, 0.0, 2 * i
    if kind == "TUBE":
        ro, ri = dims
        if not ri < ro:
            raise InputError(f"TUBE: inner radius DIM2 = {ri} must be below DIM1 = {ro}")
        i = np.pi * (ro**4 - ri**4) / 4
        return np.pi * (ro**2 - ri**2), i, i, 0.0, 2 * i
    if kind == "BAR":
        b, h = dims
        a, c = max(b, h), min(b, h)
        j = a * c**3 * (1 / 3 - 0.21 * c / a * (1 - c**4 / (12 * a**4)))
        return b * h, b * h**3 / 12, h * b**3 / 12, 0.0, j
    if kind == "BOX":
        b, h, t1, t2 = dims
        bi, hi = b - 2 * t2, h - 2 * t1
        if bi <= 0 or hi <= 0:
            raise InputError(f"BOX: walls DIM3 = {t1}, DIM4 = {t2} leave no cell in {b} x {h}")
        j = 2 * t2 * t1 * (b - t2) ** 2 * (h - t1) ** 2 / (b * t2 + h * t1 - t2**2 - t1**2)
        return b * h - bi * hi, (b * h**3 - bi * hi**3) / 12, (h * b**3 - hi * bi**3) / 12, 0.0, j
    if kind == "I":
        h, a, b, tw, ta, tb = dims
        hw = h - ta - tb
        if hw <= 0 or tw > min(a, b):
            raise InputError(f"I: flanges DIM5 + DIM6 = {ta + tb} must be below DIM1 = {h}, "
                             "the web DIM4 narrower than the flanges")
        parts = [(a, ta, 0.0, ta / 2), (tw, hw, 0.0, ta + hw / 2), (b, tb, 0.0, h - tb / 2)]
        j = (b * tb**3 + a * ta**3 + (h - (ta + tb) / 2) * tw**3) / 3
    elif kind == "CHAN":
        b, h, tw, tf = dims
        if b <= tw or h <= 2 * tf:
            raise InputError(f"CHAN: web DIM3 = {tw} and flanges DIM4 = {tf} do not fit {b} x {h}")
        parts = [(tw, h, tw / 2, h / 2), (b - tw, tf, (b + tw) / 2, tf / 2),
                 (b - tw, tf, (b + tw) / 2, h - tf / 2)]
        j = (2 * (b - tw / 2) * tf**3 + (h - tf) * tw**3) / 3
    elif kind == "T":
        b, h, tf, tw = dims
        if h <= tf or b < tw:
            raise InputError(f"T: flange DIM3 = {tf} and web DIM4 = {tw} do not fit {b} x {h}")
        parts = [(b, tf, 0.0, h - tf / 2), (tw, h - tf, 0.0, (h - tf) / 2)]
        j = (b * tf**3 + (h - tf / 2) * tw**3) / 3
    else:  # L
        b, h, t1, t2 = dims
        if b <= t2 or h <= t1:
            raise InputError(f"L: legs DIM3 = {t1}, DIM4 = {t2} do not fit {b} x {h}")
        parts = [(b, t1, b / 2, t1 / 2), (t2, h - t1, t2 / 2, t1 + (h - t1) / 2)]
        j = ((b - t2 / 2) * t1**3 + (h - t1 / 2) * t2**3) / 3
    A, i1, i2, i12 = _rectangles(parts)
    return A, i1, i2, i12, j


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
    prop : Entry
        A PBAR, PBEAM, PBARL or PBEAML entry (:mod:`.entries`).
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
        if str(prop.group).strip().upper() != "MSCBML0":
            raise InputError(f"{where}: GROUP {prop.group} is not supported (MSCBML0 only)")
        dims = np.atleast_2d(np.asarray(prop.dim, dtype=float))
        nsm = np.atleast_1d(np.asarray(prop.nsm, dtype=float))
        if np.ptp(dims, axis=0).any() or np.ptp(nsm) != 0:
            raise InputError(f"{where}: tapered sections are not supported")
        try:
            A, i1, i2, i12, j = section_properties(str(prop.beam_type).upper(),
                                                   [float(x) for x in dims[0]])
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        reader.note_once("PBARL/PBEAML: A, I1, I2, I12 of the exact section, J from the "
                         "beam library's thin-walled formulas, no shear factors (MSC Nastran "
                         ">= 2021 uses a finite element section analysis for J, K1, K2 unless "
                         "MDLPRM,TWBRBML,1)")
        return {"A": A, "I1": i1, "I2": i2, "I12": i12, "J": j, "NSM": float(nsm[0]),
                "K": (0.0, 0.0)}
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
