"""The pipeline's parameters (params.yaml and the profiles in experiments/), typed and validated.

Every number that changes a result lives here and nowhere in code. Errors name the field by its path in the file
(`pretrain.runs.vkt_general.envs`) and say what was expected. A profile is a complete parameter file;
`vkt profile NAME` installs experiments/NAME.yaml as params.yaml (git restores the default).
"""

from __future__ import annotations

import difflib
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from vkt_data.samples import TARGETS
from vkt_envs.seeds import EVALUATION

METHODS = ("vkt", "bct")
VARIANTS = ("vkt", "single_view", "bct")
CHAINS = ("full", "end_effector")


class ParamsError(ValueError):
    pass


def _require(ok: bool, path: str, expected: str, value: Any) -> None:
    if not ok:
        raise ParamsError(f"params {path}: expected {expected}, got {value!r}")


def _positive_integers(values: dict, names: tuple[str, ...], path: str) -> None:
    for name in names:
        if name in values:
            ok = isinstance(values[name], int) and values[name] > 0
            _require(ok, f"{path}.{name}", "a positive integer", values[name])


def _fields(cls, raw: Any, path: str, required: tuple[str, ...] = ()) -> dict:
    _require(isinstance(raw, dict), path, "a mapping", raw)
    known = [f.name for f in fields(cls)]
    for key in raw:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1) or [k for k in known if key in k][:1]
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ParamsError(f"params {path}.{key}: no such field{hint} (expected some of {known})")
    for key in required:
        _require(key in raw, f"{path}.{key}", "a value (the field is required)", None)
    return raw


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
    eval_runs: int = 3  # the paper: ALOHA 3 x 100 episodes, RLBench 5 x 25 per task, Calvin 3 x 1000 chains
    eval_episodes: int = 10  # per run (and per task)
    eval_start_seed: int = EVALUATION.start  # an evaluation seed (vkt_envs.seeds): never a demonstration's
    eval_max_steps: int | None = None
    eval_workers: int | None = None  # worker processes; None: every core (1 runs inline, no process start-up)

    @classmethod
    def parse(cls, raw: Any, path: str) -> EnvironmentParams:
        raw = _fields(cls, raw, path, ("env",))
        values = dict(raw, tasks=tuple(raw.get("tasks", ())))
        _positive_integers(values, ("demos_per_task", "eval_runs", "eval_episodes"), path)
        recordings = ("environment", "per_task")
        _require(values.get("recording", "environment") in recordings, f"{path}.recording", f"one of {recordings}", raw)
        start = values.get("eval_start_seed", EVALUATION.start)
        seeds = f"an evaluation seed in [{EVALUATION.start}, {EVALUATION.stop}) (demonstrations use those below)"
        _require(isinstance(start, int) and start in EVALUATION, f"{path}.eval_start_seed", seeds, start)
        return cls(**values)


@dataclass(frozen=True)
class RunParams:
    """One pretraining run: a backbone."""

    variant: str  # "vkt", "single_view" or "bct"
    envs: tuple[str, ...]  # one environment: specialized; several: general (mixed in every batch)
    chain: str = "full"  # "full" or "end_effector" (the paper's ablation)
    loss: str | None = None  # overrides model.loss.backend ("chamfer" for the ablation)
    steps: int | None = None  # overrides pretrain.train.steps
    targets: str | None = None  # overrides samples.targets for every env of the run (the forecast-target ablation)

    @classmethod
    def parse(cls, raw: Any, path: str, environments: dict) -> RunParams:
        raw = _fields(cls, raw, path, ("variant", "envs"))
        values = dict(raw, envs=tuple(raw["envs"]))
        targets = values.get("targets")
        _require(targets is None or targets in TARGETS, f"{path}.targets", f"one of {TARGETS}", targets)
        _require(values["variant"] in VARIANTS, f"{path}.variant", f"one of {VARIANTS}", values["variant"])
        _require(values.get("chain", "full") in CHAINS, f"{path}.chain", f"one of {CHAINS}", values.get("chain"))
        _require(len(values["envs"]) > 0, f"{path}.envs", "at least one environment", values["envs"])
        for env in values["envs"]:
            _require(env in environments, f"{path}.envs", f"names from environments {sorted(environments)}", env)
        return cls(**values)


@dataclass(frozen=True)
class PolicyParams:
    """A deployed policy: a backbone on one environment (VKT: with a head fitted on its tokens)."""

    backbone: str  # a pretrain run
    env: str  # an environment
    data_fraction: float = 1.0  # of the environment's demonstrations the head is fitted on (VKT only)
    backbone_step: int | None = None  # a kept pretraining snapshot (pretrain.train.keep_steps); None: the last

    @classmethod
    def parse(cls, raw: Any, path: str, runs: dict, environments: dict) -> PolicyParams:
        raw = _fields(cls, raw, path, ("backbone", "env"))
        _require(raw["backbone"] in runs, f"{path}.backbone", f"a run of pretrain.runs {sorted(runs)}", raw["backbone"])
        _require(raw["env"] in environments, f"{path}.env", f"an environment of {sorted(environments)}", raw["env"])
        run = runs[raw["backbone"]]
        _require(
            raw["env"] in run.envs,
            f"{path}.env",
            f"an environment backbone {raw['backbone']!r} saw {run.envs}",
            raw["env"],
        )
        fraction = raw.get("data_fraction", 1.0)
        _require(0 < fraction <= 1, f"{path}.data_fraction", "a fraction in (0, 1]", fraction)
        return cls(**raw)


@dataclass(frozen=True)
class OpenXDatasetParams:
    """One Open-X stand-in dataset: a recorded environment, annotated with 2D keypoints in one view."""

    source: str  # an environment of `environments`; its recorded episodes are the videos
    camera: str | None = None  # the one annotated view (Open-X keeps one canonical view); None: the first

    @classmethod
    def parse(cls, raw: Any, path: str, environments: dict) -> OpenXDatasetParams:
        raw = _fields(cls, raw, path, ("source",))
        _require(raw["source"] in environments, f"{path}.source", f"an environment of {sorted(environments)}", raw)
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
    pretrain: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields
    finetune: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields, the same for VKT and BCT

    @classmethod
    def parse(cls, raw: Any, path: str, environments: dict) -> OpenXParams:
        raw = _fields(cls, raw, path, ("datasets",))
        datasets = raw["datasets"]
        _require(isinstance(datasets, dict) and datasets, f"{path}.datasets", "a mapping of datasets", datasets)
        values = dict(raw)
        values["datasets"] = {
            k: OpenXDatasetParams.parse(v, f"{path}.datasets.{k}", environments) for k, v in datasets.items()
        }
        _positive_integers(values, ("videos", "validation_videos", "frame_stride"), path)
        videos, held_out = values.get("videos", 20), values.get("validation_videos", 4)
        _require(held_out < videos, f"{path}.validation_videos", f"fewer than videos ({videos})", held_out)
        _require(values.get("annotation_noise", 0.0) >= 0, f"{path}.annotation_noise", "pixels >= 0", raw)
        return cls(**values)


@dataclass(frozen=True)
class Params:
    profile: str
    seed: int
    environments: dict[str, EnvironmentParams]
    samples: dict  # vkt_data.SampleConfig fields but targets
    targets: dict[str, str]  # environment -> vkt_data.SampleConfig.targets (samples.targets: one kind, or per env)
    augment: dict[str, dict]  # environment -> vkt_data.AugmentConfig fields (pretrain.augment); others: none
    mix_weights: dict[str, float]  # environment -> odds of its samples in a general run (pretrain.mix_weights)
    model: dict  # {"preset": name, ...VKTConfig overrides}
    pretrain_train: dict  # vkt_train.TrainConfig fields
    runs: dict[str, RunParams]
    head_train: dict  # vkt_train.TrainConfig fields for head fitting
    policies: dict[str, PolicyParams]
    execution: dict  # vkt_heads.ExecutionConfig fields
    openx: OpenXParams | None  # the Open-X experiment; None when the profile leaves it out
    image_free: dict | None  # {"train": vkt_heads.ImageFreeConfig fields}: a baseline per environment, or None
    raw: dict

    @property
    def image_free_policies(self) -> dict[str, str]:
        """Policy name -> environment of the image-free baselines (none without an image_free section)."""
        return {f"{IMAGE_FREE}-{env}": env for env in self.environments} if self.image_free is not None else {}

    def policy_env(self, name: str) -> str:
        """The environment of a policy of params.policies or of an image-free baseline."""
        if name in self.policies:
            return self.policies[name].env
        if name in self.image_free_policies:
            return self.image_free_policies[name]
        known = sorted(self.policies) + sorted(self.image_free_policies)
        raise ValueError(f"unknown policy {name!r}; params.yaml has {known}")

    @classmethod
    def parse(cls, raw: Any, source: str = "params.yaml") -> Params:
        _require(isinstance(raw, dict), source, "a mapping", type(raw).__name__)
        for key in ("profile", "seed", "environments", "samples", "model", "pretrain", "heads", "policies"):
            _require(key in raw, f"{key}", "a value (the section is required)", None)
        environments = {k: EnvironmentParams.parse(v, f"environments.{k}") for k, v in raw["environments"].items()}
        pretrain = raw["pretrain"]
        _require(isinstance(pretrain, dict) and "runs" in pretrain, "pretrain.runs", "a mapping of runs", pretrain)
        _fields(_PretrainSection, pretrain, "pretrain")
        runs = {k: RunParams.parse(v, f"pretrain.runs.{k}", environments) for k, v in pretrain["runs"].items()}
        policies = {k: PolicyParams.parse(v, f"policies.{k}", runs, environments) for k, v in raw["policies"].items()}
        _require("augment" not in raw, "augment", "no section (it is per environment: pretrain.augment)", raw)
        samples = dict(raw["samples"])
        return cls(
            profile=str(raw["profile"]),
            seed=int(raw["seed"]),
            environments=environments,
            samples=samples,
            targets=_targets(samples.pop("targets", "stride"), environments),
            augment=_augment(pretrain.get("augment") or {}, environments),
            mix_weights=_mix_weights(pretrain.get("mix_weights") or {}, environments),
            model=dict(raw["model"]),
            pretrain_train=dict(pretrain.get("train", {})),
            runs=runs,
            head_train=dict(raw["heads"].get("train", {})),
            policies=policies,
            execution=dict(raw.get("execution", {})),
            openx=OpenXParams.parse(raw["openx"], "openx", environments) if raw.get("openx") else None,
            image_free=_image_free(raw.get("image_free")),
            raw=raw,
        )


def _targets(raw: Any, environments: dict) -> dict[str, str]:
    """samples.targets: one kind for every environment, or a mapping environment -> kind (others: "stride")."""
    kinds = raw if isinstance(raw, dict) else dict.fromkeys(environments, raw)
    for env, kind in kinds.items():
        _require(env in environments, "samples.targets", f"environments of {sorted(environments)}", env)
        _require(
            kind in TARGETS,
            f"samples.targets.{env}" if isinstance(raw, dict) else "samples.targets",
            f"one of {TARGETS}",
            kind,
        )
    return {env: kinds.get(env, "stride") for env in environments}


def _augment(raw: Any, environments: dict) -> dict[str, dict]:
    _require(isinstance(raw, dict), "pretrain.augment", "a mapping environment -> AugmentConfig fields", raw)
    for env, settings in raw.items():
        _require(env in environments, "pretrain.augment", f"environments of {sorted(environments)}", env)
        _require(isinstance(settings, dict), f"pretrain.augment.{env}", "vkt_data.AugmentConfig fields", settings)
    return dict(raw)


def _mix_weights(raw: Any, environments: dict) -> dict[str, float]:
    _require(isinstance(raw, dict), "pretrain.mix_weights", "a mapping environment -> weight", raw)
    for env, weight in raw.items():
        _require(env in environments, "pretrain.mix_weights", f"environments of {sorted(environments)}", env)
        ok = isinstance(weight, int | float) and not isinstance(weight, bool) and weight > 0
        _require(ok, f"pretrain.mix_weights.{env}", "a number > 0", weight)
    return {env: float(raw.get(env, 1.0)) for env in environments}


@dataclass(frozen=True)
class _PretrainSection:
    runs: dict  # name -> RunParams
    train: dict = field(default_factory=dict)  # vkt_train.TrainConfig fields
    # environment -> vkt_data.AugmentConfig fields: 2D augmentation of its training samples (the paper augments
    # the real robot's images, Sec. 4.3); an environment not listed is not augmented
    augment: dict = field(default_factory=dict)
    mix_weights: dict = field(default_factory=dict)  # environment -> odds in a general run's batches (default 1)


def _image_free(raw: Any) -> dict | None:
    if raw is None:
        return None
    raw = _fields(_ImageFreeSection, raw, "image_free")
    train = dict(raw.get("train", {}))
    for fixed in ("horizon", "seed"):
        _require(
            fixed not in train, f"image_free.train.{fixed}", "no value (samples and seed fix it)", train.get(fixed)
        )
    return {"train": train}


@dataclass(frozen=True)
class _ImageFreeSection:
    train: dict  # vkt_heads.ImageFreeConfig fields but horizon and seed


IMAGE_FREE = "image_free"  # policy names image_free-<environment>: the image-free baseline of each environment


def load_params(path: str | Path = "params.yaml") -> Params:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"parameter file not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ParamsError(f"{path}: not valid YAML: {err}") from err
    return Params.parse(raw, str(path))


def install_profile(name: str, root: str | Path = ".") -> Path:
    """Validate experiments/<name>.yaml and write it over params.yaml (atomically)."""
    root = Path(root)
    source = root / "experiments" / f"{name}.yaml"
    if not source.is_file():
        known = sorted(p.stem for p in (root / "experiments").glob("*.yaml"))
        raise FileNotFoundError(f"no profile {name!r}: {source} does not exist (profiles: {known})")
    load_params(source)
    target = root / "params.yaml"
    fd, tmp = tempfile.mkstemp(dir=root, prefix=".params.", suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        f.write(source.read_text())
    os.replace(tmp, target)
    return target
