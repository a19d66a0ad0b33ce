"""Figures of an update report (matplotlib, imported lazily).

Plain arrays in, one PNG file out.  Figures are drawn with matplotlib's object
API on an Agg canvas, so the caller's pyplot backend is neither needed nor
changed, and are saved without the ``Software`` metadata so that the files
depend on the data only.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["convergence_plot", "frequency_error_plot", "geometry_indicator_plot",
           "mac_matrix_plot", "new_figure", "save_figure"]

_BEFORE, _AFTER, _WITHHELD = "#c0504d", "#1f5fa8", "#efe7c8"


def new_figure(width: float, height: float):
    """A matplotlib Figure of ``width`` × ``height`` inches on the Agg canvas (no pyplot)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib is a dependency
        raise ImportError("report figures need matplotlib: pip install matplotlib") from err
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | os.PathLike) -> str:
    """Write ``fig`` to ``path`` without the software stamp (reproducible bytes); the path."""
    fig.savefig(path, metadata={"Software": None})
    return str(path)


def mac_matrix_plot(
    mac_before: np.ndarray,
    mac_after: np.ndarray,
    test_labels: Sequence[str],
    path: str | os.PathLike,
) -> str:
    """MAC between test modes (rows) and model modes (columns), before and after.

    Parameters
    ----------
    mac_before, mac_after : ndarray, shape (n_test, n_model)
        MAC values in [0, 1] at the initial and the updated parameters.
    test_labels : sequence of str
        Label of each test mode (e.g. its number, ``"13*"`` if withheld).
    path : path-like
        Output PNG.

    Returns
    -------
    str
    """
    n_test, n_model = np.shape(mac_after)
    # one panel above the other, cells wide enough for a 3-decimal label at 7 pt
    # (the report shows figures at about 8 in: 880 px at 110 dpi, so that 8 pt reads)
    width = float(np.clip(1.6 + 0.40 * n_model, 5.0, 9.0))
    height = float(np.clip(0.26 * n_test + 1.2, 2.2, 6.5))
    fig = new_figure(width, 2.0 * height)
    fig.set_layout_engine("constrained")
    axes = fig.subplots(2, 1)
    for ax, mm, title in zip(axes, (mac_before, mac_after), ("initial model", "updated model")):
        im = ax.imshow(mm, vmin=0.0, vmax=1.0, cmap="Blues", aspect="auto")
        ax.set_title(f"MAC, {title}", fontsize=10)
        ax.set_xlabel("model mode")
        ax.set_ylabel("test mode")
        ax.set_xticks(range(mm.shape[1]), [str(k + 1) for k in range(mm.shape[1])], fontsize=8)
        ax.set_yticks(range(mm.shape[0]), list(test_labels), fontsize=8)
        if mm.size <= 600:
            for (i, j), v in np.ndenumerate(mm):
                if v >= 0.05:
                    ax.text(j, i, f"{v:.3f}", ha="center", va="center",
                            fontsize=8 if n_model <= 16 else 7,
                            color="white" if v > 0.6 else "black")
    cb = fig.colorbar(im, ax=list(axes), shrink=0.8)
    cb.set_label("MAC")
    return save_figure(fig, path)


def frequency_error_plot(
    labels: Sequence[str],
    before_pct: np.ndarray,
    after_pct: np.ndarray,
    withheld: np.ndarray,
    path: str | os.PathLike,
) -> str:
    """Frequency error per test mode, before and after, withheld modes shaded.

    Parameters
    ----------
    labels : sequence of str
        Test mode numbers.
    before_pct, after_pct : ndarray, shape (n_test,)
        100 (model − test)/test, % (NaN when unpaired).
    withheld : ndarray of bool, shape (n_test,)
        Modes used by no stage.
    path : path-like

    Returns
    -------
    str
    """
    x = np.arange(len(labels))
    fig = new_figure(9.0, 4.0)
    ax = fig.subplots()
    for k in np.flatnonzero(withheld):
        ax.axvspan(k - 0.5, k + 0.5, color=_WITHHELD, zorder=0)
    ax.bar(x - 0.2, np.nan_to_num(before_pct), 0.4, color=_BEFORE, label="initial")
    ax.bar(x + 0.2, np.nan_to_num(after_pct), 0.4, color=_AFTER, label="updated")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xticks(x, list(labels))
    ax.set_xlabel("test mode (shaded: withheld, used by no stage)")
    ax.set_ylabel("frequency error, %")
    ax.set_title("Model − test frequency, % of test")
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def convergence_plot(
    stages: Sequence[tuple[str, np.ndarray, np.ndarray, Mapping[str, np.ndarray]]],
    path: str | os.PathLike,
    objective_label: str = "objective J (Eq. 34)",
) -> str:
    """Objective and parameters per iteration, one column per stage.

    Parameters
    ----------
    stages : sequence of (name, iterations, objective, ratios)
        ``iterations`` (k,) and ``objective`` (k,) J (Eq. 34) after each
        iteration; ``ratios`` maps parameter names to (k + 1,) values relative
        to the case's initial values, from the stage's starting point (entry 0).
    path : path-like
    objective_label : str
        The y-label of the objective row (the estimator's J).

    Returns
    -------
    str
    """
    from matplotlib.ticker import MaxNLocator

    n = max(len(stages), 1)
    fig = new_figure(max(3.4 * n, 6.0), 6.4)
    fig.set_layout_engine("constrained")
    axes = np.atleast_2d(fig.subplots(2, n, squeeze=False, sharex="col"))
    handles: dict = {}
    for col, (name, its, obj, ratios) in enumerate(stages):
        top, bottom = axes[0, col], axes[1, col]
        if len(its):
            top.plot(its, obj, "o-", ms=3, color="black")
            positive = obj[np.isfinite(obj) & (obj > 0)]
            if positive.size and positive.max() > 10.0 * positive.min():
                top.set_yscale("log")
            else:  # J itself on the ticks, not an offset "+5.15e5" above the axis
                top.ticklabel_format(axis="y", useOffset=False, style="plain")
        top.set_title(f"stage {col + 1}: {name}", fontsize=10, wrap=True)
        top.set_ylabel(objective_label, labelpad=6, fontsize=10)
        top.tick_params(labelsize=9)
        top.grid(alpha=0.3)
        for pname, r in ratios.items():
            (line,) = bottom.semilogy(np.arange(len(r)), r, "o-", ms=3, label=pname)
            handles.setdefault(pname, line)
        bottom.set_xlabel("iteration (0: stage start)", fontsize=10)
        bottom.set_ylabel("value / initial", labelpad=6, fontsize=10)
        bottom.tick_params(labelsize=9)
        bottom.grid(alpha=0.3)
        # both rows on the same iteration axis, from 0 (the objective starts at 1)
        bottom.set_xlim(-0.5, max([len(r) for r in ratios.values()] + [len(its) + 1]) - 0.5)
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    if handles:  # one legend for every parameter, outside the curves
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncol=min(len(handles), 7), fontsize=9, title="parameter", title_fontsize=9)
    return save_figure(fig, path)


def geometry_indicator_plot(
    nodes: Mapping[int, np.ndarray],
    segments: Sequence[tuple[int, int]],
    values: Mapping[int, float],
    sensors: Sequence[int],
    path: str | os.PathLike,
    *,
    title: str = "",
    length_unit: str | None = None,
) -> str:
    """Elements as lines and nodes colored by a residual indicator (Eq. 7, "zooming").

    The view is the plane the structure lies in, else an isometric 3-D view
    (:func:`bayesupdate.report.view.structure_view`).

    Parameters
    ----------
    nodes : mapping of int to ndarray (3,)
        Node coordinates.
    segments : sequence of (int, int)
        Element end nodes (coincident pairs, e.g. joint springs, are skipped).
    values : mapping of int to float
        Indicator per node (nodes without a value are drawn hollow).
    sensors : sequence of int
        Nodes with measured DOFs (drawn as squares).
    path : path-like
    title : str
    length_unit : str or None
        Unit of the coordinates, for the axis labels (none when ``None``).

    Returns
    -------
    str
    """
    from .view import member_segments, structure_view

    ids = sorted(nodes)
    xyz = np.array([nodes[n] for n in ids], dtype=float).reshape(-1, 3)
    view = structure_view(xyz, length_unit)
    fig = new_figure(8.0, 6.0 if view.three_d else 5.0)
    fig.set_layout_engine("constrained")
    ax = view.add_axes(fig, 1, 1, 1)
    segs, _ = member_segments(nodes, list(enumerate(segments)))
    view.lines(ax, segs, colors="0.6", linewidths=1.5, zorder=1)
    have = [n for n in ids if n in values]
    sensor_set = set(int(s) for s in sensors)
    vmax = max((values[n] for n in have), default=1.0) or 1.0
    sc = None
    for marker, group in (("o", [n for n in have if n not in sensor_set]),
                          ("s", [n for n in have if n in sensor_set])):
        if group:
            sc = view.scatter(ax, np.array([nodes[n] for n in group]),
                              c=[values[n] for n in group], cmap="inferno_r", vmin=0.0,
                              vmax=vmax, marker=marker, s=60 if marker == "s" else 35,
                              edgecolors="black", linewidths=0.5, zorder=2)
    missing = [n for n in ids if n not in values]
    if missing:
        view.scatter(ax, np.array([nodes[n] for n in missing]), facecolors="none",
                     edgecolors="0.4", s=20, zorder=2)
    view.fit(ax, xyz)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="share of Σ R̂² (per node)", shrink=0.7)
    ax.set_title(title or "Residual indicator per node (squares: sensors)", fontsize=9)
    return save_figure(fig, path)
