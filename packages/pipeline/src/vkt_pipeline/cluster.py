"""Cluster profiles (slurm/<name>.yaml) for `vkt sweep`: where its tasks run and with what.

A profile names the cluster ("slurm", or "local": submitit's local executor on this machine), the Slurm
partition, account, QoS and constraint, and per dvc.yaml stage the GPUs, CPUs, memory and time limit of each
task (one value for every stage, or a mapping `{default: ..., <stage>: ...}`), the array parallelism cap, the
shared log folder, the shell lines run before each task and the requeue policy. Every key is checked: a
misspelt one is a ClusterError naming the file and the closest known field.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from vkt_core.names import did_you_mean

CLUSTERS = ("slurm", "local")
TRAINING = ("pretrain", "fit_head", "openx_pretrain", "openx_finetune")  # a GPU each, unless the profile says
DATA_PARALLEL = ("pretrain", "openx_pretrain")  # one process per GPU (DDP in vkt_train); others run one process


class ClusterError(ValueError):
    pass


def _require(ok: bool, where: str, expected: str, value: Any) -> None:
    if not ok:
        raise ClusterError(f"{where}: expected {expected}, got {value!r}")


def _integer(value: Any, least: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


def dvc_stages(root: str | Path = ".") -> dict[str, dict]:
    """dvc.yaml's stage definitions, in its order."""
    path = Path(root) / "dvc.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"dvc.yaml not found in {Path(root).absolute()} (run vkt sweep in the repository root)")
    return dict(yaml.safe_load(path.read_text())["stages"])


@dataclass(frozen=True)
class Resources:
    """What one task of a stage's array asks for."""

    gpus: int
    cpus: int
    mem_gb: float
    timeout_min: int
    tasks: int  # processes per task: one per GPU for data-parallel stages, else 1

    def __str__(self) -> str:
        per = f" x {self.tasks} processes" if self.tasks > 1 else ""
        return f"{self.gpus} GPU, {self.cpus} CPU, {self.mem_gb:g} GB, {self.timeout_min} min{per}"


def _per_stage(raw: Any, where: str, default: dict, stages: tuple[str, ...], ok, expected: str) -> dict[str, Any]:
    """A value for every stage: one value sets all of them; a mapping sets the stages it names and, with a
    `default`, every other stage (without one, the others keep their built-in values). A key `<stage>@<pattern>`
    sets that stage's tasks whose foreach key matches the shell-style pattern (`fit_head@bct_*`), before the
    stage's own value; kept as given, in the file's order (the first that matches a task sets it)."""
    values = dict(raw) if isinstance(raw, dict) else {"default": raw}
    for key, value in values.items():
        known = key == "default" or str(key).partition("@")[0] in stages
        _require(known, f"{where}.{key}", f"a stage of {list(stages)}, '<stage>@<key pattern>' or 'default'", key)
        _require(ok(value), f"{where}.{key}", expected, value)
    if "default" not in values:
        values = {**default, **values}
    tasks = {key: value for key, value in values.items() if "@" in str(key)}
    return {**tasks, **{stage: values.get(stage, values["default"]) for stage in stages}}


@dataclass(frozen=True)
class ClusterProfile:
    """A cluster profile (slurm/<name>.yaml): where the sweep's tasks run and with what. The four resource fields
    take one value for every stage or a mapping `{default: ..., <stage>: ...}` of dvc.yaml's stage names."""

    path: str  # the file it was read from (not a field of the file)
    cluster: str = "slurm"  # "slurm", or "local" (submitit's local executor, on this machine)
    partition: str | None = None
    account: str | None = None
    qos: str | None = None
    constraint: str | None = None
    gpus_per_node: dict = field(default_factory=lambda: {"default": 0, **dict.fromkeys(TRAINING, 1)})
    cpus_per_task: dict = field(default_factory=lambda: {"default": 4})  # evaluate: also its worker processes
    mem_gb: dict = field(default_factory=lambda: {"default": 16})
    timeout_min: dict = field(default_factory=lambda: {"default": 240})
    array_parallelism: int = 16  # at most this many tasks of one array run at once
    log_folder: str = "slurm/logs/%j"  # relative to the repository root; must be seen by every node
    setup: tuple[str, ...] = ()  # shell lines run on the node before each task (module load ...)
    max_retries: int = 3  # requeues after a time-out (submitit's max_num_timeout; preemptions do not count)
    requeue: bool = True  # #SBATCH --requeue: Slurm may put a preempted task back in the queue

    @classmethod
    def known(cls) -> list[str]:
        return [f.name for f in fields(cls) if f.name != "path"]

    @classmethod
    def parse(cls, raw: Any, path: str, stages: tuple[str, ...]) -> ClusterProfile:
        """`stages`: dvc.yaml's stage names, which the per-stage mappings may use."""
        _require(isinstance(raw, dict), path, "a mapping of profile fields", raw)
        known = cls.known()
        for key in raw:
            if key not in known:
                raise ClusterError(f"{path}: {key}: no such field{did_you_mean(key, known)} (known fields: {known})")
        defaults = cls(path=path)
        values: dict[str, Any] = {"path": path}
        cluster = raw.get("cluster", defaults.cluster)
        _require(cluster in CLUSTERS, f"{path}: cluster", f"one of {list(CLUSTERS)}", cluster)
        values["cluster"] = cluster
        for name in ("partition", "account", "qos", "constraint"):
            value = raw.get(name)
            _require(value is None or isinstance(value, str), f"{path}: {name}", "a string", value)
            values[name] = value
        checks = {
            "gpus_per_node": (lambda v: _integer(v, 0), "a whole number of GPUs (0 or more)"),
            "cpus_per_task": (lambda v: _integer(v, 1), "a positive whole number of CPUs"),
            "mem_gb": (lambda v: isinstance(v, int | float) and not isinstance(v, bool) and v > 0, "GB above 0"),
            "timeout_min": (lambda v: _integer(v, 1), "a positive whole number of minutes"),
        }
        for name, (ok, expected) in checks.items():
            default = getattr(defaults, name)
            values[name] = _per_stage(raw.get(name, default), f"{path}: {name}", default, stages, ok, expected)
        for name, least in (("array_parallelism", 1), ("max_retries", 0)):
            value = raw.get(name, getattr(defaults, name))
            _require(_integer(value, least), f"{path}: {name}", f"a whole number of at least {least}", value)
            values[name] = value
        folder = raw.get("log_folder", defaults.log_folder)
        _require(isinstance(folder, str) and folder.strip() != "", f"{path}: log_folder", "a folder path", folder)
        values["log_folder"] = folder
        setup = raw.get("setup") or []
        _require(
            isinstance(setup, list) and all(isinstance(line, str) for line in setup),
            f"{path}: setup",
            "a list of shell lines",
            setup,
        )
        values["setup"] = tuple(setup)
        requeue = raw.get("requeue", defaults.requeue)
        _require(isinstance(requeue, bool), f"{path}: requeue", "true or false", requeue)
        values["requeue"] = requeue
        return cls(**values)

    def resources(self, stage: str, key: str | None = None) -> Resources:
        """What a task of `stage` asks for; `key`: its foreach key, which `<stage>@<pattern>` entries match."""

        def value(field: dict) -> Any:
            for name, found in field.items():
                owner, _, pattern = name.partition("@")
                if pattern and owner == stage and key is not None and fnmatch.fnmatchcase(key, pattern):
                    return found
            return field[stage]

        gpus = value(self.gpus_per_node)
        return Resources(
            gpus=gpus,
            cpus=value(self.cpus_per_task),
            mem_gb=value(self.mem_gb),
            timeout_min=value(self.timeout_min),
            tasks=gpus if stage in DATA_PARALLEL and gpus > 1 else 1,
        )

    def log_dir(self, root: Path) -> Path:
        return (root / self.log_folder).absolute()  # an absolute log_folder stays as it is


def load_cluster(path: str | Path, root: str | Path = ".") -> ClusterProfile:
    """Read a cluster profile: a path, or a name of slurm/ (`example` is slurm/example.yaml)."""
    path, root = Path(path), Path(root)
    if path.suffix not in (".yaml", ".yml") and len(path.parts) == 1:
        path = Path("slurm") / f"{path}.yaml"
    file = path if path.is_absolute() else root / path
    if not file.is_file():
        known = sorted(p.stem for p in (root / "slurm").glob("*.yaml"))
        raise FileNotFoundError(f"cluster profile not found: {path} (profiles in slurm/: {known})")
    try:
        raw = yaml.safe_load(file.read_text())
    except yaml.YAMLError as err:
        raise ClusterError(f"{path}: not valid YAML: {err}") from err
    return ClusterProfile.parse(raw, str(path), tuple(dvc_stages(root)))
