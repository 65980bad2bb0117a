"""One recorded demonstration, in memory: what every recorder and importer produces and the store writes.

Shapes: S steps, C cameras, H x W images, J joint positions, A action size, N chain points per camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Segment:
    """Steps [start, end) of an episode that carry one instruction (play data holds several)."""

    start: int
    end: int
    instruction: str
    task: str = ""


@dataclass(frozen=True, eq=False)
class Episode:
    env: str  # environment name, e.g. "aloha", "metaworld", "calvin", "kuka", "openx/<dataset>"
    robot: str  # vkt_chain robot name, or "" for keypoint-only data
    task: str
    instruction: str
    camera_names: tuple[str, ...]
    images: dict[str, np.ndarray]  # camera -> (S, H, W, 3) uint8
    joint_positions: np.ndarray  # (S, J) float64; (S, 0) for keypoint-only data
    actions: np.ndarray  # (S, A) float32, the environment's own action space
    intrinsics: np.ndarray  # (S, C, 3, 3) float64
    world_to_camera: np.ndarray  # (S, C, 4, 4) float64, OpenCV axes; identity rows for keypoint-only data
    chains: np.ndarray  # (S, C, N, 2) float32 pixels
    chain_visible: np.ndarray  # (S, C, N) bool
    segments: tuple[Segment, ...] = ()
    metadata: dict[str, str | int | float] = field(default_factory=dict)  # seed, success, source file, ...

    def __post_init__(self) -> None:
        S, C = len(self.actions), len(self.camera_names)
        if S == 0:
            raise ValueError(f"episode of {self.env}/{self.task} has no steps")
        if set(self.images) != set(self.camera_names):
            raise ValueError(f"episode images are for cameras {sorted(self.images)}, expected {self.camera_names}")
        checks = {
            "joint_positions": (self.joint_positions, (S,)),
            "actions": (self.actions, (S,)),
            "intrinsics": (self.intrinsics, (S, C, 3, 3)),
            "world_to_camera": (self.world_to_camera, (S, C, 4, 4)),
            "chains": (self.chains, (S, C)),
            "chain_visible": (self.chain_visible, tuple(self.chains.shape[:3])),
        }
        checks |= {f"images[{c!r}]": (self.images[c], (S,)) for c in self.camera_names}
        for name, (array, prefix) in checks.items():
            if tuple(array.shape[: len(prefix)]) != prefix:
                raise ValueError(f"episode field {name} has shape {array.shape}; expected it to start with {prefix}")
        if self.chains.ndim != 4 or self.chains.shape[-1] != 2:
            raise ValueError(f"episode field chains must be (S, C, N, 2), got {self.chains.shape}")
        for camera in self.camera_names:
            image = self.images[camera]
            if image.ndim != 4 or image.shape[-1] != 3 or image.dtype != np.uint8:
                raise ValueError(
                    f"episode images[{camera!r}] must be (S, H, W, 3) uint8, got {image.shape} {image.dtype}"
                )
        first, *others = self.camera_names
        for camera in others:  # one image size per episode: a sample stacks its views
            if self.images[camera].shape[1:3] != self.images[first].shape[1:3]:
                (h, w), (h0, w0) = self.images[camera].shape[1:3], self.images[first].shape[1:3]
                raise ValueError(
                    f"episode of {self.env}/{self.task}: camera {camera!r} has {w}x{h}-pixel images, camera "
                    f"{first!r} {w0}x{h0}: all cameras of an episode share one image size"
                )
        for segment in self.segments:
            if not 0 <= segment.start < segment.end <= S:
                raise ValueError(f"segment [{segment.start}, {segment.end}) lies outside the episode's {S} steps")
        self._check_finite()

    def _check_finite(self) -> None:
        """Every number a consumer reads is finite: NaN or inf in actions, joints or cameras would reach the losses
        and the action normalisation. Chains only where visible: an invisible point may hold anything (the losses
        ignore it; a point behind the camera has no meaningful pixel), so only visible points are checked."""
        where = f"episode of {self.env}/{self.task}"
        for name in ("actions", "joint_positions", "intrinsics", "world_to_camera"):
            finite = np.isfinite(np.asarray(getattr(self, name), dtype=np.float64))
            bad = ~finite.reshape(len(finite), -1).all(-1)
            if bad.any():
                step = int(np.argmax(bad))
                raise ValueError(
                    f"{where}: field {name} is not finite at step {step} (of {len(bad)} steps, {int(bad.sum())} bad): "
                    f"{np.asarray(getattr(self, name))[step].ravel().tolist()[:8]}"
                )
        chains = np.asarray(self.chains, dtype=np.float64)
        bad = ~np.isfinite(chains).all(-1) & np.asarray(self.chain_visible, dtype=bool)  # (S, C, N)
        if bad.any():
            step, camera, point = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"{where}: field chains is not finite at step {step}, camera {self.camera_names[camera]!r}, point "
                f"{point} ({chains[step, camera, point].tolist()}), which chain_visible marks visible "
                f"({int(bad.any(axis=(1, 2)).sum())} of {len(bad)} steps hold such points)"
            )

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the first camera; all cameras of an episode share it."""
        image = self.images[self.camera_names[0]]
        return image.shape[2], image.shape[1]

    def instruction_at(self, step: int) -> str:
        return instruction_at(self.segments, self.instruction, step)


def instruction_at(segments: tuple[Segment, ...], default: str, step: int) -> str:
    """The instruction of the segment holding `step`, else the episode's own."""
    for segment in segments:
        if segment.start <= step < segment.end:
            return segment.instruction
    return default
