"""Mode-shape figures of an update report: each paired test mode against its model mode.

Plain arrays in, one PNG out (matplotlib's object API on an Agg canvas, as in
:mod:`bayesupdate.report.plots`).  With node coordinates, every panel draws the
structure undeformed (grey), deformed in the model mode (blue lines, the model's
translations at every node) and, at the sensors, the test shape (red dots) beside
the model's own value at the same DOFs (blue rings): the model mode is scaled to the
test by the modal scale factor α = φ_mᵀφ_t / φ_mᵀφ_m at the sensors, and both are
amplified alike for the drawing.  Each panel's view is chosen from the undeformed and
that mode's deformed coordinates (:func:`bayesupdate.report.view.structure_view`), so
that a beam deflecting out of its line is seen in the plane it deflects in.  Without
coordinates each panel plots the shape components per sensor DOF.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .plots import new_figure, save_figure

__all__ = ["ShapeGeometry", "mode_shape_plot", "scale_to_test"]

_TEST, _MODEL = "#c0504d", "#1f5fa8"
_TRANSLATIONS = {"ux": 0, "uy": 1, "uz": 2}


def scale_to_test(model_at_sensors: np.ndarray, test: np.ndarray) -> float:
    """The modal scale factor α minimizing ‖α φ_m − φ_t‖ (sign included).

    Parameters
    ----------
    model_at_sensors, test : ndarray, shape (n_meas,)
    """
    m = np.asarray(model_at_sensors, dtype=float)
    den = float(m @ m)
    return float(m @ np.asarray(test, dtype=float)) / den if den > 0 else 1.0


def _translations(dof_pairs: Sequence[tuple[int, str]], column: np.ndarray,
                  keep: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """{node: (3,) translation} of a shape vector over the DOFs ``dof_pairs``."""
    out: dict[int, np.ndarray] = {}
    for k, (node, label) in enumerate(dof_pairs):
        if label in _TRANSLATIONS and (keep is None or keep[k]):
            out.setdefault(int(node), np.zeros(3))[_TRANSLATIONS[label]] = column[k]
    return out


@dataclass(frozen=True)
class ShapeGeometry:
    """The structure a mode-shape figure is drawn on.

    Attributes
    ----------
    dof_pairs : sequence of (node, label), length n_dof
        The model's DOFs (``(12, "uz")``); translations are drawn.
    nodes : mapping of int to ndarray (3,)
        Node coordinates.
    segments : sequence of (int, int)
        Element end nodes.
    length_unit : str or None
        For the axis labels.
    """

    dof_pairs: Sequence[tuple[int, str]]
    nodes: Mapping[int, np.ndarray]
    segments: Sequence[tuple[int, int]] = ()
    length_unit: str | None = None


def mode_shape_plot(
    test_shapes: np.ndarray,
    model_shapes: np.ndarray,
    sensor_dofs: np.ndarray,
    titles: Sequence[str],
    path: str | os.PathLike,
    *,
    geometry: ShapeGeometry | None = None,
    ncols: int = 3,
) -> str:
    """Test against model mode shapes, one panel per paired mode.

    Parameters
    ----------
    test_shapes : ndarray, shape (n_meas, n_panels)
        The test shapes at the sensor DOFs.
    model_shapes : ndarray, shape (n_dof, n_panels)
        The paired model modes over all model DOFs (any scale and sign).
    sensor_dofs : ndarray of int, shape (n_meas,)
        Model DOF index of each sensor.
    titles : sequence of str
        One per panel (mode numbers, frequencies, MAC).
    path : path-like
        Output PNG.
    geometry : ShapeGeometry, optional
        With node coordinates and translational DOFs the panels are drawn on
        the structure; without, per sensor DOF.
    ncols : int
        Panels per row.

    Returns
    -------
    str
    """
    test_shapes = np.asarray(test_shapes, dtype=float).reshape(len(sensor_dofs), -1)
    model_shapes = np.asarray(model_shapes, dtype=float)
    sensor_dofs = np.asarray(sensor_dofs, dtype=int)
    n = test_shapes.shape[1]
    alphas = [scale_to_test(model_shapes[sensor_dofs, j], test_shapes[:, j]) for j in range(n)]
    scaled = model_shapes * np.array(alphas)[None, :]
    ncols = max(1, min(ncols, n))
    nrows = int(np.ceil(n / ncols)) if n else 1
    if geometry is not None and geometry.nodes and any(
            lab in _TRANSLATIONS for _, lab in geometry.dof_pairs):
        return _on_geometry(test_shapes, scaled, sensor_dofs, titles, path, geometry,
                            (nrows, ncols))
    fig = new_figure(3.6 * ncols, 2.8 * nrows + 0.4)
    fig.set_layout_engine("constrained")
    x = np.arange(1, len(sensor_dofs) + 1)
    for j in range(n):
        ax = fig.add_subplot(nrows, ncols, j + 1)
        ax.plot(x, scaled[sensor_dofs, j], "-", color=_MODEL, lw=1.2, label="model (scaled)")
        ax.plot(x, test_shapes[:, j], "o", color=_TEST, ms=3.5, label="test")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_title(titles[j], fontsize=8)
        ax.set_xlabel("sensor DOF", fontsize=8)
        ax.tick_params(labelsize=7)
        if j == 0:
            ax.legend(fontsize=7)
    return save_figure(fig, path)


def _on_geometry(test_shapes: np.ndarray, scaled: np.ndarray, sensor_dofs: np.ndarray,
                 titles: Sequence[str], path: str | os.PathLike, geometry: ShapeGeometry,
                 grid: tuple[int, int]) -> str:
    """The panels drawn on the structure (``grid``: rows, columns); the saved path."""
    from .view import member_segments, structure_view

    dof_pairs, nodes, segments = geometry.dof_pairs, geometry.nodes, geometry.segments
    length_unit, (nrows, ncols) = geometry.length_unit, grid

    ids = sorted(nodes)
    xyz = np.array([nodes[k] for k in ids], dtype=float).reshape(-1, 3)
    size = float(np.max(np.ptp(xyz, axis=0))) if len(xyz) else 1.0
    size = size or 1.0
    n = test_shapes.shape[1]
    measured = np.zeros(len(dof_pairs), dtype=bool)
    measured[sensor_dofs] = True
    panels = []
    for j in range(n):
        model = _translations(dof_pairs, scaled[:, j])
        full = np.zeros(len(dof_pairs))
        full[sensor_dofs] = test_shapes[:, j]
        test = _translations(dof_pairs, full, keep=measured)
        at_sensors = _translations(dof_pairs, scaled[:, j], keep=measured)
        peak = max([float(np.abs(v).max()) for v in model.values()] + [1e-300])
        panels.append((model, test, at_sensors, 0.12 * size / peak))
    # each panel in its own view: the plane a mode deflects in, else isometric 3-D
    views = [structure_view(np.vstack([xyz] + [nodes[k] + s * d[k] for k in d if k in nodes]),
                            length_unit) for d, _, _, s in panels]
    tall = any(v.three_d for v in views)
    fig = new_figure(3.8 * ncols, (3.6 if tall else 2.9) * nrows + 0.5)
    fig.set_layout_engine("constrained")
    segs, _ = member_segments(nodes, list(enumerate(segments)))
    ends = list(segments)
    for j, ((model, test, at_sensors, s), view) in enumerate(zip(panels, views)):
        ax = view.add_axes(fig, nrows, ncols, j + 1)
        view.lines(ax, segs, colors="0.75", linewidths=0.8)
        moved = {k: nodes[k] + s * model.get(k, np.zeros(3)) for k in nodes}
        dsegs, _ = member_segments(moved, list(enumerate(ends)))
        view.lines(ax, dsegs, colors=_MODEL, linewidths=1.4)
        keys = [k for k in test if k in nodes]
        if keys:
            view.scatter(ax, np.array([nodes[k] + s * at_sensors[k] for k in keys]),
                         facecolors="none", edgecolors=_MODEL, s=28, linewidths=0.9)
            view.scatter(ax, np.array([nodes[k] + s * test[k] for k in keys]), color=_TEST,
                         s=10, zorder=3)
        view.fit(ax, np.vstack([xyz, *moved.values()]))
        ax.set_title(titles[j], fontsize=8)
    fig.suptitle("Mode shapes: model (blue lines, rings at the sensors) against test (red "
                 "dots), model scaled to the test", fontsize=9)
    return save_figure(fig, path)
