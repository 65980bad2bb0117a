"""The Open-X stages on synthetic recordings: annotate robots with 2D keypoints (no robot model reaches training),
pretrain one VKT on the keypoint chains, fine-tune VKT from it and from scratch on actions, compare them on
held-out videos."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vkt_chain import load_robot_spec, render_chain
from vkt_chain.camera import Camera
from vkt_data import ActionNormalisation
from vkt_data.store import EpisodeStore, write_episode
from vkt_heads import DeployedVKT, paper_head
from vkt_pipeline.params import Params, ParamsError
from vkt_pipeline.policies import backbone_checkpoint, load_backbone
from vkt_pipeline.profiles import read_profile
from vkt_pipeline.stages.openx import openx_finetune, openx_prepare, openx_pretrain, robot_keypoints
from vkt_train import load_weights

ROOT = Path(__file__).resolve().parents[2]


def smoke_params(**openx) -> Params:
    raw = read_profile(ROOT / "experiments" / "smoke.yaml")
    raw["openx"] = {
        "datasets": {"arm": {"source": "aloha", "camera": "cam1"}, "twin": {"source": "metaworld"}},
        "videos": 3,
        "validation_videos": 1,
        "annotation_noise": 0.0,
        "pretrain": {"steps": 4, "batch_size": 4, "warmup_steps": 1, "checkpoint_every": 2, "log_every": 2},
        "finetune": {"steps": 3, "batch_size": 4, "warmup_steps": 1, "checkpoint_every": 3, "log_every": 1},
    } | openx
    return Params.parse(raw)


@pytest.fixture
def workspace(tmp_path, monkeypatch, make_episode):
    monkeypatch.chdir(tmp_path)
    for env, seeds in (("aloha", range(3)), ("metaworld", range(10, 13))):
        for i, seed in enumerate(seeds):  # synthetic Panda episodes: one annotated segment each
            write_episode(Path("data") / env, i, make_episode(seed=seed, steps=12, cameras=2, size=48))
    return tmp_path


def test_keypoints_lie_on_the_robots_projected_chain(make_episode):
    episode = make_episode(seed=3, steps=5, cameras=2, size=64)
    steps = np.arange(5)
    names, edges, pixels, visible = robot_keypoints(episode, "cam1", steps)
    assert names[0] == "panda_link0" and len(edges) == len(names) - 1  # a tree: one edge per frame but the root
    dense = render_chain(
        load_robot_spec("panda").chain(),
        torch.from_numpy(episode.joint_positions),
        Camera(episode.intrinsics[0, 1], episode.world_to_camera[0, 1], 64, 64),
        n_points=4000,
    )
    for s in steps:  # every keypoint is a vertex of the chain the robot model draws (straight links stay straight)
        gaps = np.linalg.norm(pixels[s][:, None] - dense.pixels[s].numpy()[None], axis=-1).min(1)
        assert gaps.max() < 0.5, gaps
    assert visible.all()


def test_open_x_stages_end_to_end(workspace):
    params = smoke_params()
    counts = openx_prepare(params, "arm")
    assert counts == {"train": 2, "validation": 1}
    assert openx_prepare(params, "arm") == counts  # a second run keeps what is there
    openx_prepare(params, "twin")
    store = EpisodeStore(Path("data/openx/arm/train"))
    attrs = store.attributes(0)
    assert attrs["robot"] == "" and attrs["camera_names"] == ("cam1",) and attrs["env"] == "openx/arm"
    assert store.array(0, "joint_positions").shape[1] == 0  # no robot state: keypoints only
    source = EpisodeStore(Path("data/aloha"))
    segment = source.attributes(0)["segments"][0]
    np.testing.assert_allclose(store.array(0, "actions"), source.array(0, "actions")[segment.start : segment.end])

    openx_pretrain(params)
    assert (Path("runs/openx/vkt/checkpoints") / "step_000004").is_dir()
    record = openx_finetune(params, "arm")
    l1 = record["l1"]
    assert np.isfinite(l1["vkt"]) and np.isfinite(l1["scratch"]) and l1["vkt"] != l1["scratch"]
    assert record["relative_precision"] == pytest.approx(abs(l1["vkt"] - l1["scratch"]) / l1["vkt"])
    assert record["robot"] == "panda" and record["videos"] == {"train": 2, "validation": 1}
    assert len(record["l1_per_sample"]["vkt"]) == record["validation_samples"] > 0
    assert json.loads(Path("results/openx/arm.json").read_text())["l1"] == l1
    again = openx_finetune(params, "arm")  # resumes from the finished checkpoints: the same numbers
    assert again["l1"] == l1


def test_fine_tuning_starts_from_the_pretrained_weights(workspace):
    params = smoke_params(finetune={"steps": 1, "batch_size": 2, "warmup_steps": 0, "lr": 1e-12, "min_lr": 1e-13})
    for name in ("arm", "twin"):
        openx_prepare(params, name)
    openx_pretrain(params)
    openx_finetune(params, "arm")
    pretrained = load_backbone(backbone_checkpoint(Path("runs/openx/vkt")))
    for method, same in (("vkt", True), ("scratch", False)):
        head = paper_head(pretrained.config.dim, 8, pretrained.config.horizon)
        run = Path(f"runs/openx/finetune/arm/{method}")
        backbone = load_backbone(backbone_checkpoint(Path("runs/openx/vkt")))
        tuned = DeployedVKT(backbone, head, ActionNormalisation.load(run), freeze=False)
        load_weights(tuned, backbone_checkpoint(run))
        weights = [
            (a - b).abs().max().item()
            for a, b in zip(tuned.backbone.parameters(), pretrained.parameters(), strict=True)
        ]
        assert (max(weights) < 1e-6) == same, (method, max(weights))


def test_open_x_params_errors_name_the_field():
    with pytest.raises(ParamsError, match=r"openx\.datasets\.arm\.source: expected an environment"):
        smoke_params(datasets={"arm": {"source": "bridge"}})
    with pytest.raises(ParamsError, match=r"openx\.validation_videos: expected fewer than videos"):
        smoke_params(validation_videos=3)
    with pytest.raises(ParamsError, match=r"openx\.datasets\.arm\.view: no such field"):
        smoke_params(datasets={"arm": {"source": "aloha", "view": "top"}})
