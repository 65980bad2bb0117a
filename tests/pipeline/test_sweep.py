"""`vkt sweep`: the sbatch scripts it submits (to a fake sbatch), a real task through submitit's local executor,
cluster profile errors, the requeue path, a task's end at SIGTERM, and its expansion of dvc.yaml against DVC's
own. slurm/test-slurm.sh runs the sweep on a real one-node Slurm (opt-in: make test-slurm)."""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import signal
import sys
from pathlib import Path

import pytest
import yaml
from submitit.helpers import DelayedSubmission

from vkt_pipeline.cli import main, run_command
from vkt_pipeline.cluster import ClusterError, dvc_stages, load_cluster
from vkt_pipeline.profiles import load_params, read_profile
from vkt_pipeline.sweep import StageTask, expand_pipeline, plan, submit, sweep

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "experiments" / "smoke.yaml"
CAP = 3


def pipeline(root: Path) -> list:
    """dvc.yaml expanded for root/params.yaml (test_the_expansion_is_dvc_s checks it against DVC's)."""
    return expand_pipeline(dvc_stages(root), yaml.safe_load((root / "params.yaml").read_text()))


@pytest.fixture
def root(tmp_path):
    """A repository root: dvc.yaml, the smoke profile as params.yaml, a slurm/ folder."""
    root = tmp_path / "repo"
    (root / "slurm").mkdir(parents=True)
    shutil.copy(ROOT / "dvc.yaml", root / "dvc.yaml")
    (root / "params.yaml").write_text(yaml.safe_dump(read_profile(SMOKE), sort_keys=False))  # installed: complete
    return root


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """sbatch that keeps each submitted script as capture/<job id>.sh and answers as Slurm does; srun, which
    submitit only looks for."""
    bin_dir, capture = tmp_path / "bin", tmp_path / "capture"
    bin_dir.mkdir()
    capture.mkdir()
    (bin_dir / "sbatch").write_text(
        f'#!/bin/sh\nn=$((100 + $(ls "{capture}" | wc -l)))\ncp "$1" "{capture}/$n.sh"\necho "Submitted batch job $n"\n'
    )
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 0\n")
    for tool in bin_dir.iterdir():
        tool.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{Path(sys.executable).parent}:/usr/bin:/bin")
    return capture


def write_profile(root: Path, name: str, fields: dict) -> str:
    (root / "slurm" / f"{name}.yaml").write_text(yaml.safe_dump(fields))
    return f"slurm/{name}.yaml"


def sbatch_flags(script: str) -> dict[str, str | bool]:
    flags = {}
    for line in script.splitlines():
        if match := re.fullmatch(r"#SBATCH --([\w-]+)(?:=(.*))?", line):
            flags[match.group(1)] = match.group(2) if match.group(2) is not None else True
    return flags


def captured(capture: Path) -> list[tuple[str, str]]:
    """(job id, script) in submission order."""
    return [(p.stem, p.read_text()) for p in sorted(capture.glob("*.sh"), key=lambda p: int(p.stem))]


def submitted_tasks(capture: Path, logs: Path) -> list[tuple[str, dict, list]]:
    """(job id, sbatch flags, its pickled StageTasks) of every captured script, in submission order."""
    found = []
    for job_id, script in captured(capture):
        flags = sbatch_flags(script)
        n = int(flags["array"].split("-")[1].split("%")[0]) + 1 if "array" in flags else 1
        task_ids = [f"{job_id}_{i}" for i in range(n)] if n > 1 else [job_id]
        tasks = [DelayedSubmission.load(logs / t / f"{t}_submitted.pkl").function for t in task_ids]
        found.append((job_id, flags, tasks))
    return found


def dvc_graph(root: Path) -> dict[str, set[str]]:
    """DVC's own graph of the expanded pipeline: each entry -> the entries it reads."""
    from dvc.repo import Repo

    Repo.init(str(root), no_scm=True)
    index = Repo(str(root)).index
    reads = {stage.name: set() for stage in index.stages}
    for stage, before in index.graph.edges:
        reads[stage.name].add(before.name)
    return reads


@pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")
def test_each_task_waits_for_exactly_the_tasks_it_reads(root, fake_slurm, tmp_path):
    shared = tmp_path / "shared" / "logs"
    cluster = write_profile(
        root,
        "test",
        {
            "partition": "gpu",
            "account": "vkt",
            "gpus_per_node": {"default": 0, "pretrain": 2, "fit_head": 1, "fit_head@bct_*": 0},
            "cpus_per_task": {"default": 2, "pretrain": 6},
            "mem_gb": {"default": 8, "pretrain": 32},
            "timeout_min": {"default": 30, "pretrain": 600, "evaluate@*-calvin*": 90},
            "array_parallelism": CAP,
            "log_folder": f"{shared}/%j",
            "setup": ["module load cuda/12.4"],
        },
    )
    lines = sweep(cluster, root=root, run=run_command)
    jobs = submitted_tasks(fake_slurm, shared)
    assert len(lines) == len(jobs) + 1 and all(
        f"-> job {job_id}" in lines[i + 1] for i, (job_id, *_) in enumerate(jobs)
    )
    stages = {stage.name: stage for stage in pipeline(root)}
    name = {command: task for s in stages.values() for task, command in zip(s.tasks, s.commands, strict=True)}
    slurm_ids, members, waits = {}, {}, {}  # task -> its Slurm id; array id -> its tasks; task -> recorded waits
    for job_id, flags, tasks in jobs:
        members[job_id] = [name[t.command] for t in tasks]
        slurm_ids |= {task: (f"{job_id}_{i}" if len(tasks) > 1 else job_id) for i, task in enumerate(members[job_id])}
        ids = flags["dependency"].removeprefix("afterok:").split(":") if "dependency" in flags else []
        by_id = {v: k for k, v in slurm_ids.items()}
        after = {task for i in ids for task in (members[i] if i in members else [by_id[i]])}  # KeyError: unknown
        stage = tasks[0].stage
        for task in members[job_id]:
            waits[task] = after
            key = task.partition("@")[2]
            bct = stage == "fit_head" and key.startswith("bct_")
            assert flags.get("gpus-per-node") == {"pretrain": "2", "fit_head": None if bct else "1"}.get(stage), task
            assert flags["ntasks-per-node"] == ("2" if stage == "pretrain" else "1")  # DDP: a process per GPU
            assert flags["cpus-per-task"] == ("6" if stage == "pretrain" else "2")
            assert flags["mem"] == ("32GB" if stage == "pretrain" else "8GB")
            calvin = stage == "evaluate" and "-calvin" in key
            assert flags["time"] == ("600" if stage == "pretrain" else "90" if calvin else "30"), task
        assert flags["job-name"] == f"vkt-{stage}" and flags["partition"] == "gpu" and flags["account"] == "vkt"
        assert flags["requeue"] is True and flags["signal"] == "USR2@90"
        n = len(tasks)
        assert flags.get("array") == (f"0-{n - 1}%{min(n, CAP)}" if n > 1 else None)
        for log in ("output", "error"):
            assert flags[log].startswith(f"{shared}/%A_%a/" if n > 1 else f"{shared}/%j/"), flags[log]
        assert "module load cuda/12.4" in script_of(fake_slurm, job_id) and f"-m submitit.core._submit {shared}/%j" in (
            script_of(fake_slurm, job_id)
        )
        assert all(t.root == root and t.params == root / "params.yaml" for t in tasks)
    assert sorted(waits) == sorted(task for s in stages.values() for task in s.tasks)  # every task, once
    reads = dvc_graph(root)
    closure: dict[str, set[str]] = {}

    def before(task: str, graph: dict[str, set[str]]) -> set[str]:
        return set().union(*({b, *before(b, graph)} for b in graph[task]))

    for task, after in waits.items():
        # what it waits for is what it reads (DVC's graph), less what those already wait for, and nothing else
        implied = set().union(*(before(b, reads) for b in reads[task]))
        assert after == reads[task] - implied, task
        closure[task] = before(task, waits)
        assert closure[task] == before(task, reads), task
    raw = read_profile(SMOKE)
    for policy, entry in raw["policies"].items():  # a head fit waits for its own backbone's pretraining alone
        assert waits[f"fit_head@{policy}"] == {f"pretrain@{entry['backbone']}"}
        assert waits[f"evaluate@{policy}"] == {f"fit_head@{policy}"}
    pretrain = {job_id: flags for job_id, flags, tasks in jobs if tasks[0].stage == "pretrain"}
    ((pretrain_id, flags),) = pretrain.items()  # one array: every run reads every environment's data
    (prepare_id,) = [job_id for job_id, _, tasks in jobs if tasks[0].stage == "prepare"]
    assert flags["dependency"] == f"afterok:{prepare_id}" and len(members[pretrain_id]) == len(raw["pretrain"]["runs"])
    assert members[pretrain_id] == [f"pretrain@{run}" for run in raw["pretrain"]["runs"]]
    general = [job_id for job_id, t in members.items() if t[0] == "fit_head@vkt_general-aloha"]
    assert [t for t in members[general[0]]] == [
        f"fit_head@{p}" for p in raw["policies"] if p.startswith("vkt_general-")
    ]
    task = f"{pretrain_id}_{list(raw['pretrain']['runs']).index('vkt_general')}"  # an array task's own id
    assert dict((job_id, flags) for job_id, flags, _ in jobs)[general[0]]["dependency"] == f"afterok:{task}"
    assert members[jobs[-1][0]] == ["report"] and f"job {jobs[-1][0]}" in lines[-1]


def script_of(capture: Path, job_id: str) -> str:
    return (capture / f"{job_id}.sh").read_text()


def test_dry_run_and_a_subset_of_stages(root, fake_slurm):
    cluster = write_profile(root, "test", {"partition": "gpu", "array_parallelism": CAP})
    raw = read_profile(SMOKE)
    runs = len(raw["pretrain"]["runs"])
    lines = sweep(cluster, stages=["pretrain", "fit-head"], dry_run=True, root=root, run=run_command)
    assert not list(fake_slurm.iterdir())  # nothing submitted
    assert re.match(rf"pretrain +{runs} tasks, at most {CAP} at once: 1 GPU", lines[1]) and "after" not in lines[1]
    assert lines[1].endswith(f"[{', '.join(f'pretrain@{run}' for run in raw['pretrain']['runs'])}]")
    general = [p for p in raw["policies"] if p.startswith("vkt_general-")]
    assert lines[2].startswith("fit_head") and f"[{', '.join(f'fit_head@{p}' for p in general)}]" in lines[2]
    assert lines[2].endswith("; after pretrain@vkt_general")
    sweep(cluster, stages=["fit_head", "pretrain"], root=root, run=run_command)
    (pretrain_id, pretrain), (_, fit_head), *_ = captured(fake_slurm)
    assert "dependency" not in sbatch_flags(pretrain)  # prepare is left out: its data is taken as there
    index = list(raw["pretrain"]["runs"]).index("vkt_general")
    assert sbatch_flags(fit_head)["dependency"] == f"afterok:{pretrain_id}_{index}"
    assert sbatch_flags(pretrain)["array"] == f"0-{runs - 1}%{CAP}"
    for script in fake_slurm.iterdir():
        script.unlink()
    sweep(cluster, stages=["pretrain", "evaluate"], root=root, run=run_command)  # fit_head left out: evaluate waits
    (pretrain_id, _, _), *evaluate = submitted_tasks(fake_slurm, root / "slurm" / "logs")
    backbone = {f"exec vkt evaluate {p}": entry["backbone"] for p, entry in raw["policies"].items()}
    runs_index = {run: i for i, run in enumerate(raw["pretrain"]["runs"])}
    assert sorted(t.command for _, _, tasks in evaluate for t in tasks) == sorted(backbone)
    for _, flags, tasks in evaluate:  # an array of the evaluations of one backbone's policies
        (waits,) = {f"afterok:{pretrain_id}_{runs_index[backbone[t.command]]}" for t in tasks}
        assert flags["dependency"] == waits
    with pytest.raises(ValueError, match=r"--stages: no stage 'pretrian' in dvc\.yaml \(stages: \['prepare'"):
        sweep(cluster, stages=["pretrian"], dry_run=True, root=root, run=run_command)


def small_profile(root: Path, policies: int = 3) -> int:
    """root/params.yaml: the smoke profile with its first policies only and without the image-free baselines
    (whose records aggregate would want too), an evaluation record for each of their runs and an empty held-out
    record for each; returns the rows aggregate makes of them."""
    raw = read_profile(SMOKE)
    raw["policies"] = dict(list(raw["policies"].items())[:policies])
    raw.pop("image_free", None)
    (root / "params.yaml").write_text(yaml.safe_dump(raw))
    params, rows = load_params(root / "params.yaml"), 0
    for name, policy in params.policies.items():
        for repeat in range(params.environments[policy.env].eval_repeats):
            path = root / "results" / "eval" / name / f"repeat_{repeat}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            record = {"repeat": repeat, "metric": "success_rate", "value": 0.5, "per_task": {"a": 0.5}, "episodes": []}
            path.write_text(json.dumps(record))
            rows += 2
        held_out = {"policy": name, "env": policy.env, "replicates": [{"train_seed": params.seed, "episodes": []}]}
        (root / "results" / "eval" / name / "held_out.json").write_text(json.dumps(held_out))  # no rows of its own
    return rows


def test_the_local_executor_runs_a_real_stage(root, tmp_path, monkeypatch):
    rows = small_profile(root)
    monkeypatch.chdir(tmp_path)  # not the root: the task must go there itself
    cluster = load_cluster(write_profile(root, "here", {"cluster": "local", "log_folder": "logs/%j"}), root)
    aggregate = [stage for stage in pipeline(root) if stage.name == "aggregate"]
    (done,) = submit(cluster, plan(cluster, pipeline(root), aggregate), root / "params.yaml", root, run=run_command)
    (job,) = done.jobs
    assert job.result() is None and job.done() and job.state == "FINISHED"
    csv = (root / "results" / "results.csv").read_text().splitlines()
    assert csv[0].startswith("policy,method,") and len(csv) == 1 + rows
    assert (root / "results" / "metrics.json").is_file()
    assert Path(job.paths.stdout).is_relative_to(root / "logs")
    assert f"sweep task: vkt --params {root / 'params.yaml'} aggregate" in job.stderr()


def test_checkpoint_requeues_the_same_stage_and_key(root, tmp_path, monkeypatch):
    small_profile(root)
    monkeypatch.chdir(tmp_path)
    params = root / "params.yaml"
    task = StageTask(
        "pretrain", "exec vkt pretrain vkt_general", params, root, cpus=4, distributed=True, run=run_command
    )
    delayed = task.checkpoint()
    assert isinstance(delayed, DelayedSubmission) and delayed.function is task and not delayed.args
    delayed.dump(tmp_path / "requeued.pkl")  # what submitit writes over the job's pickle before it requeues it
    again = DelayedSubmission.load(tmp_path / "requeued.pkl").function
    assert (again.stage, again.command, again.distributed) == ("pretrain", "exec vkt pretrain vkt_general", True)
    assert again.argv() == ["--params", str(root / "params.yaml"), "pretrain", "vkt_general"]
    evaluate = StageTask("evaluate", "exec vkt evaluate image_free-aloha", params, root, cpus=4, run=run_command)
    assert evaluate.checkpoint().function.argv()[-3:] == ["image_free-aloha", "--workers", "4"]
    aggregate = StageTask("aggregate", "exec vkt aggregate", params, root, cpus=1, run=run_command)
    aggregate.checkpoint().dump(tmp_path / "a.pkl")
    DelayedSubmission.load(tmp_path / "a.pkl").result()  # the requeued task runs its stage
    assert (root / "results" / "results.csv").is_file()


@pytest.fixture
def sigterm():
    """SIGTERM's handler as submitit's job process has it (logged and ignored: SignalHandler.bypass), restored
    afterwards."""
    from submitit.core.job_environment import SignalHandler

    before = signal.signal(signal.SIGTERM, SignalHandler(None, None, None).bypass)
    yield
    signal.signal(signal.SIGTERM, before)


def test_sigterm_ends_a_task_at_once(root, tmp_path, monkeypatch, sigterm, caplog):
    """`scancel` sends SIGTERM, then SIGKILL after KillWait: the task ends at the first, not the second."""
    monkeypatch.chdir(tmp_path)
    done: list[str] = []

    def stage(argv: list[str]) -> None:
        done.append("started")
        try:
            os.kill(os.getpid(), signal.SIGTERM)  # what scancel does to the job's processes
            done.append("went on after SIGTERM")
        except BaseException:
            done.append("cleaned up")  # the stages' `except BaseException: remove the temporary file; raise`
            raise

    signal.raise_signal(signal.SIGTERM)  # ignored as submitit has it, until the task runs
    task = StageTask("pretrain", "exec vkt pretrain vkt_general", root / "params.yaml", root, cpus=1, run=stage)
    with caplog.at_level(logging.WARNING, logger="vkt"), pytest.raises(SystemExit) as ended:
        task()
    assert ended.value.code == 128 + signal.SIGTERM and done == ["started", "cleaned up"]
    assert "SIGTERM (scancel or preemption): the task ends now" in caplog.text
    # once the command is over, submitit's handler is back: the SIGTERM of a requeue, which comes while the job
    # is already leaving (submitit's own exit at USR2), is not a second SystemExit in the interpreter's exit
    assert signal.getsignal(signal.SIGTERM).__name__ == "bypass"
    done.clear()
    task.run = lambda argv: done.append(signal.getsignal(signal.SIGTERM).__name__)
    task()  # a command that returns
    assert done == ["_end_at_sigterm"] and signal.getsignal(signal.SIGTERM).__name__ == "bypass"


def test_bad_cluster_profiles_name_the_file_and_field(root, monkeypatch, caplog):
    shipped = {path.stem: load_cluster(path.relative_to(ROOT), ROOT) for path in (ROOT / "slurm").glob("*.yaml")}
    assert shipped["example"].cluster == "slurm" and shipped["local"].cluster == "local"
    example = shipped["example"]
    assert example.resources("pretrain").gpus == 2  # the paper's dual-GPU pretraining, through DDP
    networks = ("evaluate", "fit_image_free", "evaluate_image_free", "openx_pretrain", "openx_finetune")
    assert all(example.resources(stage).gpus >= 1 for stage in networks)  # the paper profile's device: cuda
    assert example.resources("fit_head", "vkt_general-aloha").gpus == 1
    assert example.resources("fit_head", "bct_general-aloha").gpus == 0  # a BCT policy's fit writes its policy.json
    assert all(minutes <= 24 * 60 for minutes in example.timeout_min.values())  # many partitions' cap
    assert example.timeout_min["evaluate_image_free"] > example.timeout_min["aggregate"]  # sized, not the default
    bad = write_profile(root, "bad", {"partiton": "gpu"})
    with pytest.raises(ClusterError, match=r"slurm/bad\.yaml: partiton: no such field; did you mean 'partition'\? "):
        load_cluster(bad, root)
    with pytest.raises(ClusterError, match=r"known fields: \['cluster', 'partition', .*'requeue'\]"):
        load_cluster(bad, root)
    for fields, message in (
        ({"timeout_min": {"pretrian": 60}}, r"slurm/bad\.yaml: timeout_min\.pretrian: expected a stage of"),
        ({"gpus_per_node": -1}, r"gpus_per_node\.default: expected a whole number of GPUs .*got -1"),
        ({"cluster": "pbs"}, r"slurm/bad\.yaml: cluster: expected one of \['slurm', 'local'\], got 'pbs'"),
        ({"array_parallelism": 0}, r"array_parallelism: expected a whole number of at least 1, got 0"),
    ):
        write_profile(root, "bad", fields)
        with pytest.raises(ClusterError, match=message):
            load_cluster(bad, root)
    with pytest.raises(FileNotFoundError, match=r"cluster profile not found: slurm/nope\.yaml .*\['bad'\]"):
        load_cluster("nope", root)
    monkeypatch.chdir(root)
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["sweep", "--cluster", "slurm/nope.yaml", "--dry-run"])
    assert exit_.value.code == 2 and "cluster profile not found: slurm/nope.yaml" in caplog.text


@pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")
def test_the_expansion_is_dvc_s(root):
    from dvc.repo import Repo

    Repo.init(str(root), no_scm=True)
    index = Repo(str(root)).index
    stages = pipeline(root)
    ours = {f"{s.name}@{k}" if k else s.name: cmd for s in stages for k, cmd in zip(s.keys, s.commands, strict=True)}
    assert ours == {stage.name: stage.cmd for stage in index.stages}  # every entry, with DVC's own command
    group = lambda stage: stage.name.split("@")[0]  # noqa: E731
    edges = {(group(before), group(stage)) for stage, before in index.graph.edges}
    assert edges == {(before, s.name) for s in stages for before in s.after}
    order = [s.name for s in stages]
    assert all(order.index(before) < order.index(s.name) for s in stages for before in s.after)


def test_vkt_help_does_not_import_submitit():
    import subprocess

    out = subprocess.run(
        [sys.executable, "-c", "import sys, vkt_pipeline.cli; print('submitit' in sys.modules)"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert out.stdout.strip() == "False"
