"""`vkt chain-check`, which holds a robot spec's chain against its simulator's own render of the robot: the shipped
robots' chains on their pixels, a spec with a wrong extra frame flagged, an arm whose links run beside its joint
frames, a camera that sees part of the robot, and the names of a URDF scene's cameras."""

from __future__ import annotations

import re

import pytest
import yaml

from helpers.robot_specs import write_spec
from vkt_chain import load_robot_spec
from vkt_chain.check import check_chain
from vkt_pipeline.cli import main


@pytest.mark.sim
@pytest.mark.parametrize("name", ["kuka_iiwa", "sawyer"])
def test_chain_check_finds_a_shipped_robots_chain_on_its_pixels(name):
    (check,) = check_chain(load_robot_spec(name))
    assert check.on_robot >= 0.95
    assert check.overlay.shape == (240, 320, 3)


@pytest.mark.sim
def test_chain_check_flags_a_spec_with_a_wrong_extra_frame(tmp_path, capsys):
    raw = yaml.safe_load(load_robot_spec("kuka_iiwa").spec_file.read_text())
    raw["model"] = str(load_robot_spec("kuka_iiwa").model_path)
    raw["extra_frames"]["lbr_iiwa_flange"]["offset"] = [0.0, 0.0, 45.0]  # millimetres where metres are meant
    spec = write_spec(tmp_path, **raw | {"name": "kuka_in_mm"})
    picture = tmp_path / "check.png"
    main(["chain-check", str(spec), "--out", str(picture)])
    line = capsys.readouterr().out.strip()
    found = re.fullmatch(
        r"gallery: (\d\.\d{3}), \d\.\d{3} of the \d+ points in the image; frames on the robot 8/9 "
        r"\(outside the image: lbr_iiwa_flange\)",
        line,
    )
    assert found, line
    assert float(found[1]) < 0.2
    assert picture.is_file()


def test_chain_check_refuses_a_picture_name_that_is_not_png(tmp_path, caplog, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:  # was: PNG bytes written into x.txt
        main(["chain-check", "panda", "--out", "x.txt"])
    assert stop.value.code == 2
    assert "vkt chain-check: x.txt: a picture is written as PNG, so its name must end in .png, got '.txt'" in (
        caplog.text
    )
    assert not list(tmp_path.iterdir())


# A UR-type arm, built by hand to UR5's sizes: each joint frame lies on its axis inside the joint's housing, but the
# upper arm runs 14 cm beside the line from the shoulder's frame to the elbow's, as in Universal Robots' own
# description (its kinematics is Denavit-Hartenberg's; the offsets along the axes are in the visuals).
def housing(y: float, z: float = 0.0, length: float = 0.14) -> str:
    """A joint housing: a cylinder along y (the joint's axis) from y - length / 2 to y + length / 2."""
    origin = f'<origin xyz="0 {y} {z}" rpy="1.5707963 0 0"/>'
    return f'<visual>{origin}<geometry><cylinder radius="0.055" length="{length}"/></geometry></visual>'


def tube(y: float, length: float, radius: float = 0.045) -> str:
    """A link along z from the frame up to `length`, `y` to the side."""
    origin = f'<origin xyz="0 {y} {length / 2}"/>'
    return f'<visual>{origin}<geometry><cylinder radius="{radius}" length="{length}"/></geometry></visual>'


def joint(name: str, parent: str, child: str, z: float, axis: str = "0 1 0") -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
    )


UR_LIKE_URDF = f"""<robot name="ur_like">
  <link name="base_link">{tube(0.0, 0.09, 0.06)}</link>
  <link name="shoulder_link">{housing(0.07)}</link>
  <link name="upper_arm_link">{tube(0.14, 0.425)}{housing(0.07, 0.425)}</link>
  <link name="forearm_link">{tube(0.0, 0.39, 0.04)}</link>
  <link name="wrist_1_link">{housing(0.055, length=0.11)}</link>
  <link name="tool0">{tube(0.0, 0.08, 0.04)}</link>
  {joint("shoulder_pan_joint", "base_link", "shoulder_link", 0.09, "0 0 1")}
  {joint("shoulder_lift_joint", "shoulder_link", "upper_arm_link", 0.0)}
  {joint("elbow_joint", "upper_arm_link", "forearm_link", 0.425)}
  {joint("wrist_1_joint", "forearm_link", "wrist_1_link", 0.39)}
  <joint name="flange" type="fixed"><parent link="wrist_1_link"/><child link="tool0"/><origin xyz="0 0 0"/></joint>
</robot>
"""


@pytest.mark.sim
def test_chain_check_of_an_arm_whose_links_are_offset_counts_its_frames_on_the_robot(tmp_path, capsys):
    model = tmp_path / "ur_like.urdf"
    model.write_text(UR_LIKE_URDF)
    gallery = {"eye": [1.6, 0.6, 0.5], "target": [0.0, 0.07, 0.5]}
    spec = write_spec(tmp_path, name="ur_like", model=str(model), gallery=gallery)
    main(["chain-check", str(spec), "--out", str(tmp_path / "check.png")])
    found = re.fullmatch(r"gallery: (\d\.\d{3}); frames on the robot 6/6", capsys.readouterr().out.strip())
    assert found and 0.5 < float(found[1]) < 0.9  # the points beside the upper arm miss, the frames do not


def test_chain_check_names_the_cameras_a_urdf_scene_has(caplog):
    with pytest.raises(SystemExit) as stop:
        main(["chain-check", "panda", "--camera", "top"])
    assert stop.value.code == 2
    assert "a URDF scene has the spec's gallery view and its own cameras (gallery); got 'top'" in caplog.text


@pytest.mark.sim
def test_chain_check_of_a_camera_that_sees_part_of_the_robot_gives_the_share_in_its_image(tmp_path, capsys):
    """A spec's own look-at camera, narrowed onto the Kuka's wrist (as a benchmark's camera looks at the table): the
    base is outside its image, so the share of all points is low, and the share of those in the image is given."""
    raw = yaml.safe_load(load_robot_spec("kuka_iiwa").spec_file.read_text())
    raw["model"] = str(load_robot_spec("kuka_iiwa").model_path)
    raw["cameras"] = {"wrist": {"eye": [1.4, 1.0, 1.0], "target": [0.55, 0.0, 0.55], "fovy": 12}}
    spec = write_spec(tmp_path, **raw)
    main(["chain-check", str(spec), "--camera", "gallery", "wrist", "--out", str(tmp_path / "check.png")])
    gallery, wrist = capsys.readouterr().out.strip().splitlines()
    assert re.fullmatch(r"gallery: (0\.9\d\d|1\.000); frames on the robot 9/9", gallery), gallery
    found = re.fullmatch(
        r"wrist: (\d\.\d{3}), (\d\.\d{3}) of the (\d+) points in the image; frames on the robot (\d)/9 "
        r"\(outside the image: ([\w, .]+)\)",
        wrist,
    )
    assert found, wrist
    assert float(found[1]) < 0.9 <= float(found[2]) and 10 <= int(found[3]) < 100, wrist
    assert "lbr_iiwa_link_0" in found[5] and int(found[4]) > 0, wrist
