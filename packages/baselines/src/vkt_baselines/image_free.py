"""The image-free baseline: the robot's joint positions and the instruction, never an image, to the next T actions.

At CPU scale an image-free policy can match small vision policies (docs/results.md: the image-free reference and the
positive controls), so the reports show one beside every success rate: a vision policy that does no better has
not used vision.

Inputs: the joint positions (J,) of an `Observation` (the proprio state the episodes store; the image-free stand-in
for "end-effector state") and a learned embedding of the instruction, from the vocabulary of the instructions seen
in training (per step, through segments, for play data); an unseen phrasing maps to the known instruction that
shares the most words with it. Output: the actions at steps t, t+1, ..., t+T-1 (those executed from step t
on), clamped at the episode's end as `vkt_data.samples.action_steps` does. Joint positions are z-normalised with
the training statistics (buffers of the model); actions as every policy's are (`vkt_data.ActionNormalisation`,
saved beside the checkpoints as a head's is).

Training is behaviour cloning, L1 on the z-normalised actions, through `vkt_train.train` like every other network
here: its optimiser and schedule, checkpoints, resume and non-finite guards. The run folder holds the trainer's
checkpoints and metrics, `normalisation.json`, and `image_free.json` (the model's config, vocabulary and sizes,
the data it was fitted on, the final losses), written last and atomically: a folder without it is a fit that
has not finished.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset

from vkt_core.interfaces import Observation
from vkt_core.records import read_record, write_record
from vkt_data.episode import instruction_at
from vkt_data.normalisation import ActionNormalisation
from vkt_data.samples import action_steps
from vkt_data.store import EpisodeStore
from vkt_heads.policy import ActionExecution, ExecutionConfig
from vkt_train import TrainConfig, latest_checkpoint, load_weights, train

log = logging.getLogger(__name__)

METADATA = "image_free.json"
_MIN_STD = 1e-6  # a joint that never moves is only centred


@dataclass(frozen=True)
class ImageFreeConfig:
    horizon: int = 10  # T: actions predicted per call
    hidden: int = 256  # width of the MLP and of the instruction embedding
    layers: int = 3  # hidden layers of the MLP

    def __post_init__(self) -> None:
        for name in ("horizon", "hidden", "layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ImageFreeConfig.{name} must be an integer of at least 1, got {value!r}")


class ImageFreeModel(nn.Module):
    """(joint positions (B, J), instruction ids (B,)) -> actions (B, T, A), in the environment's action units."""

    def __init__(
        self,
        config: ImageFreeConfig,
        vocabulary: Sequence[str],
        joint_count: int,
        action_size: int,
        normalisation: ActionNormalisation | None = None,
    ):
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
        # the action units: one environment's (env_id 0); without one, the identity
        self.normalisation = normalisation or ActionNormalisation(((0.0,) * action_size,), ((1.0,) * action_size,))
        self._ids = {text: i for i, text in enumerate(self.vocabulary)}
        self.embedding = nn.Embedding(len(self.vocabulary), config.hidden)
        width, blocks = joint_count + config.hidden, []
        for _ in range(config.layers):
            blocks += [nn.Linear(width, config.hidden), nn.GELU()]
            width = config.hidden
        self.mlp = nn.Sequential(*blocks, nn.Linear(width, config.horizon * action_size))
        self.register_buffer("joint_mean", torch.zeros(joint_count))
        self.register_buffer("joint_std", torch.ones(joint_count))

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

    def set_joint_statistics(self, joints: torch.Tensor) -> None:
        """The joint normalisation from the training joint positions (N, J)."""
        self.joint_mean.copy_(joints.mean(0))
        self.joint_std.copy_(joints.std(0, unbiased=False).clamp_min(_MIN_STD))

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
        return self.normalisation.denormalise(self.normalised(joint_positions, instruction_ids), 0)


@dataclass(frozen=True)
class ImageFreeBatch:
    joints: torch.Tensor  # (B, J)
    instructions: torch.Tensor  # (B,) vocabulary ids
    actions: torch.Tensor  # (B, T, A), the environment's units

    def to(self, device) -> ImageFreeBatch:
        return ImageFreeBatch(self.joints.to(device), self.instructions.to(device), self.actions.to(device))


@dataclass(frozen=True, eq=False)
class ImageFreeSamples(Dataset):
    """Every training sample in memory, one per step: joint positions (N, J), instruction ids (N,), target
    actions (N, T, A)."""

    joints: torch.Tensor
    instructions: torch.Tensor
    actions: torch.Tensor
    vocabulary: tuple[str, ...]
    datasets: tuple[str, ...]  # the episode folders
    episodes: int

    def __len__(self) -> int:
        return len(self.joints)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.joints[i], self.instructions[i], self.actions[i]


def collate(items: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]) -> ImageFreeBatch:
    joints, instructions, actions = zip(*items, strict=True)
    return ImageFreeBatch(torch.stack(joints), torch.stack(instructions), torch.stack(actions))


def image_free_samples(stores: EpisodeStore | Sequence[EpisodeStore], horizon: int) -> ImageFreeSamples:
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
    return ImageFreeSamples(
        joints=torch.from_numpy(np.concatenate(joints)),
        instructions=torch.tensor([ids[t] for t in texts], dtype=torch.int64),
        actions=torch.from_numpy(np.concatenate(actions)),
        vocabulary=vocabulary,
        datasets=tuple(str(s.root) for s in stores),
        episodes=sum(len(s) for s in stores),
    )


def image_free_loss(model: ImageFreeModel, batch: ImageFreeBatch) -> tuple[torch.Tensor, dict]:
    """L1 between the predicted and the recorded actions, both in z units."""
    targets = model.normalisation.normalise_actions(batch.actions, 0)
    return F.l1_loss(model.normalised(batch.joints, batch.instructions), targets), {}


def fit_image_free(
    data: ImageFreeSamples,
    config: ImageFreeConfig,
    training: TrainConfig,
    run_folder: str | Path,
    fresh: bool = False,
    record: dict | None = None,
    device: str = "auto",
) -> ImageFreeModel:
    """Train the baseline on every sample of `data` (`image_free_samples` with config.horizon) in `run_folder`
    on `device` (vkt_train.train), and return it on the CPU; deterministic given training.seed (on one machine
    and thread count). A killed fit resumes from its last checkpoint; `fresh` starts it again, and a checkpoint
    made with other settings (the configs, the data's description, `record`) is refused (vkt_train.train)."""
    if data.actions.shape[1] != config.horizon:
        raise ValueError(
            f"image-free baseline: the samples hold {data.actions.shape[1]} actions each, the config's horizon "
            f"is {config.horizon}; make them with image_free_samples(stores, {config.horizon})"
        )
    run_folder = Path(run_folder)
    (run_folder / METADATA).unlink(missing_ok=True)  # the baseline is whole again only when this fit has finished
    normalisation = ActionNormalisation.fit([[data.actions[:, 0].numpy()]])  # each step's own action
    with torch.random.fork_rng(devices=[]):  # the initialisation is seeded without touching the caller's RNG
        torch.manual_seed(training.seed)
        model = ImageFreeModel(config, data.vocabulary, data.joints.shape[1], data.actions.shape[-1], normalisation)
    model.set_joint_statistics(data.joints)
    description = {
        "config": asdict(config),
        "vocabulary": list(data.vocabulary),
        "joint_count": model.joint_count,
        "action_size": model.action_size,
        "samples": len(data),
        "episodes": data.episodes,
        "datasets": list(data.datasets),
    }
    log.info(
        "image-free baseline: %d samples of %d episodes, %d instructions",
        len(data),
        data.episodes,
        len(data.vocabulary),
    )
    record = {"image_free": description, **(record or {})}
    train(
        model, image_free_loss, [data], [1.0], training, run_folder, collate, record=record, fresh=fresh, device=device
    )
    load_weights(model, latest_checkpoint(run_folder))  # a resumed fit that had finished trains no step
    model.cpu().eval()
    with torch.no_grad():
        predicted = model.normalised(data.joints, data.instructions)
        final_loss = float(F.l1_loss(predicted, model.normalisation.normalise_actions(data.actions, 0)))
        final_l1 = float(F.l1_loss(model.normalisation.denormalise(predicted, 0), data.actions))
    normalisation.save(run_folder)
    metadata = {
        **description,
        "final_loss": final_loss,  # L1 of the z-normalised actions over every training sample
        "final_l1_actions": final_l1,  # the same, in the environment's action units
    }
    write_record(run_folder / METADATA, metadata)
    return model


def load_image_free(run_folder: str | Path) -> ImageFreeModel:
    """The baseline `fit_image_free` trained in `run_folder` (its last checkpoint), in eval mode."""
    folder = Path(run_folder)
    checkpoint = latest_checkpoint(folder)
    if not (folder / METADATA).is_file() or checkpoint is None:
        raise FileNotFoundError(
            f"no image-free baseline in {folder}: expected {METADATA} and a checkpoint (a fit that has finished)"
        )
    metadata = image_free_metadata(folder)
    config = ImageFreeConfig(**metadata["config"])
    normalisation = ActionNormalisation.load(folder)
    model = ImageFreeModel(
        config, metadata["vocabulary"], metadata["joint_count"], metadata["action_size"], normalisation
    )
    load_weights(model, checkpoint)
    return model.eval()


def image_free_metadata(run_folder: str | Path) -> dict:
    """What a finished fit wrote: config, vocabulary, sizes, data and final losses (the loss curve is the
    trainer's metrics.json)."""
    return read_record(Path(run_folder) / METADATA)


class ImageFreePolicy:
    """The baseline as a `Policy`: chunks of `execute` of the T actions (all by default), or ACT's temporal
    ensembling, as `DeployedPolicy` executes. Reads the observation's joint positions only, never its images."""

    def __init__(
        self, model: ImageFreeModel, config: ExecutionConfig | None = None, device: str | torch.device = "cpu"
    ):
        config = config or ExecutionConfig()
        horizon = model.config.horizon
        if config.execute is not None and config.execute > horizon:
            raise ValueError(f"ImageFreePolicy: execute={config.execute} exceeds the model's horizon T={horizon}")
        self.model, self.config, self.execution = model.to(device).eval(), config, ActionExecution(config)
        self.device = torch.device(device)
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
        ids = torch.tensor([self._instruction], dtype=torch.int64, device=self.device)
        actions = self.model(torch.from_numpy(q)[None].to(self.device), ids)[0]
        return actions.cpu().numpy().astype(np.float64)

    def act(self, observation: Observation) -> np.ndarray:
        return self.execution(self.predict(observation))


def _words(text: str) -> set[str]:
    return set(re.findall(r"[a-z0-9]+", text.lower()))
