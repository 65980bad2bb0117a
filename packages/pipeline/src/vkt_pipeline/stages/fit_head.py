"""Stage `fit_head`: deploy a backbone on one environment.

VKT: freeze the backbone, drop its point branch, fit the conv head on the kinematics tokens (behaviour cloning
on a fraction of the environment's demonstrations, in z units of its actions). BCT: nothing to fit, its heads
were trained with it; the policy folder records which head and which action normalisation to use.
"""

from __future__ import annotations

from vkt_data import ActionNormalisation
from vkt_heads import DeployedVKT, paper_head
from vkt_heads import fit_head as fit
from vkt_pipeline.params import Params
from vkt_pipeline.policies import backbone_checkpoint, load_backbone, write_policy
from vkt_pipeline.stages.pretrain import datasets, train_config
from vkt_pipeline.workspace import policy_dir, pretrain_dir


def fit_head(params: Params, policy_name: str) -> None:
    if policy_name not in params.policies:
        raise ValueError(f"unknown policy {policy_name!r}; params.yaml has {sorted(params.policies)}")
    policy = params.policies[policy_name]
    run = params.runs[policy.backbone]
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
        (samples,) = datasets(params, (policy.env,), chain=run.chain, augment=False, targets=run.targets)
        description["action_dim"] = int(samples.actions_per_episode[0].shape[-1])
        backbone = load_backbone(checkpoint)
        head = paper_head(backbone.config.dim, description["action_dim"], backbone.config.horizon)
        model = DeployedVKT(backbone, head, ActionNormalisation.of([samples]))
        config = train_config(params.head_train, params.seed)
        fit(model, [samples], config, folder, data_fraction=policy.data_fraction, record={"policy": description})
    write_policy(folder, description)
