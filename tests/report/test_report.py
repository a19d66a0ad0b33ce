"""The update report: tables in the paper's form, withheld modes, self-contained HTML."""

from __future__ import annotations

import io

import numpy as np
import pytest

from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.casefile import read_case_file
from bayesupdate.io.jsonio import write_test_json
from bayesupdate.measured import simulate
from bayesupdate.modal.tables import correlate
from bayesupdate.report.document import markdown_to_html, withheld_modes, write_update_report
from bayesupdate.workflows.report_data import report_data
from bayesupdate.workflows.staged import run_stages, staged_estimate

CASE = """
example = "planar-truss"
test = "test.json"
modes = [1, 2, 3, 4, 5]
sigma_omega = 0.05
expected_mac = 0.9995

[[stage]]
name = "bottom chord"
parameters = ["E1"]
modes = [1, 2, 3]
reduction = "none"

[[stage]]
name = "both, reduced"
parameters = ["E1", "E2"]
modes = [1, 2, 3, 4]
reduction = "guyan"
extra_dofs = ["uy"]
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    pm = example("planar-truss").assemble()
    test = simulate(pm, pm.dofs.indices(measured_dofs("planar-truss")), 5,
                    truth={"E1": 0.8, "E2": 1.2}, sigma_omega=0.05, expected_mac=0.9995,
                    rng=np.random.default_rng(7))[0]
    write_test_json(root / "test.json", test)
    (root / "case.toml").write_text(CASE)
    # the paper's estimator: the reduced-stage localization test reads its kernel evaluation
    spec = read_case_file(root / "case.toml").with_solver(method="gauss-newton")
    results = run_stages(spec)
    estimate = staged_estimate(spec, results)
    before, after = correlate(spec.model, None, spec.test), correlate(spec.model, estimate,
                                                                       spec.test)
    extra_fig = root / "extra.png"
    extra_fig.write_bytes(_png_bytes())
    out = root / "out"
    paths = write_update_report(out, report_data(spec, results, estimate, before, after),
                                extra_sections=[("MCMC comparison", "Laplace vs **MCMC**:\n\n"
                                                 "- item one\n\n| a | b |\n|---|---|\n| 1 | 2 |",
                                                 [extra_fig])],
                                notices=["the model cannot fit the test data (p = 0)"])
    return spec, paths, out, results, estimate


def _png_bytes() -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def test_files_exist_and_markdown_links_them(report):
    _, paths, out, *_ = report
    for key in ("markdown", "html", "mac", "frequency_errors", "convergence",
                "residual_geometry", "extra1_1"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    md = paths["markdown"].read_text()
    for name in ("mac.png", "frequency_errors.png", "convergence.png", "residual_geometry.png",
                 "mode_shapes.png"):
        assert f"](figures/{name})" in md
        assert (out / "figures" / name).is_file()


def test_html_is_self_contained(report):
    _, paths, *_ = report
    page = paths["html"].read_text()
    assert "http://" not in page and "https://" not in page
    assert 'src="figures/' not in page and "<link" not in page and "<script" not in page
    n_figures = page.count('src="data:image/png;base64,')
    assert n_figures == 6  # five report figures and the extra one
    assert "<style>" in page


def test_tables_in_the_paper_form_and_withheld_mode(report):
    spec, paths, *_ = report
    assert withheld_modes(spec) == [5]
    for text in (paths["markdown"].read_text(), paths["html"].read_text()):
        for title in ("Table 4 Initial model test comparison", "Table 5 Parameter update results",
                      "Table 5, stage 1 (bottom chord)", "Table 5, stage 2 (both, reduced)",
                      "Table 6 Final model test comparison"):
            assert title in text
        for col in ("Test frequency, Hz", "Model frequency, Hz", "% Difference frequency", "MAC",
                    "Final / initial", "COV % initial", "COV % updated"):
            assert col in text
    md_rows = [line for line in paths["markdown"].read_text().splitlines()
               if line.startswith("| 5 |")]
    assert len(md_rows) == 2 and all(row.rstrip().endswith("| withheld |") for row in md_rows)
    assert paths["html"].read_text().count('<tr class="withheld">') == 2


def test_extra_section_rendered(report):
    _, paths, *_ = report
    page = paths["html"].read_text()
    assert "<h2>MCMC comparison</h2>" in page and "<strong>MCMC</strong>" in page
    assert "<li>item one</li>" in page and "<th>a</th>" in page
    assert "MCMC comparison" in paths["markdown"].read_text()


def test_warnings_come_before_the_tables(report):
    """The caller's warnings are read before any estimate (update and demo pass them)."""
    _, paths, *_ = report
    for text in (paths["markdown"].read_text(), paths["html"].read_text()):
        warn = text.index("the model cannot fit the test data (p = 0)")
        assert text.index("Warnings") < warn < text.index("Table 4") < text.index("Table 5")


def test_markdown_subset():
    out = markdown_to_html("# Title\n\nA `x` and *y*.\n\n```\na < b\n```\n")
    assert "<h3>Title</h3>" in out and "<code>x</code>" in out and "<em>y</em>" in out
    assert "<pre>a &lt; b</pre>" in out
    assert "<h1>Title</h1>" in markdown_to_html("# Title", shift=0)


def test_a_markdown_page_keeps_its_heading_levels(tmp_path):
    """A whole document's "## Found" is an <h2> under the page's <h1>, not an <h4>."""
    from bayesupdate.report.document import markdown_page

    page = markdown_page("# Discovery\n\n## Found\n\n### Step 1\n\ntext", [], tmp_path)
    assert "<h1>Discovery</h1>" in page and "<h2>Found</h2>" in page
    assert "<h3>Step 1</h3>" in page and page.count("<h1>") == 1


def test_localization_of_a_reduced_last_stage_is_on_the_full_model(report):
    from bayesupdate.workflows.report_data import final_localization

    spec, _, _, results, estimate = report
    assert results[-1][0].reduction == "guyan"
    assert results[-1][1].evaluation.modes[0].r.size < spec.model.n_dof  # reduced DOFs
    loc = final_localization(spec, results, estimate)
    assert loc.dof.shape == (spec.model.n_dof,)
    assert set(loc.node) == set(spec.model.geometry.nodes)
    assert sum(loc.node.values()) == pytest.approx(1.0)


def test_table5_physical_values_with_units_for_a_bdf_case(tmp_path):
    """Issue 13 item 8: Table 5 shows the bulk data value times p with its unit, no
    "Initial" column when every initial value is 1 (the cantilever of tests/cantilever.py:
    PBAR 1 has I1 = 1666.7, I2 = 6666.7 mm⁴; the CONM2 0.5 kg = 5e-4 t)."""
    from tests.cantilever import write_case

    spec = read_case_file(write_case(tmp_path))
    results = run_stages(spec)
    estimate = staged_estimate(spec, results)
    out = tmp_path / "out"
    write_update_report(out, report_data(spec, results, estimate,
                                         correlate(spec.model, None, spec.test),
                                         correlate(spec.model, estimate, spec.test)))
    md = (out / "report.md").read_text()
    final = md[md.index("Table 5 Parameter update results (final)"):]
    header = next(ln for ln in final.splitlines() if ln.startswith("| Parameter"))
    assert "Initial value" in header and "Final value" in header
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[1:-1]]
            for ln in final.splitlines()[:12] if ln.startswith("| I1") or ln.startswith("| M_")}
    cols = [c.strip() for c in header.split("|")[1:-1]]
    i1 = rows["I1"]
    assert i1[cols.index("Initial value")] == "1667 L⁴"
    j = list(spec.model.names).index("I1")
    assert i1[cols.index("Final value")] == f"{1666.7 * estimate[j]:.4g} L⁴"
    assert rows["M_tip"][cols.index("Initial value")] == "0.0005 M"
    stage = md[md.index("Table 5, stage 1"):]
    stage_header = next(ln for ln in stage.splitlines() if ln.startswith("| Parameter"))
    assert "| Initial |" not in stage_header and "Final value" in stage_header


def test_a_flat_objective_is_labelled_without_an_offset(tmp_path, monkeypatch):
    """J = 515020.45 → 515020.40 (a converged stage): the ticks read J, no "+5.15e5" above."""
    from bayesupdate.report import plots

    figs = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figs.append(fig) or str(path))
    obj = np.array([515020.455, 515020.401, 515020.401])
    plots.convergence_plot([("all", np.arange(1, 4), obj, {"E": np.array([1, .31, .31, .31])})],
                           tmp_path / "c.png")
    fig = figs[0]
    fig.canvas.draw()
    top = fig.axes[0]
    assert top.get_yscale() == "linear" and top.yaxis.get_offset_text().get_text() == ""
    assert any(t.get_text().startswith("515020.") for t in top.get_yticklabels())


def test_a_truth_outside_its_95_percent_interval_is_flagged(report, tmp_path):
    """Table 5 (final) marks ✗ and names the parameter whose interval misses a known truth.

    (The stage tables flag against each stage's own intervals: stage 1 holds E2.)
    """
    import dataclasses

    spec, _, _, results, estimate = report
    res = results[-1][1]
    low, high = res.interval()
    j = res.names.index("E1")
    far = float(high[j]) + 10.0 * (float(high[j]) - float(low[j]))
    inside = dict(zip(res.names, res.estimate.tolist()))
    for truth, flagged in ((inside, False), ({**inside, "E1": far}, True)):
        case = dataclasses.replace(spec, truth=truth)
        before, after = correlate(case.model, None, case.test), correlate(case.model, estimate,
                                                                          case.test)
        out = tmp_path / ("missed" if flagged else "inside")
        paths = write_update_report(out, report_data(case, results, estimate, before, after))
        text = paths["markdown"].read_text()
        final = text.split("Table 5 Parameter update results (final)")[1].split("**Table 5,")[0]
        assert ("✗ The truth lies outside the 95 % interval: E1 (truth" in final) is flagged
        assert ("| E1 |" in final and " ✗ |" in final) is flagged
        assert "E2 (truth" not in final
