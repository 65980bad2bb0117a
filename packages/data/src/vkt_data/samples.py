"""Training samples: for a time step t, its views, instruction tokens, T future chains per view and T actions.

The T forecast chains (`SampleConfig.targets`) are those of
- "stride": steps t, t+s, ..., t+(T-1)s (stride s: the forecast may look further ahead than T steps);
- "keyframes": T evenly spaced steps from t to the next keyframe after t, as the authors' release forecasts RLBench;
- "subtask": T evenly spaced steps from t to the last step of t's subtask (its instruction segment; the whole
  episode when it has none), as the release forecasts Calvin's annotated subtasks.
Evenly spaced steps fall between recorded ones: their chains are interpolated linearly between the two neighbouring
steps (stored chains point by point, rendered ones through the joints), as the release does. The actions are those
of steps t, t+1, ..., t+T-1, the ones a policy executes one per environment step, so a deployed policy plays the
demonstration at its own speed whatever the targets. Past the episode's end the last state repeats. Samples start
at any step, or only at keyframes (the gripper changes, or the arm comes to rest), as the release does for RLBench.
Images are resized to the model's input size; chains are carried in normalised coordinates, which a resize leaves
unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from vkt_chain import Camera, load_robot_spec, project_points
from vkt_data.batch import Batch
from vkt_data.episode import instruction_at
from vkt_data.store import EpisodeStore
from vkt_data.tokenizer import InstructionTokens

STARTS = ("any", "keyframes")
TARGETS = ("stride", "keyframes", "subtask")
CHAINS = ("stored", "full", "end_effector")


@dataclass(frozen=True)
class SampleConfig:
    horizon: int = 10  # T: kinematics tokens, one per future step
    stride: int = 1  # s: steps between consecutive forecast chains ("stride" targets)
    targets: str = "stride"  # the steps the T chains forecast: "stride", "keyframes" or "subtask" (module doc)
    image_size: int = 64  # square model input, pixels
    start: str = "any"  # "any" step, or only "keyframes"
    gripper_dim: int = -1  # the action dimension that opens and closes the gripper (keyframes)
    rest_tolerance: float = 1e-3  # joint motion per step below which the arm is at rest (keyframes)
    # a random subset of at least this many of a sample's views (in camera order), drawn afresh at every visit,
    # so one network learns to act from fewer views; None keeps every view. (The paper shuffles RLBench's views;
    # VKT has no camera embedding and attends across views symmetrically, so an order alone changes nothing.)
    min_views: int | None = None
    # "stored": the chains recorded with the episode; "full" / "end_effector": rendered again from the stored
    # joints and cameras with that chain variant (the paper's end-effector ablation), n_points per chain.
    chain: str = "stored"
    n_points: int = 50

    def __post_init__(self) -> None:
        for name in ("horizon", "stride", "image_size", "n_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"SampleConfig.{name} must be at least 1, got {getattr(self, name)}")
        if self.targets not in TARGETS:
            raise ValueError(f"SampleConfig.targets must be one of {TARGETS}, got {self.targets!r}")
        if self.start not in STARTS:
            raise ValueError(f"SampleConfig.start must be one of {STARTS}, got {self.start!r}")
        if self.chain not in CHAINS:
            raise ValueError(f"SampleConfig.chain must be one of {CHAINS}, got {self.chain!r}")
        if self.min_views is not None and self.min_views < 1:
            raise ValueError(f"SampleConfig.min_views must be at least 1, got {self.min_views}")


def keyframes(joint_positions: np.ndarray, gripper: np.ndarray, rest_tolerance: float = 1e-3) -> np.ndarray:
    """Steps where the gripper command changes or the arm comes to rest (first step of each rest), and step 0."""
    steps = len(joint_positions)
    changes = np.flatnonzero(np.abs(np.diff(gripper)) > 1e-6) + 1
    motion = np.linalg.norm(np.diff(joint_positions, axis=0), axis=-1) if steps > 1 else np.zeros(0)
    resting = np.concatenate([[False], motion < rest_tolerance])
    rests = np.flatnonzero(resting & ~np.concatenate([[False], resting[:-1]]))
    return np.unique(np.concatenate([[0], changes, rests])).astype(np.int64)


def forecast_steps(t: int, length: int, horizon: int, stride: int) -> np.ndarray:
    """t, t+s, ..., t+(T-1)s, clamped to the last step: the steps of the forecast chains."""
    return np.minimum(t + stride * np.arange(horizon), length - 1)


def span_steps(t: int, end: int, horizon: int) -> np.ndarray:
    """T evenly spaced, possibly fractional steps from t to end, both included: the "keyframes" and "subtask"
    targets."""
    return np.linspace(t, max(t, end), horizon)


def segment_end(segments, t: int, length: int) -> int:
    """The last step of the segment holding step t; the episode's last step when no segment holds it."""
    return next((s.end - 1 for s in segments if s.start <= t < s.end), length - 1)


def action_steps(t: int, length: int, horizon: int) -> np.ndarray:
    """t, t+1, ..., t+T-1, clamped to the last step: the steps of the T actions executed from step t on."""
    return forecast_steps(t, length, horizon, 1)


class ChainSamples(Dataset):
    """Samples of one dataset folder; `env_id` and `task_ids` place it in a mixture of environments."""

    def __init__(
        self,
        store: EpisodeStore,
        config: SampleConfig,
        tokens: InstructionTokens,
        env_id: int = 0,
        task_ids: dict[str, int] | None = None,
        augment=None,
        seed: int = 0,
    ):
        self.store, self.config, self.tokens = store, config, tokens
        self.env_id, self.augment, self.seed = env_id, augment, seed
        self._chains = [store.array(i, "chains") for i in range(len(store))]  # small; images stay on disk
        self._visible = [store.array(i, "chain_visible") for i in range(len(store))]
        self._actions = [store.array(i, "actions").astype(np.float32) for i in range(len(store))]
        self._attrs = [store.attributes(i) for i in range(len(store))]
        self._chain_of: dict[str, object] = {}  # robot -> chain, when chains are rendered again
        self.task_ids = task_ids or {t: k for k, t in enumerate(sorted({a["task"] for a in self._attrs}))}
        needs_keyframes = "keyframes" in (config.start, config.targets)
        self._keyframes = [self._episode_keyframes(e) for e in range(len(store))] if needs_keyframes else []
        self.index = self._index()
        if len(self.index) == 0:
            raise ValueError(f"dataset {store.root} holds no sample (no episodes, or no keyframes)")

    @property
    def actions_per_episode(self) -> list[np.ndarray]:
        """Every episode's actions (S, A), float32: what action statistics (BCT's normalisation) are fitted on."""
        return self._actions

    def _episode_keyframes(self, episode: int) -> np.ndarray:
        q = self.store.array(episode, "joint_positions")
        return keyframes(q, self._actions[episode][:, self.config.gripper_dim], self.config.rest_tolerance)

    def _index(self) -> np.ndarray:
        pairs = []
        for e in range(len(self.store)):
            steps = self._keyframes[e] if self.config.start == "keyframes" else np.arange(len(self._actions[e]))
            pairs.extend((e, int(t)) for t in steps)
        return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)

    def target_steps(self, episode: int, t: int) -> np.ndarray:
        """The (possibly fractional) steps of the T forecast chains of a sample at step t (module doc)."""
        config, length = self.config, len(self._actions[episode])
        if config.targets == "stride":
            return forecast_steps(t, length, config.horizon, config.stride).astype(np.float64)
        if config.targets == "keyframes":
            later = self._keyframes[episode][self._keyframes[episode] > t]
            end = int(later[0]) if len(later) else length - 1
        else:
            end = segment_end(self._attrs[episode]["segments"], t, length)
        return span_steps(t, end, config.horizon)

    def __len__(self) -> int:
        return len(self.index)

    def views(self, episode: int, generator: np.random.Generator) -> list[int]:
        """The sample's views: all of them, or (min_views) a random subset in camera order."""
        cameras = len(self._attrs[episode]["camera_names"])
        if self.config.min_views is None:
            return list(range(cameras))
        keep = generator.integers(min(self.config.min_views, cameras), cameras + 1)
        return sorted(int(v) for v in generator.permutation(cameras)[:keep])

    def _render(self, episode: int, steps: np.ndarray, t: int, views: list[int], width: int, height: int):
        """The forecast chains drawn again with the configured variant, in the views of step t: the model
        predicts future chains in the image it sees, which matters for cameras that move (wrist cameras). Joints
        of fractional steps are interpolated between their neighbours."""
        robot = self._attrs[episode]["robot"]
        if not robot:
            raise ValueError(
                f"SampleConfig.chain={self.config.chain!r} needs a robot model; {self.store.root} has none"
            )
        if robot not in self._chain_of:
            self._chain_of[robot] = load_robot_spec(robot).chain(self.config.chain)
        f = self.store.file(episode)
        q = _interpolate(f["joint_positions"][()], steps)
        K, E = f["intrinsics"][t][views], f["world_to_camera"][t][views]
        return _render_in_current_view(self._chain_of[robot], q, K, E, width, height, self.config.n_points)

    def __getitem__(self, i: int) -> dict:
        """Sample i, its random draws new at every visit (one draw of torch's RNG picks them); training reads
        samples through `draw` instead, at their positions in the run's stream (vkt_data.mixing)."""
        return self.draw(i, int(torch.randint(2**62, ())))

    def draw(self, i: int, position: int) -> dict:
        """Sample i with its random draws (view subset, augmentation) seeded by the dataset's seed, the index and
        `position`: the same arguments give the same sample in any process."""
        episode, t = (int(x) for x in self.index[i])
        generator = np.random.default_rng((self.seed, i, position))
        attrs, config = self._attrs[episode], self.config
        views = self.views(episode, generator)
        length = len(self._actions[episode])
        steps = self.target_steps(episode, t)
        cameras = [attrs["camera_names"][v] for v in views]
        frames = np.stack([self.store.images(episode, c, t) for c in cameras])  # (V, H, W, 3)
        height, width = frames.shape[1:3]
        images = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255  # (V, 3, H, W)
        images = F.interpolate(images, size=(config.image_size,) * 2, mode="bilinear", antialias=True)
        if config.chain == "stored":
            chains, seen = self._chains[episode][:, views], self._visible[episode][:, views]
            pixels = torch.from_numpy(_interpolate(chains, steps)).transpose(0, 1)  # (V, T, N, 2)
            visible = torch.from_numpy(_visible_at(seen, steps)).transpose(0, 1)  # (V, T, N)
        else:
            pixels, visible = self._render(episode, steps, t, views, width, height)
        size = torch.tensor([width, height], dtype=torch.float32)
        chains = (pixels.float() + 0.5) * 2 / size - 1
        intrinsics = torch.from_numpy(self.store.file(episode)["intrinsics"][t][views]).float()
        scale = torch.tensor([config.image_size / width, config.image_size / height, 1.0])
        intrinsics = intrinsics * scale[:, None]  # rows u and v scale with the image (pixel centres kept)
        intrinsics[:, :2, 2] += 0.5 * (scale[:2] - 1)
        instruction = instruction_at(attrs["segments"], attrs["instruction"], t)
        sample = {
            "images": images,
            "chains": chains,
            "chain_visible": visible & (chains.abs() <= 1).all(-1),
            "actions": torch.from_numpy(self._actions[episode][action_steps(t, length, config.horizon)]),
            "instruction": instruction,
            "env_id": self.env_id,
            "task_id": self.task_ids.get(attrs["task"], -1),
            "intrinsics": intrinsics,
            "world_to_camera": torch.from_numpy(self.store.file(episode)["world_to_camera"][t][views]).float(),
        }
        if self.augment is not None:
            sample = self.augment(sample, generator)
        sample["text_tokens"] = self.tokens(sample["instruction"])
        return sample


def _neighbours(steps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recorded steps either side of each (fractional) step and the weight of the later one."""
    before = np.floor(steps).astype(np.int64)
    return before, np.ceil(steps).astype(np.int64), steps - before


def _interpolate(values: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """values (S, ...) at fractional steps (T,), linearly between neighbouring steps: (T, ...); exact at whole ones."""
    before, after, w = _neighbours(steps)
    if not w.any():
        return values[before]
    w = w.reshape(-1, *([1] * (values.ndim - 1))).astype(values.dtype)
    return values[before] * (1 - w) + values[after] * w


def _visible_at(visible: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """A point between two steps is visible when it is visible at both: (S, ...) bool -> (T, ...)."""
    before, after, _ = _neighbours(steps)
    return visible[before] & visible[after]


def _render_in_current_view(chain, q: np.ndarray, intrinsics, extrinsics, width: int, height: int, n_points: int):
    """Chains of joint positions q (T, J), all drawn in the cameras of the current step: (V, T, N, 2), (V, T, N)."""
    cameras = [Camera(K, E, width, height) for K, E in zip(intrinsics, extrinsics, strict=True)]
    # a stored episode's joints were checked against the limits when its chains were made: no warning per sample
    points = chain.points_3d(torch.from_numpy(q), n_points=n_points, check_limits=False)
    projected = project_points(points, cameras)  # (T, V, N, 2)
    return projected.pixels.transpose(0, 1), projected.visible.transpose(0, 1)


def collate(samples: Sequence[dict]) -> Batch:
    """Stack samples into a Batch, padding views, text tokens and action dimensions (with masks)."""
    B = len(samples)
    V = max(s["images"].shape[0] for s in samples)
    L = max(len(s["text_tokens"]) for s in samples)
    A = max(s["actions"].shape[-1] for s in samples)
    T, N = samples[0]["chains"].shape[1:3]
    size = samples[0]["images"].shape[-2:]
    images = torch.zeros(B, V, 3, *size)
    view_mask = torch.zeros(B, V, dtype=torch.bool)
    chains = torch.zeros(B, V, T, N, 2)
    chain_visible = torch.zeros(B, V, T, N, dtype=torch.bool)
    text_tokens = torch.zeros(B, L, dtype=torch.int64)
    text_mask = torch.zeros(B, L, dtype=torch.bool)
    actions = torch.zeros(B, T, A)
    action_mask = torch.zeros(B, A, dtype=torch.bool)
    intrinsics = torch.eye(3).repeat(B, V, 1, 1)
    world_to_camera = torch.eye(4).repeat(B, V, 1, 1)
    for b, s in enumerate(samples):
        v, n_tokens, a = s["images"].shape[0], len(s["text_tokens"]), s["actions"].shape[-1]
        if s["chains"].shape[1:3] != (T, N) or s["images"].shape[-2:] != size:
            raise ValueError("samples of one batch must share horizon, points per chain and image size")
        images[b, :v], view_mask[b, :v] = s["images"], True
        chains[b, :v], chain_visible[b, :v] = s["chains"], s["chain_visible"]
        text_tokens[b, :n_tokens], text_mask[b, :n_tokens] = s["text_tokens"], True
        actions[b, :, :a], action_mask[b, :a] = s["actions"], True
        intrinsics[b, :v], world_to_camera[b, :v] = s["intrinsics"], s["world_to_camera"]
    return Batch(
        images=images,
        view_mask=view_mask,
        text_tokens=text_tokens,
        text_mask=text_mask,
        chains=chains,
        chain_visible=chain_visible,
        actions=actions,
        action_mask=action_mask,
        env_id=torch.tensor([s["env_id"] for s in samples]),
        task_id=torch.tensor([s["task_id"] for s in samples]),
        intrinsics=intrinsics,
        world_to_camera=world_to_camera,
    )
