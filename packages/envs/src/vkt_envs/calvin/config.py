"""Settings of the Calvin-protocol tabletop, typed and validated (a bad value names its field)."""

from __future__ import annotations

from dataclasses import dataclass

from vkt_envs.pybullet_scene import check_scene_config


@dataclass(frozen=True)
class CalvinConfig:
    width: int = 200  # Calvin's static camera renders 200 x 200
    height: int = 200
    camera_eye: tuple[float, float, float] = (0.40, -0.95, 0.95)  # to the robot's right, above the desk
    camera_target: tuple[float, float, float] = (0.40, 0.05, 0.05)
    camera_fovy: float = 55.0  # degrees
    physics_hz: int = 240
    substeps: int = 8  # physics steps per action: 30 Hz control, as Calvin's
    max_steps: int = 360  # per subtask, Calvin's limit
    ik_iterations: int = 60
    position_gain: float = 0.3  # the arm's joint position controller
    robot_meshes: str = "collision"  # "collision": coarse Panda meshes, 8x faster to render; "visual": detailed
    render: bool = True  # False: observations carry black images (for oracle and expert checks only)
    instructions: str = "held_out"  # default phrasings: "held_out" (evaluation's) or "training" (demonstrations')
    annotation: str = "first"  # which of them a reset picks: the "first" or "seeded" (seed-chosen)
    task: str | None = None  # the subtask a reset starts with; None: the first of TASKS

    def __post_init__(self) -> None:
        check_scene_config(self, ("width", "height", "physics_hz", "substeps", "max_steps", "ik_iterations"))
        if not 0.0 < self.position_gain <= 1.0:
            raise ValueError(f"CalvinConfig.position_gain must be in (0, 1], got {self.position_gain}")
        if self.robot_meshes not in ("collision", "visual"):
            raise ValueError(f"CalvinConfig.robot_meshes must be 'collision' or 'visual', got {self.robot_meshes!r}")
        if self.instructions not in ("held_out", "training"):
            raise ValueError(f"CalvinConfig.instructions must be 'held_out' or 'training', got {self.instructions!r}")
        if self.annotation not in ("first", "seeded"):
            raise ValueError(f"CalvinConfig.annotation must be 'first' or 'seeded', got {self.annotation!r}")
