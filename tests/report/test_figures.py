"""Figures an engineer reads (issue 31, item 5): every member seen, units, truths marked.

The plotting functions save a PNG; these tests catch the figure at the save
(``save_figure`` replaced by one that keeps it) and read what was drawn.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from bayesupdate.report import plots, plots_mcmc, plots_modes
from bayesupdate.report.plots_discover import Panel, _draw
from bayesupdate.report.view import StructureView, member_segments, structure_view

#: A 3-D frame: two columns along z, a beam along x and one along y (the member an x–z
#: drawing collapses to a point), a column under it.
NODES = {1: np.array([0.0, 0.0, 0.0]), 2: np.array([0.0, 0.0, 3000.0]),
         3: np.array([4000.0, 0.0, 3000.0]), 4: np.array([4000.0, 0.0, 0.0]),
         5: np.array([0.0, 5000.0, 3000.0]), 6: np.array([0.0, 5000.0, 0.0])}
MEMBERS = [(1, 2), (2, 3), (3, 4), (2, 5), (5, 6)]


@pytest.fixture
def caught(monkeypatch):
    """The figures the plotting functions would have saved."""
    figs = []

    def keep(fig, path, *args, **kwargs):
        figs.append(fig)
        return str(path)

    for module, name in ((plots, "save_figure"), (plots_modes, "save_figure"),
                         (plots_mcmc, "_save")):
        monkeypatch.setattr(module, name, keep)
    return figs


def _projected_lengths(fig) -> list[float]:
    """Screen lengths (pixels) of every drawn line-collection segment, after a draw."""
    from matplotlib.collections import LineCollection

    fig.canvas.draw()
    out = []
    for ax in fig.axes:
        for c in ax.collections:
            if isinstance(c, LineCollection):
                for seg in c.get_segments():
                    xy = ax.transData.transform(np.asarray(seg)[:, :2])
                    out.append(float(np.linalg.norm(xy[1] - xy[0])))
    return out


def _overlaps(a, b) -> bool:
    return a.width > 0 and b.width > 0 and a.overlaps(b)


def _no_label_on_a_title(fig) -> None:
    renderer = fig.canvas.get_renderer()
    titles = [ax.title.get_window_extent(renderer) for ax in fig.axes if ax.get_title()]
    labels = [t.get_window_extent(renderer) for ax in fig.axes
              for t in (ax.xaxis.label, ax.yaxis.label) if t.get_text()]
    for title in titles:
        assert not any(_overlaps(title, lab) for lab in labels)


def test_the_view_is_the_structures_plane_else_isometric():
    planar = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 2.0]])
    assert structure_view(planar).axes == (0, 2)
    line = np.array([[0, 0, 0], [5.0, 0, 0]])
    assert not structure_view(line).three_d
    frame = structure_view(np.array(list(NODES.values())), "mm")
    assert frame.three_d and frame.label("y") == "y, mm"
    assert StructureView((0, 1)).label("x") == "x"
    # no coordinate direction projects to a point in the isometric view
    for axis in np.eye(3):
        assert np.linalg.norm(frame.screen(axis) - frame.screen(np.zeros(3))) > 0.5


def test_a_3d_frames_residual_map_shows_every_member(caught):
    values = {n: float(n) for n in NODES}
    plots.geometry_indicator_plot(NODES, MEMBERS, values, [2, 3, 5], "x.png",
                                  title="map", length_unit="mm")
    (fig,) = caught
    (ax,) = [a for a in fig.axes if a.name == "3d"]
    segs, _ = member_segments(NODES, list(enumerate(MEMBERS)))
    assert len(segs) == len(MEMBERS)
    lengths = _projected_lengths(fig)
    assert len(lengths) == len(MEMBERS) and min(lengths) > 20.0, lengths
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x, mm", "y, mm", "z, mm")
    _no_label_on_a_title(fig)


def test_a_map_without_units_has_bare_axis_names(caught):
    flat = {k: v * np.array([1.0, 0.0, 1.0]) for k, v in NODES.items() if v[1] == 0}
    plots.geometry_indicator_plot(flat, [(1, 2), (2, 3), (3, 4)], {}, [], "x.png")
    (ax,) = [a for a in caught[0].axes if a.get_xlabel()]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x", "z") and ax.name != "3d"


def test_discoverys_map_draws_every_member_in_3d_with_no_label_on_a_title():
    from bayesupdate.report.plots import new_figure

    elements = {k + 1: types.SimpleNamespace(id=k + 1, nodes=ends)
                for k, ends in enumerate(MEMBERS)}
    geo = types.SimpleNamespace(nodes=NODES, elements=elements)
    view = structure_view(np.array(list(NODES.values())), "mm")
    fig = new_figure(7.5, 13.8)
    fig.set_layout_engine("constrained")
    for k in (1, 2, 3):
        _draw(fig, k, 3, view, geo, Panel({e: float(e) for e in elements}, f"panel {k}",
                                          "viridis",
                                          [(NODES[5], "1: added_mass")] if k == 3 else ()))
    lengths = _projected_lengths(fig)
    assert len(lengths) == 3 * len(MEMBERS) and min(lengths) > 10.0
    _no_label_on_a_title(fig)


def test_mode_shapes_put_test_and_model_side_by_side(caught):
    pairs = [(n, lab) for n in sorted(NODES) for lab in ("ux", "uy", "uz")]
    rng = np.random.default_rng(3)
    model = rng.standard_normal((len(pairs), 2))
    sensors = np.array([k for k, (n, lab) in enumerate(pairs) if n in (3, 5) and lab != "uz"])
    test = -2.0 * model[sensors]  # the test is the model mode, scaled by -2
    assert plots_modes.scale_to_test(model[sensors, 0], test[:, 0]) == pytest.approx(-2.0)
    geometry = plots_modes.ShapeGeometry(pairs, NODES, MEMBERS, "mm")
    plots_modes.mode_shape_plot(test, model, sensors, ["mode 1", "mode 2"], "m.png",
                                geometry=geometry)
    (fig,) = caught
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["mode 1", "mode 2"]
    for ax in panels:
        assert ax.name == "3d" and ax.get_xlabel() == "x, mm"
        # undeformed and deformed members, test dots and model rings at the 2 sensor nodes
        offsets = [np.asarray(c.get_offsets()) for c in ax.collections
                   if hasattr(c, "_offsets3d")]
        assert len(offsets) == 2
        (rings, dots) = (np.array(c._offsets3d).T for c in ax.collections  # noqa: SLF001
                         if hasattr(c, "_offsets3d"))
        np.testing.assert_allclose(rings, dots)  # scaled model = test at the sensors
    assert len(_projected_lengths(fig)) == 2 * 2 * len(MEMBERS)


def test_mode_shapes_without_geometry_plot_per_sensor(caught):
    model = np.eye(4)[:, :2] + 0.1
    plots_modes.mode_shape_plot(model[[0, 1, 2]], model, np.array([0, 1, 2]), ["a", "b"],
                                "m.png")
    axes = [ax for ax in caught[0].axes if ax.get_title()]
    assert len(axes) == 2 and axes[0].get_xlabel() == "sensor DOF"


def test_the_pair_plot_marks_a_known_truth(caught):
    rng = np.random.default_rng(0)
    samples = rng.standard_normal((500, 2)) * [0.1, 0.2] + [1.0, 2.0]
    cov = np.diag([0.01, 0.04])
    plots_mcmc.pair_plot(samples, ["a", "b"], np.array([1.0, 2.0]), cov, "p.png",
                         truth=[1.05, 1.9])
    fig = caught[0]
    stars = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == "truth"
             and ln.get_marker() == "*"]
    assert len(stars) == 1 and (stars[0].get_xdata()[0], stars[0].get_ydata()[0]) == (1.05, 1.9)
    vlines = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == "truth"
              and ln.get_marker() != "*"]
    assert sorted(float(ln.get_xdata()[0]) for ln in vlines) == [1.05, 1.9]
    caught.clear()
    plots_mcmc.pair_plot(samples, ["a", "b"], np.array([1.0, 2.0]), cov, "p.png")
    assert not [ln for ax in caught[0].axes for ln in ax.get_lines()
                if ln.get_label() == "truth"]
