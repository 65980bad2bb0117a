"""Imports point one way (docs/architecture.md): vkt_core lies beneath every other package, importing the standard
library, NumPy (the interfaces' arrays) and itself only, so any member can depend on it without a cycle; and no
workspace module imports itself through others, counting every import statement a reader sees (in functions and
TYPE_CHECKING blocks too)."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

from import_graph import ImportGraph, import_cycles, made_up_workspace, workspace_modules

CORE = Path(__file__).resolve().parents[2] / "packages" / "core" / "src" / "vkt_core"


def test_vkt_core_imports_the_standard_library_numpy_and_itself_only():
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
    allowed = sys.stdlib_module_names | {"numpy", "vkt_core"}
    outside = {top: where for top, where in imported.items() if top not in allowed}
    assert imported and not outside, outside


def test_each_package_imports_only_the_members_its_pyproject_depends_on():
    """A package's imports of other members (every statement, in functions too) are among the `vkt-*` dependencies
    its pyproject.toml declares, so installing it installs what it runs: vkt_heads and vkt_baselines name an
    Observation (vkt_core.interfaces) without depending on vkt_envs and its simulators."""
    graph = ImportGraph(workspace_modules())
    undeclared = {}
    for pyproject in sorted(CORE.parents[2].glob("*/pyproject.toml")):
        declared = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
        own = f"vkt_{pyproject.parent.name}"
        members = {re.match(r"[\w-]+", d)[0].replace("-", "_") for d in declared if d.startswith("vkt-")} | {own}
        for module in (m for m in graph.modules if m.split(".")[0] == own):
            outside = {name.split(".")[0] for name in graph.named(module)} - members
            if outside:
                undeclared[module] = sorted(outside)
    assert not undeclared, undeclared
    heads = {pyproject: tomllib.loads((CORE.parents[2] / pyproject / "pyproject.toml").read_text())["project"]
             for pyproject in ("heads", "baselines")}  # fmt: skip
    assert all("vkt-envs" not in project["dependencies"] for project in heads.values())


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
