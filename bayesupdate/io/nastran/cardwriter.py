"""Writing bulk data entries: fields that fit 8 or 16 columns, small and large field cards.

:func:`format_real` gives the most precise text of a real number that fits a
field (NASTRAN's compact exponent ``1.5-7`` where it saves columns; the
shortest exact text when one fits).  :class:`BulkWriter` collects the cards of
a new deck through ``add_*`` methods with pyNastran's signatures (which the
element writers of :mod:`.writers` were written against; PBAR and PBEAM take
their section as one :class:`BeamSection`) and writes the deck.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from .bulk import parse_real

__all__ = ["BeamSection", "BulkWriter", "card_lines", "format_field", "format_real",
           "write_text_atomic"]


@dataclass(frozen=True)
class BeamSection:
    """The section of a PBAR or PBEAM, constant along the element (model units).

    Parameters
    ----------
    area : float
        Cross-section area A, length².
    i1, i2 : float
        Area moments of inertia I1 (bending in plane 1) and I2 (plane 2), length⁴.
    i12 : float
        Product of inertia I12, length⁴.
    j : float
        Torsion constant J, length⁴.
    nsm : float
        Non-structural mass per unit length, mass/length.
    """

    area: float = 0.0
    i1: float = 0.0
    i2: float = 0.0
    i12: float = 0.0
    j: float = 0.0
    nsm: float = 0.0


def _compact(text: str) -> str:
    """Python's float text in NASTRAN's shortest form: ``.5``, ``1.-5``, ``100.``."""
    mantissa, _, exponent = text.lower().partition("e")
    if "." not in mantissa:
        mantissa += "."
    mantissa = mantissa.rstrip("0") if not mantissa.endswith(".") else mantissa
    if mantissa.startswith("0."):
        mantissa = mantissa[1:]
    elif mantissa.startswith("-0."):
        mantissa = "-" + mantissa[2:]
    if mantissa in (".", "-."):
        mantissa = "0."
    if not exponent:
        return mantissa
    sign = "-" if exponent.startswith("-") else "+"
    return f"{mantissa}{sign}{int(exponent.lstrip('+-'))}"


def format_real(value: float, width: int = 16) -> str:
    """The most precise text of ``value`` in ``width`` columns (exact when one fits).

    Parameters
    ----------
    value : float
        Finite.
    width : int
        8 (small field) or 16 (large field).

    Returns
    -------
    str
        Always with a decimal point, so that it reads back as a real.
    """
    value = float(value)
    if not np.isfinite(value):
        raise InputError(f"cannot write the non-finite value {value!r} to bulk data")
    if value == 0.0:
        return "0."
    exact = _compact(repr(value))
    if len(exact) <= width:
        return exact
    for digits in range(16, 0, -1):
        options = [_compact(f"{value:.{digits}g}"), _compact(f"{value:.{digits - 1}e}")]
        fitting = [t for t in options if len(t) <= width]
        if fitting:
            return min(fitting, key=len)
    raise InputError(f"cannot write {value!r} in {width} columns")


def fits_exactly(value: float, width: int) -> bool:
    """Whether ``value`` has an exact text of at most ``width`` columns."""
    text = format_real(value, width)
    return parse_real(text) == float(value)


def format_field(value: Any, width: int) -> str:
    """A field's text: blank for None, an int, a real (:func:`format_real`) or a name."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError("a bulk data field cannot be a bool")
    if isinstance(value, (int, np.integer)):
        text = str(int(value))
    elif isinstance(value, (float, np.floating)):
        text = format_real(float(value), width)
    else:
        text = str(value)
    if len(text) > width:
        raise InputError(f"the field {text!r} does not fit {width} columns")
    return text


def card_lines(fields: Sequence[Any], large: bool | None = None) -> list[str]:
    """The lines of a card: ``fields[0]`` the name, then the data fields.

    Parameters
    ----------
    fields : sequence
        Name and field values (None blank; text already formatted is kept).
    large : bool, optional
        Large field (16 columns); default: small field when every value fits 8
        columns exactly, else large.

    Returns
    -------
    list of str
    """
    name, data = str(fields[0]), list(fields[1:])
    while data and data[-1] is None:
        data.pop()
    if large is None:
        large = not all(_fits_small(v) for v in data)
    width, per_line = (16, 4) if large else (8, 8)
    texts = [format_field(v, width) for v in data]
    lines = []
    for start in range(0, max(len(texts), 1), per_line):
        chunk = texts[start:start + per_line]
        head = (name + ("*" if large else "")) if start == 0 else ("*" if large else "+")
        body = "".join(t.ljust(width) if _is_name(t) else t.rjust(width) for t in chunk)
        lines.append((head.ljust(8) + body).rstrip())
    return lines


def _is_name(text: str) -> bool:
    return bool(text) and text[0].isalpha()


def _fits_small(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, (float, np.floating)):
        return fits_exactly(float(value), 8)
    return len(str(value)) <= 8


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and :func:`os.replace`.

    The file gets the ordinary mode of a new file (0666 less the umask), not the
    0600 of a temporary file.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror})") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def _vec(values: Any, n: int = 3) -> list:
    out = [None if v is None else float(v) for v in (values if values is not None else [])]
    return out + [None] * (n - len(out))


class BulkWriter:
    """The cards of a new deck, added by kind and written sorted by kind and id.

    The ``add_*`` methods take pyNastran's arguments for the cards bayesupdate
    writes (:mod:`.writers`, and element writers registered from outside), but
    for the section of :meth:`add_pbar` and :meth:`add_pbeam`, a :class:`BeamSection`.
    """

    #: Order of the card groups in the written deck, with their comment headers.
    GROUPS = ("PARAMS", "NODES", "ELEMENTS", "RIGID ELEMENTS", "MASSES", "PROPERTIES",
              "MATERIALS", "COORDS", "SPCs", "METHODS")

    def __init__(self) -> None:
        self.cards: dict[str, list[tuple[Any, list[str]]]] = {g: [] for g in self.GROUPS}

    def add_card(self, group: str, key: Any, fields: Sequence[Any], comment: str = "",
                 large: bool | None = None) -> None:
        """Add a card (fields with the name first) to a group, sorted there by ``key``."""
        lines = [f"$ {line}" for line in comment.splitlines()] if comment else []
        self.cards[group].append((key, lines + card_lines(fields, large)))

    def lines(self) -> list[str]:
        """Every card, group by group."""
        out = []
        for group in self.GROUPS:
            cards = sorted(self.cards[group], key=lambda c: c[0])
            if cards:
                out.append(f"${group}")
                for _, lines in cards:
                    out.extend(lines)
        return out

    def write(self, path: Path, executive: Sequence[str], case_control: Sequence[str]) -> Path:
        """Write the deck: executive control, CEND, case control, BEGIN BULK, cards, ENDDATA."""
        text = "\n".join(["$ written by bayesupdate", *executive, "CEND", *case_control,
                          "BEGIN BULK", *self.lines(), "ENDDATA"]) + "\n"
        return write_text_atomic(path, text)

    # ------------------------------------------------- cards (pyNastran signatures)
    def add_param(self, key: str, values: Sequence[Any]) -> None:
        """PARAM,key,values."""
        self.add_card("PARAMS", key, ["PARAM", key, *values])

    def add_grid(self, nid: int, xyz: Sequence[float], cp: int = 0, cd: int = 0,
                 ps: str = "", seid: int = 0) -> None:
        """GRID ID CP X1 X2 X3 CD PS SEID."""
        self.add_card("NODES", nid, ["GRID", nid, cp or None, *_vec(xyz), cd or None,
                                     ps or None, seid or None], large=True)

    def add_mat1(self, mid: int, E: float | None, G: float | None, nu: float | None,  # noqa: N803
                 rho: float = 0.0, comment: str = "") -> None:
        """MAT1 MID E G NU RHO."""
        self.add_card("MATERIALS", mid, ["MAT1", mid, _f(E), _f(G), _f(nu), _f(rho)], comment)

    def add_prod(self, pid: int, mid: int, A: float, j: float = 0.0, c: float = 0.0,  # noqa: N803
                 nsm: float = 0.0, comment: str = "") -> None:
        """PROD PID MID A J C NSM."""
        self.add_card("PROPERTIES", pid, ["PROD", pid, mid, float(A), _f(j), _f(c), _f(nsm)],
                      comment)

    def add_crod(self, eid: int, pid: int, nids: Sequence[int]) -> None:
        """CROD EID PID G1 G2."""
        self.add_card("ELEMENTS", eid, ["CROD", eid, pid, *nids])

    def add_pbar(self, pid: int, mid: int, section: BeamSection, k1: float | None = None,
                 k2: float | None = None, comment: str = "") -> None:
        """PBAR PID MID A I1 I2 J NSM; (stress points); K1 K2 I12 (K blank: rigid in shear)."""
        s = section
        shear = [_f(k1), _f(k2), _f(s.i12)]
        self.add_card("PROPERTIES", pid, ["PBAR", pid, mid, _f(s.area), _f(s.i1), _f(s.i2),
                                          _f(s.j), _f(s.nsm), None, *([None] * 8 if any(
                                              v is not None for v in shear) else []), *shear],
                      comment)

    def add_pbeam(self, pid: int, mid: int, section: BeamSection, k1: float = 1.0,
                  k2: float = 1.0, comment: str = "") -> None:
        """PBEAM of one station (end A), a constant section: PID MID A I1 I2 I12 J NSM; K1 K2."""
        s = section
        fields = ["PBEAM", pid, mid, float(s.area), _f(s.i1), _f(s.i2), _f(s.i12), _f(s.j),
                  _f(s.nsm)]
        fields += [None] * 8 + [float(k1), float(k2)]
        self.add_card("PROPERTIES", pid, fields, comment)

    def _line_element(self, name: str, eid: int, pid: int, nids: Sequence[int],
                      x: Sequence[float] | None, g0: int | None) -> None:
        orient = [g0, None, None] if g0 is not None else [float(v) for v in x]
        self.add_card("ELEMENTS", eid, [name, eid, pid, *nids, *orient])

    def add_cbar(self, eid: int, pid: int, nids: Sequence[int], x: Sequence[float] | None,
                 g0: int | None) -> None:
        """CBAR EID PID GA GB X1 X2 X3 (or G0)."""
        self._line_element("CBAR", eid, pid, nids, x, g0)

    def add_cbeam(self, eid: int, pid: int, nids: Sequence[int], x: Sequence[float] | None,
                  g0: int | None) -> None:
        """CBEAM EID PID GA GB X1 X2 X3 (or G0)."""
        self._line_element("CBEAM", eid, pid, nids, x, g0)

    def add_pbush(self, pid: int, k: Sequence[float], b: Sequence[float],
                  ge: Sequence[float], comment: str = "") -> None:
        """PBUSH PID K K1..K6 (B, GE lines when given)."""
        fields: list[Any] = ["PBUSH", pid]
        for name, values in (("K", k), ("B", b), ("GE", ge)):
            if values:
                if len(fields) > 2:
                    fields.append(None)
                fields += [name, *[_f(v) for v in values], *[None] * (6 - len(values))]
        self.add_card("PROPERTIES", pid, fields, comment)

    def add_cbush(self, eid: int, pid: int, nids: Sequence[int | None], x: Any, g0: Any,
                  cid: int | None = None) -> None:
        """CBUSH EID PID GA GB (GO/X1 X2 X3) CID."""
        orient = [g0, None, None] if g0 is not None else _vec(x)
        self.add_card("ELEMENTS", eid, ["CBUSH", eid, pid, *nids, *orient, cid])

    def add_celas2(self, eid: int, k: float, nids: Sequence[int | None], c1: int = 0,
                   c2: int = 0, comment: str = "") -> None:
        """CELAS2 EID K G1 C1 G2 C2."""
        self.add_card("ELEMENTS", eid, ["CELAS2", eid, float(k), nids[0], c1 or None,
                                        nids[1] if len(nids) > 1 else None, c2 or None],
                      comment)

    def add_cmass2(self, eid: int, mass: float, nids: Sequence[int | None], c1: int,
                   c2: int) -> None:
        """CMASS2 EID M G1 C1 G2 C2."""
        self.add_card("MASSES", eid, ["CMASS2", eid, float(mass), nids[0], c1 or None,
                                      nids[1] if len(nids) > 1 else None, c2 or None])

    def add_conm2(self, eid: int, nid: int, mass: float, cid: int = 0,
                  X: Sequence[float] | None = None, I: Sequence[float] | None = None,  # noqa: N803, E741
                  comment: str = "") -> None:
        """CONM2 EID G CID M X1 X2 X3; I11 I21 I22 I31 I32 I33."""
        fields = ["CONM2", eid, nid, cid or None, float(mass), *_vec(X), None, *_vec(I, 6)]
        self.add_card("MASSES", eid, [v if not (isinstance(v, float) and v == 0.0 and i > 4)
                                      else None for i, v in enumerate(fields)], comment)

    def add_rbe2(self, eid: int, gn: int, cm: str, Gmi: Sequence[int]) -> None:  # noqa: N803
        """RBE2 EID GN CM GM1 ..."""
        self.add_card("RIGID ELEMENTS", eid, ["RBE2", eid, gn, cm, *Gmi])

    def add_spc1(self, sid: int, components: str, nodes: Sequence[int]) -> None:
        """SPC1 SID C G1 ..."""
        self.add_card("SPCs", (sid, components, tuple(nodes)), ["SPC1", sid, components, *nodes])

    def add_eigrl(self, sid: int, v1: float | None = None, v2: float | None = None,
                  nd: int | None = None) -> None:
        """EIGRL SID V1 V2 ND."""
        self.add_card("METHODS", sid, ["EIGRL", sid, _f(v1), _f(v2), nd])

    def add_cord2r(self, cid: int, origin: Sequence[float], zaxis: Sequence[float],
                   xzplane: Sequence[float], rid: int = 0) -> None:
        """CORD2R CID RID A1 A2 A3 B1 B2 B3; C1 C2 C3 (origin, a point on z, one in x-z)."""
        self.add_card("COORDS", cid, ["CORD2R", cid, rid or None, *_vec(origin), *_vec(zaxis),
                                      *_vec(xzplane)], large=True)


def _f(value: Any) -> float | None:
    return None if value is None else float(value)
