"""The workspace's import graph, walked statically over the sources of packages/*/src/vkt_*: which files a `vkt`
command can execute or read (tests/pipeline/test_dvc_contract.py holds dvc.yaml's deps against it) and which
modules import each other (tests/core/test_layering.py: none may). Test modules import it by name: tests/ is on
sys.path (pytest puts the folder of tests/conftest.py there)."""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

PACKAGES = Path(__file__).resolve().parents[1] / "packages"
CLI_MODULE = "vkt_pipeline.cli"
VALIDATION_ONLY = "# validates params only"  # the comment that marks a function as checking params alone
RESOURCE = re.compile(r"^(vkt_\w+):([\w./-]+)$")  # `vkt_envs:kuka/assets/iiwa_wsg50.yaml`, as load_robot_spec reads


def workspace_modules(packages: Path = PACKAGES) -> dict[str, Path]:
    """Every module of the workspace packages (packages/*/src/vkt_*), by dotted name."""
    modules = {}
    for src in sorted(packages.glob("*/src")):
        for path in sorted(src.rglob("*.py")):
            parts = path.relative_to(src).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            if parts and parts[0].startswith("vkt_"):
                modules[".".join(parts)] = path
    return modules


class ImportGraph:
    """The workspace files a module can execute or read: a static walk over `import` and `from ... import`
    statements anywhere in a module (top level and inside functions and methods), followed transitively.

    Importing `a.b.c` executes a/__init__.py, a/b/__init__.py and a/b/c.py, so each counts; `from a.b import c`
    counts a.b.c when c is a submodule. Two kinds of indirect loading are followed too, and one kind of import
    left out:
    - `importlib.import_module(...)`: in a module that calls it, every string constant naming a workspace module
      (vkt_envs.registry names its environments so);
    - `if typing.TYPE_CHECKING:` blocks are left out: only a type checker reads them;
    - data files: a string constant naming a non-Python file or folder next to the module or in its top package
      (vkt_chain's `robots`, the kuka `assets`, vkt_pipeline's `paper_results.yaml`), or a `vkt_x:inner/path`
      resource string.
    """

    def __init__(self, modules: dict[str, Path]):
        self.modules = modules
        self.top_dirs = {name: path.parent for name, path in modules.items() if "." not in name}
        self.trees: dict[str, ast.Module] = {}
        self.memo: dict[tuple[str, str], set] = {}  # (what, module) -> imports or data files

    def tree(self, name: str) -> ast.Module:
        if name not in self.trees:
            self.trees[name] = ast.parse(self.modules[name].read_text(), filename=str(self.modules[name]))
        return self.trees[name]

    def executed(self, name: str) -> list[str]:
        """The workspace modules that importing `name` executes: its packages' __init__ files, then itself."""
        parts = name.split(".")
        return [m for m in (".".join(parts[: i + 1]) for i in range(len(parts))) if m in self.modules]

    def _base(self, module: str, node: ast.ImportFrom) -> str:
        if not node.level:
            return node.module or ""
        package = module if self.modules[module].name == "__init__.py" else module.rpartition(".")[0]
        package = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
        return f"{package}.{node.module}" if node.module else package

    def statements(
        self, module: str, nodes: list[ast.AST] | None = None, *, deferred: bool = True, every: bool = False
    ) -> Iterator[ast.Import | ast.ImportFrom]:
        """The import statements in `nodes` (default: the whole module). With `every`, all of them, as a reader
        sees them; else those that can decide a stage's output: not in `TYPE_CHECKING` blocks (Python never
        executes them) nor in functions marked as validating params only, and with deferred=False not in any
        function body (what merely importing the module executes)."""
        pending = list(self.tree(module).body if nodes is None else nodes)
        while pending:
            node = pending.pop()
            if not every:
                function = isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
                if function and (not deferred or self.validates_params_only(module, node)):
                    continue
                if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
                    pending.extend(node.orelse)  # a type checker's imports
                    continue
            if isinstance(node, ast.Import | ast.ImportFrom):
                yield node
            pending.extend(ast.iter_child_nodes(node))

    def imports(self, module: str, nodes: list[ast.AST] | None = None, *, deferred: bool = True) -> set[str]:
        """The workspace modules imported by `nodes` (default: the whole module). With deferred=False, imports
        inside function bodies are left out: what merely importing the module executes."""
        found: set[str] = set()
        for node in self.statements(module, nodes, deferred=deferred):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    found.update(self.executed(alias.name))
            else:
                base = self._base(module, node)
                found.update(self.executed(base))
                for alias in node.names:
                    found.update(self.executed(f"{base}.{alias.name}"))
        if nodes is None and "import_module" in self.modules[module].read_text():
            for constant in self.strings(module):
                found.update(self.executed(constant) if constant in self.modules else [])
        return found

    def named(self, module: str) -> set[str]:
        """The workspace modules that `module`'s import statements name, every one of them (in functions and
        `TYPE_CHECKING` blocks too: a reader follows them all): `import a.b` names a.b, `from a import b` names a.b
        where b is a submodule, else a. The packages around a named module, which importing it executes too, are
        not named: a submodule's `from vkt_x.y import z` does not depend on vkt_x/__init__.py."""
        found = set()
        for node in self.statements(module, every=True):
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            else:
                base = self._base(module, node)
                found.update(f"{base}.{a.name}" if f"{base}.{a.name}" in self.modules else base for a in node.names)
        return {name for name in found if name in self.modules} - {module}

    def validates_params_only(self, module: str, node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
        """A function marked by the comment line above it as checking params alone (params.py builds other
        packages' config classes to validate a file): its imports decide no stage's output, so they are no
        stage's dependency. The mark is the one exception to following every import."""
        above = self.modules[module].read_text().splitlines()[node.lineno - 2 - len(node.decorator_list)]
        return above.strip().startswith(VALIDATION_ONLY)

    def strings(self, module: str) -> set[str]:
        return {
            node.value
            for node in ast.walk(self.tree(module))
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and len(node.value) < 200
        }

    def data_files(self, module: str) -> set[Path]:
        """Non-Python files, and folders that are not packages, that the module names by a string constant."""
        if ("data", module) not in self.memo:
            self.memo["data", module] = self._data_files(module)
        return self.memo["data", module]

    def _data_files(self, module: str) -> set[Path]:
        top = self.top_dirs[module.split(".")[0]]
        found = set()
        for constant in self.strings(module):
            resource = RESOURCE.match(constant)
            if resource and resource[1] in self.top_dirs:
                within, candidates = self.top_dirs[resource[1]], [self.top_dirs[resource[1]] / resource[2]]
            elif constant.strip() and not constant.startswith("/") and "\n" not in constant:
                within, candidates = top, [self.modules[module].parent / constant, top / constant]
            else:
                continue
            if ".." in Path(constant).parts:
                continue
            for candidate in candidates:
                python = candidate.suffix == ".py" or (candidate / "__init__.py").exists()
                if candidate.exists() and not python and candidate.resolve().is_relative_to(within.resolve()):
                    found.add(candidate)
        return found

    def closure(self, start: set[str]) -> set[str]:
        """Every workspace module reachable from `start` through import statements anywhere in a module."""
        seen: set[str] = set()
        pending = list(start)
        while pending:
            module = pending.pop()
            if module not in seen:
                seen.add(module)
                if ("imports", module) not in self.memo:
                    # cli.py runs only the subcommand's function (cli_entry); importing it runs its top level only
                    self.memo["imports", module] = self.imports(module, deferred=module != CLI_MODULE)
                pending.extend(self.memo["imports", module] - seen)
        return seen

    def cli_entry(self, function: str) -> set[str]:
        """What `vkt <subcommand>` imports: cli.py's top level, then the function the subcommand calls and the
        cli.py functions it calls in turn (not every command's imports: each imports its stage lazily)."""
        tree = self.tree(CLI_MODULE)
        functions = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
        found = set(self.executed(CLI_MODULE)) | self.imports(CLI_MODULE, deferred=False)
        pending, seen = [function], set()
        while pending:
            name = pending.pop()
            if name in seen:
                continue
            seen.add(name)
            found |= self.imports(CLI_MODULE, functions[name].body)
            calls = [
                n.func.id for n in ast.walk(functions[name]) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
            ]
            pending.extend(c for c in calls if c in functions)
        return found

    def files(self, function: str) -> set[Path]:
        """The workspace files (sources and data) that the cli function `function` can execute or read."""
        modules = self.closure(self.cli_entry(function)) | {CLI_MODULE}
        return {self.modules[m] for m in modules} | {f for m in modules for f in self.data_files(m)}


def made_up_workspace(root: Path, files: dict[str, str]) -> tuple[Path, ImportGraph]:
    """For tests of the walk itself: a workspace under `root` of one package whose src folder holds `files` (path
    -> text); returns that folder and the workspace's graph."""
    src = root / "packages" / "demo" / "src"
    for name, text in files.items():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_text(text)
    return src, ImportGraph(workspace_modules(root / "packages"))


def import_cycles(graph: ImportGraph) -> list[list[str]]:
    """One cycle per group of workspace modules that import each other through `ImportGraph.named` (the strongly
    connected components of that graph, Tarjan's algorithm): [a, b, ..., a], each module naming the next."""
    named = {module: sorted(graph.named(module)) for module in sorted(graph.modules)}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[set[str]] = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for other in named[module]:
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            group = {stack.pop()}
            while module not in group:
                group.add(stack.pop())
            if len(group) > 1:
                groups.append(group)

    for module in named:
        if module not in index:
            visit(module)
    return [_cycle_through(min(group), group, named) for group in groups]


def _cycle_through(start: str, group: set[str], named: dict[str, list[str]]) -> list[str]:
    """The shortest path of imports from `start` back to it within `group` (breadth first)."""
    paths = {start: [start]}
    pending = [start]
    while pending:
        module = pending.pop(0)
        for other in named[module]:
            if other == start:
                return [*paths[module], start]
            if other in group and other not in paths:
                paths[other] = [*paths[module], other]
                pending.append(other)
    raise AssertionError(f"{start} is in a cycle of {sorted(group)} but no path leads back to it")
