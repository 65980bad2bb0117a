"""The Kuka pick-and-place: robot model, layouts, expert, demonstrations, trials, labels and bad input."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import torch

from vkt_chain import load_robot_spec
from vkt_core.interfaces import Env, Observation, StepResult
from vkt_envs.kuka import KukaConfig, evaluate_protocol, make_env, make_expert, record_dataset
from vkt_envs.kuka.demos import PER_PAIR
from vkt_envs.kuka.objects import CONTAINERS, OBJECTS, TASKS, instruction, parse_task, task_name
from vkt_envs.kuka.robot import URDF, arm_urdf_text, compose_urdf
from vkt_envs.kuka.scene import REACH, draw_layout
from vkt_envs.kuka.trials import PAIRS, TRIALS, evaluate_trials, summarize_trials, trial_tasks
from vkt_envs.registry import EnvFactory
from vkt_envs.seeds import EVALUATION


@pytest.fixture(scope="module")
def env():
    env = make_env(render=False)
    yield env
    env.close()


class PickTheWrongThing:
    """Picks at the target container's centre: nothing is grasped, nothing moves."""

    def __init__(self, env):
        self.env = env

    def reset(self, instruction: str) -> None:
        pass

    def act(self, observation):
        x, y, _ = self.env.scene.container_position(self.env.container)
        return np.array([[x, y, 0.05, 0.0, x, y, 0.08, 0.0]])


# --- without a simulator ------------------------------------------------------------------------------------
def test_objects_containers_and_instructions():
    names = {o.name for o in OBJECTS.values()}
    assert names == {
        "crackers box",
        "cup",
        "ball",
        "chips can",
        "brick",
        "tomato can",
        "mustard bottle",
        "sugar box",
        "orange",
    }
    assert {c.name for c in CONTAINERS.values()} == {"blue box", "red box"}
    assert len(TASKS) == 18 and PER_PAIR * len(TASKS) == 90  # the paper's 90 demonstrations
    assert task_name("chips can", "red box") == "chips_can_into_red_box"
    assert parse_task("chips_can_into_red_box") == ("chips_can", "red_box")
    assert instruction("cup", "blue_box") == "put the cup into the blue box"
    for shape in OBJECTS.values():  # every object fits the WSG50's 11 cm stroke across its grasp side
        assert min(shape.size[:2]) < 0.09


def test_bad_names_are_refused_clearly():
    with pytest.raises(ValueError, match=r"kuka: unknown object 'banana' \(known: 'crackers box', 'cup'"):
        task_name("banana", "blue box")
    with pytest.raises(ValueError, match=r"unknown container 'blu box'; did you mean 'blue box'"):
        task_name("cup", "blu box")
    with pytest.raises(ValueError, match=r"unknown object 'cups'; did you mean 'cup'"):
        parse_task("cups_into_red_box")
    with pytest.raises(ValueError, match=r"must read '<object>_into_<container>'"):
        parse_task("cup")
    with pytest.raises(ValueError, match=r"KukaConfig.distractors must be an integer in \[0, 8\]"):
        KukaConfig(distractors=9)
    with pytest.raises(ValueError, match=r"number of trials must be at least 1"):
        trial_tasks(0)


def test_shipped_robot_model_is_the_composed_one_and_its_arm_is_pybullets_iiwa():
    assert URDF.read_text() == compose_urdf(arm_urdf_text())  # regenerate with compose_urdf when this fails
    ours = load_robot_spec(str(URDF.with_suffix(".yaml")))
    theirs = load_robot_spec("kuka_iiwa")
    q = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, size=9))
    frames = [f"lbr_iiwa_link_{i}" for i in range(8)]
    np.testing.assert_allclose(
        ours.load_model().frame_positions(q, frames), theirs.load_model().frame_positions(q[:7], frames), atol=1e-12
    )
    edges = ours.chain().edges  # the chain ends in the gripper's fork
    assert ("wsg50_finger_left", "wsg50_left_tip") in edges and ("wsg50_finger_right", "wsg50_right_tip") in edges


def test_layouts_are_random_per_seed_free_and_within_reach():
    layouts = [draw_layout(seed, "cup", 3) for seed in range(20)]
    assert draw_layout(4, "cup", 3) == layouts[4] and layouts[4] != layouts[5]
    for layout in layouts:
        assert "cup" in layout.objects and len(layout.objects) == 4 and set(layout.containers) == set(CONTAINERS)
        places = [(x, y) for x, y in layout.containers.values()] + [(x, y) for x, y, _ in layout.objects.values()]
        assert all(np.hypot(x, y) <= REACH for x, y in places)
        (ax, ay), (bx, by) = layout.containers.values()
        assert np.hypot(ax - bx, ay - by) > 0.3  # the boxes do not overlap
        for key, (x, y, _) in layout.objects.items():
            for cx, cy in layout.containers.values():
                assert max(abs(x - cx), abs(y - cy)) > CONTAINERS["blue_box"].inner / 2 + OBJECTS[key].footprint * 0.5


def test_trials_follow_the_papers_protocol():
    tasks = trial_tasks()
    assert len(tasks) == TRIALS == 65
    per_object = Counter(parse_task(t)[0] for t in tasks)
    assert set(per_object) == set(OBJECTS) and set(per_object.values()) <= {7, 8}
    assert {parse_task(t)[1] for t in tasks} == set(CONTAINERS)


def test_trials_take_the_given_pairs_in_turn():
    assert trial_tasks(TRIALS, TASKS) == trial_tasks() == trial_tasks(TRIALS, PAIRS)  # all 18: the paper's order
    pairs = ["orange_into_blue_box", "ball_into_red_box", "cup_into_blue_box"]  # the default profile's, reordered
    assert trial_tasks(6, pairs) == ["cup_into_blue_box", "orange_into_blue_box", "ball_into_red_box"] * 2
    with pytest.raises(ValueError, match=r"kuka: unknown tasks \['cup_into_green_box'\]"):
        trial_tasks(3, ["cup_into_green_box"])


class ResetRecorder:
    """A Kuka stand-in that never simulates: it records every reset, and no action ends its episode."""

    name, tasks, camera_names, max_steps = "kuka", TASKS, ("front",), 1

    def __init__(self):
        self.resets = []
        self.observation = Observation({}, {}, np.zeros(9), "", 0)

    def reset(self, seed, task=None):
        self.resets.append((seed, task))
        return self.observation

    def step(self, action):
        return StepResult(self.observation, 0.0, False, False)

    def close(self):
        pass


class StandStill:
    def __init__(self, env):
        pass

    def reset(self, instruction):
        pass

    def act(self, observation):
        return np.zeros((1, 8))


def test_protocol_runs_the_configured_pairs_under_the_step_limit():
    env, pairs = ResetRecorder(), ["cup_into_blue_box", "ball_into_red_box", "orange_into_blue_box"]
    record = evaluate_protocol(lambda: env, StandStill, pairs, 6, EVALUATION.start, workers=1, max_steps=3)
    assert [task for _, task in env.resets] == trial_tasks(6, pairs) and set(trial_tasks(6, pairs)) == set(pairs)
    assert [seed for seed, _ in env.resets] == list(range(EVALUATION.start, EVALUATION.start + 6))  # a layout each
    assert [e["steps"] for e in record.episodes] == [3] * 6  # the step limit, not the environment's one
    assert record.value == 0.0 and record.groups == {"cup": (0, 2), "orange": (0, 2), "ball": (0, 2)}
    evaluate_protocol(lambda: env, StandStill, [], 65, EVALUATION.start, workers=1)  # no pairs: the paper's
    assert [task for _, task in env.resets[6:]] == trial_tasks()


# --- in the simulator ----------------------------------------------------------------------------------------
@pytest.mark.sim
@pytest.mark.parametrize("obj", list(OBJECTS))
def test_expert_puts_every_object_into_a_box(env, obj):
    container = list(CONTAINERS)[len(obj) % 2]
    observation = env.reset(0, task_name(obj, container))
    expert = make_expert(env)
    expert.reset(observation.instruction)
    result = env.step(expert.act(observation)[0])
    assert result.done and result.success, f"the expert failed to put the {obj} into the {container}"
    assert env.scene.inside(obj, container) and not env.scene.inside(obj, list(CONTAINERS)[1 - len(obj) % 2])


@pytest.mark.sim
@pytest.mark.slow
def test_expert_succeeds_on_every_task_and_more_seeds(env):
    failures = []
    for task in TASKS:
        for seed in (1, 2, 3):
            observation = env.reset(seed, task)
            if not env.step(make_expert(env).act(observation)[0]).success:
                failures.append((task, seed))
    assert not failures


@pytest.mark.sim
def test_resets_are_deterministic_by_seed():
    env = make_env(width=64, height=64)
    try:
        first = env.reset(7, "ball_into_red_box")
        env.step(make_expert(env).act(first)[0])
        again = env.reset(7, "ball_into_red_box")
        np.testing.assert_array_equal(again.images["front"], first.images["front"])
        np.testing.assert_allclose(again.joint_positions, first.joint_positions, atol=1e-9)
        position, _ = env.scene.object_pose("ball")
        np.testing.assert_allclose(position[:2], env.layout.objects["ball"][:2], atol=2e-3)
        assert not np.array_equal(env.reset(8, "ball_into_red_box").images["front"], first.images["front"])
    finally:
        env.close()


@pytest.mark.sim
def test_demonstrations_carry_the_motion_and_the_pick_and_place_action():
    env = make_env(record_frames=True, frame_every=6)
    try:
        assert isinstance(env, Env)
        with pytest.raises(ValueError, match=r"record_frames=True"):
            next(record_dataset(make_env(render=False), demos_per_task=1))
        ((_, episode),) = record_dataset(env, ("sugar_box_into_blue_box",), 1, seed=3, n_points=60)
        assert episode.instruction == "put the sugar box into the blue box" and episode.metadata["success"]
        assert episode.length > 20 and episode.actions.shape == (episode.length, 8)
        assert np.all(episode.actions == episode.actions[0])  # the one pick-and-place pose of the episode
        pick = episode.actions[0]
        layout_xy = env.layout.objects["sugar_box"][:2]
        np.testing.assert_allclose(pick[:2], layout_xy, atol=5e-3)
        fingers = episode.joint_positions[:, 7:]
        assert fingers.min() < 0.03 < fingers.max()  # the gripper closes on the box and opens again
        # chain labels lie on the robot (checked on the current frame: the robot is back home)
        observation = env._observe()
        chain = load_robot_spec(env.robot).chain()
        counts = env.scene.chain_agreement(chain, observation.joint_positions)
        assert counts.seen >= 60 and counts.fraction >= 0.9, counts
        wrong = observation.joint_positions + np.array([0.7, 0.4, 0, -0.5, 0, 0, 0, 0, 0])
        assert env.scene.chain_agreement(chain, wrong).fraction < 0.9
    finally:
        env.close()


@pytest.mark.sim
def test_recorded_dataset_is_indexed_and_a_resumed_one_leaves_out_the_first():
    env = make_env(render=False, record_frames=True, frame_every=20)
    try:
        pairs = ("cup_into_blue_box", "ball_into_red_box")
        full = [(i, e.task, e.metadata["seed"]) for i, e in record_dataset(env, pairs, demos_per_task=1, seed=3)]
        assert [(i, task) for i, task, _ in full] == [(0, pairs[0]), (1, pairs[1])]
        resumed = [(i, e.task, e.metadata["seed"]) for i, e in record_dataset(env, pairs, 1, seed=3, skip=1)]
        assert resumed == full[1:]
    finally:
        env.close()


@pytest.mark.sim
def test_trial_evaluator_counts_per_object():
    make_env = EnvFactory("kuka", {"render": False})
    results = evaluate_trials(make_env, make_expert, trials=3, start_seed=50, workers=1)
    assert [r.seed for r in results] == [50, 51, 52] and [r.task for r in results] == trial_tasks(3)
    summary = summarize_trials(results)
    assert summary.value == 1.0 and summary.groups == {"crackers box": (1, 1), "cup": (1, 1), "ball": (1, 1)}
    wrong = summarize_trials(evaluate_trials(make_env, PickTheWrongThing, trials=2, start_seed=50, workers=1))
    assert wrong.value == 0.0 and sum(n for _, n in wrong.groups.values()) == 2


@pytest.mark.sim
def test_bad_task_and_action_are_named(env):
    with pytest.raises(ValueError, match=r"kuka: unknown task 'cup_into_green_box'; expected one of"):
        env.reset(0, "cup_into_green_box")
    env.reset(0, "cup_into_blue_box")
    with pytest.raises(ValueError, match=r"kuka: action must have shape \(8,\)"):
        env.step(np.zeros(7))
