"""The device of a run: `auto`, `cuda` or `cpu`, resolved without a silent fall-back (a run that asks for CUDA and
finds none stops, naming what torch found), cuda:LOCAL_RANK under torchrun, and recorded in every checkpoint so a
run resumes on the kind of device it was made on. The GPU is faked (torch.cuda monkeypatched): this is a CPU build."""

from __future__ import annotations

import json

import pytest
import torch

from helpers.regression import CONFIG, Regression, collate, mse, network  # the trainer tests' toy regression
from vkt_train import ResumeMismatch, latest_checkpoint, train
from vkt_train.distributed import NoCudaDevice, resolve_device


def fake_gpus(monkeypatch, count: int) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: count > 0)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: count)


@pytest.mark.parametrize(
    ("choice", "gpus", "local_rank", "expected"),
    [
        ("auto", 0, None, "cpu"),
        ("auto", 1, None, "cuda:0"),
        ("cuda", 1, None, "cuda:0"),
        ("cuda", 2, "1", "cuda:1"),  # torchrun's second process on a node
        ("cpu", 2, None, "cpu"),
    ],
)
def test_the_device_a_choice_resolves_to(monkeypatch, choice, gpus, local_rank, expected):
    fake_gpus(monkeypatch, gpus)
    if local_rank is None:
        monkeypatch.delenv("LOCAL_RANK", raising=False)
    else:
        monkeypatch.setenv("LOCAL_RANK", local_rank)
    assert resolve_device(choice) == torch.device(expected)


def test_cuda_without_a_gpu_stops_naming_what_torch_found(monkeypatch):
    fake_gpus(monkeypatch, 0)
    monkeypatch.delenv("LOCAL_RANK", raising=False)
    with pytest.raises(NoCudaDevice) as raised:
        resolve_device("cuda")
    message = str(raised.value)
    assert message.startswith("device 'cuda' asks for a GPU, but no CUDA device is usable: ")
    assert f"torch {torch.__version__}, built for CUDA {torch.version.cuda or 'none'}" in message
    assert "torch.cuda.is_available() False" in message
    assert isinstance(raised.value, ValueError)  # the CLI's one-line errors


def test_a_rank_beyond_the_gpus_is_refused_naming_its_local_rank(monkeypatch):
    fake_gpus(monkeypatch, 2)
    monkeypatch.setenv("LOCAL_RANK", "2")
    with pytest.raises(
        NoCudaDevice, match=r"no CUDA device for LOCAL_RANK 2 is usable: .*is_available\(\) True, 2 devices"
    ):
        resolve_device("auto")


def test_an_unknown_choice_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"device must be one of \('auto', 'cuda', 'cpu'\), got 'gpu'"):
        resolve_device("gpu")


def test_training_on_cuda_without_a_gpu_stops_before_the_run_folder_is_touched(monkeypatch, tmp_path):
    fake_gpus(monkeypatch, 0)
    with pytest.raises(NoCudaDevice):
        train(network(), mse, [Regression()], [1.0], CONFIG, tmp_path / "run", collate, device="cuda")
    assert not (tmp_path / "run").exists()


def test_cpu_is_used_when_asked_for_although_a_gpu_is_there(monkeypatch, tmp_path):
    """The model is moved to the CPU, not to the (fake) GPU; the checkpoint records the device's type."""
    fake_gpus(monkeypatch, 1)
    model = network()
    moved = []
    to = model.to
    monkeypatch.setattr(model, "to", lambda device: moved.append(torch.device(device)) or to(device))
    train(model, mse, [Regression()], [1.0], CONFIG, tmp_path / "run", collate, device="cpu")
    assert moved == [torch.device("cpu")]
    record = json.loads((latest_checkpoint(tmp_path / "run") / "checkpoint.json").read_text())["config"]
    assert record["device"] == "cpu"


def test_a_checkpoint_made_on_a_gpu_does_not_resume_on_the_cpu(tmp_path):
    """A CUDA run's numbers are not the CPU's: the resume is refused naming the device (the checkpoint is made
    here on the CPU and its record says cuda, as a GPU run's would)."""
    run = tmp_path / "run"
    train(network(), mse, [Regression()], [1.0], CONFIG, run, collate, device="cpu", stop_after=10)
    meta = latest_checkpoint(run) / "checkpoint.json"
    written = json.loads(meta.read_text())
    assert written["config"]["device"] == "cpu"
    written["config"]["device"] = "cuda"
    meta.write_text(json.dumps(written))
    with pytest.raises(ResumeMismatch, match=r'trained with device="cuda"; the config now says device="cpu"'):
        train(network(), mse, [Regression()], [1.0], CONFIG, run, collate, device="cpu")
