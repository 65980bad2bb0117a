"""A robot spec written as a user writes one: a YAML file of RobotSpec fields (docs/your-robot.md), named after its
`name`, for the tests of robot files and chain-check."""

from __future__ import annotations

from pathlib import Path

import yaml


def write_spec(folder: Path, **fields) -> Path:
    path = folder / f"{fields['name']}.yaml"
    path.write_text(yaml.safe_dump(fields))
    return path
