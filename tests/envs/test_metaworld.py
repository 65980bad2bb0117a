"""The 17-task Meta-World suite (MuJoCo): seeding, actions, experts, the evaluator, chain labels, errors."""

from __future__ import annotations

import functools
import re

import mujoco
import numpy as np
import pytest
import torch

from vkt_chain import load_robot_spec
from vkt_envs import registry
from vkt_envs.evaluation import evaluate_tasks
from vkt_envs.metaworld import CAMERAS, SUITE, MetaWorldExpert, MetaWorldSuite, make_env, make_expert
from vkt_envs.mujoco_rendering import recorded_chain_agreement
from vkt_envs.recording import rollout_expert

pytestmark = pytest.mark.sim

SMALL = {"cameras": ("front",), "width": 32, "height": 32}  # rendering is most of a step
# The columns of the paper's Table A4 (its 17 RLBench tasks), as the suite names them.
TABLE_A4 = (
    "put in drawer", "reach and drag", "turn tap", "slide blocks", "open drawer", "money in safe", "place wine",
    "sweep to pan", "meat off grill", "phone on base", "lid off pan", "close microwave", "close box",
    "ball in hoop", "push button", "lift block", "close jar",
)  # fmt: skip


@pytest.fixture(scope="module")
def env():
    env = make_env(**SMALL)
    yield env
    env.close()


def expert_actions(env, seed: int, task: str, steps: int) -> tuple[np.ndarray, list]:
    observation = env.reset(seed, task)
    expert = make_expert(env)
    expert.reset(observation.instruction)
    actions, observations = [], [observation]
    for _ in range(steps):
        (action,) = expert.act(observation)
        observation = env.step(action).observation
        actions.append(action)
        observations.append(observation)
    return np.array(actions).reshape(steps, 4), observations


def test_suite_mirrors_the_papers_rlbench_tasks():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS
    from metaworld.policies import ENV_POLICY_MAP

    assert len(SUITE) == 17 and len({t.name for t in SUITE}) == 17
    assert tuple(t.rlbench for t in SUITE) == TABLE_A4
    for task in SUITE:
        assert f"{task.name}-v3" in ALL_V3_ENVIRONMENTS and f"{task.name}-v3" in ENV_POLICY_MAP
        assert len(set(task.instructions)) >= 3 and task.match in ("exact", "close", "partial", "weak")


def test_same_seed_gives_the_same_first_frame_and_expert_trajectory():
    env = make_env(width=32, height=32)  # the three views
    try:
        actions, first = expert_actions(env, 3, "push", 15)
        again_actions, again = expert_actions(env, 3, "push", 15)
        for camera in ("front", "left", "right"):
            np.testing.assert_array_equal(first[0].images[camera], again[0].images[camera])
        np.testing.assert_array_equal(actions, again_actions)
        np.testing.assert_array_equal(first[-1].joint_positions, again[-1].joint_positions)
        other_actions, other = expert_actions(env, 4, "push", 15)
        assert not np.array_equal(other[0].images["front"], first[0].images["front"])
        assert np.abs(other_actions - actions).max() > 1e-3
    finally:
        env.close()


def test_instructions_are_phrased_several_ways_and_fixed_by_the_seed(env):
    phrasings = {env.reset(seed, "drawer-open").instruction for seed in range(12)}
    assert len(phrasings) > 1 and phrasings <= set(SUITE[4].instructions)
    assert env.reset(5, "drawer-open").instruction == env.reset(5, "drawer-open").instruction


@pytest.mark.parametrize("actions", ["delta", "target"])
def test_both_action_spaces_reproduce_metaworlds_own_delta_rollout(actions):
    """The learner's action (the clipped delta, or the end-effector target + gripper it reaches) steps Meta-World
    exactly as the scripted policy's own delta does."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
    from metaworld.policies import ENV_POLICY_MAP

    env = make_env(cameras=("front",), width=16, height=16, actions=actions)
    native = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["drawer-open-v3-goal-observable"](seed=0)
    native.seeded_rand_vec, native._freeze_rand_vec = True, False
    native.seed(6)
    obs, _ = native.reset()
    policy = ENV_POLICY_MAP["drawer-open-v3"]()
    try:
        actions_sent, observations = expert_actions(env, 6, "drawer-open", 40)
        for step in range(40):
            delta = np.clip(policy.get_action(obs), -1, 1)
            expected = delta[:3] if actions == "delta" else native.data.mocap_pos[0] + delta[:3] / 100
            np.testing.assert_allclose(actions_sent[step, :3], expected, atol=1e-7)
            obs, *_ = native.step(delta)
        np.testing.assert_allclose(env.metaworld_observation, obs, atol=1e-6)
        assert np.abs(observations[-1].joint_positions[:7] - observations[0].joint_positions[:7]).max() > 0.05
        assert env.action_space.names[0] == ("dx" if actions == "delta" else "x")
        target = np.append(env.data.mocap_pos[0] + [0.004, -0.003, 0.002], 0.5)  # within one step: the two invert
        np.testing.assert_allclose(env.delta_to_target(env.target_to_delta(target)), target)
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"metaworld options\.actions must be one of"):
        make_env(actions="velocity")


def test_sawyer_spec_is_the_robot_of_every_task(env):
    """vkt_chain's `sawyer` spec (sawyer_reach_v3.xml) has every task's kinematics: FK against MuJoCo's bodies."""
    spec = load_robot_spec("sawyer")
    robot, frames = spec.load_model(), spec.chain().frames
    limits = robot.joint_limits
    rng = np.random.default_rng(0)
    for task in SUITE:
        scene = env.scene(task.name)
        model, data = scene.sim.model, scene.sim.data
        q = rng.uniform(limits[:, 0], limits[:, 1])
        data.qpos[scene.qpos] = q
        mujoco.mj_forward(model, data)
        expected = robot.frame_positions(torch.from_numpy(q), frames).numpy()
        np.testing.assert_allclose(np.stack([data.body(f).xpos for f in frames]), expected, atol=1e-9)


def test_experts_succeed_on_fixed_seeds(env):
    for task in ("drawer-open", "basketball"):
        episode = rollout_expert(env, make_expert, 0, task, load_robot_spec(env.robot).chain(), 20)
        assert episode.metadata == {"seed": 0, "success": True} and episode.task == task
        assert episode.actions.shape == (episode.length, 4) and episode.joint_positions.shape == (episode.length, 9)
        assert episode.length < env.max_steps and episode.chains.shape == (episode.length, 1, 20, 2)


def test_evaluator_with_the_expert_reproduces_its_success(env):
    make = functools.partial(make_env, **SMALL)
    results = evaluate_tasks(make, make_expert, ["button-press"], episodes=2, start_seed=0, workers=1).episodes
    chain = load_robot_spec(env.robot).chain()
    direct = [rollout_expert(env, make_expert, seed, "button-press", chain, 4) for seed in (0, 1)]
    assert [(r["seed"], r["success"], r["steps"], r["task"]) for r in results] == [
        (e.metadata["seed"], e.metadata["success"], e.length, "button-press") for e in direct
    ]
    assert all(r["success"] for r in results)


def test_recorded_chain_lies_on_the_robot_in_every_camera():
    env = make_env(cameras=CAMERAS, width=128, height=128)
    try:
        for step in (0, 40):
            _, observations = expert_actions(env, 0, "drawer-open", step)
            for camera, counts in recorded_chain_agreement(env, observations[-1]).items():
                assert counts.on_robot + counts.off_robot >= 40, (step, camera, counts)
                assert counts.fraction >= 0.9, (step, camera, counts)
    finally:
        env.close()


def test_frames_are_rendered_without_reflections(env):
    """The reflective floor and table cost about a third of a software render: off, and kept off by every frame."""
    env.reset(0, "push")
    renderer = env.renderer
    plain = renderer.images(env.data)["front"]
    flags = renderer.renderer.scene.flags
    assert not flags[mujoco.mjtRndFlag.mjRND_REFLECTION]
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = True
    try:
        reflected = renderer.images(env.data)["front"]
    finally:
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    assert np.abs(plain.astype(int) - reflected).sum() > 0  # the flag shows in this scene
    np.testing.assert_array_equal(renderer.images(env.data)["front"], plain)


def test_bad_input_is_named(env):
    with pytest.raises(ValueError, match=r"metaworld: unknown task 'open-drawer'; expected one of \['bin-picking'"):
        env.reset(0, "open-drawer")
    with pytest.raises(ValueError, match=r"metaworld options.cameras: unknown cameras \['corner'\]"):
        make_env(cameras=["front", "corner"])
    with pytest.raises(ValueError, match=r"metaworld options.max_steps must be at most 500"):
        make_env(max_steps=501)
    with pytest.raises(ValueError, match=re.escape("metaworld options.camera: no such field; did you mean 'cameras'?")):
        registry.make_env("metaworld", camera="front")
    env.reset(0, "push")
    shape = r"metaworld: action must have shape \(4,\) for \['dx', 'dy', 'dz', 'gripper'\]"
    with pytest.raises(ValueError, match=shape):
        env.step(np.zeros(3))
    with pytest.raises(TypeError, match="needs a MetaWorldSuite"):
        make_expert(object())
    assert isinstance(registry.make_expert("metaworld", env), MetaWorldExpert)
    assert isinstance(registry.make_env("metaworld", **SMALL), MetaWorldSuite)


@pytest.mark.slow
def test_every_expert_succeeds_on_a_fixed_seed(env):
    for task in SUITE:  # seed 1 is among the successes of every task (benchmarks/expert_success.py, seeds 0-19)
        episode = rollout_expert(env, make_expert, 1, task.name, load_robot_spec(env.robot).chain(), 4)
        assert episode.metadata["success"], task.name


@pytest.mark.slow
def test_recorded_chain_lies_on_the_robot_in_every_task():
    env = make_env(cameras=CAMERAS, width=128, height=128)
    try:
        for task in SUITE:
            _, observations = expert_actions(env, 1, task.name, 25)
            for camera, counts in recorded_chain_agreement(env, observations[-1]).items():
                assert counts.fraction >= 0.9, (task.name, camera, counts)
    finally:
        env.close()
