"""Synthetic episodes: a Panda moving through random joint targets, seen by two or three cameras, with its
chain rendered by vkt_chain and drawn into the images, so every field is real and mutually consistent."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vkt_chain import Camera, load_robot_spec, render_chain
from vkt_data.episode import Episode, Segment


def ring_cameras(count: int, size: int) -> list[Camera]:
    K = np.array([[size * 0.9, 0, (size - 1) / 2], [0, size * 0.9, (size - 1) / 2], [0, 0, 1.0]])
    cameras = []
    for yaw in np.linspace(-0.8, 0.8, count):
        eye = np.array([1.6 * np.cos(yaw), 1.6 * np.sin(yaw), 0.9])
        forward = np.array([0.0, 0.0, 0.45]) - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        R = np.stack([right, np.cross(forward, right), forward])
        cameras.append(Camera.from_opencv(K, R, -R @ eye, size, size, name=f"cam{len(cameras)}"))
    return cameras


def synthetic_episode(
    seed: int = 0, steps: int = 12, cameras: int = 3, size: int = 48, n_points: int = 20, env: str = "synthetic"
) -> Episode:
    rng = np.random.default_rng(seed)
    spec = load_robot_spec("panda")
    home = spec.home_posture()
    target = home + rng.uniform(-0.4, 0.4, size=home.shape)
    q = home + (target - home) * np.linspace(0, 1, steps)[:, None]
    q[steps // 2 :, -2:] = 0.0  # the gripper closes half-way
    views = ring_cameras(cameras, size)
    points = render_chain(spec.chain(), torch.from_numpy(q), views, n_points=n_points)  # (S, C, N, 2)
    images = {}
    for c, camera in enumerate(views):
        frames = np.full((steps, size, size, 3), 30, dtype=np.uint8)
        for s in range(steps):
            uv = points.pixels[s, c][points.visible[s, c]].round().long().numpy()
            frames[s, uv[:, 1], uv[:, 0]] = 255
        images[camera.name] = frames
    actions = np.concatenate([q[:, :7], (q[:, -1:] > 0.01).astype(np.float64)], axis=1).astype(np.float32)
    return Episode(
        env=env,
        robot="panda",
        task="reach" if seed % 2 == 0 else "grasp",
        instruction="move the arm to the left",
        camera_names=tuple(c.name for c in views),
        images=images,
        joint_positions=q,
        actions=actions,
        intrinsics=np.stack([np.stack([c.intrinsics for c in views])] * steps),
        world_to_camera=np.stack([np.stack([c.world_to_camera for c in views])] * steps),
        chains=points.pixels.numpy().astype(np.float32),
        chain_visible=points.visible.numpy(),
        segments=(Segment(0, steps // 2, "reach to the right", "reach"),),
        metadata={"seed": seed},
    )


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny models are dominated by per-op overhead: one intra-op thread is faster on 2 cores, and far steadier when
    the other core is busy (two OpenMP threads spin-waiting on a shared core made a 5 s test take 60 s)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def episodes() -> list[Episode]:
    return [synthetic_episode(seed) for seed in range(3)]


@pytest.fixture(scope="session")
def make_episode():
    """The synthetic-episode factory, for tests that need other sizes, camera counts or environments."""
    return synthetic_episode


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Longest files first, so that `make test`'s two workers (one file each at a time) finish together: the smoke
    `dvc repro` (tests/e2e, most of the suite's time), then the files with slow tests, then the rest, each file's
    tests in their own order. `make test` passes --no-loadscope-reorder, without which xdist hands out the files
    with the most tests first (tests/e2e, with one, last)."""

    def rank(path) -> int:
        if path.parent.name == "e2e":
            return 0
        return 1 if any(item.get_closest_marker("slow") for item in by_file[path]) else 2

    by_file: dict = {}
    for item in items:
        by_file.setdefault(item.path, []).append(item)
    order = {path: (rank(path), index) for index, path in enumerate(by_file)}
    items.sort(key=lambda item: order[item.path])


def save_tiny_clip(folder, seed: int = 1):
    """A CLIP (both towers) the size of the smoke preset's, saved into `folder` the way a downloaded model is laid
    out (config.json, model.safetensors); returns the folder. No hub: built at random (benchmarks/gpu_confirm.py
    caches one)."""
    from transformers import CLIPConfig, CLIPModel, CLIPTextConfig, CLIPVisionConfig

    from vkt_model import preset

    v, t = preset("smoke").vision, preset("smoke").text
    vision = CLIPVisionConfig(
        hidden_size=v.width, intermediate_size=v.mlp_dim, num_hidden_layers=v.layers,
        num_attention_heads=v.heads, image_size=v.image_size, patch_size=v.patch_size,
    )  # fmt: skip
    text = CLIPTextConfig(
        vocab_size=t.vocab_size, hidden_size=t.width, intermediate_size=t.mlp_dim, num_hidden_layers=t.layers,
        num_attention_heads=t.heads, max_position_embeddings=t.max_length,
    )  # fmt: skip
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        CLIPModel(CLIPConfig(vision_config=vision.to_dict(), text_config=text.to_dict())).save_pretrained(folder)
    return folder


@pytest.fixture
def tiny_clip():
    """`tiny_clip(folder, seed)`: save_tiny_clip."""
    return save_tiny_clip
