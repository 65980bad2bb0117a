"""vkt_heads: deploying a pretrained VKT: a tiny head on the frozen backbone's kinematics tokens, its fitting,
and the `Policy` the evaluators run.

    model = DeployedVKT(backbone, paper_head(config.dim, action_dim=14, horizon=config.horizon))
    fit_head(model, [samples], TrainConfig(steps=2000), "runs/heads/aloha", data_fraction=0.05)
    policy = DeployedPolicy(model, cameras=["top"], config=ExecutionConfig(execute=10))

    baseline = fit_image_free([store], ImageFreeConfig(horizon=10), "runs/image_free/aloha")  # joints + language
    policy = ImageFreePolicy(load_image_free("runs/image_free/aloha"), ExecutionConfig(execute=10))
"""

from vkt_heads.deployed import DeployedBCT, DeployedVKT, paper_head
from vkt_heads.fitting import episode_fraction, fit_head, head_loss, validation_l1
from vkt_heads.image_free import (
    ImageFreeConfig,
    ImageFreeModel,
    ImageFreePolicy,
    fit_image_free,
    image_free_data,
    image_free_metadata,
    load_image_free,
)
from vkt_heads.policy import DeployedPolicy, ExecutionConfig

__all__ = [
    "DeployedBCT",
    "DeployedPolicy",
    "DeployedVKT",
    "ExecutionConfig",
    "ImageFreeConfig",
    "ImageFreeModel",
    "ImageFreePolicy",
    "episode_fraction",
    "fit_head",
    "fit_image_free",
    "head_loss",
    "image_free_data",
    "image_free_metadata",
    "load_image_free",
    "paper_head",
    "validation_l1",
]
