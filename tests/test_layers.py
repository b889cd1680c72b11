"""The package layout is the data flow: a lower layer never imports a higher one (README)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "lpvlane"
LAYERS = ("vehicle", "road", "plant", "lpv", "synthesis", "control", "sim", "experiments",
          "report")


def _imported_layers(path: Path) -> set[tuple[str, int]]:
    """(layer, line) of every ``lpvlane.<layer>`` import in a module, lazy ones included."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for n in names:
            parts = n.split(".")
            if parts[0] == "lpvlane" and len(parts) > 1:
                out.add((parts[1], node.lineno))
    return out


def test_no_lower_layer_imports_a_higher_one():
    rank = {name: i for i, name in enumerate(LAYERS)}
    bad = []
    for path in ROOT.rglob("*.py"):
        layer = path.relative_to(ROOT).parts[0]
        if layer not in rank:
            continue
        for other, line in _imported_layers(path):
            if other == "cli" or (other in rank and rank[other] > rank[layer]):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports lpvlane.{other}")
    assert not bad, "\n".join(sorted(bad))


def test_the_check_sees_a_lazy_upward_import(tmp_path):
    mod = tmp_path / "m.py"
    mod.write_text("def f():\n    from lpvlane.report.suite_report import x\n")
    assert ("report", 2) in _imported_layers(mod)
