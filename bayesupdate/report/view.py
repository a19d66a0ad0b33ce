"""How a structure is drawn: the plane it lies in, else an isometric 3-D view.

Every figure on the geometry (the update's residual indicator, discovery's residual
map, the mode shapes) asks :func:`structure_view` for the view of its node
coordinates and draws through it, so that no member collapses to a point: a
structure whose nodes lie in a coordinate plane (or on a line) is drawn in that
plane, any other in an orthographic isometric view (elevation arctan(1/√2) ≈ 35.26°,
azimuth 45°), where no coordinate direction projects to a point.  Axis labels carry
the case's length unit when it gives one (``[units] length``), else none.

matplotlib is imported by the caller's figure; this module only needs its 3-D axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["ISO_AZIMUTH", "ISO_ELEVATION", "StructureView", "member_segments", "structure_view"]

#: The isometric view: every coordinate axis at the same angle to the screen.
ISO_ELEVATION = float(np.degrees(np.arctan(1.0 / np.sqrt(2.0))))
ISO_AZIMUTH = 45.0
#: A coordinate whose extent is below this fraction of the largest is flat.
FLAT = 1e-6


@dataclass(frozen=True)
class StructureView:
    """The coordinates a figure draws and how.

    Attributes
    ----------
    axes : tuple of int
        The coordinate indices drawn (0 x, 1 y, 2 z): two for a planar view, three for
        the isometric one.
    length_unit : str or None
        For the axis labels (``"x, mm"``); ``None``: plain ``"x"``.
    """

    axes: tuple[int, ...]
    length_unit: str | None = None

    @property
    def three_d(self) -> bool:
        """Whether the view is the isometric 3-D one."""
        return len(self.axes) == 3

    def coords(self, points: np.ndarray) -> np.ndarray:
        """The drawn coordinates of ``points`` (..., 3): shape (..., 2) or (..., 3)."""
        return np.asarray(points, dtype=float)[..., list(self.axes)]

    def screen(self, points: np.ndarray) -> np.ndarray:
        """Where ``points`` (..., 3) land on the page (..., 2), for checks of a view.

        The planar view's two coordinates, or the orthographic isometric projection.
        """
        p = self.coords(points)
        if not self.three_d:
            return p
        az, el = np.radians(ISO_AZIMUTH), np.radians(ISO_ELEVATION)
        right = np.array([-np.sin(az), np.cos(az), 0.0])
        up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        return np.stack([p @ right, p @ up], axis=-1)

    def label(self, name: str) -> str:
        """An axis label: the coordinate name, with the unit when known."""
        return f"{name}, {self.length_unit}" if self.length_unit else name

    def add_axes(self, fig, *args, **kwargs):
        """A subplot of ``fig`` for this view (3-D and isometric where needed), labelled."""
        if self.three_d:
            ax = fig.add_subplot(*args, projection="3d", proj_type="ortho", **kwargs)
            ax.view_init(elev=ISO_ELEVATION, azim=ISO_AZIMUTH)
        else:
            ax = fig.add_subplot(*args, **kwargs)
        names = [self.label("xyz"[k]) for k in self.axes]
        ax.set_xlabel(names[0], fontsize=8)
        ax.set_ylabel(names[1], fontsize=8)
        if self.three_d:
            ax.set_zlabel(names[2], fontsize=8)
        ax.tick_params(labelsize=7)
        if self.three_d:  # fewer ticks: a flat box's labels would run together
            ax.locator_params(nbins=4)
        return ax

    def fit(self, ax, points: np.ndarray) -> None:
        """Limits (and, in 3-D, the box) that show ``points`` at equal scales."""
        p = self.coords(np.asarray(points, dtype=float).reshape(-1, 3))
        if not p.size:
            return
        lo, hi = p.min(axis=0), p.max(axis=0)
        span = float(np.max(hi - lo)) or 1.0
        pad = 0.06 * span
        if self.three_d:
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) + pad
            ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
            ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
            ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
            ax.set_box_aspect(tuple(2.0 * half))
        else:
            ax.update_datalim(p)
            ax.margins(0.06)
            ax.autoscale_view()
            ax.set_aspect("equal", adjustable="datalim")

    def lines(self, ax, segments: np.ndarray, **kwargs):
        """Draw segments (n, 2, 3) as one collection; returns it (colour it with set_array)."""
        segs = self.coords(np.asarray(segments, dtype=float).reshape(-1, 2, 3))
        if self.three_d:
            from mpl_toolkits.mplot3d.art3d import Line3DCollection

            lc = Line3DCollection(segs, **kwargs)
            ax.add_collection3d(lc)
        else:
            from matplotlib.collections import LineCollection

            lc = LineCollection(segs, **kwargs)
            ax.add_collection(lc)
        return lc

    def scatter(self, ax, points: np.ndarray, **kwargs):
        """Scatter points (n, 3) in the view."""
        p = self.coords(np.asarray(points, dtype=float).reshape(-1, 3))
        return ax.scatter(*p.T, **kwargs)


def structure_view(xyz: np.ndarray, length_unit: str | None = None) -> StructureView:
    """The view of a structure with node coordinates ``xyz``.

    Parameters
    ----------
    xyz : ndarray, shape (n_nodes, 3)
        Node coordinates.
    length_unit : str or None
        The case's length unit, for the axis labels.

    Returns
    -------
    StructureView
        Planar (the two coordinates of largest extent) when the third extent is
        below :data:`FLAT` times the largest, else the isometric 3-D view.
    """
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    span = np.ptp(xyz, axis=0) if len(xyz) else np.array([1.0, 1.0, 0.0])
    order = np.argsort(-span, kind="stable")
    if span[order[2]] <= FLAT * max(float(span[order[0]]), 1e-300):
        return StructureView(tuple(sorted(int(k) for k in order[:2])), length_unit)
    return StructureView((0, 1, 2), length_unit)


def member_segments(nodes, elements: Sequence) -> tuple[np.ndarray, list[int]]:
    """Two-node elements of distinct end points as segments (n, 2, 3) and their element ids.

    Parameters
    ----------
    nodes : mapping of int to ndarray (3,)
    elements : sequence of (element id, (node 1, node 2, ...))
    """
    segs, ids = [], []
    for eid, ends in elements:
        if len(ends) == 2 and ends[0] in nodes and ends[1] in nodes:
            p, q = np.asarray(nodes[ends[0]], float), np.asarray(nodes[ends[1]], float)
            if np.linalg.norm(q - p) > 0:
                segs.append([p, q])
                ids.append(eid)
    return np.array(segs, dtype=float).reshape(-1, 2, 3), ids
