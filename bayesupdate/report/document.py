"""The update report: ``report.md`` and a self-contained ``report.html``.

:func:`write_update_report` writes the paper's tables for a (staged) update —
Table 4 (initial model–test comparison), Table 5 (parameters: final value
relative to initial, prior and posterior COV, per stage and overall) and Table
6 (final comparison), with the test modes that no stage used marked
*withheld* — and its figures (:mod:`bayesupdate.report.plots`): the MAC matrix
before and after, the frequency error per mode, the convergence history of
every stage, the residual indicator of Eq. 7 on the geometry (localization
at the final estimate) and the mode shapes.  ``extra_sections`` append further
sections (e.g. an MCMC comparison).

Figures are PNG files in ``figures/`` beside ``report.md``, which links them;
``report.html`` embeds them (base64) and its CSS, so it can be mailed alone.
The report describes; it does not judge the case (its messages are the
caller's), and it solves nothing: the model's modes, the MAC matrices, the
localization and the bulk data values it shows come computed in a
:class:`~bayesupdate.workflows.report_data.ReportData`.
"""

from __future__ import annotations

import base64
import html
import os
import re
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..workflows.report_data import ReportData

__all__ = ["markdown_page", "write_update_report", "withheld_modes", "markdown_to_html"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;max-width:70em;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #1f5fa8}h2{font-size:1.25em;margin-top:2em;
border-bottom:1px solid #ccc}h3{font-size:1.05em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.9em}
caption{text-align:left;font-weight:600;padding-bottom:.3em}
th,td{border:1px solid #bbb;padding:.2em .6em;text-align:right}th{background:#eef2f8}
td:first-child,th:first-child{text-align:left}tr.withheld td{background:#f7f1dc}
.note{color:#555;font-size:.85em}figure{margin:1em 0}figure img{max-width:100%}
figcaption{color:#555;font-size:.85em}code{background:#f3f3f3;padding:0 .2em}
pre{background:#f3f3f3;padding:.6em;overflow-x:auto}
"""


# --------------------------------------------------------------- helpers
def withheld_modes(spec) -> list[int]:
    """Test mode numbers (of the test file) selected by the case but used by no stage."""
    used = {m for st in spec.stages for m in st.modes}
    return [m for m in spec.mode_numbers if m not in used]


def _num(x: float, fmt: str) -> str:
    return format(x, fmt) if x is not None and np.isfinite(x) else "–"


def _correlation_table(rows, spec, caption: str) -> tuple:
    withheld = set(withheld_modes(spec))
    header = ["Test mode", "Test frequency, Hz", "Model mode", "Model frequency, Hz",
              "% Difference frequency", "MAC", "Use"]
    body, marks = [], []
    for r in rows:
        number = spec.mode_numbers[r.test_mode - 1]
        paired = r.model_mode > 0
        body.append([str(number), f"{r.test_hz:.4f}", str(r.model_mode) if paired else "–",
                     _num(r.model_hz, ".4f"), _num(r.diff_pct, ".2f"), _num(r.mac, ".4f"),
                     "withheld" if number in withheld else "updating"])
        marks.append(number in withheld)
    note = ("Withheld: test modes used by no stage (validation, as modes 13 and 14 in the "
            "paper's Table 6)." if withheld else "")
    return ("table", caption, header, body, note, marks)


def _summary(rows, spec) -> str:
    withheld = set(withheld_modes(spec))
    parts = []
    for label, want in (("updating modes", False), ("withheld modes", True)):
        sel = [r for r in rows if r.model_mode > 0 and
               (spec.mode_numbers[r.test_mode - 1] in withheld) == want]
        if sel:
            d = np.abs([r.diff_pct for r in sel])
            parts.append(f"{label}: max |Δf| {d.max():.2f} %, mean {d.mean():.2f} %, "
                         f"min MAC {min(r.mac for r in sel):.4f}")
    unpaired = [spec.mode_numbers[r.test_mode - 1] for r in rows if r.model_mode <= 0]
    if unpaired:
        parts.append(f"unpaired test modes {unpaired}")
    return "; ".join(parts) + "."


def _cov_updated(res, j: int) -> tuple[str, bool]:
    c = float(res.cov_pct_updated[j])
    if np.isfinite(c):
        return f"{c:.3g}", False
    gn = 100.0 * float(res.std_gn[j]) / abs(float(res.estimate[j]))
    return (f"{gn:.3g}†", True) if np.isfinite(gn) else ("–", False)


def _truth_ratio(spec, name: str, initial: float, res=None, j: int | None = None) -> str:
    """Truth / initial, marked ✗ where the truth lies outside the 95 % interval of ``res``."""
    truth = spec.truth or {}
    if name not in truth:
        return "–"
    cell = f"{truth[name] / initial:.4g}"
    return cell + " ✗" if res is not None and _misses(res, j, truth[name]) else cell


def _misses(res, j: int, truth: float) -> bool:
    """Whether ``truth`` lies outside the 95 % interval of parameter ``j`` of ``res``."""
    low, high = res.interval()
    lo, hi = float(low[j]), float(high[j])
    return bool(np.isfinite(lo) and np.isfinite(hi) and not lo <= truth <= hi)


def _truth_note(spec, pairs) -> str:
    """The line under a Table 5 naming every parameter whose 95 % interval misses the truth."""
    truth = spec.truth or {}
    missed = []
    for name, res, j in pairs:
        if name in truth and _misses(res, j, truth[name]):
            low, high = res.interval()
            missed.append(f"{name} (truth {truth[name]:.4g}, interval "
                          f"[{float(low[j]):.4g}, {float(high[j]):.4g}])")
    if not missed:
        return ""
    return "✗ The truth lies outside the 95 % interval: " + "; ".join(missed) + "."


def _units(spec) -> dict[str, str]:
    """The case's ``[units]`` (force, length, mass labels), or {}."""
    return dict(getattr(spec, "units", None) or {})


def _in_units(dimension: str, units: dict[str, str]) -> str:
    """A dimension such as ``F·L/rad`` in the case's units (``N·mm/rad``) where it gives them."""
    names = {"F": units.get("force"), "L": units.get("length"), "M": units.get("mass")}
    if not all(names[c] for c in set(dimension) & set(names)):
        return dimension
    return "".join(names.get(c) or c for c in dimension)


def _value(phys: dict, name: str, p: float, units: dict[str, str] | None = None) -> str:
    if name not in phys:
        return "–"
    nominal, unit = phys[name]
    return f"{p * nominal:.4g} {_in_units(unit, units or {})}".strip()


def _stage_table(number: int, stage, res, data: ReportData) -> tuple:
    spec, phys = data.spec, data.physical
    ones = bool(np.all(np.asarray(res.initial, dtype=float) == 1.0))
    header = (["Parameter"] + ([] if ones else ["Initial"])
              + ["Final / initial"] + (["Final value"] if phys else [])
              + ["COV % initial", "COV % updated"] + (["Truth / initial"] if spec.truth else []))
    body, gn = [], False
    for j, name in enumerate(res.names):
        init, est = float(res.initial[j]), float(res.estimate[j])
        cu, used_gn = _cov_updated(res, j)
        gn = gn or used_gn
        row = ([name] + ([] if ones else [f"{init:.5g}"]) + [f"{est / init:.4f}"]
               + ([_value(phys, name, est, _units(spec))] if phys else [])
               + [_num(float(res.cov_pct_initial[j]), ".3g"), cu])
        body.append(row + ([_truth_ratio(spec, name, init, res, j)] if spec.truth else []))
    modes = list(stage.modes)
    span = f"{modes[0]}–{modes[-1]}" if modes == list(range(modes[0], modes[-1] + 1)) else \
        ", ".join(map(str, modes))
    extra = f" + {len(stage.extra_dofs)} kept DOFs" if stage.extra_dofs else ""
    caption = (f"Table 5, stage {number} ({stage.name}): modes {span}, reduction "
               f"{stage.reduction}{extra}; {res.method}, W = {res.weighting}; "
               f"{res.reason}, {res.iterations} iterations")
    note = "† Gauss–Newton covariance (the Newton curvature is not positive definite)." \
        if gn else ""
    missed = _truth_note(spec, [(name, res, j) for j, name in enumerate(res.names)])
    note = " ".join(x for x in (note, missed) if x)
    return ("table", caption, header, body, note, None)


def _final_table(data: ReportData) -> tuple:
    spec, results, estimate, phys = data.spec, data.results, data.estimate, data.physical
    last = {}
    for _, res in results:
        for j, name in enumerate(res.names):
            last[name] = (res, j)
    units = _units(spec)
    header = (["Parameter", "Final / initial"]
              + (["Initial value", "Final value"] if phys else [])
              + ["COV % initial", "COV % updated"] + (["Truth / initial"] if spec.truth else []))
    body = []
    for j, q in enumerate(spec.model.parameters):
        init = float(q.initial)
        ci = "none" if q.prior_cov is None else f"{100.0 * q.prior_cov:.3g}"
        cu = _cov_updated(*last[q.name])[0] if q.name in last else "held (no stage)"
        row = ([q.name, f"{float(estimate[j]) / init:.4f}"]
               + ([_value(phys, q.name, init, units), _value(phys, q.name,
                                                             float(estimate[j]), units)]
                  if phys else []) + [ci, cu])
        body.append(row + ([_truth_ratio(spec, q.name, init, *last[q.name])]
                           if spec.truth and q.name in last else
                           [_truth_ratio(spec, q.name, init)] if spec.truth else []))
    modal = all(res.method in ("constrained", "eigensensitivity") for _, res in results)
    source = ("the Laplace covariance of the modal-data posterior, (CᵀC + Q_p⁻¹)⁻¹," if modal
              else "Eq. 36")
    note = (f"COV updated: 100 σ/p from {source} at the last stage that freed the parameter, "
            "given the parameters it held (conditional).")
    if phys and units:
        note += (" Values: the bulk data field times the estimate, in the case's units ("
                 + ", ".join(f"{k} {v}" for k, v in units.items()) + ").")
    elif phys:
        note += (" Values: the bulk data field times the estimate, in the deck's own units of "
                 "force F, length L and mass M (name them in the case file's [units]).")
    missed = _truth_note(spec, [(n, *last[n]) for n in spec.model.names if n in last])
    if missed:
        note += " " + missed
    return ("table", "Table 5 Parameter update results (final)", header, body, note, None)


def _stage_starts(spec, results) -> list[np.ndarray]:
    current = dict(zip(spec.model.names, spec.model.initial.tolist()))
    starts = []
    for _, res in results:
        starts.append(np.array([current[n] for n in res.names]))
        current.update(zip(res.names, res.estimate.tolist()))
    return starts


def _convergence_data(spec, results) -> list:
    init = dict(zip(spec.model.names, spec.model.initial.tolist()))
    out = []
    for (stage, res), start in zip(results, _stage_starts(spec, results)):
        its = np.array([h.iteration for h in res.history], dtype=float)
        obj = np.array([h.objective for h in res.history], dtype=float)
        path = np.vstack([start] + [h.p for h in res.history])
        ratios = {n: np.abs(path[:, j]) / abs(init[n]) for j, n in enumerate(res.names)}
        out.append((stage.name, its, obj, ratios))
    return out


def _geometry_figure(data: ReportData, path: Path) -> tuple[str, list] | None:
    """The residual indicator on the geometry and its five largest nodes, or None."""
    from .plots import geometry_indicator_plot

    spec, loc = data.spec, data.localization
    if loc is None:
        return None
    geo = spec.model.geometry
    segments = [tuple(el.nodes) for el in geo.elements.values() if len(el.nodes) == 2]
    sensors = sorted({int(spec.model.dofs.pair(int(k))[0]) for k in spec.test.dofs})
    values = {n: v for n, v in loc.node.items() if n in geo.nodes}
    stage = data.results[-1][0]
    geometry_indicator_plot(geo.nodes, segments, values, sensors, path,
                            title=f"Residual indicator at the final estimate\n(stage "
                                  f"{len(data.results)}: {stage.name}; squares: sensors)",
                            length_unit=_units(spec).get("length"))
    return str(path), loc.top_nodes(5)


def _mode_shape_figure(data: ReportData, path: Path) -> str | None:
    """Test against model shape for each paired test mode of ``data.shapes``, or None."""
    from .plots_modes import ShapeGeometry, mode_shape_plot

    spec, shapes = data.spec, data.shapes
    if shapes is None:
        return None
    titles = [f"test {spec.mode_numbers[r.test_mode - 1]} ({r.test_hz:.4g} Hz) / model "
              f"{r.model_mode} ({r.model_hz:.4g} Hz)\nMAC {r.mac:.3f}" for r in shapes.rows]
    geo = spec.model.geometry
    nodes = getattr(geo, "nodes", None) if geo is not None else None
    geometry = None
    if nodes:
        segments = ([tuple(el.nodes) for el in geo.elements.values() if len(el.nodes) == 2]
                    if hasattr(geo, "elements") else [])
        geometry = ShapeGeometry([spec.model.dofs.pair(k) for k in range(spec.model.n_dof)],
                                 nodes, segments, _units(spec).get("length"))
    return mode_shape_plot(shapes.test, shapes.model, spec.test.dofs, titles, path,
                           geometry=geometry)


# --------------------------------------------------------------- render
def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"(?<![*\w])\*([^*\s][^*]*)\*(?!\w)", r"<em>\1</em>", out)


def markdown_to_html(text: str, *, shift: int = 2) -> str:
    """A small Markdown subset as HTML: headings, paragraphs, lists, pipe tables, code.

    Parameters
    ----------
    text : str
    shift : int
        Levels added to every heading: 2 for a section's text under the
        report's own headings (``#`` becomes ``<h3>``), 0 for a whole document.

    Returns
    -------
    str
    """
    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        if not line.strip():
            i += 1
        elif line.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            out.append("<pre>" + html.escape("\n".join(lines[i + 1:j])) + "</pre>")
            i = j + 1
        elif m := re.match(r"(#{1,4})\s+(.*)", line):
            level = min(len(m.group(1)) + shift, 6)
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
            i += 1
        elif line.lstrip().startswith(("- ", "* ")):
            items = []
            while i < len(lines) and lines[i].lstrip().startswith(("- ", "* ")):
                items.append(f"<li>{_inline(lines[i].lstrip()[2:])}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(re.fullmatch(r":?-{2,}:?", c) for c in cells):
                    rows.append(cells)
                i += 1
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0]) if rows else ""
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>"
                           for r in rows[1:])
            out.append(f"<table><tr>{head}</tr>{body}</table>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not re.match(
                    r"(#{1,4}\s|```|\||\s*[-*]\s)", lines[i]):
                para.append(lines[i].strip())
                i += 1
            out.append("<p>" + _inline(" ".join(para)) + "</p>")
    return "\n".join(out)


def _md_table(block) -> str:
    _, caption, header, body, note, _marks = block
    lines = [f"**{caption}**", "", "| " + " | ".join(header) + " |",
             "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines + ([""] + [note] if note else []))


def _html_table(block) -> str:
    _, caption, header, body, note, marks = block
    rows = []
    for k, row in enumerate(body):
        cls = ' class="withheld"' if marks and marks[k] else ""
        rows.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    note_html = f'<p class="note">{html.escape(note)}</p>' if note else ""
    return (f"<table><caption>{html.escape(caption)}</caption><tr>{head}</tr>"
            + "".join(rows) + "</table>" + note_html)


def _render(blocks: list, out_dir: Path) -> tuple[str, str]:
    md, body = [], []
    title = "Model update report"
    for block in blocks:
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            level = int(kind[1])
            md.append("#" * level + " " + block[1])
            body.append(f"<{kind}>{html.escape(block[1])}</{kind}>")
            title = block[1] if kind == "h1" else title
        elif kind == "p":
            md.append(block[1])
            body.append(f"<p>{_inline(block[1])}</p>")
        elif kind == "md":
            md.append(block[1])
            body.append(markdown_to_html(block[1], shift=block[2] if len(block) > 2 else 2))
        elif kind == "table":
            md.append(_md_table(block))
            body.append(_html_table(block))
        elif kind == "figure":
            path, caption = Path(block[1]), block[2]
            rel = path.relative_to(out_dir).as_posix()
            md.append(f"![{caption}]({rel})\n\n*{caption}*")
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            body.append(f'<figure><img alt="{html.escape(caption)}" '
                        f'src="data:image/png;base64,{data}"><figcaption>'
                        f"{html.escape(caption)}</figcaption></figure>")
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    return "\n\n".join(md) + "\n", page


def markdown_page(markdown: str, figures: Sequence[str | os.PathLike],
                  out_dir: str | os.PathLike) -> str:
    """A self-contained HTML page of a Markdown report and its figures.

    Parameters
    ----------
    markdown : str
        The report; a first line ``# Title`` is the page's title.
    figures : sequence of path-like
        PNG files inside ``out_dir``, embedded after the text, each captioned
        by its file name.
    out_dir : path-like
        The folder the figures are in.

    Returns
    -------
    str
        The page (the CSS of the update report, the figures base64-embedded).
    """
    lines = markdown.splitlines()
    titled = bool(lines) and lines[0].startswith("# ")
    title = lines[0][2:].strip() if titled else "Report"
    body = "\n".join(lines[1:] if titled else lines)
    blocks = [("h1", title), ("md", body, 0)]  # its "## Found" is the page's <h2>
    blocks += [("figure", Path(f), Path(f).stem.replace("_", " ")) for f in figures]
    return _render(blocks, Path(out_dir))[1]


# ------------------------------------------------------------------ main
def _header(spec, results) -> list:
    test = spec.test
    noise = ("perfect data (Q_i = I)" if test.perfect else
             f"σ_ω = {_num(test.sigma_omega, '.4g')} rad/s (Eq. A1), E[MAC] = "
             f"{_num(test.expected_mac, '.4g')} (Eq. A2)")
    withheld = withheld_modes(spec)
    lines = [f"Case `{spec.path}`" + (f": {spec.description}" if spec.description else "."),
             f"Model: {spec.model_source or spec.model.name} ({spec.model.n_dof} DOFs, "
             f"{spec.model.n_params} parameters); test: {spec.test_source or 'given'} "
             f"({test.n_modes} modes at {test.n_meas} measured DOFs); {noise}.",
             f"{len(results)} stage(s); test modes used: "
             f"{sorted({m for st, _ in results for m in st.modes})}; withheld: "
             f"{withheld if withheld else 'none'}."]
    return [("h1", "Model update report"), *[("p", s) for s in lines]]


def write_update_report(
    out_dir: str | os.PathLike,
    data: ReportData,
    *,
    extra_sections: Iterable[tuple[str, str, Sequence]] = (),
    notices: Sequence[str] = (),
) -> dict[str, Path]:
    """Write ``report.md``, ``report.html`` and ``figures/*.png`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Directory (created if needed).
    data : ReportData
        The staged run and what the report shows besides
        (:func:`bayesupdate.workflows.report_data.report_data`); ``data.spec.model.geometry``
        (a :class:`~bayesupdate.fem.model.Model`) enables the geometry figure.
    extra_sections : iterable of (title, markdown, figures)
        Appended sections: a title, Markdown text (a small subset is rendered
        in HTML, see :func:`markdown_to_html`) and PNG files (copied into
        ``figures/`` unless already there), each a path or a (path, caption)
        pair (without a caption the file name is the caption).
    notices : sequence of str
        The caller's warnings (a failed fit test, estimators that disagree),
        listed under "Warnings" before the tables, so that no estimate is read
        without them.

    Returns
    -------
    dict of str to Path
        ``"markdown"``, ``"html"`` and one entry per figure written.
    """
    out = Path(out_dir)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    blocks = _table_blocks(data, notices)
    blocks += _figure_blocks(data, figdir, paths)
    blocks += _extra_blocks(extra_sections, figdir, paths)
    md, page = _render(blocks, out)
    paths["markdown"] = out / "report.md"
    paths["html"] = out / "report.html"
    paths["markdown"].write_text(md, encoding="utf-8")
    paths["html"].write_text(page, encoding="utf-8")
    return paths


def _table_blocks(data: ReportData, notices: Sequence[str]) -> list:
    """The header, the warnings and Tables 4, 5 (final and per stage) and 6."""
    spec, results = data.spec, data.results
    blocks = _header(spec, results)
    if notices:
        blocks += [("h2", "Warnings"), ("md", "\n".join(f"* ⚠ {t}" for t in notices))]
    blocks += [("h2", "Initial model–test comparison"),
               _correlation_table(data.before, spec, "Table 4 Initial model test comparison"),
               ("p", "Initial: " + _summary(data.before, spec))]
    blocks += [("h2", "Parameter update results"), _final_table(data)]
    blocks += [_stage_table(k, st, res, data) for k, (st, res) in enumerate(results, start=1)]
    return blocks + [("h2", "Final model–test comparison"),
                     _correlation_table(data.after, spec, "Table 6 Final model test comparison"),
                     ("p", "Final: " + _summary(data.after, spec))]


def _figure_blocks(data: ReportData, figdir: Path, paths: dict[str, Path]) -> list:
    """The figures (MAC, frequency errors, convergence, geometry, mode shapes), drawn."""
    from .plots import convergence_plot, frequency_error_plot, mac_matrix_plot

    spec, results = data.spec, data.results
    withheld = set(withheld_modes(spec))
    labels = [f"{m}*" if m in withheld else str(m) for m in spec.mode_numbers]
    blocks: list = [("h2", "Figures")]
    paths["mac"] = figdir / "mac.png"
    mac_matrix_plot(data.mac_initial, data.mac_final, labels, paths["mac"])
    blocks.append(("figure", paths["mac"], "MAC matrix of the test modes against the model "
                   "modes, initial (top) and updated (bottom), 3 decimals in the cells; "
                   "* withheld modes"))
    paths["frequency_errors"] = figdir / "frequency_errors.png"
    frequency_error_plot(labels, np.array([r.diff_pct for r in data.before]),
                         np.array([r.diff_pct for r in data.after]),
                         np.array([m in withheld for m in spec.mode_numbers]),
                         paths["frequency_errors"])
    blocks.append(("figure", paths["frequency_errors"],
                   "Frequency error per test mode before and after the update"))
    paths["convergence"] = figdir / "convergence.png"
    modal = all(res.method in ("constrained", "eigensensitivity") for _, res in results)
    convergence_plot(_convergence_data(spec, results), paths["convergence"],
                     objective_label="objective J (modal misfit + prior)" if modal
                     else "objective J (Eq. 34)")
    what = ("J, the whitened modal-data misfit plus the prior term, falls monotonically"
            if modal else "J (Eq. 34, with the residual variances Q_i of each iterate, so it "
            "need not fall monotonically)")
    blocks.append(("figure", paths["convergence"], f"Convergence per stage: objective {what}; "
                   "free parameters relative to their initial values"))
    geo = _geometry_figure(data, figdir / "residual_geometry.png")
    if geo is not None:
        paths["residual_geometry"] = Path(geo[0])
        top = ", ".join(f"{n} ({v:.3f})" for n, v in geo[1])
        blocks.append(("figure", paths["residual_geometry"],
                       "Residual indicator (share of Σ_i R̂_i² per node, Eq. 7) at the final "
                       f"estimate, full-model DOFs; largest at nodes {top}"))
    else:
        blocks.append(("p", "No geometry figure: the model has no node coordinates."))
    shapes = _mode_shape_figure(data, figdir / "mode_shapes.png")
    if shapes is not None:
        paths["mode_shapes"] = Path(shapes)
        blocks.append(("figure", paths["mode_shapes"],
                       "Mode shapes at the updated parameters: each paired test mode (red, "
                       "at the sensors) against its model mode (blue, scaled to the test by "
                       "the modal scale factor)" + ("" if spec.model.geometry is not None
                                                    else ", per sensor DOF")))
    return blocks


def _extra_blocks(sections: Iterable[tuple[str, str, Sequence]], figdir: Path,
                  paths: dict[str, Path]) -> list:
    """The caller's sections, their figures copied into ``figdir``."""
    blocks: list = []
    for k, (title, text, figures) in enumerate(sections, start=1):
        blocks += [("h2", title), ("md", text)]
        for f, item in enumerate(figures, start=1):
            src, caption = (item if isinstance(item, tuple) else (item, None))
            src = Path(src)
            target = src if src.resolve().parent == figdir.resolve() else \
                figdir / f"extra{k}_{f}_{src.name}"
            if target != src:
                shutil.copyfile(src, target)
            paths[f"extra{k}_{f}"] = target
            blocks.append(("figure", target, caption or src.stem.replace("_", " ")))
    return blocks
