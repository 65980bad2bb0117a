"""The image-free baseline: the robot's joint positions and the instruction, never an image, to the next T actions.

At CPU scale an image-free policy can match small vision policies (README: the image-free reference and the
positive controls), so the reports show one beside every success rate: a vision policy that does no better has
not used vision.

    model = fit_image_free([EpisodeStore("data/metaworld")], ImageFreeConfig(horizon=10), "runs/image_free/metaworld")
    policy = ImageFreePolicy(load_image_free("runs/image_free/metaworld"), ExecutionConfig(execute=5))

Inputs: the joint positions (J,) of an `Observation` (the proprio state the episodes store; the image-free stand-in
for "end-effector state") and a learned embedding of the instruction, from the vocabulary of the instructions seen
in training (per step, through segments, for play data); an unseen phrasing maps to the known instruction that
shares the most words with it. Output: the actions at steps t, t+1, ..., t+T-1 (those executed from step t
on), clamped at the episode's end as `vkt_data.samples.action_steps` does. Joint positions and actions are
z-normalised with the training statistics (the actions as every policy's are: `vkt_data.normalisation`), which
the model keeps as buffers, so it deploys as one object.

Training is behaviour cloning (L1 on the z-normalised actions, AdamW, cosine decay), all in memory: only
joint positions, actions and instructions are read, never images. The run folder gets `model.safetensors` and
`image_free.json` (config, vocabulary, sizes, losses, the weights' SHA-256), each written to a temporary file and
renamed; `load_image_free` checks that the two belong together.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import save_file
from torch import nn
from tqdm import tqdm

from vkt_chain.atomic_files import atomic_path, atomic_write
from vkt_data.episode import instruction_at
from vkt_data.normalisation import action_statistics
from vkt_data.samples import action_steps
from vkt_data.store import EpisodeStore
from vkt_envs.protocols import Observation
from vkt_heads.policy import ActionExecution, ExecutionConfig
from vkt_train.checkpoint import load_weights

log = logging.getLogger(__name__)

WEIGHTS, METADATA = "model.safetensors", "image_free.json"
_MIN_STD = 1e-6  # a joint that never moves is only centred


@dataclass(frozen=True)
class ImageFreeConfig:
    horizon: int = 10  # T: actions predicted per call
    hidden: int = 256  # width of the MLP and of the instruction embedding
    layers: int = 3  # hidden layers of the MLP
    steps: int = 3000  # optimiser steps
    batch_size: int = 256
    lr: float = 1e-3  # peak learning rate, decayed to 0 with a cosine
    weight_decay: float = 1e-4
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("horizon", "hidden", "layers", "steps", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ImageFreeConfig.{name} must be an integer of at least 1, got {value!r}")
        if not (isinstance(self.lr, int | float) and math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"ImageFreeConfig.lr must be a positive number, got {self.lr!r}")
        if not (isinstance(self.weight_decay, int | float) and self.weight_decay >= 0):
            raise ValueError(f"ImageFreeConfig.weight_decay must be non-negative, got {self.weight_decay!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"ImageFreeConfig.seed must be an integer, got {self.seed!r}")


class ImageFreeModel(nn.Module):
    """(joint positions (B, J), instruction ids (B,)) -> actions (B, T, A), in the environment's action units."""

    def __init__(self, config: ImageFreeConfig, vocabulary: Sequence[str], joint_count: int, action_size: int):
        super().__init__()
        if not vocabulary:
            raise ValueError("ImageFreeModel needs at least one instruction in its vocabulary")
        if len(set(vocabulary)) != len(vocabulary):
            raise ValueError(f"ImageFreeModel vocabulary holds duplicates: {list(vocabulary)}")
        if joint_count < 0 or action_size < 1:
            raise ValueError(
                f"ImageFreeModel needs joint_count >= 0 and action_size >= 1, got {joint_count}, {action_size}"
            )
        self.config, self.vocabulary = config, tuple(vocabulary)
        self.joint_count, self.action_size = int(joint_count), int(action_size)
        self._ids = {text: i for i, text in enumerate(self.vocabulary)}
        self.embedding = nn.Embedding(len(self.vocabulary), config.hidden)
        width, blocks = joint_count + config.hidden, []
        for _ in range(config.layers):
            blocks += [nn.Linear(width, config.hidden), nn.GELU()]
            width = config.hidden
        self.mlp = nn.Sequential(*blocks, nn.Linear(width, config.horizon * action_size))
        self.register_buffer("joint_mean", torch.zeros(joint_count))
        self.register_buffer("joint_std", torch.ones(joint_count))
        self.register_buffer("action_mean", torch.zeros(action_size))
        self.register_buffer("action_std", torch.ones(action_size))

    def instruction_id(self, instruction: str) -> int:
        """The vocabulary index of `instruction`; an unseen phrasing (Calvin samples one of several per task)
        takes the known instruction sharing the most words with it (Jaccard); none shared is a ValueError."""
        if instruction in self._ids:
            return self._ids[instruction]
        words = _words(instruction)
        overlap = [len(words & _words(known)) / len(words | _words(known)) for known in self.vocabulary]
        best = int(np.argmax(overlap))
        if overlap[best] == 0:
            raise ValueError(
                f"image-free model: unknown instruction {instruction!r} shares no word with those it was trained "
                f"on: {list(self.vocabulary)}"
            )
        return best

    def set_statistics(self, joints: torch.Tensor, actions: torch.Tensor) -> None:
        """Normalisation statistics from training joint positions (N, J) and recorded actions (N, A); the actions'
        are `vkt_data.normalisation.action_statistics`, the convention every policy shares."""
        self.joint_mean.copy_(joints.mean(0))
        self.joint_std.copy_(joints.std(0, unbiased=False).clamp_min(_MIN_STD))
        mean, std = action_statistics(actions.numpy())
        self.action_mean.copy_(torch.from_numpy(mean))
        self.action_std.copy_(torch.from_numpy(std))

    def normalised(self, joint_positions: torch.Tensor, instruction_ids: torch.Tensor) -> torch.Tensor:
        """The prediction in z-normalised action units (B, T, A): what training compares with."""
        if joint_positions.ndim != 2 or joint_positions.shape[1] != self.joint_count:
            raise ValueError(
                f"image-free model: joint positions must be (B, {self.joint_count}), got {tuple(joint_positions.shape)}"
            )
        q = (joint_positions.to(self.joint_mean) - self.joint_mean) / self.joint_std
        x = torch.cat([q, self.embedding(instruction_ids)], dim=-1)
        return self.mlp(x).view(len(x), self.config.horizon, self.action_size)

    def forward(self, joint_positions: torch.Tensor, instruction_ids: torch.Tensor) -> torch.Tensor:
        return self.normalised(joint_positions, instruction_ids) * self.action_std + self.action_mean


@dataclass(frozen=True, eq=False)
class ImageFreeData:
    """Every training sample in memory: joint positions (N, J), instruction ids (N,), target actions (N, T, A)."""

    joints: torch.Tensor
    instructions: torch.Tensor
    actions: torch.Tensor
    vocabulary: tuple[str, ...]
    episodes: int


def image_free_data(stores: EpisodeStore | Sequence[EpisodeStore], horizon: int) -> ImageFreeData:
    """One sample per step of every episode (targets at t, t+1, ... clamped at the end); never reads images."""
    stores = [stores] if isinstance(stores, EpisodeStore) else list(stores)
    if not stores:
        raise ValueError("image-free baseline: no dataset given")
    joints, texts, actions, sizes = [], [], [], None
    for store in stores:
        if len(store) == 0:
            raise ValueError(f"image-free baseline: dataset {store.root} holds no episodes")
        for e in range(len(store)):
            q = np.asarray(store.array(e, "joint_positions"), dtype=np.float32)
            a = np.asarray(store.array(e, "actions"), dtype=np.float32)
            if q.ndim != 2 or a.ndim != 2 or len(q) != len(a):
                raise ValueError(
                    f"image-free baseline: episode {e} of {store.root} has joint positions {q.shape} and actions "
                    f"{a.shape}; expected (S, J) and (S, A)"
                )
            if sizes is None:
                sizes = (q.shape[1], a.shape[1], f"episode {e} of {store.root}")
            elif (q.shape[1], a.shape[1]) != sizes[:2]:
                raise ValueError(
                    f"image-free baseline: episode {e} of {store.root} has {q.shape[1]} joints and action size "
                    f"{a.shape[1]}, but {sizes[2]} has {sizes[0]} joints and action size {sizes[1]}; "
                    "fit one baseline per robot and action space"
                )
            attrs = store.attributes(e)
            steps = np.arange(len(a))
            targets = np.stack([action_steps(int(t), len(a), horizon) for t in steps])  # (S, T)
            joints.append(q)
            actions.append(a[targets])
            texts += [instruction_at(attrs["segments"], attrs["instruction"], int(t)) for t in steps]
    vocabulary = tuple(sorted(set(texts)))
    ids = {text: i for i, text in enumerate(vocabulary)}
    return ImageFreeData(
        joints=torch.from_numpy(np.concatenate(joints)),
        instructions=torch.tensor([ids[t] for t in texts], dtype=torch.int64),
        actions=torch.from_numpy(np.concatenate(actions)),
        vocabulary=vocabulary,
        episodes=sum(len(s) for s in stores),
    )


def fit_image_free(
    stores: EpisodeStore | Sequence[EpisodeStore],
    config: ImageFreeConfig,
    run_folder: str | Path,
    progress: bool | None = None,
) -> ImageFreeModel:
    """Train the baseline on every step of `stores` and save it into `run_folder`; deterministic given the seed
    (on one machine and thread count). `progress`: a tqdm bar (None: only on a terminal)."""
    stores = [stores] if isinstance(stores, EpisodeStore) else list(stores)
    data = image_free_data(stores, config.horizon)
    with torch.random.fork_rng(devices=[]):  # the initialisation is seeded without touching the caller's RNG
        torch.manual_seed(config.seed)
        model = ImageFreeModel(config, data.vocabulary, data.joints.shape[1], data.actions.shape[-1])
    model.set_statistics(data.joints, data.actions[:, 0])  # each step's own action
    targets = (data.actions - model.action_mean) / model.action_std
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda step: 0.5 * (1 + math.cos(math.pi * min(step, config.steps) / config.steps))
    )
    generator = torch.Generator().manual_seed(config.seed)
    count, batch = len(targets), min(config.batch_size, len(targets))
    order, position = torch.randperm(count, generator=generator), 0
    every = max(1, config.steps // 100)
    curve, window = [], []
    log.info(
        "image-free baseline: %d samples of %d episodes, %d instructions", count, data.episodes, len(data.vocabulary)
    )
    model.train()
    bar = tqdm(
        range(config.steps),
        desc="fit image-free",
        unit="step",
        disable=(not progress) if progress is not None else None,
    )
    for step in bar:
        if position + batch > count:  # a fresh permutation per epoch; every sample once before any twice
            order, position = torch.randperm(count, generator=generator), 0
        index = order[position : position + batch]
        position += batch
        loss = F.l1_loss(model.normalised(data.joints[index], data.instructions[index]), targets[index])
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        schedule.step()
        window.append(float(loss.detach()))
        if (step + 1) % every == 0 or step + 1 == config.steps:
            curve.append([step + 1, float(np.mean(window))])
            window = []
            bar.set_postfix(l1=f"{curve[-1][1]:.4f}")
            if (step + 1) % max(1, config.steps // 10) == 0:
                log.info("image-free baseline: step %d/%d, L1 %.4f", step + 1, config.steps, curve[-1][1])
    model.eval()
    with torch.no_grad():
        predicted = model.normalised(data.joints, data.instructions)
        final_loss = float(F.l1_loss(predicted, targets))
        final_l1 = float(F.l1_loss(predicted * model.action_std + model.action_mean, data.actions))
    metadata = {
        "config": asdict(config),
        "vocabulary": list(data.vocabulary),
        "action_size": model.action_size,
        "joint_count": model.joint_count,
        "samples": count,
        "episodes": data.episodes,
        "datasets": [str(s.root) for s in stores],
        "final_loss": final_loss,  # L1 of the z-normalised actions over every training sample
        "final_l1_actions": final_l1,  # the same, in the environment's action units
        "loss_curve": curve,  # [step, mean training L1 (z-normalised) since the previous point]
    }
    save_image_free(model, run_folder, metadata)
    return model


def save_image_free(model: ImageFreeModel, run_folder: str | Path, metadata: dict | None = None) -> Path:
    """Weights, then the JSON that names their SHA-256, each written to a temporary file and renamed."""
    folder = Path(run_folder)
    folder.mkdir(parents=True, exist_ok=True)
    weights = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    with atomic_path(folder / WEIGHTS) as tmp:
        save_file(weights, tmp)
    metadata = dict(
        metadata or {},
        config=asdict(model.config),
        vocabulary=list(model.vocabulary),
        action_size=model.action_size,
        joint_count=model.joint_count,
        weights_sha256=_sha256(folder / WEIGHTS),
    )
    with atomic_write(folder / METADATA) as f:
        f.write(json.dumps(metadata, indent=2))
    return folder


def load_image_free(run_folder: str | Path) -> ImageFreeModel:
    """The baseline `fit_image_free` saved into `run_folder`, in eval mode."""
    folder = Path(run_folder)
    meta_path = folder / METADATA
    if not meta_path.is_file() or not (folder / WEIGHTS).is_file():
        raise FileNotFoundError(f"no image-free baseline in {folder}: expected {WEIGHTS} and {METADATA}")
    metadata = json.loads(meta_path.read_text())
    if metadata.get("weights_sha256") != _sha256(folder / WEIGHTS):
        raise ValueError(f"image-free baseline in {folder}: {WEIGHTS} does not match {METADATA} (an interrupted save?)")
    config = ImageFreeConfig(**metadata["config"])
    model = ImageFreeModel(config, metadata["vocabulary"], metadata["joint_count"], metadata["action_size"])
    load_weights(model, folder)
    return model.eval()


def image_free_metadata(run_folder: str | Path) -> dict:
    """The JSON a fit wrote: config, vocabulary, sizes, final losses and the loss curve."""
    return json.loads((Path(run_folder) / METADATA).read_text())


class ImageFreePolicy:
    """The baseline as a `Policy`: chunks of `execute` of the T actions (all by default), or ACT's temporal
    ensembling, as `DeployedPolicy` executes. Reads the observation's joint positions only, never its images."""

    def __init__(self, model: ImageFreeModel, config: ExecutionConfig | None = None):
        config = config or ExecutionConfig()
        horizon = model.config.horizon
        if config.execute is not None and config.execute > horizon:
            raise ValueError(f"ImageFreePolicy: execute={config.execute} exceeds the model's horizon T={horizon}")
        self.model, self.config, self.execution = model.eval(), config, ActionExecution(config)
        self._instruction: int | None = None

    def reset(self, instruction: str) -> None:
        self._instruction = self.model.instruction_id(instruction)
        self.execution.reset()

    @torch.no_grad()
    def predict(self, observation: Observation) -> np.ndarray:
        """The T actions (T, A) predicted from this observation's joint positions."""
        if self._instruction is None:
            raise RuntimeError("ImageFreePolicy.act called before reset(instruction)")
        q = np.asarray(observation.joint_positions, dtype=np.float32)
        if q.shape != (self.model.joint_count,):
            raise ValueError(
                f"ImageFreePolicy: the observation has joint positions of shape {q.shape}; the model was trained "
                f"on ({self.model.joint_count},)"
            )
        ids = torch.tensor([self._instruction], dtype=torch.int64)
        return self.model(torch.from_numpy(q)[None], ids)[0].numpy().astype(np.float64)

    def act(self, observation: Observation) -> np.ndarray:
        return self.execution(self.predict(observation))


def _words(text: str) -> set[str]:
    return set(re.findall(r"[a-z0-9]+", text.lower()))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
