"""Stage `pretrain`: one backbone (VKT, single-view VKT or BCT; general or specialized; ablations) per run.

A run's envs are environments (their episodes in data/<env>, recorded by prepare) or imported datasets (in
data/imported/<name>, by the import stage): both are mixed alike.

Resumable, as every training stage (`resumable_training`): a restarted run continues from its last checkpoint
(vkt_train), and the trainer refuses a checkpoint made with other settings (ResumeMismatch). The settings it
compares are the run's config and the settings its data was made with (data/<env>/prepare.json,
data/imported/<name>/import.json), so data made again with other settings is not trained on from a checkpoint of
the old.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import TypeVar

from vkt_core.records import read_record
from vkt_data import ChainAugmentation, ChainSamples, EpisodeStore, InstructionTokens
from vkt_model import VKTConfig
from vkt_pipeline.device import run_device
from vkt_pipeline.entries import RunParams
from vkt_pipeline.held_out import backbone_validation
from vkt_pipeline.params import Params, run_model
from vkt_pipeline.workspace import IMPORT_RECORD, data_dir, imported_dir, pretrain_dir
from vkt_train import ResumeMismatch, TrainConfig, latest_checkpoint
from vkt_train.pretraining import pretrain as pretrain_backbone

log = logging.getLogger(__name__)
T = TypeVar("T")
PREPARE_RECORD = "prepare.json"  # stages.prepare.RECORD (not imported: this stage does not run prepare's code)


def data_folder(params: Params, env: str) -> Path:
    """The episodes of an environment (data/<env>) or of an imported dataset (data/imported/<name>)."""
    return imported_dir(env) if env in params.imports else data_dir(env)


def augmentation(params: Params, env: str, learns_actions: bool = False) -> ChainAugmentation | None:
    """The 2D image augmentation of pretrain.augment.<env>, or None when the environment is not augmented. For a
    run that `learns_actions` (BCT) its colour jitter alone: a homography moves the image and the chains, not the
    actions (the Kuka's 3D poses), so it would teach wrong targets (the paper: image-plane actions are what make
    2D augmentation usable)."""
    config = params.augment.get(env)
    if config is not None and learns_actions:
        config = config.photometric()
    return ChainAugmentation(config) if config is not None else None


def datasets(
    params: Params,
    envs: tuple[str, ...],
    seed: int,
    chain: str = "full",
    augment: bool = True,
    targets: str | None = None,
    learns_actions: bool = False,
) -> list[ChainSamples]:
    """The samples of each environment (env_id = its position), their random draws seeded by `seed` (the training
    seed), augmented as it is configured (for a run that `learns_actions`, its colour jitter alone) unless
    `augment` is False (head fitting and the positive controls fit on plain samples)."""
    tokens = InstructionTokens()
    stores = [EpisodeStore(data_folder(params, env)) for env in envs]
    return [
        ChainSamples(
            store,
            params.sample_config(env, stored_without_robot(store, chain), targets),
            tokens,
            env_id=i,
            augment=augmentation(params, env, learns_actions) if augment else None,
            seed=seed,
        )
        for i, (env, store) in enumerate(zip(envs, stores, strict=True))
    ]


def stored_without_robot(store: EpisodeStore, chain: str) -> str:
    """The chain variant of a dataset: "stored" for the full chain of data without a robot model (keypoint chains:
    there are no joints to render them again from), else `chain`."""
    robotless = not any(store.attributes(i)["robot"] for i in range(len(store)))
    return "stored" if chain == "full" and robotless else chain


def check_actions(params: Params, run_name: str, samples: list[ChainSamples]) -> None:
    """A BCT run learns actions: every episode of each of its datasets must carry some."""
    for env, data in zip(params.runs[run_name].envs, samples, strict=True):
        missing = [e for e, actions in enumerate(data.actions_per_episode) if actions.shape[-1] == 0]
        if missing:
            where = f"imports.{env}" if env in params.imports else f"environments.{env}"
            raise ValueError(
                f"pretrain run {run_name!r}: variant bct learns actions, but {where} ({data.store.root}) has "
                f"{len(missing)} of {len(data.actions_per_episode)} episodes with no actions (episode {missing[0]} "
                "first); a vkt run learns its chains only"
            )


def model_config(params: Params, run: RunParams, samples: list[ChainSamples]) -> VKTConfig:
    """params.model (its preset, overrides and samples' sizes) with what the run and its data fix: the variant,
    the loss backend of the ablation and BCT's action size per environment."""
    bct = run.variant == "bct"
    action_dims = tuple(int(d.actions_per_episode[0].shape[-1]) for d in samples) if bct else ()
    return run_model(params.model, run.variant, run.loss, action_dims)


def train_config(config: TrainConfig, seed: int, steps: int | None = None) -> TrainConfig:
    """A params training section with a run's training seed and, where it sets them, its own steps."""
    return replace(config, seed=seed, steps=steps or config.steps)


def data_settings(params: Params, envs: tuple[str, ...]) -> dict:
    """{"data": {env: the settings its data was made with (data/<env>/prepare.json, an import's import.json), or
    None without one}}: part of a training run's record, so the trainer resumes only on the data its checkpoints
    were trained on."""
    found = {}
    for env in envs:
        record = IMPORT_RECORD if env in params.imports else PREPARE_RECORD
        try:
            found[env] = read_record(data_folder(params, env) / record)["settings"]
        except (OSError, ValueError, KeyError, TypeError):
            found[env] = None
    return {"data": found}


def trained_steps(run: Path) -> int:
    """The step of the run's newest checkpoint (0 without one)."""
    checkpoint = latest_checkpoint(run)
    return 0 if checkpoint is None else int(checkpoint.name.removeprefix("step_"))


def resumable_training(
    stage: str, train: Callable[[bool], T], fresh: bool, restart_if_changed: bool, finished: bool
) -> T:
    """`train(fresh)`: a vkt_train run, which resumes from its checkpoints by itself; `fresh` starts it again.
    With `restart_if_changed` (what `dvc repro` runs: the output is persistent, so DVC no longer empties the run
    folder), a run whose resume the trainer refuses (ResumeMismatch: its checkpoint was made with other settings)
    and a `finished` one (DVC reruns a finished stage only when its code, inputs or parameters changed) start
    again, each with one log line saying why; without it a refused resume is the trainer's error, naming what
    changed."""
    if restart_if_changed and finished and not fresh:
        log.info(
            "%s: it had finished, and DVC reruns a finished stage only when its code, inputs or parameters "
            "changed: training again from the start",
            stage,
        )
        fresh = True
    try:
        return train(fresh)
    except ResumeMismatch as err:
        if fresh or not restart_if_changed:
            raise
        what = str(err).partition(": cannot resume: ")[2].partition(". Put the old values back")[0] or str(err)
        log.info("%s: its settings changed (%s): training again from the start", stage, what)
    return train(True)


def pretrain(params: Params, run_name: str, fresh: bool = False, restart_if_changed: bool = False) -> None:
    """runs/pretrain/<run_name>/; resumes from its checkpoints (see `resumable_training` for the options)."""
    run_device(params)  # before any data is read: a run meant for a GPU stops at once without one
    if run_name not in params.runs:
        raise ValueError(f"unknown pretrain run {run_name!r}; params.yaml has {sorted(params.runs)}")
    run = params.runs[run_name]
    seed, bct = params.training_seed(run_name), run.variant == "bct"
    samples = datasets(params, run.envs, seed, chain=run.chain, targets=run.targets, learns_actions=bct)
    if bct:
        check_actions(params, run_name, samples)
    config = model_config(params, run, samples)
    probabilities = [params.mix_weights[env] for env in run.envs]  # every environment in each batch
    folder = pretrain_dir(run_name)
    training = train_config(params.pretrain_train, params.training_seed(run_name), steps=run.steps)
    record = {
        "run": run_name,
        "envs": list(run.envs),
        "chain": run.chain,
        "samples": [asdict(d.config) for d in samples],
        **data_settings(params, run.envs),
    }
    validate = backbone_validation(params, run_name)  # the learning curve: held-out errors at every checkpoint
    resumable_training(
        f"pretrain {run_name}",
        lambda fresh: pretrain_backbone(
            config,
            samples,
            probabilities,
            training,
            folder,
            record=record,
            fresh=fresh,
            device=params.device,
            validate=validate,
        ),
        fresh,
        restart_if_changed,
        finished=trained_steps(folder) >= training.steps,
    )
