"""Settings of the real CALVIN environment, typed and validated at params load (a bad value names its field);
the files they name are checked where they are read, so that a profile loads on a machine without CALVIN's data."""

from __future__ import annotations

from dataclasses import dataclass

from vkt_core.interfaces import check_cameras

CAMERAS = ("static", "gripper")


@dataclass(frozen=True)
class CalvinDConfig:
    dataset: str | None = None  # a CALVIN split folder (task_D_D/validation); None: calvin_env's own configuration
    cameras: tuple[str, ...] = ("static",)  # "static" (200 x 200), "gripper" (84 x 84)
    annotations: str | None = None  # CALVIN's calvin_models/conf/annotations/new_playtable_validation.yaml
    max_steps: int = 360  # per subtask, CALVIN's EP_LEN
    egl: bool = False  # calvin_env's EGL renderer (needs a GPU's EGL); False: PyBullet's CPU renderer
    task: str | None = None  # the subtask a reset starts with; None: the first of CALVIN's tasks
    training: str | None = None  # the split `prepare` imports as the demonstrations (task_D_D/training)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cameras", tuple(self.cameras))
        check_cameras(self.cameras, CAMERAS, "calvin_d")
        if self.max_steps < 1:
            raise ValueError(f"calvin_d: max_steps must be at least 1, got {self.max_steps}")
