"""Backbone plus head as a `Policy` for the evaluators: action chunks, optionally temporally ensembled, and the
predicted chains of the last step for overlays.

Execution (from config): run k of the T predicted actions, then predict again (k = T by default); or temporal
ensembling (ACT's): predict at every step and execute the weighted mean of every prediction made for this step,
weights exp(-m i) with i = 0 for the oldest prediction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from vkt_chain import PointSet
from vkt_core.interfaces import Observation
from vkt_data import InstructionTokens
from vkt_heads.deployed import DeployedBCT, DeployedVKT


@dataclass(frozen=True)
class ExecutionConfig:
    execute: int | None = None  # actions executed per prediction; None = all T
    ensemble: bool = False  # temporal ensembling instead of chunks
    ensemble_decay: float = 0.01  # m in exp(-m i)

    def __post_init__(self) -> None:
        if self.execute is not None and self.execute < 1:
            raise ValueError(f"ExecutionConfig.execute must be at least 1 or None, got {self.execute}")
        if self.ensemble_decay < 0:
            raise ValueError(f"ExecutionConfig.ensemble_decay must be non-negative, got {self.ensemble_decay}")


class ActionExecution:
    """What runs of each prediction of T actions: its first k (a chunk), or the temporal ensemble of every
    prediction made for the current step (one action)."""

    def __init__(self, config: ExecutionConfig):
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._predictions: list[tuple[int, np.ndarray]] = []  # (step made, (T, A)) for ensembling
        self._step = 0

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        """The (k, A) actions to execute now, from the (T, A) just predicted."""
        if not self.config.ensemble:
            k = self.config.execute or len(actions)
            self._step += k
            return actions[:k]
        step = self._step
        self._predictions = [(made, a) for made, a in self._predictions if step - made < len(a)] + [(step, actions)]
        candidates = np.stack([a[step - made] for made, a in self._predictions])  # oldest first
        weights = np.exp(-self.config.ensemble_decay * np.arange(len(candidates)))
        self._step += 1
        return (weights[:, None] * candidates).sum(0, keepdims=True) / weights.sum()


class DeployedPolicy:
    """A deployed network (VKT with its head, `DeployedVKT`, or BCT, `DeployedBCT`) as an environment's policy:
    it reads the cameras it was trained on, predicts T actions and executes them in chunks or ensembles them
    (`ExecutionConfig`), and keeps the chains VKT forecast for overlays. The network runs on `device` (the
    pipeline passes its run's); observations come in and actions go out on the CPU."""

    def __init__(
        self,
        model: DeployedVKT | DeployedBCT,
        cameras: Sequence[str],
        tokens: InstructionTokens | None = None,
        config: ExecutionConfig = ExecutionConfig(),
        device: str | torch.device = "cpu",
    ):
        self.model = model.to(device).eval()
        self.cameras, self.config, self.device = tuple(cameras), config, torch.device(device)
        self.execution = ActionExecution(config)
        self.tokens = tokens or InstructionTokens()
        self.image_size = model.backbone.config.vision.image_size
        self._chains: dict[str, list[PointSet]] = {}

    def reset(self, instruction: str) -> None:
        self._text = self.tokens(instruction)[None].to(self.device)  # (1, L)
        self.execution.reset()

    @torch.no_grad()
    def predict(self, observation: Observation) -> np.ndarray:
        """The T actions (T, A) predicted from this observation; remembers the predicted chains."""
        frames = [torch.from_numpy(observation.images[c]).permute(2, 0, 1) for c in self.cameras]
        frames = torch.stack(frames).to(self.device).float() / 255  # the bytes cross to the device, not floats
        images = F.interpolate(frames, size=(self.image_size,) * 2, mode="bilinear", antialias=True)
        view_mask = torch.ones(1, len(self.cameras), dtype=torch.bool, device=self.device)
        text_mask = torch.ones_like(self._text, dtype=torch.bool)
        actions, out = self.model(images[None], view_mask, text_mask, self._text)
        if out.chains is not None:
            for v, camera in enumerate(self.cameras):
                height, width = observation.images[camera].shape[:2]
                steps = out.chains[0, v].cpu()  # (T, N, 2) normalised
                self._chains[camera] = [PointSet.from_normalised(c, width, height) for c in steps]
        return actions[0].cpu().numpy().astype(np.float64)

    def act(self, observation: Observation) -> np.ndarray:
        return self.execution(self.predict(observation))

    def predicted_chains(self) -> dict[str, list[PointSet]]:
        return self._chains
