"""Checkpoints: model weights (safetensors), optimizer, scheduler and RNG states, step and config (JSON).

A checkpoint is a folder `step_000200/`, written under a temporary name and renamed, so a killed run leaves the
last whole checkpoint or nothing. `latest_checkpoint(run)` finds where a restarted run resumes.
"""

from __future__ import annotations

import json
import random
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

_STEP = re.compile(r"step_(\d{6,})")


def checkpoint_path(run: Path, step: int) -> Path:
    return run / "checkpoints" / f"step_{step:06d}"


def save_checkpoint(run: Path, step: int, model: torch.nn.Module, optimizer, scheduler, config: dict) -> Path:
    final = checkpoint_path(run, step)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}."))
    try:
        weights = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
        save_file(weights, tmp / "model.safetensors")
        state = {
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "numpy": np.random.get_state(),
                "python": random.getstate(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            },
        }
        torch.save(state, tmp / "training_state.pt")
        (tmp / "checkpoint.json").write_text(json.dumps({"step": step, "config": config}, indent=2))
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def latest_checkpoint(run: Path) -> Path | None:
    folder = run / "checkpoints"
    if not folder.is_dir():
        return None
    steps = sorted((int(m.group(1)), p) for p in folder.iterdir() if (m := _STEP.fullmatch(p.name)))
    return steps[-1][1] if steps else None


def load_weights(model: torch.nn.Module, checkpoint: Path, strict: bool = True) -> None:
    path = Path(checkpoint) / "model.safetensors"
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint weights not found: {path}")
    missing, unexpected = model.load_state_dict(load_file(path), strict=False)
    if strict and (missing or unexpected):
        raise ValueError(f"checkpoint {checkpoint} does not fit the model: missing {missing}, unexpected {unexpected}")


def load_checkpoint(checkpoint: Path, model: torch.nn.Module, optimizer, scheduler) -> int:
    """Restore everything a run needs to continue exactly; returns the step the checkpoint was taken at."""
    load_weights(model, checkpoint)
    state = torch.load(checkpoint / "training_state.pt", weights_only=False)
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])
    if state["rng"]["cuda"]:
        torch.cuda.set_rng_state_all(state["rng"]["cuda"])
    return int(json.loads((checkpoint / "checkpoint.json").read_text())["step"])


def prune_checkpoints(run: Path, keep_last: int, keep_steps: tuple[int, ...]) -> None:
    folder = run / "checkpoints"
    steps = sorted((int(m.group(1)), p) for p in folder.iterdir() if (m := _STEP.fullmatch(p.name)))
    for step, path in steps[:-keep_last]:
        if step not in keep_steps:
            shutil.rmtree(path)
