"""The package's layering, read from the source (every import, lazy ones too).

Each folder of the package is a layer on a floor; the table of ``docs/layers.md``
(:data:`FLOORS`, read from the page) lists the imports allowed between layers, and
every import of another layer must be in it.  In particular the core (fem, modal,
measured, kernel, modalfit, estimate, sampling, discovery, experiments) and io
never import workflows, report or cli; workflows never imports report or cli;
report never imports cli, and never a module that solves (:data:`SOLVERS`: report
formats results).  No module imports itself
through others (no import cycle).  The graph is built with :mod:`ast` from the
files, so a test module that imported the package could not hide an edge import
behind an import that already happened.  Imports under ``if TYPE_CHECKING:``
(annotations only) never run and are not counted.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "bayesupdate"
CORE = {"fem", "modal", "measured", "kernel", "modalfit", "estimate", "sampling", "discovery",
        "experiments"}
EDGE = {"io", "workflows", "report", "cli"}

#: The page that draws the floors; its table is the rule this module enforces.
LAYERS_PAGE = PACKAGE.parent / "docs" / "layers.md"


def read_floors(page: Path = LAYERS_PAGE) -> dict[str, set[str]]:
    """The table of ``docs/layers.md``: layer -> the layers it may import at run time.

    Rows ``| layer | a, b, c |`` between the header ``| layer | may import |`` and the
    first line that is not a table row.
    """
    floors: dict[str, set[str]] = {}
    rows = False
    for line in page.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| layer | may import |"):
            rows = True
        elif rows and line.startswith("|") and not set(line) <= set("|- "):
            floors[cells[0]] = {x.strip() for x in cells[1].split(",") if x.strip()}
        elif rows and not line.startswith("|"):
            break
    return floors


FLOORS = read_floors()
#: Modules that solve (eigenproblems, the residual kernel, the estimators, the staged run
#: and its second run): report/ imports none of them at runtime (their result types under
#: ``if TYPE_CHECKING:`` only).  A name covers its submodules.
SOLVERS = ("bayesupdate.modal.eigen", "bayesupdate.modal.reduction", "bayesupdate.kernel",
           "bayesupdate.modalfit",
           "bayesupdate.estimate.update", "bayesupdate.estimate.constrained",
           "bayesupdate.estimate.eigensens", "bayesupdate.estimate.optimizer",
           "bayesupdate.estimate.search", "bayesupdate.discovery.localize",
           "bayesupdate.discovery.discover", "bayesupdate.sampling.sample",
           "bayesupdate.workflows")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """``{module: {bayesupdate modules it imports}}``, every import statement counted."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        tree = ast.parse(path.read_text(), str(path))
        typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                       and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
                       for stmt in block.body for n in ast.walk(stmt)}
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                # ``from pkg import sub`` imports the submodule when there is one
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod
                           for a in node.names]
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t.startswith("bayesupdate") and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def _layer(module: str) -> str | None:
    """The layer (folder, or ``errors``) of a module; None for the package's façade."""
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in FLOORS) else None


def _cross_layer_imports() -> list[tuple[str, str, str, str]]:
    """(module, its layer, imported module, its layer) for every import between layers."""
    return sorted((m, _layer(m), d, _layer(d)) for m, deps in import_graph().items()
                  for d in deps if _layer(m) and _layer(d) and _layer(m) != _layer(d))


def test_the_graph_sees_known_imports():
    g = import_graph()
    assert "bayesupdate.kernel.residual" in g["bayesupdate.estimate.update"]
    assert "bayesupdate.estimate.registry" in g["bayesupdate.cli.app"]  # a lazy import
    assert "bayesupdate.estimate.update" in g["bayesupdate.workflows.staged"]  # lazy too
    # a type under ``if TYPE_CHECKING:`` is not an import
    assert "bayesupdate.workflows.report_data" not in g["bayesupdate.report.document"]


def test_every_layer_is_in_the_table():
    layers = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    assert layers | {"errors", "options"} == set(FLOORS)
    assert all(allowed <= set(FLOORS) for allowed in FLOORS.values())


def test_core_never_imports_io_workflows_report_or_cli():
    bad = sorted((m, d) for m, deps in import_graph().items() if _layer(m) in CORE
                 for d in deps if _layer(d) in EDGE)
    assert not bad, "core modules import the edges: " + ", ".join(f"{m} -> {d}" for m, d in bad)


def test_every_import_between_layers_is_in_the_floors_table():
    bad = [(m, d) for m, a, d, b in _cross_layer_imports() if b not in FLOORS[a]]
    assert not bad, "imports outside FLOORS: " + ", ".join(f"{m} -> {d}" for m, d in bad)


def test_the_table_keeps_workflows_a_floor_above_core_and_io():
    for layer in CORE | {"io"}:
        assert not FLOORS[layer] & {"workflows", "report", "cli"}, layer
    assert not FLOORS["workflows"] & {"report", "cli"}
    assert "cli" not in FLOORS["report"]


def test_the_report_imports_no_solver():
    bad = sorted((m, d) for m, deps in import_graph().items() if _layer(m) == "report"
                 for d in deps if any(d == s or d.startswith(s + ".") for s in SOLVERS))
    assert not bad, "report modules import solvers: " + ", ".join(f"{m} -> {d}" for m, d in bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    cycles = _cycles(import_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def private_imports() -> list[str]:
    """``from .x import _name`` anywhere in the package: a module reading another's privates."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and (
                    node.level > 0 or (node.module or "").startswith("bayesupdate")):
                found += [f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {a.name}"
                          for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_no_module_imports_another_modules_private_names():
    """The import twin of ruff's SLF001 (which sees attributes only)."""
    assert private_imports() == []


def test_private_import_finder_finds_one(tmp_path, monkeypatch):
    pkg = tmp_path / "bayesupdate"
    pkg.mkdir()
    (pkg / "a.py").write_text("from .b import _hidden\nfrom .b import visible as _alias\n")
    monkeypatch.setitem(globals(), "PACKAGE", pkg)
    assert private_imports() == ["bayesupdate/a.py:1 _hidden"]


def test_the_floors_page_is_read_and_names_the_solvers():
    """The page's table has every layer's row, and its report rule names every solver."""
    assert FLOORS["fem"] == {"errors", "options"} and "modalfit" in FLOORS["estimate"]
    assert "workflows" not in FLOORS["io"] and "report" in FLOORS["cli"]
    text = LAYERS_PAGE.read_text()
    missing = [s for s in SOLVERS if f"`{s.removeprefix('bayesupdate.')}`" not in text]
    assert not missing, f"docs/layers.md does not name the solvers {missing}"


def test_read_floors_reads_a_table(tmp_path):
    page = tmp_path / "layers.md"
    page.write_text("# x\n\n| layer | may import |\n|---|---|\n| a | |\n| b | a, c |\n\nafter\n")
    assert read_floors(page) == {"a": set(), "b": {"a", "c"}}
