"""Stage `fit_head`: deploy a backbone on one environment.

VKT: freeze the backbone, drop its point branch, fit the conv head on the kinematics tokens (behaviour cloning
on a fraction of the environment's demonstrations, in z units of its actions). BCT: nothing to fit, its heads
were trained with it; the policy folder records which head and which action normalisation to use.

Resumable (`stages.pretrain.resumable_training`): the head's run continues from its last checkpoint. The settings
the trainer compares are the head's config, the policy, the digest of the backbone's weights and the recording
settings of the data, so a backbone trained again is not fitted on from a checkpoint of the old one. policy.json
is written last: a folder without it holds a fit under way.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import torch

from vkt_data import ActionNormalisation
from vkt_heads import DeployedVKT, paper_head
from vkt_heads import fit_head as fit
from vkt_pipeline.device import run_device
from vkt_pipeline.held_out import head_validation
from vkt_pipeline.params import Params
from vkt_pipeline.policies import POLICY_FILE, backbone_checkpoint, load_backbone, write_policy
from vkt_pipeline.stages.pretrain import data_settings, datasets, resumable_training, train_config
from vkt_pipeline.workspace import policy_dir, pretrain_dir


def fit_head(params: Params, policy_name: str, fresh: bool = False, restart_if_changed: bool = False) -> None:
    """runs/policies/<policy_name>/ (options: `stages.pretrain.resumable_training`)."""
    if policy_name not in params.policies:
        raise ValueError(f"unknown policy {policy_name!r}; params.yaml has {sorted(params.policies)}")
    policy = params.policies[policy_name]
    run = params.runs[policy.backbone]
    if run.variant != "bct":  # a BCT policy trains nothing here (its heads were trained with it): any device
        run_device(params)
    checkpoint = backbone_checkpoint(pretrain_dir(policy.backbone), policy.backbone_step)
    description = {
        "policy": policy_name,
        "method": "bct" if run.variant == "bct" else "vkt",
        "backbone": policy.backbone,
        "backbone_run": str(pretrain_dir(policy.backbone)),
        "backbone_checkpoint": str(checkpoint),
        "env": policy.env,
        "env_id": run.envs.index(policy.env),
        "data_fraction": policy.data_fraction,
    }
    folder = policy_dir(policy_name)
    if run.variant != "bct":
        seed = params.training_seed(policy.backbone)
        (samples,) = datasets(params, (policy.env,), seed, chain=run.chain, augment=False, targets=run.targets)
        description["action_dim"] = int(samples.actions_per_episode[0].shape[-1])
        backbone = load_backbone(checkpoint)
        with torch.random.fork_rng(devices=[]):  # the head's initialisation follows the training seed alone
            torch.manual_seed(seed)
            head = paper_head(backbone.config.dim, description["action_dim"], backbone.config.horizon)
        model = DeployedVKT(backbone, head, ActionNormalisation.of([samples]))
        config = train_config(params.head_train, seed)
        record = {"policy": description, "backbone_sha256": _sha256(checkpoint / "model.safetensors")}
        record |= data_settings(params, (policy.env,))

        validate = head_validation(params, policy_name)  # the learning curve: held-out action L1 at every checkpoint

        def train(fresh: bool):
            if fresh:  # the policy is whole again only when this fit has finished
                (folder / POLICY_FILE).unlink(missing_ok=True)
            fraction, device = policy.data_fraction, params.device
            return fit(model, [samples], config, folder, fraction, record, fresh, device, validate)

        finished = (folder / POLICY_FILE).is_file()
        resumable_training(f"fit_head {policy_name}", train, fresh, restart_if_changed, finished)
    elif folder.is_dir():  # a BCT policy is its policy.json alone: anything else is left from another fit
        for path in folder.iterdir():
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.name != POLICY_FILE:
                path.unlink()
    write_policy(folder, description)


def _sha256(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
