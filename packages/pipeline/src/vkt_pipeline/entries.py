"""The entries of params.yaml's mappings, typed and checked: an environment (`environments.<name>`), a pretraining
run (`pretrain.runs.<name>`), a policy (`policies.<name>`), an imported dataset (`imports.<name>`) and the Open-X
stand-ins (`openx`). Each checks its own fields against the others it names (a policy's backbone is a run, a run's
environments are environments or imports); how the entries fit into one `Params` is vkt_pipeline.params' job.
"""

from __future__ import annotations

import re
import typing
from dataclasses import dataclass, field
from typing import Any

from vkt_core.configs import ConfigError, check_value, positive_integers, require, unknown_keys
from vkt_data.samples import TARGETS
from vkt_envs.seeds import EVALUATION
from vkt_pipeline.validation import ParamsError, build, known_fields, loss_backends, params_errors, train_section

if typing.TYPE_CHECKING:
    from vkt_train.config import TrainConfig

METHODS = ("vkt", "bct")
VARIANTS = ("vkt", "single_view", "bct")
CHAINS = ("full", "end_effector")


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
    eval_repeats: int = 3  # the paper's runs: ALOHA 3 x 100 episodes, RLBench 5 x 25 per task, Calvin 3 x 1000
    eval_episodes: int = 10  # per repeat (and per task)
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
        counts = ("demos_per_task", "eval_repeats", "eval_episodes", "validation_demos_per_task", "validation_steps")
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
    eval_repeats: int | None = None  # evaluation repeats per training seed; None: its environment's (ablations: fewer)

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
        positive_integers(raw, ("eval_repeats",), path, optional=True)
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

    format: str  # a vkt_data.importers format: calvin_dataset, rlbench_dataset, aloha_act, lerobot, keypoints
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
        except ConfigError as err:  # it names the option's own field: config.base_positon
            raise ParamsError(f"params {path}.{err}") from err
        except (ValueError, TypeError) as err:
            raise ParamsError(f"params {path}.{name}: {err}") from err


@params_errors()
def parse_import(name: Any, raw: Any, environments: dict) -> ImportParams:
    """The imported dataset `name` (imports.<name>, or `vkt import`'s): a folder name, data/imported/<name>, and
    no environment's, since a run's envs names either; then its entry."""
    ok = isinstance(name, str) and IMPORT_NAME.fullmatch(name) is not None
    require(ok, "imports", f"names of folders ({IMPORT_NAME.pattern})", name)
    require(name not in environments, f"imports.{name}", "a name that is no environment's", name)
    return ImportParams.parse(raw, f"imports.{name}")


def parse_imports(raw: Any, environments: dict) -> dict[str, ImportParams]:
    require(isinstance(raw, dict), "imports", "a mapping name -> dataset", raw)
    return {name: parse_import(name, entry, environments) for name, entry in raw.items()}
