"""Data parallelism through torchrun: one process per device, gradients averaged by DDP; and which device a run
uses (`resolve_device`).

torchrun sets RANK, WORLD_SIZE and LOCAL_RANK; without them a run is a single process. The backend is NCCL on
GPUs and gloo on the CPU (so the two-process test runs anywhere).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

DEVICES = ("auto", "cuda", "cpu")  # auto: a CUDA device where this process has one, else the CPU


class NoCudaDevice(ValueError):
    """A run asked for a GPU and this process has no usable CUDA device; `found` says what torch found."""

    def __init__(self, asked: str, found: str):
        super().__init__(f"{asked} asks for a GPU, but {found}")
        self.found = found


def cuda_report() -> str:
    """What this process's torch says about CUDA, in one line: its version, its CUDA build, whether a device is
    usable, and how many there are."""
    available = torch.cuda.is_available()
    count = f", {torch.cuda.device_count()} devices" if available else ""
    return (
        f"torch {torch.__version__}, built for CUDA {torch.version.cuda or 'none'}, "
        f"torch.cuda.is_available() {available}{count}"
    )


def resolve_device(choice: str = "auto") -> torch.device:
    """The device of a run: "cpu"; "cuda": this process's GPU (cuda:LOCAL_RANK under torchrun), or NoCudaDevice
    when it has none, so a run meant for a GPU never falls back to the CPU; "auto": that GPU where there is one,
    else the CPU."""
    if choice not in DEVICES:
        raise ValueError(f"device must be one of {DEVICES}, got {choice!r}")
    if choice == "cpu" or (choice == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if local_rank >= count:
        rank = f" for LOCAL_RANK {local_rank}" if local_rank else ""
        raise NoCudaDevice(f"device {choice!r}", f"no CUDA device{rank} is usable: {cuda_report()}")
    return torch.device("cuda", local_rank)


@dataclass(frozen=True)
class Context:
    rank: int
    world_size: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str = "auto") -> Context:
    """This process's rank, the world size and its device (`resolve_device(device)`)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    resolved = resolve_device(device)
    if world_size == 1:
        return Context(0, 1, resolved)
    if resolved.type == "cuda":
        torch.cuda.set_device(resolved)
    if not dist.is_initialized():
        backend = "nccl" if resolved.type == "cuda" else "gloo"
        dist.init_process_group(backend, rank=int(os.environ["RANK"]), world_size=world_size)
    return Context(int(os.environ["RANK"]), world_size, resolved)


def barrier(context: Context) -> None:
    if context.world_size > 1:
        dist.barrier()
