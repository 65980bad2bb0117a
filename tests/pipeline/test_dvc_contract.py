"""DVC's contract: the same code and params give the same outputs, so an edit to the code a stage runs must make
that stage (and what is downstream of it) stale.

The first test checks dvc.yaml against the code: for every stage, the workspace files its `vkt` command can execute
must lie under one of the stage's `deps`. Which files a command can execute is found statically, by an import-graph
walk over the sources (see `ImportGraph`, tests/import_graph.py), not by running the stages (that needs simulators,
data and minutes). The walk is a deliberate over-approximation: it follows every import statement of a module, the
ones inside functions too, whether or not the stage ever calls that function. Only the `vkt` command line itself
(cli.py, whose functions import every stage lazily) is followed function by function, from the subcommand the
stage's `cmd` names. Over-approximating is the safe side: at worst a stage is re-run for an edit it did not need.

The tests marked slow check DVC itself, on a scratch copy of the repository with a dvc.lock recorded over
placeholder outputs: after an edit to vkt_chain, `dvc status` reports `prepare` and everything downstream of it as
changed; after an edit to one report module, only the report.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
from import_graph import ImportGraph, made_up_workspace, workspace_modules

ROOT = Path(__file__).resolve().parents[2]


# --- dvc.yaml against the import graph -------------------------------------------------------------------------

FILE_OUTS = {".json", ".csv", ".md", ".txt", ".yaml", ".tex", ".png"}  # outs that are files, not folders


def stage_bodies(dvc_yaml: Path) -> dict[str, dict]:
    """dvc.yaml's stages by name, a `foreach` stage by its `do` (its deps and outs still templated)."""
    return {name: stage.get("do", stage) for name, stage in yaml.safe_load(dvc_yaml.read_text())["stages"].items()}


def cli_function(cmd) -> str:
    """The name of the cli.py function that a stage's `exec vkt ...` command runs, found by the cli's own parser."""
    from vkt_pipeline.cli import parser
    from vkt_pipeline.sweep import vkt_arguments

    assert isinstance(cmd, str), f"{cmd!r}: not one `exec vkt` command; extend this test"
    return parser().parse_args(vkt_arguments(cmd, "test")).function.__name__


def covered(path: Path, deps: list[str]) -> bool:
    return any(path == ROOT / dep or ROOT / dep in path.parents for dep in deps if "${" not in dep)


def out_names(entries: list) -> list[str]:
    return [name for entry in entries for name in (entry if isinstance(entry, dict) else [entry])]


def produced(dep: str, outs: list[str]) -> bool:
    """Whether `dep` is some stage's output, or a folder of outputs (an out `data/${key}` produces `data/aloha`
    and `data/`)."""

    def matches(part: str, template: str) -> bool:
        pattern = "".join(
            "[^/]+" if piece.startswith("${") else re.escape(piece) for piece in re.split(r"(\$\{[^}]*\})", template)
        )
        return re.fullmatch(pattern, part) is not None

    dep_parts = Path(dep).parts
    return any(len(dep_parts) <= len(Path(out).parts) and all(map(matches, dep_parts, Path(out).parts)) for out in outs)


def short(paths: list[Path]) -> list[str]:
    """Paths relative to the repository; when many are in one package, the package folder and their names."""
    lines, by_package = [], {}
    for path in sorted(paths):
        package = next((p for p in path.parents if p.parent.name == "src"), path.parent)
        by_package.setdefault(package, []).append(path)
    for package, files in by_package.items():
        if len(files) > 3:
            names = ", ".join(str(f.relative_to(package)) for f in files)
            lines.append(f"{package.relative_to(ROOT)}  (the folder, or its {len(files)} reached files: {names})")
        else:
            lines.extend(str(f.relative_to(ROOT)) for f in files)
    return lines


def contract_problems(dvc_yaml: Path) -> list[str]:
    """What breaks the contract in `dvc_yaml`: per stage, the workspace files its command can run (or read) that
    none of its deps covers; code deps that are missing or that the command never reaches; other deps that
    neither exist nor are produced by a stage."""
    graph = ImportGraph(workspace_modules())
    bodies = stage_bodies(dvc_yaml)
    outs = [out for body in bodies.values() for out in out_names(body.get("outs", []) + body.get("metrics", []))]
    problems = []
    for name, body in bodies.items():
        deps, reached = body.get("deps", []), graph.files(cli_function(body["cmd"]))
        missing = sorted(path for path in reached if not covered(path, deps))
        if missing:
            lines = "\n    ".join(short(missing))
            problems.append(f"{name} (`{body['cmd']}`) runs code it does not depend on; add to its deps:\n    {lines}")
        for dep in deps:
            if "${" in dep:
                continue
            if dep.startswith("packages/"):
                if not (ROOT / dep).exists():
                    problems.append(f"{name}: dep {dep} does not exist")
                elif not any(covered(path, [dep]) for path in reached):
                    problems.append(f"{name}: dep {dep} holds nothing `{body['cmd']}` imports or reads; remove it")
            elif not (ROOT / dep).exists() and not produced(dep, outs):
                problems.append(f"{name}: dep {dep} neither exists nor is any stage's output")
    return problems


def test_every_stage_depends_on_the_code_it_runs():
    """For each stage of dvc.yaml: every workspace file (vkt_* source or package data) that its `vkt` command can
    execute or read, by the static import walk above, lies under one of its deps; every code dep exists and holds
    something the command reaches; every other dep exists or is a stage's output."""
    problems = contract_problems(ROOT / "dvc.yaml")
    assert not problems, "dvc.yaml breaks DVC's contract (same code + params -> same outputs):\n" + "\n".join(problems)


def test_the_import_walk_follows_lazy_relative_and_dynamic_imports(tmp_path):
    """The walk itself, on a made-up workspace: imports in functions, `from a import submodule`, relative imports,
    importlib.import_module by name, data files named by a string, and what importing a package executes."""
    files = {
        "vkt_a/__init__.py": "",
        "vkt_a/top.py": "def run():\n    from vkt_b import sub\n    from . import near\n",
        "vkt_a/near.py": "import importlib\nNAMES = {'x': 'vkt_b.dyn'}\nimportlib.import_module(NAMES['x'])\n",
        "vkt_a/unused.py": "",
        "vkt_a/tables/spec.yaml": "",
        "vkt_b/__init__.py": "from vkt_b.base import X\n",
        "vkt_b/base.py": "X = 1\n",
        "vkt_b/sub.py": "SPEC = 'vkt_a:tables/spec.yaml'\n",
        "vkt_b/dyn.py": "from pathlib import Path\nASSETS = Path(__file__).parent / 'assets'\n",
        "vkt_b/assets/mesh.stl": "",
    }
    src, graph = made_up_workspace(tmp_path, files)
    modules = graph.closure({"vkt_a.top"})
    assert modules == {"vkt_a", "vkt_a.top", "vkt_a.near", "vkt_b", "vkt_b.base", "vkt_b.sub", "vkt_b.dyn"}
    assert set().union(*map(graph.data_files, modules)) == {src / "vkt_a/tables/spec.yaml", src / "vkt_b/assets"}


# --- dvc status on a scratch copy ------------------------------------------------------------------------------


def dvc(root: Path, *args: str) -> str:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "DVC_SITE_CACHE_DIR": str(root.parent / "dvc-site")}
    done = subprocess.run([sys.executable, "-m", "dvc", *args], cwd=root, env=env, capture_output=True, text=True)
    assert done.returncode == 0, f"dvc {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def status(root: Path) -> dict[str, dict[str, str]]:
    """`dvc status --json`: each stale stage's changed deps, path -> how it changed."""
    found = json.loads(dvc(root, "status", "--json") or "{}")
    return {
        stage: {
            path: how
            for change in changes
            if isinstance(change, dict)
            for path, how in change.get("changed deps", {}).items()
        }
        for stage, changes in found.items()
    }


@pytest.fixture(scope="module")
def locked_copy(tmp_path_factory):
    """The repository's tracked files as they are in the working tree (uncommitted edits included), in a fresh git
    repository, with a placeholder for every stage's outputs and a dvc.lock recorded by `dvc commit -f`: a
    pipeline that is up to date without having run. Gives its root and DVC's stage graph (stage -> the stages
    it runs after)."""
    if shutil.which("git") is None:
        pytest.skip("needs git")
    root = tmp_path_factory.mktemp("contract") / "repo"
    listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True).stdout
    for name in filter(None, listed.decode().split("\0")):
        if (ROOT / name).is_file():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, root / name)
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)

    from dvc.repo import Repo

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DVC_SITE_CACHE_DIR", str(root.parent / "dvc-site"))  # as dvc() does: nothing outside tmp
        with Repo(str(root)) as repo:
            stages = list(repo.index.stages)
            after = {stage.name: {before.name for before in repo.index.graph.successors(stage)} for stage in stages}
            for stage in stages:
                for out in stage.outs:
                    path = root / out.def_path
                    if path.suffix in FILE_OUTS:
                        path.parent.mkdir(parents=True, exist_ok=True)
                        path.write_text(f"{stage.name}\n")
                    else:
                        path.mkdir(parents=True, exist_ok=True)
                        (path / "placeholder").write_text(f"{stage.name}\n")
    dvc(root, "commit", "--force", "--quiet")
    assert status(root) == {}, "same code, same params, same outputs: nothing should be stale"
    return root, after


def downstream(after: dict[str, set[str]], roots: set[str]) -> set[str]:
    """The stages in `roots` and every stage that runs after one of them, transitively."""
    found = set(roots)
    while grown := {stage for stage, before in after.items() if before & found} - found:
        found |= grown
    return found


@contextmanager
def edited(root: Path, relative: str):
    """`relative`, in the copy at `root`, with one more line; restored afterwards."""
    path = root / relative
    text = path.read_text()
    path.write_text(text + "# an edit (test_dvc_contract)\n")
    try:
        yield
    finally:
        path.write_text(text)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")
def test_an_edit_to_vkt_chain_makes_prepare_and_everything_downstream_stale(locked_copy):
    """`dvc status` judges each stage by its own deps: it does not look through an output that has not been rebuilt
    yet. So `prepare` and everything downstream of it are reported after an edit to the projection only because
    each of them lists vkt_chain, which it runs (test_every_stage_depends_on_the_code_it_runs)."""
    root, after = locked_copy
    with edited(root, "packages/chain/src/vkt_chain/camera.py"):
        stale = status(root)
    prepare = {stage for stage in after if stage.split("@")[0] == "prepare"}
    assert prepare, "dvc.yaml has no prepare stage"
    expected = downstream(after, prepare)
    assert {stage.split("@")[0] for stage in expected} >= {"prepare", "pretrain", "fit_head", "evaluate", "report"}
    assert sorted(expected - set(stale)) == [], "stale after an edit to vkt_chain, but dvc status says up to date"
    for stage in expected:
        assert stale[stage].get("packages/chain/src/vkt_chain") == "modified", (stage, stale[stage])


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")
def test_an_edit_to_one_report_module_leaves_the_training_stages_alone(locked_copy):
    """The converse: vkt_pipeline's modules are deps one by one, so an edit to the LaTeX tables makes only the
    stages that import them stale (the report), not every pretraining run."""
    root, _ = locked_copy
    relative = "packages/pipeline/src/vkt_pipeline/tables.py"
    graph = ImportGraph(workspace_modules())
    bodies = stage_bodies(ROOT / "dvc.yaml")
    readers = {name for name, body in bodies.items() if ROOT / relative in graph.files(cli_function(body["cmd"]))}
    assert readers == {"report"}
    with edited(root, relative):
        stale = status(root)
    assert {stage.split("@")[0] for stage in stale} == readers
    assert status(root) == {}, "restoring the file makes the pipeline up to date again"
