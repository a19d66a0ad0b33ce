"""NASTRAN coordinate systems CORD1R/C/S and CORD2R/C/S, resolved to basic.

A system has an origin and axes (rows i, j, k) in basic; a point in it is
rectangular (x, y, z), cylindrical (R, θ°, z) or spherical (R, θ°, φ°) (QRG
CORD2C/CORD2S: x = R cos θ, y = R sin θ; x = R sin θ cos φ, y = R sin θ sin φ,
z = R cos θ).  CORD2 points A (origin), B (on the z axis), C (in the x–z plane)
are given in the system RID; CORD1 points are grids.
"""

from __future__ import annotations

import numpy as np

from ...errors import InputError

__all__ = ["Coord", "local_to_rectangular"]


def local_to_rectangular(kind: str, xyz) -> np.ndarray:
    """A point in a system's own coordinates as rectangular coordinates in its axes.

    Parameters
    ----------
    kind : {"R", "C", "S"}
        Rectangular, cylindrical or spherical.
    xyz : (3,)
    """
    a, b, c = (float(v) for v in xyz)
    if kind == "R":
        return np.array([a, b, c])
    if kind == "C":
        t = np.radians(b)
        return np.array([a * np.cos(t), a * np.sin(t), c])
    t, p = np.radians(b), np.radians(c)
    return np.array([a * np.sin(t) * np.cos(p), a * np.sin(t) * np.sin(p), a * np.cos(t)])


class Coord:
    """A coordinate system card (CORD1x or CORD2x); usable once resolved.

    Attributes
    ----------
    type : str
        ``CORD2R``, ``CORD1C``, ... (``CORD2R`` for the basic system 0).
    cid : int
    rid : int
        CORD2: the system of A, B, C (0 basic).
    points : (3, 3) or None
        CORD2: A, B, C in RID.
    grids : tuple of int or None
        CORD1: G1, G2, G3.
    origin : (3,) ndarray
        In basic, once resolved.
    axes : (3, 3) ndarray
        Rows i, j, k in basic, once resolved.
    where : str
        ``file line N`` of the card.
    """

    __slots__ = ("type", "cid", "rid", "points", "grids", "origin", "axes", "where")

    def __init__(self, type: str, cid: int, *, rid: int = 0, points=None, grids=None,
                 where: str = "") -> None:
        self.type, self.cid, self.rid, self.where = type, cid, rid, where
        self.points = points
        self.grids = grids
        self.origin: np.ndarray | None = None
        self.axes: np.ndarray | None = None

    @classmethod
    def basic(cls) -> Coord:
        """The basic system, cid 0."""
        c = cls("CORD2R", 0)
        c.origin, c.axes = np.zeros(3), np.eye(3)
        return c

    @property
    def kind(self) -> str:
        """``R``, ``C`` or ``S``."""
        return self.type[-1]

    def beta(self) -> np.ndarray:
        """The axes, rows i, j, k in basic (3, 3)."""
        return self.axes

    def transform_node_to_global(self, xyz) -> np.ndarray:
        """A point given in this system, in basic coordinates (3,)."""
        return self.origin + local_to_rectangular(self.kind, xyz) @ self.axes

    def set_from_points(self, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
        """Origin and axes from A (origin), B (on z) and C (in the x–z plane), in basic."""
        k = b - a
        nk = np.linalg.norm(k)
        e = c - a
        j = np.cross(k, e)
        nj = np.linalg.norm(j)
        if nk == 0.0 or nj <= 1e-12 * nk * max(np.linalg.norm(e), 1e-300):
            raise InputError(f"{self.where}: {self.type} {self.cid}: points A, B, C are "
                             "coincident or collinear")
        k = k / nk
        j = j / nj
        self.origin = a
        self.axes = np.array([np.cross(j, k), j, k])
