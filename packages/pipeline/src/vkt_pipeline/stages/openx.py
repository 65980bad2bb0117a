"""Stages `openx_prepare`, `openx_pretrain` and `openx_finetune`: the paper's Open-X experiment (Sec. 4.4).

Open-X ships neither robot models nor camera parameters, so the authors annotated the robots' joints by hand in
80 videos of four datasets; the chains come from those 2D keypoints alone. The stand-in does the same with four
of our recorded robots: one view per video, the robot's joint frames as 2D keypoints (what an annotator clicks,
with an optional Gaussian clicking error), written in the keypoint annotation format and read back through its
importer, so no robot model or camera reaches training. Then, as the paper: one VKT pretrained on the chains of
all four datasets; per dataset, the whole network (backbone and head) fine-tuned on the actions from those
weights (`vkt`) or from a random initialisation with the same set-up (`scratch`: the paper calls it BCT here, but it
is the VKT network, not Table 1's BCT); action L1 on held-out videos, and the paper's relative precision
|L_vkt - L_scratch| / L_vkt (its |L_vkt - L_bct| / L_vkt).
"""

from __future__ import annotations

import logging
import zlib
from dataclasses import replace

import numpy as np
import torch

from vkt_chain import Camera, load_robot_spec, project_points
from vkt_core.records import write_record
from vkt_data import ActionNormalisation, ChainSamples, EpisodeStore, InstructionTokens
from vkt_data.episode import Episode
from vkt_data.importers import import_keypoints, write_annotation
from vkt_data.importers.keypoints import ANNOTATION
from vkt_heads import DeployedVKT, paper_head, validation_l1
from vkt_heads import fit_head as fit
from vkt_model import VisualKinematicsTransformer
from vkt_pipeline.device import run_device
from vkt_pipeline.entries import OpenXParams, RunParams
from vkt_pipeline.params import Params
from vkt_pipeline.policies import backbone_checkpoint, load_backbone
from vkt_pipeline.stages.pretrain import augmentation, model_config, train_config
from vkt_pipeline.workspace import data_dir, openx_data_dir, openx_finetune_dir, openx_pretrain_dir, openx_record
from vkt_train.pretraining import pretrain as pretrain_backbone

log = logging.getLogger(__name__)
SPLITS = ("train", "validation")
METHODS = ("vkt", "scratch")  # fine-tuned from the Open-X backbone, or from a random initialisation


def _settings(params: Params) -> OpenXParams:
    if params.openx is None:
        raise ValueError("params.yaml has no openx section; the Open-X stages need one")
    return params.openx


def _dataset(params: Params, name: str):
    settings = _settings(params)
    if name not in settings.datasets:
        raise ValueError(f"unknown Open-X dataset {name!r}; params.yaml has {sorted(settings.datasets)}")
    return settings.datasets[name]


def robot_keypoints(episode: Episode, camera: str, steps: np.ndarray):
    """The robot's joint frames in one camera at `steps`, as an annotator would click them: names, edges
    (index pairs), pixels (S, K, 2) and visibility (S, K: in front of the camera and inside the image)."""
    chain = load_robot_spec(episode.robot).chain("full")
    names = chain.frames
    index = {frame: k for k, frame in enumerate(names)}
    edges = [(index[a], index[b]) for a, b in chain.edges]
    positions = chain.robot.frame_positions(torch.from_numpy(episode.joint_positions[steps]), names)  # (S, K, 3)
    view = episode.camera_names.index(camera)
    width, height = episode.image_size
    pixels, visible = [], []
    for i, step in enumerate(steps):
        camera_at = Camera(episode.intrinsics[step, view], episode.world_to_camera[step, view], width, height)
        projected = project_points(positions[i], camera_at)
        pixels.append(projected.pixels.numpy())
        visible.append(projected.visible.numpy())
    return names, edges, np.stack(pixels), np.stack(visible)


def videos(store: EpisodeStore) -> list[tuple[int, int, int, str, str]]:
    """(episode, start, end, instruction, task) of every video: a play episode's segments each make one."""
    found = []
    for e in range(len(store)):
        attrs = store.attributes(e)
        segments = attrs["segments"] or ()
        if segments:
            found += [(e, s.start, s.end, s.instruction, s.task or s.instruction) for s in segments]
        else:
            length = len(store.array(e, "actions"))
            found.append((e, 0, length, attrs["instruction"], attrs["task"]))
    return found


def openx_prepare(params: Params, name: str) -> dict[str, int]:
    """data/openx/<name>/: annotations/{train,validation}/video_XXX/ and the imported stores {train,validation}/.
    Resumable: finished annotation folders and imported episodes are kept."""
    settings, dataset = _settings(params), _dataset(params, name)
    store = EpisodeStore(data_dir(dataset.source))
    found = videos(store)
    if len(found) < settings.videos:
        raise ValueError(
            f"openx.videos = {settings.videos} but data/{dataset.source} holds {len(found)} videos; "
            f"record more (environments.{dataset.source}.demos_per_task) or annotate fewer"
        )
    root = openx_data_dir(name)
    cached: dict[int, Episode] = {}
    for v, (e, start, end, instruction, task) in enumerate(found[: settings.videos]):
        split = SPLITS[v >= settings.videos - settings.validation_videos]
        folder = root / "annotations" / split / f"video_{v:03d}"
        if (folder / ANNOTATION).is_file():
            continue
        if e not in cached:
            cached.clear()  # videos come in episode order: keep one episode's images in memory
            cached[e] = store.episode(e)
        episode = cached[e]
        camera = dataset.camera or episode.camera_names[0]
        if camera not in episode.camera_names:
            raise ValueError(f"openx.datasets.{name}.camera: {camera!r} is not a camera of {episode.camera_names}")
        steps = np.arange(start, end, settings.frame_stride)
        names, edges, pixels, visible = robot_keypoints(episode, camera, steps)
        clicking = np.random.default_rng((params.seed, zlib.crc32(name.encode()), v))  # one per video: resumable
        pixels = pixels + clicking.normal(0.0, settings.annotation_noise, size=pixels.shape)
        write_annotation(
            folder,
            dataset=name,
            instruction=instruction,
            task=task,
            camera=camera,
            keypoint_names=names,
            edges=edges,
            images=episode.images[camera][steps],
            keypoints=pixels,
            visible=visible,
            actions=episode.actions[steps],
        )
    n_points = params.samples.n_points
    for split in SPLITS:
        import_keypoints(root / "annotations" / split, root / split, n_points=n_points)
    counts = {split: len(EpisodeStore(root / split)) for split in SPLITS}
    log.info("openx_prepare %s: %s videos from data/%s in %s", name, counts, dataset.source, root)
    return counts


def openx_samples(params: Params, name: str, split: str, env_id: int = 0, augment: bool = False) -> ChainSamples:
    """One split of a stand-in as samples: the stored keypoint chains (there is no robot model to render)."""
    source = _dataset(params, name).source
    # keyframes need joint positions, which annotated videos lack: any start, fixed-stride targets
    config = replace(params.sample_config(source, "stored", targets="stride"), start="any")
    store = EpisodeStore(openx_data_dir(name) / split)
    augment_with = augmentation(params, source) if augment else None
    return ChainSamples(store, config, InstructionTokens(), env_id=env_id, augment=augment_with, seed=params.seed)


def openx_pretrain(params: Params) -> None:
    """One VKT on the training videos of every dataset, mixed in each batch, chains only (EMD)."""
    run_device(params)
    names = tuple(_settings(params).datasets)
    samples = [openx_samples(params, name, "train", env_id=i, augment=True) for i, name in enumerate(names)]
    config = model_config(params, RunParams(variant="vkt", envs=names), samples)
    pretrain_backbone(
        config,
        samples,
        [1.0 / len(samples)] * len(samples),
        train_config(_settings(params).pretrain, params.seed),
        openx_pretrain_dir(),
        record={"run": "openx", "datasets": list(names)},
        device=params.device,
    )


def openx_finetune(params: Params, name: str) -> dict:
    """Fine-tune VKT from the Open-X backbone and from scratch on one dataset's actions; write and
    return results/openx/<name>.json with both validation L1s and the relative precision."""
    run_device(params)
    settings, dataset = _settings(params), _dataset(params, name)
    train_samples = openx_samples(params, name, "train", augment=True)
    validation = openx_samples(params, name, "validation")
    action_dim = int(train_samples.actions_per_episode[0].shape[-1])
    if action_dim == 0:
        raise ValueError(f"data/openx/{name} has no actions: the annotations carry none")
    checkpoint = backbone_checkpoint(openx_pretrain_dir())
    errors = {}
    for method in METHODS:
        if method == "vkt":
            backbone = load_backbone(checkpoint)
        else:  # the same network, randomly initialised
            torch.manual_seed(params.seed)
            backbone = VisualKinematicsTransformer(load_backbone(checkpoint).config)
        torch.manual_seed(params.seed)  # the same head initialisation for both
        head = paper_head(backbone.config.dim, action_dim, backbone.config.horizon)
        model = DeployedVKT(backbone, head, ActionNormalisation.of([train_samples]), freeze=False)
        run = openx_finetune_dir(name, method)
        training = train_config(settings.finetune, params.seed)
        fit(model, [train_samples], training, run, record={"openx": name}, device=params.device)
        errors[method] = validation_l1(model, validation)
    l1 = {method: float(e.mean()) for method, e in errors.items()}
    record = {
        "dataset": name,
        "source": dataset.source,
        # the annotations do not name the robot; the recording they came from does
        "robot": load_robot_spec(EpisodeStore(data_dir(dataset.source)).attributes(0)["robot"]).name,
        "videos": {split: len(EpisodeStore(openx_data_dir(name) / split)) for split in SPLITS},
        "validation_samples": len(validation),
        "l1": l1,
        "l1_per_sample": {method: e.round(6).tolist() for method, e in errors.items()},
        "relative_precision": abs(l1["vkt"] - l1["scratch"]) / l1["vkt"],
        "vkt_better": l1["vkt"] < l1["scratch"],
    }
    write_record(openx_record(name), record, indent=1)
    log.info(
        "openx %s: L1 VKT %.4f, from scratch %.4f, relative precision %.3f",
        name,
        l1["vkt"],
        l1["scratch"],
        record["relative_precision"],
    )
    return record
