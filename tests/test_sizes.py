"""The size limits of the package's code (issue "one house"), read from the source with ``ast``.

No module over 600 lines, no function over 100 lines (its ``def`` line to its last), no
function over 8 parameters (``self``/``cls`` not counted; dataclass constructors are
generated, not written, so they do not appear here).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "bayesupdate"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 100
MAX_PARAMETERS = 8


def oversize(root: Path = PACKAGE) -> list[str]:
    """Every module, function and signature over the limits, one line each."""
    found = []
    for path in sorted(root.rglob("*.py")):
        source = path.read_text()
        name = path.relative_to(root.parent)
        if len(source.splitlines()) > MAX_MODULE_LINES:
            found.append(f"{name}: {len(source.splitlines())} lines")
        for node in ast.walk(ast.parse(source, str(path))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            lines = node.end_lineno - node.lineno + 1
            a = node.args
            params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *filter(None, (a.vararg, a.kwarg))]
            n = len(params) - (1 if a.args and a.args[0].arg in ("self", "cls") else 0)
            if lines > MAX_FUNCTION_LINES:
                found.append(f"{name}:{node.lineno} {node.name}: {lines} lines")
            if n > MAX_PARAMETERS:
                found.append(f"{name}:{node.lineno} {node.name}: {n} parameters")
    return found


def test_no_module_function_or_signature_is_over_the_limits():
    assert oversize() == []


def test_the_size_check_finds_each_kind(tmp_path):
    pkg = tmp_path / "bayesupdate"
    pkg.mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(101))
    (pkg / "a.py").write_text(f"def long():\n{body}\n\n\ndef wide(self, a, b, c, d, e, f, g, h, i):"
                              "\n    pass\n" + "\n" * 500)
    assert [s.split(": ")[1] for s in oversize(pkg)] == ["606 lines", "102 lines",
                                                         "9 parameters"]
