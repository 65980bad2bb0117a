"""Fixtures for vkt_chain: a planar two-link arm whose every pixel can be computed by hand."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

# A planar arm in the world's x-y plane: a revolute joint at the origin (z axis), a 1 m link along x to a
# second revolute joint, a 0.5 m link to the tip. A fixed "tool" link hangs 0.1 m beside the tip (a fork).
TWO_LINK_URDF = textwrap.dedent(
    """\
    <robot name="two_link">
      <link name="base"/>
      <link name="upper"/>
      <link name="fore"/>
      <link name="tip"/>
      <link name="tool"/>
      <joint name="shoulder" type="revolute">
        <parent link="base"/><child link="upper"/>
        <origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
      </joint>
      <joint name="elbow" type="revolute">
        <parent link="upper"/><child link="fore"/>
        <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
      </joint>
      <joint name="wrist" type="fixed">
        <parent link="fore"/><child link="tip"/><origin xyz="0.5 0 0"/>
      </joint>
      <joint name="tool_mount" type="fixed">
        <parent link="fore"/><child link="tool"/><origin xyz="0.5 0.1 0"/>
      </joint>
    </robot>
    """
)


@pytest.fixture
def two_link_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "two_link.urdf"
    path.write_text(TWO_LINK_URDF)
    return path
