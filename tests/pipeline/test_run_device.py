"""The run's device at the pipeline's entries: every stage that trains or runs a network resolves params' device
first, so a profile meant for a GPU (the paper's `device: cuda`) stops on a machine without one before it reads
any data or builds any model, in one line; and the policies of an evaluation are built on that device, in each
worker. The GPU is faked (torch.cuda monkeypatched) where one is needed: this is a CPU build."""

from __future__ import annotations

import copy
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import yaml

from vkt_heads import ExecutionConfig
from vkt_pipeline import policies
from vkt_pipeline.control import run_control
from vkt_pipeline.params import Params
from vkt_pipeline.policies import LoadPolicy, write_policy
from vkt_pipeline.stages import evaluate as evaluate_stage
from vkt_pipeline.stages.evaluate import evaluate, evaluate_adhoc, run_protocol
from vkt_pipeline.stages.fit_head import fit_head
from vkt_pipeline.stages.image_free import image_free
from vkt_pipeline.stages.openx import openx_finetune, openx_pretrain
from vkt_pipeline.stages.pretrain import pretrain
from vkt_train.distributed import NoCudaDevice

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = yaml.safe_load((ROOT / "params.yaml").read_text())
ON_CUDA = Params.parse({**copy.deepcopy(DEFAULT), "device": "cuda"})


def fake_gpus(monkeypatch, count: int) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: count > 0)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: count)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU: the paper profile would run")
def test_vkt_pretrain_of_the_paper_profile_without_a_gpu_stops_at_once_with_one_line(tmp_path):
    """In a copy that holds the profiles and nothing else (no data at all: reaching it would be another error)."""
    shutil.copytree(ROOT / "experiments", tmp_path / "experiments")

    def vkt(*arguments: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "vkt_pipeline.cli", *arguments]
        return subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)

    assert vkt("profile", "paper").returncode == 0
    done = vkt("pretrain", "vkt_general")
    lines = [line for line in done.stderr.splitlines() if " vkt: " in line]  # not PyOpenGL's import notice
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].split(" vkt: ", 1)[1] == (
        "vkt pretrain: device 'cuda' (params.yaml device) asks for a GPU, but no CUDA device is usable: "
        f"torch {torch.__version__}, built for CUDA {torch.version.cuda or 'none'}, torch.cuda.is_available() False; "
        "install a CUDA build of torch (docs/gpu-cluster.md) or set device: auto or cpu"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["experiments", "params.yaml"]  # nothing read or made


ENTRIES = {
    "pretrain": lambda params, _: pretrain(params, "vkt_general"),
    "fit_head": lambda params, _: fit_head(params, "vkt_general-aloha"),
    "fit_image_free": lambda params, _: image_free(params, "aloha"),
    "evaluate": lambda params, _: evaluate(params, "vkt_general-aloha"),
    "vkt rollout": lambda params, _: evaluate_adhoc(params, "vkt_general-aloha"),
    "openx_pretrain": lambda params, _: openx_pretrain(params),
    "openx_finetune": lambda params, _: openx_finetune(params, "aloha"),
    "control": lambda _, folder: run_control("metaworld", folder / "control", folder / "params.yaml", CONTROLS),
}
CONTROLS = ROOT / "controls.yaml"


@pytest.mark.parametrize("stage", ENTRIES)
def test_every_stage_that_runs_a_network_checks_the_device_before_anything_else(stage, tmp_path, monkeypatch):
    """In an empty folder: without the check each would fail on its missing data, policy or backbone instead."""
    fake_gpus(monkeypatch, 0)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({**DEFAULT, "device": "cuda"}))
    with pytest.raises(NoCudaDevice, match=r"^device 'cuda' \(params\.yaml device\) asks for a GPU, but no CUDA"):
        ENTRIES[stage](ON_CUDA, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def test_a_bct_policys_fit_trains_nothing_and_needs_no_gpu(tmp_path, monkeypatch):
    """fit_head of a BCT policy writes its policy.json only (slurm/example.yaml gives those tasks no GPU): with
    device cuda and no GPU it goes on to look for its backbone, and says that is missing, not the GPU."""
    fake_gpus(monkeypatch, 0)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match="bct_general"):
        fit_head(ON_CUDA, "bct_general-aloha")


class Recorded(torch.nn.Module):
    """A stand-in network that records where it is moved to."""

    def __init__(self, moved: list):
        super().__init__()
        self.moved = moved
        self.backbone = SimpleNamespace(config=SimpleNamespace(vision=SimpleNamespace(image_size=8)))

    def to(self, device):
        self.moved.append(torch.device(device))
        return self


@pytest.mark.parametrize(("choice", "expected"), [("auto", "cuda:0"), ("cuda", "cuda:0"), ("cpu", "cpu")])
def test_a_worker_builds_its_policy_on_the_run_s_device(choice, expected, tmp_path, monkeypatch):
    fake_gpus(monkeypatch, 1)
    moved = []
    monkeypatch.setattr(policies, "build_model", lambda folder: Recorded(moved))
    write_policy(tmp_path, {"policy": "vkt-toy", "method": "vkt", "env": "toy"})
    policy = LoadPolicy(str(tmp_path), ExecutionConfig(), choice)(SimpleNamespace(camera_names=("top",)))
    assert moved == [torch.device(expected)] and policy.device == torch.device(expected)


def test_an_image_free_policy_runs_on_the_run_s_device_too(tmp_path, monkeypatch):
    fake_gpus(monkeypatch, 1)
    moved = []
    model = Recorded(moved)
    model.config = SimpleNamespace(horizon=4)
    monkeypatch.setattr(policies, "load_image_free", lambda folder: model)
    write_policy(tmp_path, {"policy": "image_free-toy", "method": "image_free", "env": "toy"})
    policy = LoadPolicy(str(tmp_path), ExecutionConfig(), "auto")(SimpleNamespace(camera_names=("top",)))
    assert moved == [torch.device("cuda:0")] and policy.device == torch.device("cuda:0")


@pytest.mark.parametrize("device", ["cpu", "cuda"])
def test_the_evaluation_protocol_gets_a_policy_factory_for_the_run_s_device(device, tmp_path, monkeypatch):
    """What the workers build their policies from carries params' device (checked where the factory runs)."""
    handed = []

    def protocol(make_env, make_policy, *rest):
        handed.append(make_policy)
        return {}

    probe = SimpleNamespace(tasks=("push",), close=lambda: None)
    monkeypatch.setattr(evaluate_stage, "EnvFactory", lambda env, options: lambda: probe)
    monkeypatch.setattr(evaluate_stage, "environment", lambda name: SimpleNamespace(protocol=protocol))
    write_policy(tmp_path, {"policy": "vkt_general-metaworld", "method": "vkt", "env": "metaworld"})
    run_protocol(replace(ON_CUDA, device=device), "metaworld", tmp_path, episodes=1, start_seed=0)
    (factory,) = handed
    assert factory == LoadPolicy(str(tmp_path), ON_CUDA.execution, device)
