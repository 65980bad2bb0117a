"""vkt_core lies beneath every other package: it imports the standard library and itself only, so any member can
depend on it without a cycle (docs/architecture.md, "Imports point one way")."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[2] / "packages" / "core" / "src" / "vkt_core"


def test_vkt_core_imports_the_standard_library_and_itself_only():
    imported = {}
    for path in sorted(CORE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                imported.setdefault(name.split(".")[0], path.name)
    outside = {top: where for top, where in imported.items() if top not in sys.stdlib_module_names | {"vkt_core"}}
    assert imported and not outside, outside
