"""`vkt sweep`: the DVC pipeline's stages as Slurm job arrays, all queued in one call through submitit.

`dvc repro` runs one stage entry after another on one machine; a cluster can run every entry of a matrix stage
(one environment, one backbone, one policy) as its own job. The sweep reads dvc.yaml and expands each stage's
`foreach` from the chosen parameter file, as DVC does (environments, pretrain.runs, policies, ...; a stage
without one is a single task), then submits each task waiting (`afterok`) for the tasks whose outputs it reads
(a dependency is an output path, or a path inside or around one, as in DVC's own graph); a stage's tasks of the
same waits and resources share a job array. So the whole pipeline is queued at once, and the scheduler starts a
task when those it reads have succeeded.

Each task runs its entry's command (`exec vkt pretrain vkt_general`, less the exec) in the repository root, in the
job's own process, with `--params` set to the sweep's parameter file, through the `vkt` command line the sweep is
handed (`vkt_pipeline.cli.run_command`: the command line runs the sweep, so the sweep does not import it). A task
that is preempted or reaches its time limit is requeued (submitit's Checkpointable): nothing in memory needs saving,
because every stage resumes on its own from what it left on disk (finished episodes and annotations, the trainer's
last checkpoint, finished evaluation repeats). For the same reason a task ends at SIGTERM (`scancel`), which submitit's
jobs ignore.

The cluster profile (slurm/<name>.yaml) says where and with what: partition, GPUs, CPUs, memory and time limit
per stage (or per task, `<stage>@<pattern>`), the array parallelism cap, the shared log folder. `cluster: local`
runs the same tasks on this machine through submitit's local executor, one array after another (no scheduler to
hold dependencies).
The sweep does not write dvc.lock: `dvc commit -f` records its outputs afterwards (slurm/README.md).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import shlex
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Any

import submitit
from submitit.core.utils import FailedJobError

from vkt_pipeline.cluster import ClusterProfile, Resources, dvc_stages, load_cluster
from vkt_pipeline.profiles import load_params
from vkt_pipeline.resolved import resolved

log = logging.getLogger("vkt")

_VARIABLE = re.compile(r"\$\{\s*([\w.-]+)\s*\}")
Command = Callable[[list[str]], None]  # runs one `vkt` argument list in this process, its errors propagating


def _lookup(scope: dict, name: str, where: str) -> Any:
    value: Any = scope
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            raise ValueError(f"dvc.yaml {where}: ${{{name}}} is not in the parameter file")
        value = value[part]
    return value


def _fill(text: str, scope: dict, where: str) -> str:
    """dvc.yaml's ${...} interpolation of one string: ${key}, ${item.field} or a parameter."""
    return _VARIABLE.sub(lambda m: str(_lookup(scope, m.group(1), where)), text)


def _paths(entries: list, scope: dict, where: str) -> tuple[PurePosixPath, ...]:
    names = [next(iter(e)) if isinstance(e, dict) else e for e in entries or []]  # `- path: {cache: false}`
    return tuple(PurePosixPath(_fill(str(name), scope, where)) for name in names)


@dataclass(frozen=True)
class Stage:
    """A stage of dvc.yaml expanded for one parameter file: a task per foreach entry."""

    name: str
    keys: tuple[str | None, ...]  # the foreach keys; (None,) for a stage without foreach
    commands: tuple[str, ...]  # each task's cmd, interpolated
    reads: tuple[tuple[PurePosixPath, ...], ...]  # each task's deps
    writes: tuple[tuple[PurePosixPath, ...], ...]  # each task's outs and metrics
    after: tuple[str, ...] = ()  # the stages whose outputs it reads

    @property
    def tasks(self) -> tuple[str, ...]:
        """Its tasks' names as DVC gives them: `<stage>@<key>`, or the stage's name without foreach."""
        return tuple(self.name if key is None else f"{self.name}@{key}" for key in self.keys)

    @property
    def deps(self) -> tuple[PurePosixPath, ...]:  # of all its tasks
        return tuple(path for paths in self.reads for path in paths)

    @property
    def outs(self) -> tuple[PurePosixPath, ...]:
        return tuple(path for paths in self.writes for path in paths)


def _reads(deps: tuple[PurePosixPath, ...], outs: tuple[PurePosixPath, ...]) -> bool:
    """A dependency reads an output when either path holds the other (a file of a folder, or the folder)."""
    return any(d == o or d in o.parents or o in d.parents for d in deps for o in outs)


def expand_pipeline(definitions: dict[str, dict], raw: dict) -> list[Stage]:
    """Expand every stage with the parameter file `raw`; stages in dvc.yaml's order, moved after those they read
    where needed."""
    stages = []
    for name, spec in definitions.items():
        where = f"stage {name}"
        if "matrix" in spec:
            raise ValueError(f"dvc.yaml {where}: matrix stages are not supported by the sweep (use foreach)")
        if "foreach" in spec:
            entries = spec["foreach"]
            if isinstance(entries, str):
                match = _VARIABLE.fullmatch(entries.strip())
                entries = _lookup(raw, match.group(1), where) if match else entries
            if not isinstance(entries, dict):
                raise ValueError(f"dvc.yaml {where}: foreach must expand to a mapping, got {entries!r}")
            if not entries:  # no entry, no stage, as in DVC (the default profile imports no dataset)
                continue
            body, scopes = spec["do"], [(key, {**raw, "key": key, "item": item}) for key, item in entries.items()]
        else:
            body, scopes = spec, [(None, raw)]
        keys = tuple(key for key, _ in scopes)
        commands = tuple(_fill(body["cmd"], scope, where) for _, scope in scopes)
        for command in commands:
            vkt_arguments(command, where)
        produced = [*body.get("outs", []), *body.get("metrics", [])]
        reads = tuple(_paths(body.get("deps"), scope, where) for _, scope in scopes)
        writes = tuple(_paths(produced, scope, where) for _, scope in scopes)
        stages.append(Stage(name, keys, commands, reads, writes))
    stages = [replace(s, after=tuple(o.name for o in stages if o is not s and _reads(s.deps, o.outs))) for s in stages]
    ordered: list[Stage] = []
    while len(ordered) < len(stages):  # dvc.yaml's order, each stage after the ones it reads
        placed = {s.name for s in ordered}
        ready = [s for s in stages if s.name not in placed and set(s.after) <= placed]
        if not ready:
            raise ValueError(f"dvc.yaml: the stages {sorted({d.name for d in stages} - placed)} read each other")
        ordered.append(ready[0])
    return ordered


def vkt_arguments(command: str, where: str) -> list[str]:
    """The `vkt` arguments of a dvc.yaml command, `exec vkt <subcommand> ...` (the exec is for DVC's shell; the
    sweep runs the command in its own process)."""
    words = shlex.split(command)
    if words[:2] != ["exec", "vkt"] or len(words) < 3:
        raise ValueError(f"dvc.yaml {where}: the sweep runs `exec vkt <subcommand> ...` commands, not {command!r}")
    return words[2:]


def params_file(profile: str | None, params: str | Path = "params.yaml", root: str | Path = ".") -> Path:
    """The parameter file the tasks read: experiments/<profile>.yaml, or `params` (default params.yaml)."""
    root = Path(root)
    if profile is None:
        path = Path(params)
        return (path if path.is_absolute() else root / path).absolute()
    path = root / "experiments" / f"{profile}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (root / "experiments").glob("*.yaml"))
        raise FileNotFoundError(f"no profile {profile!r}: {path} does not exist (profiles: {known})")
    return path.absolute()


@dataclass(frozen=True)
class TaskArray:
    """A job array of one stage's tasks that ask for the same resources and wait for the same tasks."""

    stage: Stage
    indices: tuple[int, ...]  # its tasks, as indices of the stage's keys
    resources: Resources
    after: tuple[str, ...]  # the submitted tasks it waits for, by name

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.stage.tasks[i] for i in self.indices)

    @property
    def commands(self) -> tuple[str, ...]:
        return tuple(self.stage.commands[i] for i in self.indices)

    def describe(self, cluster: ClusterProfile) -> str:
        n = len(self.indices)
        tasks = f"{n} task{'s' if n > 1 else ''}" + (f", at most {cluster.array_parallelism} at once" if n > 1 else "")
        after = f"; after {', '.join(self.after)}" if self.after else ""
        return f"{self.stage.name:<19} {tasks}: {self.resources} [{', '.join(self.tasks)}]{after}"


def select_stages(pipeline: list[Stage], names: list[str] | None) -> list[Stage]:
    """The stages to submit, in pipeline order (the CLI's spelling `fit-head` is the stage `fit_head`)."""
    if not names:
        return pipeline
    known = [s.name for s in pipeline]
    chosen = {name.replace("-", "_") for name in names}
    unknown = sorted(chosen - set(known))
    if unknown:
        raise ValueError(f"--stages: no stage {unknown[0]!r} in dvc.yaml (stages: {known})")
    return [s for s in pipeline if s.name in chosen]


def task_graph(pipeline: list[Stage]) -> dict[str, tuple[str, ...]]:
    """Each task (DVC's name) -> the tasks of other stages whose outputs it reads, in pipeline order."""
    writers = [(s.name, task, outs) for s in pipeline for task, outs in zip(s.tasks, s.writes, strict=True)]
    return {
        task: tuple(w for stage, w, outs in writers if stage != s.name and _reads(deps, outs))
        for s in pipeline
        for task, deps in zip(s.tasks, s.reads, strict=True)
    }


def plan(cluster: ClusterProfile, pipeline: list[Stage], chosen: list[Stage]) -> list[TaskArray]:
    """The chosen stages' tasks as job arrays, each task after the chosen tasks it reads (for a task left out,
    taken as done, after the chosen ones it would have waited for), less those another of them already waits for;
    a stage's tasks of the same resources and the same waits share an array."""
    graph, chosen_tasks = task_graph(pipeline), {task for s in chosen for task in s.tasks}
    waits: dict[str, set[str]] = {}
    before: dict[str, set[str]] = {}  # every chosen task that must succeed first

    def waits_for(task: str) -> set[str]:
        if task not in waits:
            waits[task] = set()
            for read in graph[task]:
                waits[task] |= {read} if read in chosen_tasks else waits_for(read)
        return waits[task]

    def ancestors(task: str) -> set[str]:
        if task not in before:
            before[task] = set().union(*({w, *ancestors(w)} for w in waits_for(task)))
        return before[task]

    order = {task: i for i, task in enumerate(graph)}
    arrays = []
    for stage in chosen:
        groups: dict[tuple, list[int]] = {}
        for i, task in enumerate(stage.tasks):
            direct = waits_for(task)
            needed = {w for w in direct if not any(w in ancestors(v) for v in direct - {w})}
            resources = cluster.resources(stage.name, stage.keys[i])
            groups.setdefault((resources, tuple(sorted(needed, key=order.get))), []).append(i)
        arrays += [TaskArray(stage, tuple(ix), res, after) for (res, after), ix in groups.items()]
    return arrays


class StageTask(submitit.helpers.Checkpointable):
    """One array task: a dvc.yaml command (`exec vkt <subcommand> <key>`) in the repository root, in the job's own
    process, reading the sweep's parameter file, run by `run` (pickled with the task: a module-level function)."""

    def __init__(
        self, stage: str, command: str, params: Path, root: Path, cpus: int, distributed: bool = False, *, run: Command
    ):
        self.stage, self.command = stage, command  # command: dvc.yaml's cmd of the entry, `exec vkt ...`
        self.run = run
        self.params, self.root = Path(params), Path(root)
        self.cpus = cpus
        self.distributed = distributed

    def argv(self) -> list[str]:
        """`vkt` arguments: the command's own, after --params; evaluate gets --workers (os.cpu_count() on a node
        counts every core, not the task's)."""
        words = vkt_arguments(self.command, f"stage {self.stage}")
        workers = ["--workers", str(self.cpus)] if words[0] == "evaluate" else []
        return ["--params", str(self.params), *words, *workers]

    def __call__(self) -> None:
        os.chdir(self.root)  # every stage reads and writes relative to the repository root
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
        if self.distributed:  # RANK, WORLD_SIZE, MASTER_ADDR, ... from Slurm's tasks, as torchrun sets them
            submitit.helpers.TorchDistributedEnvironment().export(set_cuda_visible_devices=False)
        log.info("sweep task: vkt %s", shlex.join(self.argv()))
        with _ending_at_sigterm():
            self.run(self.argv())  # errors propagate: submitit records the trace and the job fails

    def checkpoint(self, *args: Any, **kwargs: Any) -> submitit.helpers.DelayedSubmission:
        """submitit calls this on preemption or time-out, before it requeues the task: the stage keeps its state on
        disk, so the requeued task is this same one, and it resumes where the stage stopped."""
        log.info("requeueing `%s`: it resumes from what the stage left on disk", self.command)
        return submitit.helpers.DelayedSubmission(self, *args, **kwargs)

    def __repr__(self) -> str:
        return f"StageTask({self.command!r})"


@contextlib.contextmanager
def _ending_at_sigterm() -> Iterator[None]:
    """SIGTERM ends the stage's command while it runs; afterwards submitit's handler is back (a requeue sends
    SIGTERM too, when the job is already leaving). Signal handlers belong to the main thread: elsewhere, as is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _end_at_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _end_at_sigterm(signum: int, frame: Any) -> None:
    """SIGTERM ends the task at once. submitit's jobs log SIGTERM and go on (a job is meant to save its state at
    the USR2 that follows a preemption's SIGTERM), so a `scancel`led task went on writing its stage's outputs
    until Slurm's KillWait (30 s by default) ran out and SIGKILL came: on Slurm 22.05 (slurm/test-slurm.sh) a
    pretraining task cancelled at step 20 trained on to its last step, 300, and a task submitted again in its
    place could have written the same run meanwhile. A stage has nothing in memory to save; SystemExit lets its
    cleanup (the temporary files of unfinished writes) run."""
    log.warning("SIGTERM (scancel or preemption): the task ends now; the stage resumes from what it left on disk")
    raise SystemExit(128 + signum)


@dataclass(frozen=True)
class SubmittedArray:
    array: TaskArray
    jobs: list  # submitit jobs, one per task

    @property
    def job_id(self) -> str:
        return str(self.jobs[0].job_id).split("_")[0]  # an array's tasks are <id>_<index>


def executor_parameters(cluster: ClusterProfile, array: TaskArray, after: list[str]) -> dict:
    """submitit's AutoExecutor parameters of one job array (None: not set); `after`: Slurm job ids."""
    r = array.resources
    return {
        "name": f"vkt-{array.stage.name}",
        "timeout_min": r.timeout_min,
        "cpus_per_task": r.cpus,
        "mem_gb": r.mem_gb,
        "gpus_per_node": r.gpus or None,  # no --gpus-per-node=0 line for CPU tasks
        "tasks_per_node": r.tasks,
        "slurm_partition": cluster.partition,
        "slurm_account": cluster.account,
        "slurm_qos": cluster.qos,
        "slurm_constraint": cluster.constraint,
        "slurm_array_parallelism": cluster.array_parallelism,
        "slurm_setup": list(cluster.setup) or None,
        "slurm_dependency": "afterok:" + ":".join(after) if after else None,
        "slurm_additional_parameters": {"requeue": True} if cluster.requeue else None,
        "local_setup": list(cluster.setup) or None,
    }


def dependency_ids(after: tuple[str, ...], submitted: list[SubmittedArray]) -> list[str]:
    """The Slurm ids of the tasks `after` names: an array's id where it waits for all of that array's tasks, else
    each task's own (`<array id>_<index>`; a job of one task has no index)."""
    ids = []
    for done in submitted:
        mine = [(task, job) for task, job in zip(done.array.tasks, done.jobs, strict=True) if task in after]
        ids += [done.job_id] if mine and len(mine) == len(done.jobs) else [str(job.job_id) for _, job in mine]
    return ids


def submit(
    cluster: ClusterProfile, arrays: list[TaskArray], params: Path, root: Path, *, run: Command
) -> list[SubmittedArray]:
    """Slurm: queue every array now, each after the tasks it waits for. Local: run them here, one after another.
    Each task runs its command through `run`."""
    root = Path(root).absolute()
    if cluster.cluster == "slurm" and not (shutil.which("sbatch") and shutil.which("srun")):
        raise ValueError(f"{cluster.path}: cluster: slurm, but sbatch/srun are not on PATH (try --dry-run)")
    submitted: list[SubmittedArray] = []
    for array in arrays:
        executor = submitit.AutoExecutor(
            cluster.log_dir(root),
            cluster=cluster.cluster,
            slurm_max_num_timeout=cluster.max_retries,
            local_max_num_timeout=cluster.max_retries,
        )
        after = dependency_ids(array.after, submitted) if cluster.cluster == "slurm" else []
        executor.update_parameters(**executor_parameters(cluster, array, after))
        r, name = array.resources, array.stage.name
        tasks = [StageTask(name, command, params, root, r.cpus, r.tasks > 1, run=run) for command in array.commands]
        if cluster.cluster == "local":
            jobs = _run_locally(executor, tasks, cluster.array_parallelism)
        else:
            try:
                jobs = executor.submit_array(tasks)
            except FailedJobError as err:
                queued = ", ".join(f"{s.array.stage.name} {s.job_id}" for s in submitted) or "none"
                raise ValueError(f"sbatch refused stage {name} (already queued: {queued}): {err}") from err
        submitted.append(SubmittedArray(array, jobs))
    return submitted


def _run_locally(executor, tasks: list[StageTask], cap: int) -> list:
    """At most `cap` tasks at once; the first failure stops the sweep (its error carries the task's log)."""
    jobs = []
    for start in range(0, len(tasks), cap):
        batch = executor.submit_array(tasks[start : start + cap])
        for job in batch:
            job.result()
        jobs.extend(batch)
    return jobs


def sweep(
    cluster: str | Path,
    profile: str | None = None,
    params: str | Path = "params.yaml",
    stages: list[str] | None = None,
    dry_run: bool = False,
    root: str | Path = ".",
    *,
    run: Command,
) -> list[str]:
    """Validate, expand and submit (or, dry, describe) the sweep, each task running its command through `run`;
    returns what to show, a line per stage."""
    root = Path(root).absolute()
    target = load_cluster(cluster, root)
    path = params_file(profile, params, root)
    pipeline = expand_pipeline(dvc_stages(root), resolved(load_params(path)))  # as DVC reads params.yaml
    arrays = plan(target, pipeline, select_stages(pipeline, stages))
    where = f"partition {target.partition}" if target.partition else "the default partition"
    if target.cluster == "local":
        where = "this machine"
    lines = [f"{target.path}: {target.cluster} on {where}; params {path}; logs in {target.log_dir(root)}"]
    if dry_run:
        return [*lines, *(array.describe(target) for array in arrays), "dry run: nothing submitted"]
    for done in submit(target, arrays, path, root, run=run):
        outcome = "done" if target.cluster == "local" else f"job {done.job_id}"
        lines.append(f"{done.array.describe(target)} -> {outcome}")
    return lines
