"""ALOHA cube transfer (MuJoCo): seeding, the scripted expert, the evaluator, chain labels against segmentation."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vkt_chain import load_robot_spec
from vkt_envs import registry
from vkt_envs.aloha import CAMERAS, AlohaTransferCube, ScriptedTransferExpert, make_env, make_expert
from vkt_envs.evaluation import evaluate_tasks
from vkt_envs.mujoco_rendering import recorded_chain_agreement
from vkt_envs.recording import rollout_expert

pytestmark = pytest.mark.sim

SMALL = {"width": 32, "height": 24}  # for tests that do not look at the images: rendering is most of a step
SEEDS = (0, 1)


@pytest.fixture(scope="module")
def env():
    env = make_env(**SMALL)
    yield env
    env.close()


@pytest.fixture(scope="module")
def demonstrations(env):
    """The expert's recorded demonstrations of SEEDS (keeping failures, so a failure shows as one)."""
    chain = load_robot_spec(env.robot).chain()
    return [rollout_expert(env, make_expert, seed, None, chain, 40) for seed in SEEDS]


def test_same_seed_gives_the_same_first_frame_and_expert_trajectory(env):
    expert = ScriptedTransferExpert(env)
    first = env.reset(7)
    cube, plan = env.cube_pose, expert.plan()
    again = env.reset(7)
    np.testing.assert_array_equal(first.images["top"], again.images["top"])
    np.testing.assert_array_equal(plan, expert.plan())
    joints = []
    for _ in range(2):  # the joint environment follows the plan the same way twice
        env.reset(7)
        for action in plan[:40]:
            observation = env.step(action).observation
        joints.append(observation.joint_positions)
    np.testing.assert_array_equal(*joints)
    other = env.reset(8)
    assert np.abs(env.cube_pose[:3] - cube[:3]).max() > 1e-3
    assert not np.array_equal(other.images["top"], first.images["top"])
    assert np.abs(expert.plan() - plan).max() > 1e-2


def test_cube_is_placed_as_gym_aloha_places_it(env):
    from gym_aloha.utils import sample_box_pose

    env.reset(3)
    np.testing.assert_allclose(env.cube_pose, sample_box_pose(3), atol=1e-9)


def test_expert_transfers_the_cube_on_fixed_seeds(demonstrations):
    for seed, episode in zip(SEEDS, demonstrations, strict=True):
        assert episode.metadata == {"seed": seed, "success": True}
        assert episode.actions.shape == (episode.length, 14) and episode.length < 400
        assert episode.joint_positions.shape == (episode.length, 16)
        assert episode.chains.shape == (episode.length, 1, 40, 2) and episode.images["top"].shape[1:] == (24, 32, 3)
        # the arm joints follow their targets: within 0.1 rad of the action by the end of the episode
        arm = [0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13]
        targets = np.concatenate([episode.actions[:, :6], episode.actions[:, 7:13]], axis=1)
        assert np.abs(episode.joint_positions[-1, arm] - targets[-2]).max() < 0.1


def test_without_termination_the_left_arm_ends_up_holding_the_cube():
    env = make_env(terminate_on_success=False, **SMALL)
    try:
        observation = env.reset(2)
        expert = make_expert(env)
        expert.reset(observation.instruction)
        for action in expert.act(observation):
            result = env.step(action)
            if result.done:
                break
        assert result.observation.step == 400 and result.success and result.info["max_reward"] == 4
        assert result.reward == 4 and env.cube_pose[2] > 0.15  # the cube is up in the air, held by the left alone
    finally:
        env.close()


def test_evaluator_with_the_expert_reproduces_its_success(demonstrations):
    make = functools.partial(make_env, **SMALL)
    record = evaluate_tasks(make, make_expert, ["transfer_cube"], len(SEEDS), SEEDS[0], workers=2)
    results = record.episodes
    assert [(r["seed"], r["success"], r["steps"]) for r in results] == [
        (e.metadata["seed"], e.metadata["success"], e.length) for e in demonstrations
    ]
    assert all(r["max_reward"] == 4 for r in results) and record.value == 1.0


def assert_chain_on_robot(env, observation) -> None:
    """>= 90% of the unoccluded chain points of the frame, as recorded, fall on the robot, in every camera."""
    for camera, counts in recorded_chain_agreement(env, observation).items():
        assert counts.on_robot + counts.off_robot >= 40, (observation.step, camera, counts)
        assert counts.fraction >= 0.9, (observation.step, camera, counts)


def test_recorded_chain_lies_on_the_robot_in_every_camera():
    env = make_env(cameras=CAMERAS, width=128, height=96)
    try:
        observation = env.reset(0)
        assert_chain_on_robot(env, observation)
        expert = make_expert(env)
        expert.reset(observation.instruction)
        for action in expert.act(observation)[:150]:  # by step 150 the right gripper has lifted the cube
            observation = env.step(action).observation
        assert_chain_on_robot(env, observation)
    finally:
        env.close()


def test_bad_input_is_named(env):
    with pytest.raises(ValueError, match=r"aloha: unknown task 'insertion'; expected one of \['transfer_cube'\]"):
        env.reset(0, "insertion")
    with pytest.raises(ValueError, match=r"aloha options.cameras: unknown cameras \['wrist'\]; expected some of"):
        make_env(cameras=["top", "wrist"])
    with pytest.raises(ValueError, match=r"aloha options.fps: no such field \(expected some of \['cameras', 'width'"):
        registry.make_env("aloha", fps=50)
    with pytest.raises(ValueError, match=r"aloha options.width must be a positive integer"):
        make_env(width=0)
    env.reset(0)
    with pytest.raises(ValueError, match=r"aloha: action must have shape \(14,\)"):
        env.step(np.zeros(16))
    with pytest.raises(TypeError, match="needs an AlohaTransferCube"):
        make_expert(object())


def test_registry_builds_the_environment_and_its_expert():
    env = registry.make_env("aloha", **SMALL)
    try:
        assert isinstance(env, AlohaTransferCube) and env.camera_names == ("top",) and env.max_steps == 400
        assert isinstance(registry.make_expert("aloha", env), ScriptedTransferExpert)
        assert env.action_space.size == 14 and env.action_space.names[6] == "left_arm_gripper"
    finally:
        env.close()


@pytest.mark.slow
def test_expert_succeeds_on_ten_seeds(env):
    chain = load_robot_spec(env.robot).chain()
    episodes = [rollout_expert(env, make_expert, seed, None, chain, 10) for seed in range(100, 110)]
    assert sum(e.metadata["success"] for e in episodes) >= 9
