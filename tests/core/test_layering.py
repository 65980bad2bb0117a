"""Imports point one way (docs/architecture.md): vkt_core lies beneath every other package, importing the standard
library and itself only, so any member can depend on it without a cycle; and no workspace module imports itself
through others, counting every import statement a reader sees (in functions and TYPE_CHECKING blocks too)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

from import_graph import ImportGraph, import_cycles, made_up_workspace, workspace_modules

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


def test_no_workspace_module_imports_itself_through_others():
    cycles = import_cycles(ImportGraph(workspace_modules()))
    assert not cycles, "modules that import each other (each names the next):\n" + "\n".join(map(" -> ".join, cycles))


def test_a_cycle_through_a_function_or_a_type_checking_import_is_named(tmp_path):
    """The walk behind the test above, on a made-up workspace: a cycle closed by an import inside a function, one
    closed by a TYPE_CHECKING import, and a package whose __init__ imports its submodules, which is no cycle."""
    files = {
        "vkt_a/__init__.py": "from vkt_a.env import Env\n",  # a submodule's `from vkt_a.x import` is not this
        "vkt_a/env.py": "from vkt_a.expert import plan\n",
        "vkt_a/expert.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from vkt_a.env import Env\n",
        "vkt_a/tasks.py": "import vkt_a.env\n",
        "vkt_b/__init__.py": "",
        "vkt_b/cli.py": "def main():\n    from vkt_b import sweep\n",
        "vkt_b/sweep.py": "from . import plan\n",
        "vkt_b/plan.py": "def run():\n    from .cli import main\n",
    }
    _, graph = made_up_workspace(tmp_path / "cycles", files)
    assert graph.named("vkt_a.env") == {"vkt_a.expert"} and graph.named("vkt_a.tasks") == {"vkt_a.env"}
    assert sorted(import_cycles(graph)) == [
        ["vkt_a.env", "vkt_a.expert", "vkt_a.env"],
        ["vkt_b.cli", "vkt_b.sweep", "vkt_b.plan", "vkt_b.cli"],
    ]
    _, broken = made_up_workspace(tmp_path / "none", {**files, "vkt_a/expert.py": "", "vkt_b/plan.py": ""})
    assert import_cycles(broken) == []
