"""Stage `fit_image_free`: the image-free baseline of one environment (joint positions and instruction to
actions, never an image), so every success rate in the reports has a no-vision reference beside it.

At CPU scale such a baseline can match small vision policies (README); a VKT or BCT number that is no better
than this one has not shown that the policy used its camera. Resumable as every training stage
(`stages.pretrain.resumable_training`): a killed fit continues from its last checkpoint.
"""

from __future__ import annotations

from vkt_baselines import fit_image_free, image_free_samples
from vkt_data import EpisodeStore
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.policies import POLICY_FILE, write_policy
from vkt_pipeline.stages.pretrain import data_settings, resumable_training, train_config
from vkt_pipeline.workspace import data_dir, policy_dir


def image_free(params: Params, env: str, fresh: bool = False, restart_if_changed: bool = False) -> None:
    """runs/policies/image_free-<env>/ (options: `stages.pretrain.resumable_training`)."""
    if params.image_free is None:
        raise ValueError("params.yaml has no image_free section; the image-free baselines need one")
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    name = f"{IMAGE_FREE}-{env}"
    folder = policy_dir(name)
    data = image_free_samples(EpisodeStore(data_dir(env)), params.image_free.horizon)
    training = train_config(params.image_free_train, params.seed)

    def train(fresh: bool) -> None:
        if fresh:  # the policy is whole again only when this fit has finished
            (folder / POLICY_FILE).unlink(missing_ok=True)
        fit_image_free(data, params.image_free, training, folder, fresh=fresh, record=data_settings(params, (env,)))

    finished = (folder / POLICY_FILE).is_file()
    resumable_training(f"fit_image_free {name}", train, fresh, restart_if_changed, finished)
    write_policy(folder, {"policy": name, "method": IMAGE_FREE, "env": env})
