"""The device of a run: params' `device` resolved on this machine, at the entry of every stage that builds a
network, before it reads any data or builds any model, so a run meant for a GPU stops at once on a machine
without one, in one line saying what torch found and how to choose, rather than running on the CPU."""

from __future__ import annotations

import torch

from vkt_pipeline.params import Params
from vkt_train.distributed import NoCudaDevice, resolve_device


def run_device(params: Params) -> torch.device:
    """params.device on this machine (vkt_train.distributed.resolve_device); NoCudaDevice (a ValueError: the CLI
    prints it as one line) when it asks for a GPU and there is none."""
    try:
        return resolve_device(params.device)
    except NoCudaDevice as err:
        found = f"{err.found}; install a CUDA build of torch (docs/gpu-cluster.md) or set device: auto or cpu"
        raise NoCudaDevice(f"device {params.device!r} (params.yaml device)", found) from None
