"""vkt_heads: deploying a pretrained VKT: a tiny head on the frozen backbone's kinematics tokens, its fitting,
and the `Policy` the evaluators run.

    model = DeployedVKT(backbone, paper_head(config.dim, action_dim=14, horizon=config.horizon))
    fit_head(model, [samples], TrainConfig(steps=2000), "runs/heads/aloha", data_fraction=0.05)
    policy = DeployedPolicy(model, cameras=["top"], config=ExecutionConfig(execute=10))

The image-free baseline, which executes its actions as these policies do, is vkt_baselines'.
"""

from vkt_heads.deployed import DeployedBCT, DeployedVKT, paper_head
from vkt_heads.fitting import episode_fraction, fit_head, head_loss, validation_l1
from vkt_heads.policy import DeployedPolicy, ExecutionConfig

__all__ = [
    "DeployedBCT",
    "DeployedPolicy",
    "DeployedVKT",
    "ExecutionConfig",
    "episode_fraction",
    "fit_head",
    "head_loss",
    "paper_head",
    "validation_l1",
]
