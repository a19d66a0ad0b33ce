"""Figures of a missing-effect discovery (:mod:`bayesupdate.discovery.discover`).

* ``residual_map.png`` — the model drawn in the plane of its two largest
  extents, each two-node element a line coloured by its Eq. 7 residual
  indicator (share of Σ R̂², :func:`bayesupdate.discovery.localize.localize`), before
  (step 0) and after (the last step); when a search was made, a third panel
  colours the elements by the score-test map of the first search (the largest
  log-evidence gain of a candidate on that element or its nodes), with the
  added effects marked.
* ``frequency_errors.png`` — 100 (f_model − f_test)/f_test per test mode for
  the model at its prior mean, after the step-0 update and after each added
  effect.

matplotlib is imported here only, with the Agg canvas (no display needed).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

__all__ = ["plot_discovery"]


def _plane(xyz: np.ndarray) -> tuple[int, int]:
    """Indices of the two coordinates of largest extent."""
    span = xyz.max(axis=0) - xyz.min(axis=0) if xyz.size else np.ones(3)
    a, b = np.argsort(-span)[:2]
    return int(min(a, b)), int(max(a, b))


def _segments(geo, axes: tuple[int, int]):
    segs, ids, points, point_ids = [], [], [], []
    for el in geo.elements.values():
        if len(el.nodes) == 2:
            p, q = geo.nodes[el.nodes[0]], geo.nodes[el.nodes[1]]
            if np.linalg.norm(q - p) > 0:
                segs.append([p[list(axes)], q[list(axes)]])
                ids.append(el.id)
                continue
        points.append(geo.nodes[el.nodes[0]][list(axes)])
        point_ids.append(el.id)
    return segs, ids, np.array(points).reshape(-1, 2), point_ids


def _draw(ax, geo, axes, values: dict, title: str, cmap, marks=()):
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    segs, ids, pts, pids = _segments(geo, axes)
    vals = np.array([values.get(e, np.nan) for e in ids], dtype=float)
    pvals = np.array([values.get(e, np.nan) for e in pids], dtype=float)
    finite = np.concatenate([vals, pvals])
    finite = finite[np.isfinite(finite)]
    top = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    norm = Normalize(0.0, top)
    lc = LineCollection(segs, cmap=cmap, norm=norm, linewidths=3.0)
    lc.set_array(np.nan_to_num(vals, nan=0.0))
    ax.add_collection(lc)
    if pts.size:
        ax.scatter(pts[:, 0], pts[:, 1], c=np.nan_to_num(pvals, nan=0.0), cmap=cmap, norm=norm,
                   s=40, edgecolors="k", linewidths=0.5, zorder=3)
    for xy, text in marks:
        ax.annotate(text, xy, xytext=(6, 6), textcoords="offset points", fontsize=7,
                    color="k", zorder=4)
        ax.plot(*xy, marker="*", color="k", ms=12, zorder=4)
    ax.autoscale()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("xyz"[axes[0]])
    ax.set_ylabel("xyz"[axes[1]])
    ax.figure.colorbar(lc, ax=ax, shrink=0.8)


def _element_scores(result, geo) -> dict:
    smap = result.score_maps[0]
    out = dict(smap["element"])
    for el in geo.elements.values():
        node_best = max((smap["node"].get(n, -math.inf) for n in el.nodes), default=-math.inf)
        best = max(out.get(el.id, -math.inf), node_best)
        if np.isfinite(best):
            out[el.id] = max(best, 0.0)
    return out


def plot_discovery(result, out_dir: str | os.PathLike) -> list[Path]:
    """Write the figures of a :class:`~bayesupdate.discovery.discover.DiscoveryResult` in a folder.

    Parameters
    ----------
    result : DiscoveryResult
    out_dir : path-like
        Existing directory.

    Returns
    -------
    list of Path
        The files written (no map without model geometry).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    written: list[Path] = []
    geo = result.states[0].model.geometry
    if geo is not None and hasattr(geo, "nodes") and geo.nodes:
        xyz = np.array(list(geo.nodes.values()))
        axes = _plane(xyz)
        panels = [(result.residual_maps[0].element, "Eq. 7 residual share, step 0", "viridis",
                   ()),
                  (result.residual_maps[-1].element,
                   f"Eq. 7 residual share, step {len(result.residual_maps) - 1}", "viridis", ())]
        if result.score_maps:
            marks = []
            for s in result.found:
                c = s.candidate
                node = c.node if c.node is not None else (c.nodes[0] if c.nodes else None)
                if node is not None and node in geo.nodes:
                    marks.append((geo.nodes[node][list(axes)], f"{s.index}: {c.name}"))
            panels.append((_element_scores(result, geo),
                           "score test: best log-evidence gain (step 1)", "magma_r", marks))
        fig, axs = plt.subplots(len(panels), 1, figsize=(7.5, 3.2 * len(panels)))
        for ax, (vals, title, cmap, marks) in zip(np.atleast_1d(axs), panels):
            _draw(ax, geo, axes, vals, title, cmap, marks)
        fig.tight_layout()
        path = out_dir / "residual_map.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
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
