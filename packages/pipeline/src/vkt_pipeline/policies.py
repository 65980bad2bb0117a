"""Deployed policies on disk: runs/policies/<name>/policy.json says how to rebuild one in any process.

VKT: the pretrained backbone with the head fitted on its kinematics tokens (the head's checkpoint holds both).
BCT: the pretrained network with its own head for the environment and its action normalisation.
Image-free baseline: its own weights (vkt_baselines), no backbone; one replicate per training seed in seed_<s>/.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vkt_baselines import ImageFreePolicy, load_image_free
from vkt_core.names import did_you_mean
from vkt_core.records import read_record, write_record
from vkt_data import ActionNormalisation
from vkt_heads import (
    DeployedBCT,
    DeployedPolicy,
    DeployedVKT,
    ExecutionConfig,
    paper_head,
)
from vkt_model import VisualKinematicsTransformer, VKTConfig
from vkt_pipeline.params import IMAGE_FREE
from vkt_train import latest_checkpoint, load_weights
from vkt_train.distributed import resolve_device

POLICY_FILE = "policy.json"


def backbone_checkpoint(run: Path, step: int | None = None) -> Path:
    checkpoint = latest_checkpoint(run) if step is None else run / "checkpoints" / f"step_{step:06d}"
    if checkpoint is None or not checkpoint.is_dir():
        which = "no checkpoint" if step is None else f"no checkpoint at step {step} (list it in keep_steps)"
        raise FileNotFoundError(f"pretraining run {run} has {which}; run its pretrain stage first")
    return checkpoint


def load_backbone(checkpoint: Path) -> VisualKinematicsTransformer:
    record = read_record(checkpoint / "checkpoint.json")["config"]
    model = VisualKinematicsTransformer(VKTConfig.from_dict(record["model"]))
    load_weights(model, checkpoint)
    return model


def replicate_folder(seed: int) -> str:
    """The subfolder of a policy folder that holds its replicate trained from `seed` (image-free baselines)."""
    return f"seed_{seed}"


def replicate_folders(folder: Path) -> list[Path]:
    """The policy folders a policy folder holds, one per training seed: the seed_<s>/ subfolders its policy.json
    lists (an image-free baseline's replicates), else the folder itself."""
    description = read_record(folder / POLICY_FILE)
    return [folder / replicate_folder(int(s)) for s in description.get("replicates", [])] or [folder]


def write_policy(folder: Path, description: dict) -> Path:
    return write_record(folder / POLICY_FILE, description)


def _vkt(folder: Path, description: dict) -> DeployedVKT:
    """VKT + head: the frozen backbone and the head fitted on its tokens (the head's checkpoint holds both)."""
    backbone = load_backbone(Path(description["backbone_checkpoint"]))
    head = paper_head(backbone.config.dim, description["action_dim"], backbone.config.horizon)
    model = DeployedVKT(backbone, head, ActionNormalisation.load(folder))
    load_weights(model, backbone_checkpoint(folder))
    return model


def _bct(folder: Path, description: dict) -> DeployedBCT:
    """BCT: the pretrained network with its own head for the environment and its run's action normalisation."""
    backbone = load_backbone(Path(description["backbone_checkpoint"]))
    normalisation = ActionNormalisation.load(Path(description["backbone_run"]))
    return DeployedBCT(backbone, description["env_id"], normalisation)


NETWORKS = {"vkt": _vkt, "bct": _bct}  # policy.json's method -> the deployed network it rebuilds


def _method(folder: Path, description: dict, known) -> str:
    method = description.get("method")
    if method not in known:
        hint = did_you_mean(str(method), list(known))
        raise ValueError(
            f"{folder / POLICY_FILE}: no policy loads with method {method!r}{hint} (expected {list(known)})"
        )
    return method


def build_model(folder: Path) -> DeployedVKT | DeployedBCT:
    """The network that a VKT or BCT policy folder describes, with its weights."""
    description = read_record(folder / POLICY_FILE)
    return NETWORKS[_method(folder, description, NETWORKS)](folder, description)


@dataclass(frozen=True)
class LoadPolicy:
    """A picklable policy factory for the evaluators' worker processes: `LoadPolicy(folder, execution,
    device)(env)`. Each worker builds its policy on `device` (params' device, resolved in the worker: the workers
    are spawned, so none inherits a CUDA context; several share one GPU). Every method a policy folder names loads
    here: VKT + head and BCT as a `DeployedPolicy` of their network (NETWORKS), the image-free reference as its own."""

    folder: str
    execution: ExecutionConfig
    device: str  # "auto", "cuda" or "cpu" (vkt_train.distributed.DEVICES)

    def __call__(self, env) -> DeployedPolicy | ImageFreePolicy:
        config, folder, device = self.execution, Path(self.folder), resolve_device(self.device)
        description = read_record(folder / POLICY_FILE)
        if "replicates" in description:
            names = [p.name for p in replicate_folders(folder)]
            raise ValueError(f"{folder} holds replicates, one policy per training seed: load one of {names}")
        method = _method(folder, description, [*NETWORKS, IMAGE_FREE])
        if method == IMAGE_FREE:
            return ImageFreePolicy(load_image_free(folder), config, device)
        return DeployedPolicy(build_model(folder), env.camera_names, config=config, device=device)
