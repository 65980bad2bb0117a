"""The pipeline's parameters (params.yaml and the profiles in experiments/), typed and validated.

Every number that changes a result is in params.yaml: a profile sets some, the config dataclasses' defaults and
the model's presets hold the rest, and `vkt_pipeline.resolved` writes each of them out when `vkt profile`
installs the file, so a stage reads the file's value and a default in code changes no installed params.yaml.
Errors name the field by its path in the file (`pretrain.runs.vkt_general.envs`) and say what was expected.
`Params` is typed to the leaves: each section is the config dataclass of the package that uses it (`samples` a
SampleConfig, `pretrain.train` a TrainConfig, `model` the VKTConfig every run starts from, ...), built and checked
at load, so a stage reads a field and never a default.

Profiles (experiments/NAME.yaml, resolved into complete parameters) are vkt_pipeline.profiles' job, how a section
is checked (known keys, annotated types, named errors) vkt_core.configs' with vkt_pipeline.validation naming the
errors by params.yaml's paths, an entry of a mapping (an environment, a run, a policy, an import)
vkt_pipeline.entries', the training-seed axis
vkt_pipeline.replicates'; this module is the schema: every section of params.yaml and how the sections fit
together. `Params.parse` takes complete parameters only.

Names that state a value are checked against it (`_named_values`): a policy's `-step100` against its backbone_step
(which must be a checkpoint its run keeps), `-data25` against its data_fraction, and a run's or a policy's `-seed1`
against the training seed (a replicate: runs that differ in their seed alone are pooled in the tables).
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field, fields
from typing import Any

from vkt_core.configs import check_types, named, require, unknown_keys
from vkt_data.augment import AugmentConfig
from vkt_data.samples import TARGETS, SampleConfig
from vkt_pipeline.entries import (
    EnvironmentParams,
    ImportParams,
    OpenXParams,
    PolicyParams,
    RunParams,
    parse_imports,
)
from vkt_pipeline.replicates import expand_seeds
from vkt_pipeline.validation import (
    ParamsError,
    build,
    config_classes,
    known_fields,
    params_errors,
    train_section,
)
from vkt_pipeline.workspace import VALIDATION

if typing.TYPE_CHECKING:
    from vkt_baselines.image_free import ImageFreeConfig
    from vkt_heads.policy import ExecutionConfig
    from vkt_model.config import VKTConfig
    from vkt_train.config import TrainConfig

OVERRIDES = "overrides"  # a profile's first key: the profile of its folder (experiments/) it changes


# the top level of params.yaml: any other key is refused (a misspelt `device:` must not leave the default in place)
SECTIONS = (
    "profile", "seed", "device", "environments", "imports", "samples", "model", "pretrain", "heads", "policies",
    "execution", "image_free", "openx",
)  # fmt: skip


@dataclass(frozen=True)
class Params:
    profile: str
    seed: int
    device: str  # where every network trains and runs: "auto", "cuda" or "cpu" (vkt_train.distributed.DEVICES)
    environments: dict[str, EnvironmentParams]
    imports: dict[str, ImportParams]  # real datasets in data/imported/<name>: pretraining data, no simulator
    samples: SampleConfig  # samples: the layout of every sample (a run sets its chain, `targets` its targets)
    # these three are per environment or imported dataset
    targets: dict[str, str]  # -> vkt_data.SampleConfig.targets (samples.targets: one kind, or per env)
    augment: dict[str, AugmentConfig]  # pretrain.augment: the augmented environments' 2D augmentation
    mix_weights: dict[str, float]  # -> odds of its samples in a general run (pretrain.mix_weights)
    model: VKTConfig  # model's preset and overrides, with samples' sizes; a run sets its variant, loss, actions
    pretrain_train: TrainConfig  # pretrain.train (a run's own steps and seed over it)
    runs: dict[str, RunParams]
    head_train: TrainConfig  # heads.train (the seed of its backbone's run over it)
    policies: dict[str, PolicyParams]
    execution: ExecutionConfig  # execution: how a deployed policy executes its predicted actions
    openx: OpenXParams | None  # the Open-X experiment; None when the profile leaves it out
    # image_free.model and image_free.train: the baseline of every environment and its training, or both None
    image_free: ImageFreeConfig | None
    image_free_train: TrainConfig | None
    image_free_seeds: tuple[int, ...]  # image_free.seeds: its replicates' training seeds (default: the profile's)
    raw: dict  # the parameters as read: what a composed parameter set (the positive controls) starts from

    @property
    def image_free_policies(self) -> dict[str, str]:
        """Policy name -> environment of the image-free baselines (none without an image_free section)."""
        return {f"{IMAGE_FREE}-{env}": env for env in self.environments} if self.image_free is not None else {}

    def training_seed(self, run: str) -> int:
        """The seed pretraining run `run` trains with, and the heads of its policies: its own, else the profile's.
        Runs that differ in their seed alone are replicates: the tables pool their policies by training seed."""
        seed = self.runs[run].seed
        return self.seed if seed is None else seed

    def eval_repeats(self, name: str) -> int:
        """How many evaluation repeats each replicate of a policy (or image-free baseline) gets: its own eval_repeats,
        else its environment's."""
        own = self.policies[name].eval_repeats if name in self.policies else None
        return self.environments[self.policy_env(name)].eval_repeats if own is None else own

    def replicates(self, name: str) -> tuple[int, ...]:
        """The training seeds of a policy's replicates, each evaluated for `eval_repeats(name)` repeats: an
        image-free baseline's image_free.seeds (its policy folder holds one fit per seed), else its run's seed."""
        if name in self.image_free_policies:
            return self.image_free_seeds
        return (self.training_seed(self.policies[name].backbone),)

    def policy_env(self, name: str) -> str:
        """The environment of a policy of params.policies or of an image-free baseline."""
        if name in self.policies:
            return self.policies[name].env
        if name in self.image_free_policies:
            return self.image_free_policies[name]
        known = sorted(self.policies) + sorted(self.image_free_policies)
        raise ValueError(f"unknown policy {name!r}; params.yaml has {known}")

    def sample_config(self, env: str, chain: str = "full", targets: str | None = None) -> SampleConfig:
        """The sample layout of one environment: samples, its forecast targets (or the run's), and the chain variant
        (chains are rendered again from joints and cameras; data without a robot model keeps its stored chains).
        Pretraining and the held-out errors lay out their samples with it."""
        return dataclasses.replace(self.samples, chain=chain, targets=targets or self.targets[env])

    @classmethod
    @params_errors()
    def parse(cls, raw: Any, source: str = "params.yaml") -> Params:
        require(isinstance(raw, dict), source, "a mapping", type(raw).__name__)
        if OVERRIDES in raw:
            raise ParamsError(
                f"params {OVERRIDES}: {raw[OVERRIDES]!r} makes this a profile of changes to another one; "
                "load_params(path) or read_profile(path) resolves it, Params.parse takes complete parameters"
            )
        require("augment" not in raw, "augment", "no section (it is per environment: pretrain.augment)", raw)
        unknown_keys(raw, list(SECTIONS), "")
        for key in ("profile", "seed", "environments", "samples", "model", "pretrain", "heads", "policies"):
            require(key in raw, f"{key}", "a value (the section is required)", None)
        seed = raw["seed"]
        require(isinstance(seed, int) and not isinstance(seed, bool), "seed", "an integer", seed)
        device = _device(raw.get("device", "auto"))
        require(isinstance(raw["environments"], dict), "environments", "a mapping of environments", raw["environments"])
        environments = {k: EnvironmentParams.parse(v, f"environments.{k}") for k, v in raw["environments"].items()}
        why = f"no environment named {VALIDATION!r} (data/{VALIDATION} holds every environment's held-out split)"
        require(VALIDATION not in environments, f"environments.{VALIDATION}", why, VALIDATION)
        imports = parse_imports(raw.get("imports") or {}, environments)
        datasets = {**environments, **imports}  # what a pretraining run may mix
        pretrain = raw["pretrain"]
        require(isinstance(pretrain, dict) and "runs" in pretrain, "pretrain.runs", "a mapping of runs", pretrain)
        known_fields(_PretrainSection, pretrain, "pretrain")
        require(isinstance(pretrain["runs"], dict), "pretrain.runs", "a mapping of runs", pretrain["runs"])
        require(isinstance(raw["policies"], dict), "policies", "a mapping of policies", raw["policies"])
        run_specs, policy_specs = expand_seeds(pretrain["runs"], raw["policies"], seed)
        runs = {k: RunParams.parse(v, f"pretrain.runs.{k}", datasets) for k, v in run_specs.items()}
        policies = {
            k: PolicyParams.parse(v, f"policies.{k}", runs, environments, imports) for k, v in policy_specs.items()
        }
        require(isinstance(raw["samples"], dict), "samples", "a mapping of SampleConfig fields", raw["samples"])
        samples = dict(raw["samples"])
        targets = _targets(samples.pop("targets", "stride"), datasets)
        samples = build(SampleConfig, samples, "samples", {"chain": ("full", "each run sets it")})
        heads = known_fields(_HeadsSection, raw["heads"] or {}, "heads")
        pretrain_train = train_section(pretrain.get("train"), "pretrain.train", seed)
        execution = build(config_classes()["execution"], raw.get("execution"), "execution")
        image_free, image_free_train, image_free_seeds = _image_free(raw.get("image_free"), samples, seed)
        params = cls(
            profile=str(raw["profile"]),
            seed=seed,
            device=device,
            environments=environments,
            imports=imports,
            samples=samples,
            targets=targets,
            augment=_augment(pretrain.get("augment") or {}, datasets),
            mix_weights=_mix_weights(pretrain.get("mix_weights") or {}, datasets),
            model=_model(raw["model"], samples, runs),
            pretrain_train=pretrain_train,
            runs=runs,
            head_train=train_section(heads.get("train"), "heads.train", seed),
            policies=policies,
            execution=execution,
            openx=OpenXParams.parse(raw["openx"], "openx", environments, seed) if raw.get("openx") else None,
            image_free=image_free,
            image_free_train=image_free_train,
            image_free_seeds=image_free_seeds,
            raw=raw,
        )
        _named_values(params)
        return params


# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def _device(raw: Any) -> str:
    """device: one of vkt_train's DEVICES (whether this machine has the one asked for is the stages' check,
    vkt_pipeline.device, not the parameters')."""
    from vkt_train.distributed import DEVICES

    require(isinstance(raw, str) and raw in DEVICES, "device", f"one of {DEVICES}", raw)
    return raw


_NAMED_VALUE = re.compile(r"(step|data|seed)(\d+)")  # a dash-separated part of a name that states a value


def _stated(name: str) -> list[tuple[str, int]]:
    """The values a run's or policy's name states: ("step", 100) for `...-step100`, as for -dataN and -seedN."""
    matches = (_NAMED_VALUE.fullmatch(part) for part in name.split("-")[1:])
    return [(m.group(1), int(m.group(2))) for m in matches if m is not None]


def _named_values(params: Params) -> None:
    """A name's `-seedN` is the training seed (`Params.training_seed`; a policy's is its backbone's), a policy
    name's `-stepN` its backbone_step and `-dataN` its data_fraction in percent; every backbone_step is a checkpoint
    its run keeps (one of pretrain.train.keep_steps, or its last step)."""
    runs, policies, train = params.runs, params.policies, params.pretrain_train
    seeds = {name: params.training_seed(name) for name in runs}
    for name, kind, number in ((n, k, v) for n in runs for k, v in _stated(n)):
        if kind == "seed" and seeds[name] != number:
            raise ParamsError(
                f"params pretrain.runs.{name}.seed: the name says seed {number}, but the run trains with seed "
                f"{seeds[name]} ({'its seed' if runs[name].seed is not None else 'the profile seed'})"
            )
    keep = train.keep_steps
    for name, policy in policies.items():
        path = f"policies.{name}"
        for kind, number in _stated(name):
            if kind == "seed" and seeds[policy.backbone] != number:
                raise ParamsError(
                    f"params {path}.backbone: the name {name!r} says seed {number}, but its backbone "
                    f"{policy.backbone!r} trains with seed {seeds[policy.backbone]}"
                )
            if kind == "step" and policy.backbone_step != number:
                raise ParamsError(
                    f"params {path}.backbone_step: the name {name!r} says step {number}, "
                    f"but backbone_step is {policy.backbone_step!r}"
                )
            if kind == "data" and not math.isclose(policy.data_fraction, number / 100):
                raise ParamsError(
                    f"params {path}.data_fraction: the name {name!r} says {number}% of the data "
                    f"({number / 100:g}), but data_fraction is {policy.data_fraction!r}"
                )
        step = policy.backbone_step
        if step is not None:
            last = runs[policy.backbone].steps or train.steps
            require(
                step in keep or step == last,
                f"{path}.backbone_step",
                f"a step whose checkpoint run {policy.backbone!r} keeps: one of pretrain.train.keep_steps "
                f"{list(keep)} or its last step ({last})",
                step,
            )


def _targets(raw: Any, datasets: dict) -> dict[str, str]:
    """samples.targets: one kind for every environment and imported dataset (`datasets`), or a mapping name -> kind
    (others: "stride")."""
    kinds = raw if isinstance(raw, dict) else dict.fromkeys(datasets, raw)
    for env, kind in kinds.items():
        require(env in datasets, "samples.targets", f"environments of {sorted(datasets)}", env)
        require(
            kind in TARGETS,
            f"samples.targets.{env}" if isinstance(raw, dict) else "samples.targets",
            f"one of {TARGETS}",
            kind,
        )
    return {env: kinds.get(env, "stride") for env in datasets}


def _augment(raw: Any, datasets: dict) -> dict[str, AugmentConfig]:
    require(isinstance(raw, dict), "pretrain.augment", "a mapping environment -> AugmentConfig fields", raw)
    augment = {}
    for env, settings in raw.items():
        require(env in datasets, "pretrain.augment", f"environments of {sorted(datasets)}", env)
        require(isinstance(settings, dict), f"pretrain.augment.{env}", "vkt_data.AugmentConfig fields", settings)
        augment[env] = build(AugmentConfig, settings, f"pretrain.augment.{env}")
    return augment


def _mix_weights(raw: Any, datasets: dict) -> dict[str, float]:
    require(isinstance(raw, dict), "pretrain.mix_weights", "a mapping environment -> weight", raw)
    for env, weight in raw.items():
        require(env in datasets, "pretrain.mix_weights", f"environments of {sorted(datasets)}", env)
        ok = isinstance(weight, int | float) and not isinstance(weight, bool) and weight > 0
        require(ok, f"pretrain.mix_weights.{env}", "a number > 0", weight)
    return {env: float(raw.get(env, 1.0)) for env in datasets}


@dataclass(frozen=True)
class _PretrainSection:
    runs: dict  # name -> RunParams
    train: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields
    # environment -> vkt_data.AugmentConfig fields: 2D augmentation of its training samples (the paper augments
    # the real robot's images, Sec. 4.3); an environment not listed is not augmented
    augment: dict = field(default_factory=dict)
    mix_weights: dict = field(default_factory=dict)  # environment -> odds in a general run's batches (default 1)


def _image_free(raw: Any, samples: SampleConfig, seed: int) -> tuple:
    """image_free: (the model's config, its training, the replicates' seeds), or (None, None, ()) without one."""
    if raw is None:
        return None, None, ()
    raw = known_fields(_ImageFreeSection, raw, "image_free")
    fixed = {"horizon": (samples.horizon, "samples.horizon sets it")}
    model = build(config_classes()["image_free"], raw.get("model"), "image_free.model", fixed)
    seeds = raw.get("seeds", [seed])
    ok = seeds and all(type(s) is int and s >= 0 for s in seeds) and len(set(seeds)) == len(seeds)
    require(bool(ok), "image_free.seeds", "a list of distinct integers >= 0 (training seeds)", seeds)
    return model, train_section(raw.get("train"), "image_free.train", seed), tuple(seeds)


@dataclass(frozen=True)
class _HeadsSection:
    train: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields for head fitting


# model fields each run sets from its samples and its variant (pretrain.model_config): not the profile's to set
MODEL_FIXED = {
    "variant": "each run's variant sets it",
    "horizon": "samples.horizon sets it",
    "n_points": "samples.n_points sets it",
    "action_dims": "BCT's environments set it",
}


# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def _model(raw: Any, samples: SampleConfig, runs: dict[str, RunParams]) -> VKTConfig:
    """model: a vkt_model preset and its nested overrides, with samples' horizon, points and image size; checked
    by building the VKTConfig of every run as `pretrain.model_config` will (the run's variant and loss), so a wrong
    model field fails at load naming its params path (`model.vision.width`)."""
    from vkt_model.config import PRESETS, VKTConfig, preset

    require(isinstance(raw, dict), "model", "a mapping: a preset and its overrides", raw)
    overrides = {k: v for k, v in raw.items() if k != "preset"}
    name = raw.get("preset", "default")
    require(isinstance(name, str) and name in PRESETS, "model.preset", f"one of {sorted(PRESETS)}", name)
    for key, why in MODEL_FIXED.items():
        require(key not in overrides, f"model.{key}", f"no value ({why})", overrides.get(key))
    unknown_keys(overrides, [f.name for f in fields(VKTConfig) if f.name not in MODEL_FIXED], "model")
    vision = overrides.get("vision")
    if isinstance(vision, dict):
        why = "no value (samples.image_size sets it: the images are resized to it before the tower)"
        require("image_size" not in vision, "model.vision.image_size", why, vision.get("image_size"))
    check_types(VKTConfig, overrides, "model")
    owners = {name: f"model.{part}" for name, part in (("VisionConfig", "vision"), ("TextConfig", "text"))}
    owners |= {"LossConfig": "model.loss", "VKTConfig": "model"}  # the error's owner -> its params path
    changes = dict(overrides, horizon=samples.horizon, n_points=samples.n_points)
    changes["vision"] = {**changes.get("vision", {}), "image_size": samples.image_size}
    try:
        model = preset(name, **changes)
        for variant, loss in sorted({(run.variant, run.loss) for run in runs.values()}, key=str):
            run_model(model, variant, loss, (1,))
    except (ValueError, TypeError) as err:
        raise named(err, owners) from err
    return model


def run_model(model: VKTConfig, variant: str, loss: str | None, action_dims: tuple[int, ...]) -> VKTConfig:
    """The network of a run: params' `model` with the run's variant, its loss backend (None: model.loss's) and,
    for BCT, the action size of each of its environments."""
    changes = {"variant": variant, "action_dims": action_dims if variant == "bct" else ()}
    if loss is not None:
        changes["loss"] = dataclasses.replace(model.loss, backend=loss)
    return model.replace(**changes)


@dataclass(frozen=True)
class _ImageFreeSection:
    model: dict = field(default_factory=dict)  # vkt_baselines.ImageFreeConfig fields but horizon
    train: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields but seed
    # training seeds: one fit of the baseline per seed, replicates pooled in the tables (default: [seed])
    seeds: list = field(default_factory=list)


IMAGE_FREE = "image_free"  # policy names image_free-<environment>: the image-free baseline of each environment
