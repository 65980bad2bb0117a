"""Stage `fit_image_free`: the image-free baseline of one environment (joint positions and instruction to
actions, never an image), so every success rate in the reports has a no-vision reference beside it.

At CPU scale such a baseline can match small vision policies (README); a VKT or BCT number that is no better
than this one has not shown that the policy used its camera.
"""

from __future__ import annotations

from vkt_data import EpisodeStore
from vkt_heads import ImageFreeConfig, fit_image_free
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.policies import write_policy
from vkt_pipeline.workspace import data_dir, policy_dir


def image_free(params: Params, env: str) -> None:
    if params.image_free is None:
        raise ValueError("params.yaml has no image_free section; the image-free baselines need one")
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    name = f"{IMAGE_FREE}-{env}"
    config = ImageFreeConfig(
        horizon=params.sample_setting("horizon"),
        seed=params.seed,
        **params.image_free["train"],
    )
    folder = policy_dir(name)
    fit_image_free(EpisodeStore(data_dir(env)), config, folder)
    write_policy(folder, {"policy": name, "method": IMAGE_FREE, "env": env})
