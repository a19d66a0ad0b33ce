"""Figures of a missing-effect discovery (:mod:`bayesupdate.discovery.discover`).

* ``residual_map.png`` — the model drawn in the plane it lies in, else in an
  isometric 3-D view (:mod:`bayesupdate.report.view`), each two-node element a
  line coloured by its Eq. 7 residual indicator (share of Σ R̂²,
  :func:`bayesupdate.discovery.localize.localize`), before (step 0) and after
  (the last step); when a search was made, a third panel colours the elements
  by the score-test map of the first search (the largest log-evidence gain of a
  candidate on that element or its nodes), with the added effects marked.
* ``frequency_errors.png`` — 100 (f_model − f_test)/f_test per test mode for
  the model at its prior mean, after the step-0 update and after each added
  effect.

matplotlib is imported here only, with the Agg canvas (no display needed).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["Panel", "plot_discovery"]


class Panel(NamedTuple):
    """One panel of the map.

    Attributes
    ----------
    values : dict
        Element id → the value it is coloured by.
    title : str
    cmap : str
        A matplotlib colormap name.
    marks : sequence of (ndarray (3,), str)
        Points starred and labelled (the added effects).
    """

    values: dict
    title: str
    cmap: str
    marks: Sequence[tuple] = ()


def _draw(fig, index: int, n: int, view, geo, panel: Panel):
    """Panel ``index`` of ``n``: two-node elements coloured by its values, one-node ones as dots.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    index, n : int
        The panel's row (from 1) and the number of rows.
    view : StructureView
        The plane or the 3-D view (:func:`bayesupdate.report.view.structure_view`).
    geo : Geometry
        The model's nodes and elements.
    panel : Panel

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.colors import Normalize

    values, title, cmap, marks = panel

    from .view import member_segments

    elements = [(el.id, tuple(el.nodes)) for el in geo.elements.values()]
    segs, ids = member_segments(geo.nodes, elements)
    drawn = set(ids)
    pids = [eid for eid, ends in elements if eid not in drawn and ends and ends[0] in geo.nodes]
    pts = np.array([geo.nodes[dict(elements)[e][0]] for e in pids]).reshape(-1, 3)
    vals = np.array([values.get(e, np.nan) for e in ids], dtype=float)
    pvals = np.array([values.get(e, np.nan) for e in pids], dtype=float)
    finite = np.concatenate([vals, pvals])
    finite = finite[np.isfinite(finite)]
    top = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    norm = Normalize(0.0, top)
    ax = view.add_axes(fig, n, 1, index)
    lc = view.lines(ax, segs, cmap=cmap, norm=norm, linewidths=3.0)
    lc.set_array(np.nan_to_num(vals, nan=0.0))
    if pts.size:
        view.scatter(ax, pts, c=np.nan_to_num(pvals, nan=0.0), cmap=cmap, norm=norm, s=40,
                     edgecolors="k", linewidths=0.5, zorder=3)
    for xyz, text in marks:
        view.scatter(ax, np.asarray(xyz)[None, :], marker="*", color="k", s=140, zorder=4)
        ax.text(*view.coords(np.asarray(xyz)), f"  {text}", fontsize=7, color="k", zorder=4)
    view.fit(ax, np.array(list(geo.nodes.values())))
    ax.set_title(title, fontsize=9)
    fig.colorbar(lc, ax=ax, shrink=0.8)
    return ax


def _element_scores(result, geo) -> dict:
    smap = result.score_maps[0]
    out = dict(smap["element"])
    for el in geo.elements.values():
        node_best = max((smap["node"].get(n, -math.inf) for n in el.nodes), default=-math.inf)
        best = max(out.get(el.id, -math.inf), node_best)
        if np.isfinite(best):
            out[el.id] = max(best, 0.0)
    return out


def plot_discovery(result, out_dir: str | os.PathLike, *,
                   length_unit: str | None = None) -> list[Path]:
    """Write the figures of a :class:`~bayesupdate.discovery.discover.DiscoveryResult` in a folder.

    Parameters
    ----------
    result : DiscoveryResult
    out_dir : path-like
        Existing directory (``discover`` passes ``OUT/figures``, as ``update`` does).
    length_unit : str or None
        The case's length unit, for the map's axis labels (none when ``None``).

    Returns
    -------
    list of Path
        The files written (no map without model geometry).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import new_figure
    from .view import structure_view

    out_dir = Path(out_dir)
    written: list[Path] = []
    geo = result.states[0].model.geometry
    if geo is not None and hasattr(geo, "nodes") and geo.nodes:
        view = structure_view(np.array(list(geo.nodes.values())), length_unit)
        panels = [Panel(result.residual_maps[0].element, "Eq. 7 residual share, step 0",
                        "viridis"),
                  Panel(result.residual_maps[-1].element,
                        f"Eq. 7 residual share, step {len(result.residual_maps) - 1}", "viridis")]
        if result.score_maps:
            marks = []
            for s in result.found:
                c = s.candidate
                node = c.node if c.node is not None else (c.nodes[0] if c.nodes else None)
                if node is not None and node in geo.nodes:
                    marks.append((geo.nodes[node], f"{s.index}: {c.name}"))
            panels.append(Panel(_element_scores(result, geo),
                                "score test: best log-evidence gain (step 1)", "magma_r", marks))
        fig = new_figure(7.5, (4.6 if view.three_d else 3.2) * len(panels))
        fig.set_layout_engine("constrained")
        for k, panel in enumerate(panels, start=1):
            _draw(fig, k, len(panels), view, geo, panel)
        path = out_dir / "residual_map.png"
        fig.savefig(path, dpi=120, metadata={"Software": None})
        written.append(path)

    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    gaps = [result.nominal_gap, *result.gaps]
    # the effect each step added, kept or pruned later (then found is shorter than the steps)
    added = {s.index: s for s in [*result.found, *(p.step for p in result.pruned)]}
    for g in gaps:
        if g.step < 0:
            label = "prior mean"
        elif g.step == 0:
            label = "step 0 (updated)"
        else:
            step = added.get(g.step)
            label = f"step {g.step}" + (f": {step.candidate.name}" if step else "")
            if step is not None and step not in result.found:
                label += " (pruned)"
        modes = np.arange(1, len(g.diff_pct) + 1)
        ax.plot(modes, g.diff_pct, marker="o", ms=4, label=label)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("test mode")
    ax.set_ylabel("frequency error, %")
    ax.set_title("100 (f_model - f_test) / f_test per step", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out_dir / "frequency_errors.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(path)
    return written
