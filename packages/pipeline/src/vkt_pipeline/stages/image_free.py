"""Stage `fit_image_free`: the image-free baseline of one environment (joint positions and instruction to
actions, never an image), so every success rate in the reports has a no-vision reference beside it.

At CPU scale such a baseline can match small vision policies (docs/results.md); a VKT or BCT number that is no better
than this one has not shown that the policy used its camera. One fit per training seed of image_free.seeds
(replicates: the tables pool them, as they pool pretraining runs that differ in their seed alone). Resumable as
every training stage (`stages.pretrain.resumable_training`): a killed fit continues from its last checkpoint.
"""

from __future__ import annotations

import shutil

from vkt_baselines import fit_image_free, image_free_samples
from vkt_data import EpisodeStore
from vkt_pipeline.device import run_device
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.policies import POLICY_FILE, replicate_folder, write_policy
from vkt_pipeline.stages.pretrain import data_settings, resumable_training, train_config
from vkt_pipeline.workspace import data_dir, policy_dir


def image_free(params: Params, env: str, fresh: bool = False, restart_if_changed: bool = False) -> None:
    """runs/policies/image_free-<env>/: one fit per seed of image_free.seeds in seed_<s>/ (each a policy folder
    of its own), then the policy.json that lists them (options: `stages.pretrain.resumable_training`)."""
    run_device(params)
    if params.image_free is None:
        raise ValueError("params.yaml has no image_free section; the image-free baselines need one")
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    name = f"{IMAGE_FREE}-{env}"
    folder = policy_dir(name)
    data = image_free_samples(EpisodeStore(data_dir(env)), params.image_free.horizon)
    seeds = params.image_free_seeds
    for seed in seeds:
        replicate = folder / replicate_folder(seed)
        training = train_config(params.image_free_train, seed)

        def train(fresh: bool, replicate=replicate, training=training) -> None:
            if fresh:  # the policy is whole again only when every fit has finished
                (folder / POLICY_FILE).unlink(missing_ok=True)
                (replicate / POLICY_FILE).unlink(missing_ok=True)
            record = data_settings(params, (env,))
            fit_image_free(data, params.image_free, training, replicate, fresh, record, params.device)

        finished = (replicate / POLICY_FILE).is_file()
        resumable_training(f"fit_image_free {name} (seed {seed})", train, fresh, restart_if_changed, finished)
        write_policy(replicate, {"policy": name, "method": IMAGE_FREE, "env": env, "train_seed": seed})
    for stale in folder.glob("seed_*"):  # fits of seeds the parameters no longer list
        if stale.name not in {replicate_folder(s) for s in seeds}:
            shutil.rmtree(stale)
    write_policy(folder, {"policy": name, "method": IMAGE_FREE, "env": env, "replicates": list(seeds)})
