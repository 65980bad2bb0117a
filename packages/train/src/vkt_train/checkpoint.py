"""Checkpoints: model weights (safetensors), optimizer, scheduler and RNG states, step and config (JSON).

A checkpoint is a folder `step_000200/`, written under a temporary name `.step_000200.XXXX` and renamed, so a
killed run leaves the last whole checkpoint or nothing, plus at worst a temporary folder that is never taken
for a checkpoint and that `remove_leftovers(run)` deletes at the next start. `latest_checkpoint(run)` is the
newest checkpoint by name; `resume_point(run)` is where a restarted run resumes: the newest checkpoint whose
files all read and whose weights and optimizer state are finite. A checkpoint that fails is moved to
`rejected/` beside `checkpoints/` (kept for inspection, never resumed from), with a warning naming the file.

A checkpoint stores what training made, not what a base gives back: the tensors of a module with a
`frozen_base()` (a pretrained CLIP tower's frozen weights, a head's frozen backbone) are left out, and
checkpoint.json records each such base (its source, tensor count and a SHA-256 of its tensors). Loading builds the
network from its config, which loads the bases again, checks each against the record (another base is refused,
naming it) and loads the rest: the same network, tensor for tensor. A tower built at random has no base and is
stored whole.
"""

from __future__ import annotations

import hashlib
import json
import logging
import random
import re
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from vkt_core.atomic_files import space_error
from vkt_core.records import write_record

log = logging.getLogger(__name__)
_STEP = re.compile(r"step_(\d{6,})")
_TEMPORARY = re.compile(r"\.step_\d{6,}\..+")  # save_checkpoint's temporary and replaced folders


class UnusableCheckpoint(ValueError):
    """A checkpoint file that does not read, or holds non-finite numbers; the message names the file."""


@dataclass(frozen=True)
class Checkpoint:
    """Everything one checkpoint folder holds, read and checked."""

    path: Path
    step: int
    config: dict  # the run's record: {"train": TrainConfig fields, "model": ..., ...}
    weights: dict[str, torch.Tensor]
    state: dict  # optimizer, scheduler and RNG states
    base: dict  # {module name: its frozen base's record} (`frozen_bases`), the tensors `weights` leaves out


def checkpoint_path(run: Path, step: int) -> Path:
    return run / "checkpoints" / f"step_{step:06d}"


def checkpoints(run: Path) -> list[Path]:
    """The run's checkpoint folders, oldest first."""
    folder = Path(run) / "checkpoints"
    if not folder.is_dir():
        return []
    steps = sorted((int(m.group(1)), p) for p in folder.iterdir() if (m := _STEP.fullmatch(p.name)))
    return [p for _, p in steps]


def non_finite(tensors: object, prefix: str = "") -> list[str]:
    """The names (dotted paths) of the floating-point tensors holding NaN or infinity in a nest of dicts,
    lists and tuples, such as a state dict or an optimizer's state dict."""
    if isinstance(tensors, torch.Tensor):
        finite = not tensors.is_floating_point() or bool(torch.isfinite(tensors).all())
        return [] if finite else [prefix or "tensor"]
    if isinstance(tensors, Mapping):
        items = tensors.items()
    elif isinstance(tensors, list | tuple):
        items = enumerate(tensors)
    else:
        return []
    return [name for key, value in items for name in non_finite(value, f"{prefix}.{key}" if prefix else str(key))]


def _listed(names: list[str], most: int = 3) -> str:
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


def frozen_bases(model: torch.nn.Module) -> dict[str, tuple[str, list[str]]]:
    """{module name: (its base's source, the model's state-dict keys it takes from it)} for the modules whose
    `frozen_base()` names one; a module inside another such module is covered by the outer one."""
    found: dict[str, tuple[str, list[str]]] = {}
    for name, module in model.named_modules():
        if any(outer == "" or name.startswith(f"{outer}.") for outer in found):
            continue
        base = module.frozen_base() if callable(getattr(module, "frozen_base", None)) else None
        if base is not None:
            source, keys = base
            found[name] = (source, [f"{name}.{key}" if name else key for key in keys])
    return found


def base_record(source: str, state: dict[str, torch.Tensor], keys: list[str]) -> dict:
    """What identifies a base: its source, how many tensors and numbers, and a SHA-256 of names, dtypes, shapes
    and bytes."""
    digest = hashlib.sha256()
    for key in sorted(keys):
        tensor = state[key].detach().cpu().contiguous()
        digest.update(f"{key} {tensor.dtype} {tuple(tensor.shape)}\n".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy())
    numel = sum(state[key].numel() for key in keys)
    return {"source": source, "tensors": len(keys), "numel": numel, "sha256": digest.hexdigest()}


def save_checkpoint(run: Path, step: int, model: torch.nn.Module, optimizer, scheduler, config: dict) -> Path:
    final = checkpoint_path(run, step)
    state_dict = model.state_dict()
    bases = frozen_bases(model)
    base = {name: base_record(source, state_dict, keys) for name, (source, keys) in bases.items()}
    left_out = {key for _, keys in bases.values() for key in keys}
    weights = {k: v.detach().contiguous().cpu() for k, v in state_dict.items() if k not in left_out}
    optimizer_state = optimizer.state_dict()
    if bad := non_finite(weights) + non_finite(optimizer_state["state"], "optimizer"):
        raise FloatingPointError(f"not writing {final}: non-finite values in {_listed(bad)}")
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}."))
    try:
        save_file(weights, tmp / "model.safetensors")
        state = {
            "optimizer": optimizer_state,
            "scheduler": scheduler.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "numpy": np.random.get_state(),
                "python": random.getstate(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            },
        }
        torch.save(state, tmp / "training_state.pt")
        record = {"step": step, "config": config, "base": base}
        write_record(tmp / "checkpoint.json", record)
        if final.exists():  # moved aside, not deleted in place: a kill now leaves leftovers, not half a folder
            replaced = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.replaced."))
            final.rename(replaced)  # onto the empty folder
            tmp.rename(final)
            shutil.rmtree(replaced)
        else:
            tmp.rename(final)
    except BaseException as err:
        full = space_error(err, final, tmp) if isinstance(err, Exception) else None
        shutil.rmtree(tmp, ignore_errors=True)
        if full is not None:
            raise full from err
        raise
    return final


def latest_checkpoint(run: Path) -> Path | None:
    found = checkpoints(run)
    return found[-1] if found else None


def _read_weights(checkpoint: Path) -> dict[str, torch.Tensor]:
    path = Path(checkpoint) / "model.safetensors"
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint weights not found: {path}")
    try:
        weights = load_file(path)
    except Exception as err:  # SafetensorError, OSError, ...: any failure means the file is unusable
        raise UnusableCheckpoint(f"{path} does not read ({type(err).__name__}: {err})") from err
    if bad := non_finite(weights):  # never resumed from, nor loaded into a model (a head fitted on it)
        raise UnusableCheckpoint(f"{path} holds non-finite weights: {_listed(bad)}")
    return weights


def _check_bases(model: torch.nn.Module, own: dict, weights: dict, base: dict, checkpoint: Path) -> set[str]:
    """The keys that the checkpoint leaves out and the model's bases provide, each base checked against the
    checkpoint's record of it (a ValueError naming the module and both sources when they differ)."""
    provided = set()
    for name, (source, keys) in frozen_bases(model).items():
        absent = [key for key in keys if key not in weights]
        if not absent or name not in base:
            continue
        ours, theirs = base_record(source, own, keys), base[name]
        if {k: v for k, v in ours.items() if k != "source"} != {k: v for k, v in theirs.items() if k != "source"}:
            raise ValueError(
                f"checkpoint {checkpoint} was trained on another base for {name or 'the model'}: it records "
                f"{theirs['source']} ({theirs['tensors']} tensors, sha256 {theirs['sha256'][:12]}), the model "
                f"built from its config has {source} ({ours['tensors']} tensors, sha256 {ours['sha256'][:12]}); "
                "build the model on the base it was trained on"
            )
        provided.update(absent)
    return provided


def _fit(model: torch.nn.Module, weights: dict[str, torch.Tensor], checkpoint: Path, base: dict, strict=True) -> None:
    own = model.state_dict()
    wrong = [
        f"{k} {tuple(v.shape)} (the model's: {tuple(own[k].shape)})"
        for k, v in weights.items()
        if k in own and own[k].shape != v.shape
    ]
    if wrong:
        raise ValueError(f"checkpoint {checkpoint} does not fit the model: shapes {_listed(wrong)}")
    provided = _check_bases(model, own, weights, base, checkpoint)
    missing, unexpected = model.load_state_dict(weights, strict=False)
    missing = [key for key in missing if key not in provided]
    if strict and (missing or unexpected):
        raise ValueError(f"checkpoint {checkpoint} does not fit the model: missing {missing}, unexpected {unexpected}")


def _read_base(checkpoint: Path) -> dict:
    meta = Path(checkpoint) / "checkpoint.json"
    return json.loads(meta.read_text()).get("base", {}) if meta.is_file() else {}


def load_weights(model: torch.nn.Module, checkpoint: Path, strict: bool = True) -> None:
    """Load a checkpoint's weights into `model`, built from the checkpoint's config (so with its bases); an
    UnusableCheckpoint naming the file when they do not read or are not finite."""
    _fit(model, _read_weights(checkpoint), checkpoint, _read_base(checkpoint), strict)


def read_checkpoint(checkpoint: Path) -> Checkpoint:
    """Read every file of a checkpoint folder; UnusableCheckpoint (naming the file) when one does not read or
    holds non-finite weights or optimizer state."""
    checkpoint = Path(checkpoint)
    meta = checkpoint / "checkpoint.json"
    try:
        record = json.loads(meta.read_text())
        step, config, base = int(record["step"]), dict(record["config"]), dict(record.get("base", {}))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UnusableCheckpoint(f"{meta} does not read ({type(err).__name__}: {err})") from err
    try:
        weights = _read_weights(checkpoint)
    except FileNotFoundError as err:
        raise UnusableCheckpoint(str(err)) from err
    path = checkpoint / "training_state.pt"
    try:
        state = torch.load(path, weights_only=False, map_location="cpu")
        if not isinstance(state, dict) or not {"optimizer", "scheduler", "rng"} <= state.keys():
            raise ValueError("not a training state (optimizer, scheduler, rng)")
    except Exception as err:  # EOFError, UnpicklingError, RuntimeError, ...: any failure means it is unusable
        raise UnusableCheckpoint(f"{path} does not read ({type(err).__name__}: {err})") from err
    if bad := non_finite(state["optimizer"].get("state", {}), "optimizer"):
        raise UnusableCheckpoint(f"{path} holds a non-finite optimizer state: {_listed(bad)}")
    return Checkpoint(checkpoint, step, config, weights, state, base)


def restore(checkpoint: Checkpoint, model: torch.nn.Module, optimizer, scheduler) -> int:
    """Put a read checkpoint back into the model, optimizer, scheduler and RNGs; returns its step."""
    _fit(model, checkpoint.weights, checkpoint.path, checkpoint.base)
    state = checkpoint.state
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])
    if state["rng"]["cuda"]:
        torch.cuda.set_rng_state_all(state["rng"]["cuda"])
    return checkpoint.step


def load_checkpoint(checkpoint: Path, model: torch.nn.Module, optimizer, scheduler) -> int:
    """Restore everything a run needs to continue exactly; returns the step the checkpoint was taken at."""
    return restore(read_checkpoint(checkpoint), model, optimizer, scheduler)


def resume_point(run: Path) -> Checkpoint | None:
    """The newest intact checkpoint of `run`, read; newer ones that fail are moved to `run/rejected/` with a
    warning naming the file. None when there is none left: the run starts from step 0 (with a warning when
    there were checkpoints)."""
    run = Path(run)
    found = checkpoints(run)
    for path in reversed(found):
        try:
            return read_checkpoint(path)
        except UnusableCheckpoint as err:
            aside = run / "rejected" / path.name
            if aside.exists():
                shutil.rmtree(aside)
            aside.parent.mkdir(exist_ok=True)
            path.rename(aside)
            log.warning("%s; moved %s to %s; falling back to the checkpoint before it", err, path.name, aside)
    if found:
        log.warning("%s: no intact checkpoint is left; the run starts again from step 0", run / "checkpoints")
    return None


def remove_leftovers(run: Path) -> list[Path]:
    """Delete the temporary folders of checkpoint writes that a kill interrupted; returns what it deleted."""
    folder = Path(run) / "checkpoints"
    if not folder.is_dir():
        return []
    removed = sorted(p for p in folder.iterdir() if _TEMPORARY.fullmatch(p.name))
    for path in removed:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
        log.info("removed %s, left by an interrupted checkpoint write", path)
    return removed


def discard_checkpoints(run: Path) -> None:
    """Delete every checkpoint of `run` (a fresh start on request)."""
    shutil.rmtree(Path(run) / "checkpoints", ignore_errors=True)


def prune_checkpoints(run: Path, keep_last: int, keep_steps: tuple[int, ...]) -> None:
    found = checkpoints(run)
    for path in found[:-keep_last]:
        if int(_STEP.fullmatch(path.name).group(1)) not in keep_steps:
            shutil.rmtree(path)
