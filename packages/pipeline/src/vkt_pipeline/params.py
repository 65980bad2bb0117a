"""The pipeline's parameters (params.yaml and the profiles in experiments/), typed and validated.

Every number that changes a result is in params.yaml: a profile sets some, the config dataclasses' defaults and
the model's presets hold the rest, and `resolved` writes each of them out when `vkt profile` installs the file, so
a stage reads the file's value and a default in code changes no installed params.yaml. Errors name the field by
its path in the file (`pretrain.runs.vkt_general.envs`) and say what was expected. `Params` is typed to the
leaves: each section is the config dataclass of the package that uses it (`samples` a SampleConfig,
`pretrain.train` a TrainConfig, `model` the VKTConfig every run starts from, ...), built and checked at load, so a
stage reads a field and never a default.

Profiles (experiments/NAME.yaml, resolved into complete parameters) are vkt_pipeline.profiles' job, and how a
section is checked (known keys, annotated types, named errors) vkt_pipeline.validation's; this module is the
schema: every section of params.yaml and how the sections fit together. `Params.parse` takes complete parameters
only.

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

from vkt_data.augment import AugmentConfig
from vkt_data.samples import TARGETS, SampleConfig
from vkt_envs.seeds import EVALUATION
from vkt_pipeline.replicates import expand_seeds
from vkt_pipeline.validation import (
    ParamsError,
    build,
    check_types,
    check_value,
    config_classes,
    known_fields,
    loss_backends,
    named,
    positive_integers,
    require,
    train_section,
    unknown_keys,
)
from vkt_pipeline.workspace import VALIDATION

if typing.TYPE_CHECKING:
    from vkt_baselines.image_free import ImageFreeConfig
    from vkt_heads.policy import ExecutionConfig
    from vkt_model.config import VKTConfig
    from vkt_train.config import TrainConfig

METHODS = ("vkt", "bct")
VARIANTS = ("vkt", "single_view", "bct")
CHAINS = ("full", "end_effector")


OVERRIDES = "overrides"  # a profile's first key: the profile of its folder (experiments/) it changes
IMPORT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")  # an imported dataset's name: its folder data/imported/<name>


@dataclass(frozen=True)
class EnvironmentParams:
    """One environment of the pipeline: how `prepare` records it and how `evaluate` runs it."""

    env: str  # vkt_envs registry name
    options: dict = field(default_factory=dict)  # make_env options (cameras, width, height, ...)
    record_options: dict = field(default_factory=dict)  # make_env options for recording only (over options)
    # "environment": its own recorder where it has one (Calvin's play, Kuka's pick-and-place demos);
    # "per_task": scripted-expert demonstrations of each task (every environment has them)
    recording: str = "environment"
    tasks: tuple[str, ...] = ()  # tasks recorded and evaluated; () = the environment's own list
    demos_per_task: int = 5
    eval_runs: int = 3  # the paper: ALOHA 3 x 100 episodes, RLBench 5 x 25 per task, Calvin 3 x 1000 sequences
    eval_episodes: int = 10  # per run (and per task)
    eval_start_seed: int = EVALUATION.start  # an evaluation seed (vkt_envs.seeds): never a demonstration's
    eval_max_steps: int | None = None
    eval_workers: int | None = None  # worker processes; None: one per usable CPU (1 runs inline, no process start-up)
    # held-out demonstrations per task (Calvin: play episodes), recorded by prepare into data/validation/<env> from
    # seeds of their own (vkt_envs.seeds.VALIDATION); nothing trains on them, the held-out errors are measured there
    validation_demos_per_task: int = 1
    validation_steps: int = 8  # steps of each held-out episode the errors are measured at, evenly spaced

    @classmethod
    def parse(cls, raw: Any, path: str) -> EnvironmentParams:
        raw = known_fields(cls, raw, path, ("env",))
        values = dict(raw, tasks=tuple(raw.get("tasks", ())))
        tasks = values["tasks"]
        require(len(set(tasks)) == len(tasks), f"{path}.tasks", "a list of distinct task names", list(tasks))
        _environment_options(values, path)
        counts = ("demos_per_task", "eval_runs", "eval_episodes", "validation_demos_per_task", "validation_steps")
        positive_integers(values, counts, path)
        positive_integers(values, ("eval_max_steps", "eval_workers"), path, optional=True)
        recordings = ("environment", "per_task")
        require(values.get("recording", "environment") in recordings, f"{path}.recording", f"one of {recordings}", raw)
        start = values.get("eval_start_seed", EVALUATION.start)
        seeds = f"an evaluation seed in [{EVALUATION.start}, {EVALUATION.stop}) (demonstrations use those below)"
        require(isinstance(start, int) and start in EVALUATION, f"{path}.eval_start_seed", seeds, start)
        return cls(**values)


# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def _environment_options(values: dict, path: str) -> None:
    """An environment's options and record_options (over them): the fields of its config class, checked by
    building it, so a misspelt option is named at load, not when a stage that may have deleted work makes it."""
    from vkt_envs.registry import environment

    try:
        config = environment(values["env"]).config
    except ValueError as err:
        raise ParamsError(f"params {path}.env: {err}") from err
    options = values.get("options", {})
    build(config, options, f"{path}.options")
    build(config, {**options, **values.get("record_options", {})}, f"{path}.record_options")


@dataclass(frozen=True)
class RunParams:
    """One pretraining run: a backbone."""

    variant: str  # "vkt", "single_view" or "bct"
    envs: tuple[str, ...]  # one environment: specialized; several: general (mixed in every batch)
    chain: str = "full"  # "full" or "end_effector" (the paper's ablation)
    loss: str | None = None  # overrides model.loss.backend ("chamfer" for the ablation)
    steps: int | None = None  # overrides pretrain.train.steps
    targets: str | None = None  # overrides samples.targets for every env of the run (the forecast-target ablation)
    seed: int | None = None  # the training seed of the run and of its policies' heads; null: the profile's seed

    @classmethod
    def parse(cls, raw: Any, path: str, datasets: dict) -> RunParams:
        """`datasets`: the environments and the imported datasets, which a run may mix alike."""
        raw = known_fields(cls, raw, path, ("variant", "envs"))
        values = dict(raw, envs=tuple(raw["envs"]))
        positive_integers(values, ("steps",), path, optional=True)
        seed = values.get("seed")
        require(seed is None or (type(seed) is int and seed >= 0), f"{path}.seed", "null or an integer >= 0", seed)
        backends = loss_backends()
        loss = values.get("loss")
        require(loss is None or loss in backends, f"{path}.loss", f"null or one of {backends}", loss)
        targets = values.get("targets")
        require(targets is None or targets in TARGETS, f"{path}.targets", f"one of {TARGETS}", targets)
        require(values["variant"] in VARIANTS, f"{path}.variant", f"one of {VARIANTS}", values["variant"])
        require(values.get("chain", "full") in CHAINS, f"{path}.chain", f"one of {CHAINS}", values.get("chain"))
        require(len(values["envs"]) > 0, f"{path}.envs", "at least one environment", values["envs"])
        for env in values["envs"]:
            require(env in datasets, f"{path}.envs", f"names from environments or imports {sorted(datasets)}", env)
        return cls(**values)


@dataclass(frozen=True)
class PolicyParams:
    """A deployed policy: a backbone on one environment (VKT: with a head fitted on its tokens)."""

    backbone: str  # a pretrain run
    env: str  # an environment
    data_fraction: float = 1.0  # of the environment's demonstrations the head is fitted on (VKT only)
    backbone_step: int | None = None  # a kept pretraining snapshot (pretrain.train.keep_steps); None: the last
    eval_runs: int | None = None  # evaluation runs per training seed; None: its environment's (ablations run fewer)

    @classmethod
    def parse(cls, raw: Any, path: str, runs: dict, environments: dict, imports: dict) -> PolicyParams:
        raw = known_fields(cls, raw, path, ("backbone", "env"))
        require(raw["backbone"] in runs, f"{path}.backbone", f"a run of pretrain.runs {sorted(runs)}", raw["backbone"])
        if raw["env"] in imports:
            raise ParamsError(
                f"params {path}.env: {raw['env']!r} is an imported dataset (imports.{raw['env']}), which has no "
                "simulator: no policy is fitted or evaluated on it; a policy's env is one of environments "
                f"{sorted(environments)}"
            )
        require(raw["env"] in environments, f"{path}.env", f"an environment of {sorted(environments)}", raw["env"])
        run = runs[raw["backbone"]]
        require(
            raw["env"] in run.envs,
            f"{path}.env",
            f"an environment backbone {raw['backbone']!r} saw {run.envs}",
            raw["env"],
        )
        fraction = raw.get("data_fraction", 1.0)
        require(0 < fraction <= 1, f"{path}.data_fraction", "a fraction in (0, 1]", fraction)
        positive_integers(raw, ("eval_runs",), path, optional=True)
        return cls(**raw)


@dataclass(frozen=True)
class OpenXDatasetParams:
    """One Open-X stand-in dataset: a recorded environment, annotated with 2D keypoints in one view."""

    source: str  # an environment of `environments`; its recorded episodes are the videos
    camera: str | None = None  # the one annotated view (Open-X keeps one canonical view); None: the first

    @classmethod
    def parse(cls, raw: Any, path: str, environments: dict) -> OpenXDatasetParams:
        raw = known_fields(cls, raw, path, ("source",))
        require(raw["source"] in environments, f"{path}.source", f"an environment of {sorted(environments)}", raw)
        return cls(**raw)


@dataclass(frozen=True)
class OpenXParams:
    """The paper's Open-X experiment (Sec. 4.4) on keypoint-annotated stand-ins: one VKT pretrained on the
    keypoint chains of every dataset, then per dataset the whole network fine-tuned on actions from those weights
    (VKT) or from a random initialisation (BCT), compared by action L1 on held-out videos."""

    datasets: dict[str, OpenXDatasetParams]
    videos: int = 20  # annotated videos per dataset (the paper: 80 videos over four datasets)
    validation_videos: int = 4  # of them, the last ones, held out for the L1 comparison
    frame_stride: int = 1  # annotate every k-th frame of a video
    annotation_noise: float = 0.0  # pixels: standard deviation of the annotators' error on every keypoint
    pretrain: TrainConfig | None = None  # of the pretraining (params: vkt_train.TrainConfig fields)
    finetune: TrainConfig | None = None  # of every fine-tuning, VKT and BCT alike (params: the same)

    @classmethod
    def parse(cls, raw: Any, path: str, environments: dict, seed: int = 0) -> OpenXParams:
        raw = known_fields(cls, raw, path, ("datasets",))
        datasets = raw["datasets"]
        require(isinstance(datasets, dict) and datasets, f"{path}.datasets", "a mapping of datasets", datasets)
        values = dict(raw)
        values["datasets"] = {
            k: OpenXDatasetParams.parse(v, f"{path}.datasets.{k}", environments) for k, v in datasets.items()
        }
        positive_integers(values, ("videos", "validation_videos", "frame_stride"), path)
        videos, held_out = values.get("videos", 20), values.get("validation_videos", 4)
        require(held_out < videos, f"{path}.validation_videos", f"fewer than videos ({videos})", held_out)
        require(values.get("annotation_noise", 0.0) >= 0, f"{path}.annotation_noise", "pixels >= 0", raw)
        for section in ("pretrain", "finetune"):
            values[section] = train_section(values.get(section), f"{path}.{section}", seed)
        return cls(**values)


@dataclass(frozen=True)
class ImportParams:
    """A real dataset, imported by `vkt import-dataset <name>` (dvc.yaml's import stage) into data/imported/<name>:
    pretraining data that a run lists in its envs beside the simulated environments, and mixes alike. It has no
    simulator, so no policy is fitted or evaluated on it. Every key but format and source is an option of the
    format's importer (vkt_data.importers.import_<format>), as YAML writes it (docs/your-data.md lists them)."""

    format: str  # a vkt_data.importers format: calvin, rlbench, aloha_act, lerobot, keypoints
    source: str  # the dataset's folder: relative to the repository root, or absolute
    options: dict = field(default_factory=dict)  # the importer's options but n_points (samples.n_points sets it)

    @classmethod
    def parse(cls, raw: Any, path: str) -> ImportParams:
        require(isinstance(raw, dict), path, "a mapping: format, source and the importer's options", raw)
        for key in ("format", "source"):
            require(key in raw, f"{path}.{key}", "a value (the field is required)", None)
        source = raw["source"]
        require(isinstance(source, str) and source.strip() != "", f"{path}.source", "the dataset's folder", source)
        options = {k: v for k, v in raw.items() if k not in ("format", "source")}
        _importer_options(raw["format"], options, path)
        return cls(raw["format"], source, options)


# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def _importer_options(format: Any, options: dict, path: str) -> None:
    """An imports entry's format and options: the importer's option names, values of their annotated types, and
    what its converters (vkt_data.importers.CONVERTERS) build from them (cameras, keypoints, configs)."""
    from vkt_data.importers import IMPORTERS, importer, importer_option, importer_options

    require(isinstance(format, str) and format in IMPORTERS, f"{path}.format", f"one of {list(IMPORTERS)}", format)
    why = "no value (samples.n_points sets it)"
    require("n_points" not in options, f"{path}.n_points", why, options.get("n_points"))
    unknown_keys(options, ["format", "source", *(n for n in importer_options(format) if n != "n_points")], path)
    hints = typing.get_type_hints(importer(format))
    for name, value in options.items():
        check_value(value, hints.get(name, Any), f"{path}.{name}")
        try:
            importer_option(format, name, value)
        except (ValueError, TypeError) as err:
            raise ParamsError(f"params {path}.{name}: {err}") from err


def parse_import(name: Any, raw: Any, environments: dict) -> ImportParams:
    """The imported dataset `name` (imports.<name>, or `vkt import`'s): a folder name, data/imported/<name>, and
    no environment's, since a run's envs names either; then its entry."""
    ok = isinstance(name, str) and IMPORT_NAME.fullmatch(name) is not None
    require(ok, "imports", f"names of folders ({IMPORT_NAME.pattern})", name)
    require(name not in environments, f"imports.{name}", "a name that is no environment's", name)
    return ImportParams.parse(raw, f"imports.{name}")


def _imports(raw: Any, environments: dict) -> dict[str, ImportParams]:
    require(isinstance(raw, dict), "imports", "a mapping name -> dataset", raw)
    return {name: parse_import(name, entry, environments) for name, entry in raw.items()}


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

    def eval_runs(self, name: str) -> int:
        """How many evaluation runs each replicate of a policy (or image-free baseline) gets: its own eval_runs,
        else its environment's."""
        own = self.policies[name].eval_runs if name in self.policies else None
        return self.environments[self.policy_env(name)].eval_runs if own is None else own

    def replicates(self, name: str) -> tuple[int, ...]:
        """The training seeds of a policy's replicates, each evaluated for `eval_runs(name)` runs: an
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
        imports = _imports(raw.get("imports") or {}, environments)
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
_MODEL_FIXED = {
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
    for key, why in _MODEL_FIXED.items():
        require(key not in overrides, f"model.{key}", f"no value ({why})", overrides.get(key))
    unknown_keys(overrides, [f.name for f in fields(VKTConfig) if f.name not in _MODEL_FIXED], "model")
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


def resolved(params: Params) -> dict:
    """The parameters as `vkt profile` writes them into params.yaml: every field of every section's config class
    spelt out, the profile's value where it sets one, else the default of its dataclass or of the model's preset
    (their one home). So params.yaml, which DVC tracks, shows every number that changes a result, and a changed
    default in code changes no installed params.yaml's results. Fields the pipeline sets (a run's variant, the
    seed of a training section, the sizes samples sets) are left out, as `Params.parse` refuses them;
    `Params.parse(resolved(params))` is `params` again (but its raw). An environment's options and an import's
    are written as set: their defaults are the environment's and the importer's own."""
    raw = params.raw
    sections = {
        "profile": params.profile,
        "seed": params.seed,
        "device": params.device,
        "environments": {name: _plain(env) for name, env in params.environments.items()},
        "imports": {name: {"format": i.format, "source": i.source, **i.options} for name, i in params.imports.items()},
        "samples": {**_plain(params.samples, ("chain", "targets")), "targets": dict(params.targets)},
        "model": {"preset": raw["model"].get("preset", "default"), **_model_fields(params.model)},
        "pretrain": {
            "train": _plain(params.pretrain_train, ("seed",)),
            "augment": {env: _plain(config) for env, config in params.augment.items()},
            "mix_weights": dict(params.mix_weights),
            "runs": {name: _plain(run) for name, run in params.runs.items()},
        },
        "heads": {"train": _plain(params.head_train, ("seed",))},
        "policies": {name: _plain(policy) for name, policy in params.policies.items()},
        "execution": _plain(params.execution),
    }
    if params.image_free is not None:
        sections["image_free"] = {
            "model": _plain(params.image_free, ("horizon",)),
            "seeds": list(params.image_free_seeds),
            "train": _plain(params.image_free_train, ("seed",)),
        }
    if params.openx is not None:
        sections["openx"] = {
            **_plain(params.openx, ("pretrain", "finetune")),
            "pretrain": _plain(params.openx.pretrain, ("seed",)),
            "finetune": _plain(params.openx.finetune, ("seed",)),
        }
    return sections


def _model_fields(model: VKTConfig) -> dict:
    """The model's fields as params.yaml sets them: all but those each run or samples sets."""
    values = _plain(model, tuple(_MODEL_FIXED))
    values["vision"] = {k: v for k, v in values["vision"].items() if k != "image_size"}  # samples.image_size
    return values


def _plain(value: Any, leave_out: tuple[str, ...] = ()) -> Any:
    """A config as YAML writes it: a dataclass a mapping of its fields (but `leave_out`), nested ones too, a tuple
    a list."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value) if f.name not in leave_out}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value
