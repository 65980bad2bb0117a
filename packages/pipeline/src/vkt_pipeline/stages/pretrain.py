"""Stage `pretrain`: one backbone (VKT, single-view VKT or BCT; general or specialized; ablations) per run."""

from __future__ import annotations

from dataclasses import asdict, fields

from vkt_data import AugmentConfig, ChainAugmentation, ChainSamples, EpisodeStore, InstructionTokens, SampleConfig
from vkt_model import VKTConfig, preset
from vkt_pipeline.params import Params, RunParams
from vkt_pipeline.workspace import data_dir, pretrain_dir
from vkt_train import TrainConfig
from vkt_train.pretraining import pretrain as pretrain_backbone


def sample_config(params: Params, env: str, chain: str = "full", targets: str | None = None) -> SampleConfig:
    """The sample layout of one environment: samples, its forecast targets (or the run's), and the chain variant
    (chains are rendered again from joints and cameras; data without a robot model keeps its stored chains)."""
    known = {f.name for f in fields(SampleConfig)} - {"targets", "chain"}
    unknown = sorted(set(params.samples) - known)
    if unknown:
        raise ValueError(f"params samples.{unknown[0]}: no such field (expected some of {sorted(known)})")
    return SampleConfig(**params.samples, chain=chain, targets=targets or params.targets[env])


def augmentation(params: Params, env: str) -> ChainAugmentation | None:
    """The 2D image augmentation of pretrain.augment.<env>, or None when the environment is not augmented."""
    settings = params.augment.get(env)
    return ChainAugmentation(AugmentConfig(**settings)) if settings is not None else None


def datasets(
    params: Params, envs: tuple[str, ...], chain: str = "full", augment: bool = True, targets: str | None = None
) -> list[ChainSamples]:
    """The samples of each environment (env_id = its position), augmented as it is configured unless `augment`
    is False (head fitting and the positive controls fit on plain samples)."""
    tokens = InstructionTokens()
    return [
        ChainSamples(
            EpisodeStore(data_dir(env)),
            sample_config(params, env, chain, targets),
            tokens,
            env_id=i,
            augment=augmentation(params, env) if augment else None,
            seed=params.seed,
        )
        for i, env in enumerate(envs)
    ]


def model_config(params: Params, run: RunParams, samples: list[ChainSamples]) -> VKTConfig:
    """params.model (a preset and its overrides) with what the run and the data fix: the variant, the horizon,
    the points per chain, BCT's action sizes and the loss backend of the ablation."""
    overrides = {k: v for k, v in params.model.items() if k != "preset"}
    overrides |= {"variant": run.variant, "horizon": samples[0].config.horizon, "n_points": samples[0].config.n_points}
    if run.variant == "bct":
        overrides["action_dims"] = tuple(int(d.actions_per_episode[0].shape[-1]) for d in samples)
    if run.loss is not None:
        overrides["loss"] = {**overrides.get("loss", {}), "backend": run.loss}
    return preset(params.model.get("preset", "default"), **overrides)


def train_config(values: dict, seed: int, **changes) -> TrainConfig:
    values = {**values, **{k: v for k, v in changes.items() if v is not None}, "seed": seed}
    if "keep_steps" in values:
        values["keep_steps"] = tuple(values["keep_steps"])
    return TrainConfig(**values)


def pretrain(params: Params, run_name: str) -> None:
    if run_name not in params.runs:
        raise ValueError(f"unknown pretrain run {run_name!r}; params.yaml has {sorted(params.runs)}")
    run = params.runs[run_name]
    samples = datasets(params, run.envs, chain=run.chain, targets=run.targets)
    config = model_config(params, run, samples)
    probabilities = [params.mix_weights[env] for env in run.envs]  # every environment in each batch
    pretrain_backbone(
        config,
        samples,
        probabilities,
        train_config(params.pretrain_train, params.seed, steps=run.steps),
        pretrain_dir(run_name),
        record={
            "run": run_name,
            "envs": list(run.envs),
            "chain": run.chain,
            "samples": [asdict(d.config) for d in samples],
        },
    )
