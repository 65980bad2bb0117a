"""The real CALVIN (`calvin_d`) against CALVIN's own code: `make test-calvin CALVIN_ENV=<calvin_env clone>
[CALVIN=<calvin clone>] [CALVIN_DATA=<split>]`. Skipped, with the reason, where calvin_env is not installed (as in
`make test`); the sequence and scene checks also need CALVIN's repository (its calvin_models), the dataset check a
split of task_D_D.

Nothing here is ours on both sides: the oracle is calvin_env's, the sequences and scenes are compared with those of
CALVIN's calvin_agent.evaluation functions, and the average length with CALVIN's own computation of it.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import types
from collections import Counter

import numpy as np
import pytest
import torch

pytest.importorskip("calvin_env", reason="calvin_env is not installed: make test-calvin CALVIN_ENV=<its clone>")

from vkt_chain import Camera, chain_agreement, load_robot_spec
from vkt_chain.chain import render_chain
from vkt_chain.check import check_chain
from vkt_chain.point_set import project_points
from vkt_chain.scenes import open_scene
from vkt_envs.calvin.sequence_eval import SequenceResult, summarize
from vkt_envs.calvin_d import sequences
from vkt_envs.calvin_d.env import ROBOT
from vkt_envs.registry import make_env

pytestmark = pytest.mark.sim
ORIENTATION = (3.09045411, -0.02908596, 1.50013585)  # the TCP's Euler angles in CALVIN's initial posture
START = {"led": 0, "lightbulb": 0, "slider": "right", "drawer": "open", "red_block": "table",
         "blue_block": "slider_left", "pink_block": "table", "grasped": 0}  # fmt: skip


@pytest.fixture(scope="module")
def env():
    environment = make_env("calvin_d", cameras=["static", "gripper"], dataset=os.environ.get("CALVIN_DATA") or None)
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def calvin():
    """CALVIN's calvin_agent.evaluation (utils, multistep_sequences) from its repository. Their module imports a
    model class, a text helper and pyhash, which the functions compared here never call (pyhash's fnv1_32 aside:
    the hash is checked on its published test vectors below, and stands in for it)."""
    repo = os.environ.get("CALVIN")
    if not repo:
        pytest.skip("CALVIN (a clone of CALVIN's repository, for calvin_models) is not set")
    sys.path.insert(0, os.path.join(repo, "calvin_models"))
    stubs = {"calvin_agent.models.mcil": {"MCIL": None}, "calvin_agent.utils.utils": {"add_text": None,
             "format_sftp_path": None}, "pyhash": {"fnv1_32": lambda: sequences.fnv1_32}}  # fmt: skip
    for name, attributes in stubs.items():
        if name == "pyhash" and importlib.util.find_spec("pyhash") is not None:
            continue
        module = types.ModuleType(name)
        vars(module).update(attributes)
        sys.modules[name] = module
    utils = importlib.import_module("calvin_agent.evaluation.utils")
    return utils, importlib.import_module("calvin_agent.evaluation.multistep_sequences")


def test_fnv1_32_matches_the_published_test_vectors():
    assert [sequences.fnv1_32(s) for s in ("", "a", "foobar")] == [0x811C9DC5, 0x050C5D7E, 0x31F0B262]


def test_the_tasks_and_their_order_are_calvin_envs(env):
    assert tuple(env.oracle.tasks) == sequences.TASK_NAMES


def test_the_sequences_are_those_of_calvins_generator(calvin):
    _, generator = calvin
    theirs = generator.get_sequences(sequences.SEQUENCES, num_workers=2)
    ours = sequences.evaluation_sequences(sequences.SEQUENCES)
    assert [(dict(c), tuple(s)) for c, s in theirs] == [(c, s) for c, s in ours]


def test_the_initial_scenes_are_those_of_calvins_evaluation(calvin):
    utils, _ = calvin
    for condition in sequences.initial_conditions():
        _, scene = utils.get_env_state_for_initial_condition(condition)
        np.testing.assert_allclose(sequences.initial_scene(condition), scene, atol=1e-12)


def test_our_average_length_is_calvins_on_the_same_results(calvin):
    utils, _ = calvin
    rng = np.random.default_rng(0)
    lengths = rng.integers(0, 6, size=200).tolist()
    results = [SequenceResult(i, i, ("t",) * 5, (True,) * n + (False,) * (n < 5), ()) for i, n in enumerate(lengths)]
    summary = summarize(results)
    assert summary["average_length"] == pytest.approx(float(np.mean(lengths)))
    assert summary["success_rates"] == pytest.approx(utils.count_success(lengths))
    assert Counter(r.length for r in results) == Counter(lengths)


def test_the_calvin_panda_spec_sits_on_its_render():
    gallery, static = check_chain(load_robot_spec(ROBOT), ["gallery", "static"])
    assert gallery.on_robot >= 0.9
    # the static camera sees the gripper and the forearm only: of the points in its image, nearly all on the robot
    assert static.agreement.seen >= 20 and static.agreement.fraction >= 0.9, static.agreement


def test_the_cameras_project_the_arm_where_calvins_cameras_do(env):
    """calvin_env's static camera (its view and projection matrices, in the world) projects PyBullet's own link
    frames where the environment's static camera, in the robot's base frame, projects the spec's forward
    kinematics, and where the spec's `static` camera does (chain-check's view of the same image)."""
    spec = load_robot_spec(ROBOT)
    observation = env.reset(0, "turn_on_led", START)
    p, table = env.play_table.p, env.play_table
    robot, static = table.robot.robot_uid, next(c for c in table.cameras if c.name == "static")
    frames = list(spec.chain().frames)
    links = {p.getJointInfo(robot, i, physicsClientId=table.cid)[12].decode(): i
             for i in range(p.getNumJoints(robot, physicsClientId=table.cid))}  # fmt: skip
    world = [p.getLinkState(robot, links[f], computeForwardKinematics=True, physicsClientId=table.cid)[4]
             for f in frames if f in links]  # fmt: skip
    camera = Camera.from_pybullet(static.viewMatrix, static.projectionMatrix, 200, 200, tiny_renderer=True)
    theirs = project_points(torch.tensor(world, dtype=torch.float64), camera)
    kinematics = spec.load_model().frame_positions(torch.from_numpy(observation.joint_positions), frames)
    kinematics = kinematics[[k for k, f in enumerate(frames) if f in links]]
    scene = open_scene(spec)
    try:
        _, chain_check = scene.render(spec.cameras["static"])
    finally:
        scene.close()
    assert theirs.visible.sum() >= 5
    for camera in (observation.cameras["static"], chain_check):
        ours = project_points(kinematics, camera)
        assert ours.visible.tolist() == theirs.visible.tolist(), (ours.pixels, theirs.pixels)
        assert torch.allclose(ours.pixels[ours.visible], theirs.pixels[theirs.visible], atol=0.05)


def test_chains_sit_on_the_robot_in_the_static_camera(env):
    """Of the chain's points in the static image (the base and shoulder stand left of it), nearly all land on the
    robot's pixels in calvin_env's own segmentation of that image."""
    observation = env.reset(0, "turn_on_led", START)
    p, table = env.play_table.p, env.play_table
    static = next(c for c in table.cameras if c.name == "static")
    _, _, _, _, segmentation = p.getCameraImage(200, 200, static.viewMatrix, static.projectionMatrix,
                                                physicsClientId=table.cid)  # fmt: skip
    robot = np.asarray(segmentation).reshape(200, 200) & ((1 << 24) - 1) == table.robot.robot_uid
    points = render_chain(load_robot_spec(ROBOT).chain(), torch.from_numpy(observation.joint_positions),
                          observation.cameras["static"], n_points=100)  # fmt: skip
    counts = chain_agreement(points.pixels.numpy(), robot, visible=points.visible.numpy(), tolerance_px=1)
    assert counts.seen >= 20 and counts.fraction >= 0.9, counts
    assert observation.images["static"].shape == (200, 200, 3) and observation.images["gripper"].shape == (84, 84, 3)


def _move(env, waypoints, steps=25):
    """Straight TCP lines through `waypoints`, (x, y, z) with the gripper closed or (x, y, z, gripper action: 1
    opens, -1 closes); True as soon as the oracle says solved."""
    position = np.asarray(env.play_table.get_info()["robot_info"]["tcp_pos"])
    for waypoint in waypoints:
        *goal, grip = (*waypoint, -1.0) if len(waypoint) == 3 else waypoint
        goal = np.asarray(goal)
        for k in range(1, steps + 1):
            if env.step(np.array([*(position + (goal - position) * k / steps), *ORIENTATION, grip])).success:
                return True
        position = goal
    return False


def _drawer(env) -> float:
    return env.play_table.get_info()["scene_info"]["doors"]["base__drawer"]["current_state"]


CLOSED = {**START, "drawer": "closed"}
MOTIONS = {  # task: (its start, the motion)
    "turn_on_led": (START, [(-0.12, -0.12, 0.56), (-0.12, -0.12, 0.46), (-0.12, -0.12, 0.46)]),  # press the button
    "move_slider_left": (START, [(0.25, -0.03, 0.62), (0.25, -0.03, 0.53), (0.0, -0.03, 0.53), (-0.12, -0.03, 0.53)]),
    "close_drawer": (START, [(0.18, -0.45, 0.45), (0.18, -0.45, 0.37), (0.18, -0.05, 0.37)]),  # push it in
    # grasp the closed drawer's handle (in front of its face at y = -0.265) and pull it out by 0.22 of its 0.24
    "open_drawer": (CLOSED, [(0.18, -0.30, 0.46, 1), (0.18, -0.25, 0.46, 1), (0.18, -0.25, 0.36, 1),
                             (0.18, -0.25, 0.36, -1), (0.18, -0.47, 0.36, -1)]),
}  # fmt: skip


@pytest.mark.parametrize("task", list(MOTIONS))
def test_calvins_oracle_judges_a_scripted_motion_solved(env, task):
    start, motion = MOTIONS[task]
    env.reset(0, task, start)
    assert _move(env, motion)


def test_calvins_oracle_judges_a_motion_that_misses_failed(env):
    env.reset(0, "turn_on_led", START)
    assert not _move(env, [(-0.25, -0.12, 0.56), (-0.25, -0.12, 0.47), (-0.25, -0.12, 0.47)])  # beside the button
    assert env.play_table.get_info()["scene_info"]["lights"]["led"]["logical_state"] == 0
    env.reset(0, "open_drawer", CLOSED)  # the same pull, its grasp 3 cm in front of the handle: the drawer stays shut
    assert not _move(env, [(0.18, -0.33, 0.46, 1), (0.18, -0.28, 0.46, 1), (0.18, -0.28, 0.36, 1),
                           (0.18, -0.28, 0.36, -1), (0.18, -0.50, 0.36, -1)])  # fmt: skip
    assert abs(_drawer(env)) < 0.01


def test_frames_written_from_calvin_envs_observations_import_and_replay_to_their_states(env, tmp_path):
    """A split in CALVIN's layout from calvin_env's own observations (rgb_static, robot_obs, scene_obs and the
    absolute action of each frame, one annotated window): calvin_d's `prepare` imports it with the calvin_dataset
    importer, the joints as calvin_d reports them, and resetting calvin_env to a frame's robot_obs and scene_obs gives
    that frame's state back. (CALVIN's VR recorder and renderer are not run: they need a VR headset's events.)"""
    from types import SimpleNamespace

    from vkt_envs.calvin_d import CalvinDConfig, record_dataset

    split = tmp_path / "training"
    (split / "lang_annotations").mkdir(parents=True)
    env.reset(0, "turn_on_led", START)
    table, joints, states = env.play_table, [], []
    goal = np.array([-0.12, -0.12, 0.56])
    for k in range(6):
        action = np.array(
            [*(np.asarray(table.get_info()["robot_info"]["tcp_pos"]) * 0.5 + goal * 0.5), *ORIENTATION, 1]
        )
        obs = table.get_obs()
        np.savez(split / f"episode_{k:07d}.npz", rgb_static=obs["rgb_obs"]["rgb_static"], actions=action,
                 robot_obs=obs["robot_obs"], scene_obs=obs["scene_obs"])  # fmt: skip
        joints.append(env.joint_positions())
        states.append((obs["robot_obs"], obs["scene_obs"]))
        env.step(action)
    language = {"ann": ["press the button"], "task": ["turn_on_led"], "emb": np.zeros((1, 1, 384))}
    np.save(split / "lang_annotations" / "auto_lang_ann.npy", {"info": {"indx": [(0, 5)]}, "language": language})
    (episode,) = [e for _, e in record_dataset(SimpleNamespace(config=CalvinDConfig(training=str(split))), (), 5)]
    assert episode.env == "calvin_d" and episode.instruction == "press the button" and len(episode.joint_positions) == 6
    np.testing.assert_allclose(episode.joint_positions[:, :7], np.array(joints)[:, :7], atol=1e-6)
    np.testing.assert_allclose(episode.joint_positions[:, 7:], np.array(joints)[:, 7:], atol=2e-3)  # half the width
    for robot_obs, scene_obs in (states[0], states[-1]):
        table.reset(robot_obs=robot_obs, scene_obs=scene_obs)
        replayed = table.get_obs()
        np.testing.assert_allclose(replayed["robot_obs"][7:14], robot_obs[7:14], atol=1e-4)
        np.testing.assert_allclose(replayed["scene_obs"], scene_obs, atol=1e-3)


def test_a_recording_by_calvin_envs_own_recorder_and_renderer_imports_and_replays(env, tmp_path, monkeypatch):
    """calvin_env's DataRecorder, the writer of its VR data collector (driven by a scripted motion here, not by a
    headset's events), saves each frame as calvin_env serialises it; its datarenderer's worker renders the frames
    into a split of CALVIN's npz files, as CALVIN's dataset was made. calvin_d's `prepare` imports that split, its
    joints those calvin_d reports at each recorded frame, and resetting calvin_env to a rendered frame's robot_obs
    and scene_obs gives that frame's state back."""
    from types import SimpleNamespace

    from calvin_env.io_utils.data_recorder import DataRecorder
    from omegaconf import OmegaConf, open_dict

    from vkt_envs.calvin_d import CalvinDConfig, record_dataset
    from vkt_envs.calvin_d.env import play_table_config

    recording, split = tmp_path / "recording", tmp_path / "training"
    recording.mkdir()
    (split / "lang_annotations").mkdir(parents=True)
    table, joints, frames = env.play_table, [], 8
    env.reset(0, "turn_on_led", START)
    monkeypatch.chdir(recording)  # the recorder writes <frame>.pickle into the working folder
    recorder = DataRecorder(table, record_fps=1e9, enable_tts=False)  # every step a frame, as at the headset's rate
    goal = np.array([-0.12, -0.12, 0.56])
    try:
        for k in range(frames):
            joints.append(env.joint_positions())
            recorder.step([], table.get_state_obs(), k == frames - 1, table.get_info())  # the last frame ends it
            position = np.asarray(table.get_info()["robot_info"]["tcp_pos"])
            env.step(np.array([*(position * 0.5 + goal * 0.5), *ORIENTATION, 1]))
    finally:
        recorder.close()
    assert sorted(p.name for p in recording.glob("*.pickle")) == [f"{k:012d}.pickle" for k in range(frames)]
    cfg = play_table_config(env.config)
    with open_dict(cfg):
        cfg.env.cameras = cfg.cameras  # the renderer instantiates the env node alone
    OmegaConf.save(cfg, tmp_path / "rendering.yaml")
    # the renderer in a process of its own, as CALVIN runs it: calvin_env adds a robot's base cylinder to the first
    # PyBullet client of a process, so a second environment in this one would number its bodies otherwise
    render = (
        "import sys; from pathlib import Path; from omegaconf import OmegaConf; from calvin_env import datarenderer; "
        "datarenderer.set_egl_device = lambda device: None; "  # no GPU here: PyBullet's own renderer
        "datarenderer.worker_run(Path(sys.argv[1]), OmegaConf.load(sys.argv[2]), 0, 0, int(sys.argv[3]), 0)"
    )
    done = subprocess.run([sys.executable, "-c", render, str(recording), str(tmp_path / "rendering.yaml"), str(frames)],
                          cwd=split, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    rendered = sorted(split.glob("episode_*.npz"))
    assert [p.name for p in rendered] == [f"episode_{k:07d}.npz" for k in range(frames - 1)]
    language = {"ann": ["press the button"], "task": ["turn_on_led"], "emb": np.zeros((1, 1, 384))}
    np.save(
        split / "lang_annotations" / "auto_lang_ann.npy", {"info": {"indx": [(0, frames - 2)]}, "language": language}
    )
    (episode,) = [e for _, e in record_dataset(SimpleNamespace(config=CalvinDConfig(training=str(split))), (), 5)]
    assert episode.env == "calvin_d" and len(episode.joint_positions) == frames - 1
    np.testing.assert_allclose(episode.joint_positions[:, :7], np.array(joints[:-1])[:, :7], atol=1e-6)
    for path in (rendered[0], rendered[-1]):
        saved = np.load(path)
        table.reset(robot_obs=saved["robot_obs"], scene_obs=saved["scene_obs"])
        replayed = table.get_obs()
        np.testing.assert_allclose(replayed["robot_obs"][7:14], saved["robot_obs"][7:14], atol=1e-4)
        np.testing.assert_allclose(replayed["scene_obs"], saved["scene_obs"], atol=1e-3)
