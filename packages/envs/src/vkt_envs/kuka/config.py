"""Settings of the Kuka pick-and-place environment, typed and validated (a bad value names its field)."""

from __future__ import annotations

from dataclasses import dataclass

from vkt_envs.pybullet_scene import check_scene_config


@dataclass(frozen=True)
class KukaConfig:
    width: int = 200
    height: int = 200
    camera_eye: tuple[float, float, float] = (1.5, -0.6, 1.15)  # in front of the table, to the robot's right
    camera_target: tuple[float, float, float] = (0.38, 0.0, 0.22)
    camera_fovy: float = 55.0  # degrees
    physics_hz: int = 240
    substeps: int = 8  # physics steps per motion step (30 Hz)
    ik_iterations: int = 60
    distractors: int = 3  # objects on the table besides the one to move
    record_frames: bool = False  # StepResult.info["frames"]: observations along the planned motion
    frame_every: int = 3  # motion steps between recorded frames
    render: bool = True  # False: observations carry black images (for expert checks only)
    task: str | None = None  # the task a reset starts with when none is given; None: the first of TASKS

    def __post_init__(self) -> None:
        check_scene_config(self, ("width", "height", "physics_hz", "substeps", "ik_iterations", "frame_every"))
        if not isinstance(self.distractors, int) or not 0 <= self.distractors <= 8:
            raise ValueError(f"KukaConfig.distractors must be an integer in [0, 8], got {self.distractors!r}")
