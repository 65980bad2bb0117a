"""The Calvin-protocol tabletop: oracle, experts, evaluation sequences, evaluator, play data, labels and bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vkt_baselines.image_free import _words  # the image-free baseline's words, by which it matches unseen phrasings
from vkt_chain import load_robot_spec
from vkt_core.interfaces import Env
from vkt_envs.calvin import CalvinConfig, evaluate_protocol, layout, make_env, make_expert, record_dataset
from vkt_envs.calvin.planner import plan
from vkt_envs.calvin.play import SUBTASKS
from vkt_envs.calvin.sequence_eval import SequenceResult, evaluate_sequences, summarize
from vkt_envs.calvin.sequences import EvaluationSequence, check_sequence, sample_sequences
from vkt_envs.calvin.symbolic import feasible_start, from_initial, infeasible
from vkt_envs.calvin.tasks import TASK_NAMES, TASKS
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_envs.registry import EnvFactory


@pytest.fixture(scope="module")
def env():
    env = make_env(render=False)
    yield env
    env.close()


def run_plan(env, task: str, seed: int) -> bool:
    """Reset to a start where `task` is feasible, play the expert's whole plan; did the oracle fire?"""
    env.reset(seed, task)
    fired = False
    for action in plan(env.task, env.scene):
        fired |= env.step(action).success
    return fired


class HoldStill:
    """Keeps the hand where it is: the no-op policy."""

    def __init__(self, env):
        self.env = env

    def reset(self, instruction: str) -> None:
        pass

    def act(self, observation):
        state = self.env.scene.snapshot()
        return np.array([[*state.tcp, np.pi, 0.0, 0.0, 1.0 if state.gripper > 0.03 else -1.0]])


class Listening:
    """The scripted expert, noting (subtask, instruction) for every instruction it is given or observes."""

    def __init__(self, env, heard: list[tuple[str, str]]):
        self.env, self.expert, self.heard = env, make_expert(env), heard

    def reset(self, instruction: str) -> None:
        self.heard.append((self.env.task.name, instruction))
        self.expert.reset(instruction)

    def act(self, observation):
        self.heard.append((self.env.task.name, observation.instruction))
        return self.expert.act(observation)


def jaccard(a: str, b: str) -> float:
    """Word overlap, as the image-free baseline scores an unseen phrasing against the instructions it knows."""
    a, b = _words(a), _words(b)
    return len(a & b) / len(a | b)


# --- without a simulator ------------------------------------------------------------------------------------
def test_tasks_cover_calvins_families_with_several_annotations():
    assert len(TASK_NAMES) >= 20
    families = {t.family for t in TASKS.values()}
    expected = {"drawer", "slider", "led", "bulb", "lift", "push", "rotate", "stack", "unstack", "push_into_drawer"}
    assert expected <= families
    assert all(len(set(t.annotations)) >= 3 for t in TASKS.values())


def test_evaluation_phrasings_are_held_out_and_nearest_to_their_own_tasks_training_ones():
    training = {a: name for name, task in TASKS.items() for a in task.annotations}  # every phrasing play draws
    held_out = {a: name for name, task in TASKS.items() for a in getattr(task, "held_out", ())}
    assert {name for name in held_out.values()} == set(TASK_NAMES), "every task needs a held-out phrasing"
    assert not set(training) & set(held_out), "a held-out phrasing is also a training annotation"
    for phrasing, name in held_out.items():
        own = max(jaccard(phrasing, a) for a in TASKS[name].annotations)
        assert own > 0, f"{phrasing!r} shares no word with the training annotations of {name}"
        other, nearest = max((jaccard(phrasing, a), a) for a, task in training.items() if task != name)
        assert own > other, f"{phrasing!r} ({name}) is as close to {nearest!r} ({training[nearest]}) as to its own"
    with pytest.raises(ValueError, match=r"CalvinConfig.instructions must be 'held_out' or 'training'"):
        CalvinConfig(instructions="validation")


def test_every_sampled_sequence_is_feasible_and_sampling_is_deterministic():
    sequences = sample_sequences(300, seed=0)
    assert sequences == sample_sequences(300, seed=0) and sequences != sample_sequences(300, seed=1)
    assert all(len(c.tasks) == 5 for c in sequences)
    for sequence in sequences:
        states = check_sequence(sequence)  # raises on the first infeasible task
        for state, task in zip(states, sequence.tasks, strict=False):
            assert infeasible(TASKS[task], state) is None
    used = {task for sequence in sequences for task in sequence.tasks}
    assert len(used) == len(TASK_NAMES)  # every task shows up in 300 sequences


def test_infeasible_sequences_and_bad_names_are_refused_clearly():
    start = layout.initial_state(3)
    closing = "open_drawer" if start.drawer > layout.DRAWER_IS_OPEN else "close_drawer"
    with pytest.raises(ValueError, match=rf"task 1 '{closing}' cannot be done because the drawer is already"):
        check_sequence(EvaluationSequence(3, (closing,)))
    with pytest.raises(ValueError, match=r"task 2 'stack_block' cannot be done because the hand holds no block"):
        check_sequence(EvaluationSequence(3, ("turn_on_led" if not start.led else "turn_off_led", "stack_block")))
    with pytest.raises(ValueError, match=r"is infeasible: task 1 'stack_block' cannot be done"):
        # refused before any environment is built
        evaluate_sequences(EnvFactory("calvin"), make_expert, [EvaluationSequence(3, ("stack_block",))], workers=1)
    with pytest.raises(ValueError, match=r"unknown tasks \['fly'\]"):
        EvaluationSequence(0, ("open_drawer", "fly"))
    with pytest.raises(ValueError, match=r"number of sequences must be at least 1"):
        sample_sequences(0)
    with pytest.raises(ValueError, match=r"CalvinConfig.width must be a positive integer"):
        CalvinConfig(width=0)
    with pytest.raises(ValueError, match=r"CalvinConfig.robot_meshes must be 'collision' or 'visual'"):
        CalvinConfig(robot_meshes="fancy")
    assert from_initial(start).where == dict.fromkeys(layout.BLOCKS, "table")


def test_summary_follows_calvins_definitions(tmp_path):
    tasks = ("open_drawer", "turn_on_led", "lift_red_block_table", "stack_block", "close_drawer")
    results = [
        SequenceResult(0, 1, tasks, (True, True, False), (90, 60, 360)),
        SequenceResult(1, 2, tasks, (True,) * 5, (90, 60, 70, 40, 100)),
        SequenceResult(2, 3, tasks, (False,), (360,)),
    ]
    summary = summarize(results)
    assert summary["success_rates"] == pytest.approx([2 / 3, 2 / 3, 1 / 3, 1 / 3, 1 / 3])
    assert summary["average_length"] == pytest.approx(sum(summary["success_rates"])) == pytest.approx(7 / 3)
    assert summary["per_task"]["open_drawer"] == {"successes": 2, "attempts": 3, "rate": 2 / 3}
    assert summary["per_task"]["lift_red_block_table"]["rate"] == 0.5


# --- in the simulator ----------------------------------------------------------------------------------------
@pytest.mark.sim
@pytest.mark.parametrize("task", TASK_NAMES)
def test_oracle_fires_on_the_experts_execution_and_not_on_a_no_op(env, task):
    assert run_plan(env, task, seed=0), f"the expert's execution of {task} did not satisfy the oracle"
    observation = env.reset(0, task)
    still = HoldStill(env)
    for _ in range(25):
        result = env.step(still.act(observation)[0])
        observation = result.observation
        assert not result.success, f"the oracle of {task} fired while the robot held still"


@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.parametrize("task", TASK_NAMES)
def test_experts_succeed_on_more_seeds(env, task):
    assert all(run_plan(env, task, seed) for seed in (1, 2, 3))


@pytest.mark.sim
def test_resets_are_deterministic_by_seed():
    env = make_env(width=64, height=64)
    try:
        first = env.reset(5, "push_blue_block_left")
        for action in plan(env.task, env.scene)[:40]:
            env.step(action)
        again = env.reset(5, "push_blue_block_left")
        fresh = make_env(width=64, height=64)
        other = fresh.reset(5, "push_blue_block_left")
        fresh.close()
        for observation in (again, other):
            np.testing.assert_array_equal(observation.images["static"], first.images["static"])
            np.testing.assert_allclose(observation.joint_positions, first.joint_positions, atol=1e-9)
        blocks = env.scene.snapshot().blocks
        start, _ = feasible_start(layout.initial_state(5), TASKS["push_blue_block_left"], 5)
        for color, (x, y, _) in start.blocks.items():  # the seeded layout, settled by a few millimetres at most
            np.testing.assert_allclose(blocks[color].position[:2], (x, y), atol=3e-3)
        assert not np.array_equal(env.reset(6, "push_blue_block_left").images["static"], first.images["static"])
    finally:
        env.close()


@pytest.mark.sim
def test_recorded_chain_labels_lie_on_the_robot():
    env = make_env()  # 200 x 200, as Calvin's static camera
    try:
        assert isinstance(env, Env) and env.robot == "panda"
        ((_, episode),) = record_tasks(env, expert_rollout(make_expert), ("open_drawer",), 1, seed=0, n_points=100)
        assert episode.metadata["success"] and episode.chains.shape == (episode.length, 1, 100, 2)
        check = {0, episode.length // 2, episode.length - 1}
        chain = load_robot_spec(env.robot).chain()
        observation = env.reset(0, "open_drawer")  # the same seed replays the same episode
        expert = make_expert(env)
        expert.reset(observation.instruction)
        step = 0
        while step < episode.length:
            for action in expert.act(observation):
                if step in check:
                    np.testing.assert_allclose(observation.joint_positions, episode.joint_positions[step], atol=1e-9)
                    counts = env.scene.chain_agreement(chain, observation.joint_positions)
                    assert counts.seen >= 60 and counts.fraction >= 0.9, (step, counts)
                observation = env.step(action).observation
                step += 1
        # the check can fail: a wrong joint configuration puts the chain off the robot
        wrong = episode.joint_positions[-1] + np.array([0.8, -0.5, 0, 0.6, 0, 0, 0, 0, 0])
        assert env.scene.chain_agreement(chain, wrong).fraction < 0.9
    finally:
        env.close()


@pytest.mark.sim
def test_play_episodes_hold_annotated_consecutive_subtasks():
    env = make_env(width=64, height=64)
    try:
        ((_, episode),) = record_dataset(env, demos_per_task=1, seed=2, n_points=40)
    finally:
        env.close()
    assert episode.task == "play" and 2 <= len(episode.segments) <= SUBTASKS, episode.segments
    segments = episode.segments
    assert segments[0].start == 0 and segments[-1].end == episode.length
    assert all(a.end == b.start for a, b in itertools.pairwise(segments))
    for segment in episode.segments:
        assert segment.instruction in TASKS[segment.task].annotations  # a training phrasing, never a held-out one
        assert segment.instruction not in TASKS[segment.task].held_out
        assert episode.instruction_at(segment.start) == segment.instruction
    assert episode.actions.shape == (episode.length, 7) and set(np.unique(episode.actions[:, 6])) <= {-1.0, 1.0}


@pytest.mark.sim
def test_sequence_evaluator_runs_the_expert_and_stops_a_failing_policy():
    sequences = sample_sequences(2, seed=0)
    results = evaluate_sequences(EnvFactory("calvin", {"render": False}), make_expert, sequences, workers=1)
    assert [r.seed for r in results] == [c.seed for c in sequences] and all(r.length == 5 for r in results)
    assert summarize(results)["average_length"] == 5.0
    still = evaluate_sequences(
        EnvFactory("calvin", {"render": False}), HoldStill, sequences[:1], workers=1, max_steps=20
    )
    assert still[0].successes == (False,) and still[0].steps == (20,)


@pytest.mark.sim
def test_evaluation_rollouts_are_instructed_with_held_out_phrasings_only(env):
    training = {a for task in TASKS.values() for a in task.annotations}
    heard: list[tuple[str, str]] = []
    summary = evaluate_protocol(
        EnvFactory("calvin", {"render": False}), lambda e: Listening(e, heard), TASK_NAMES, 2, start_seed=0, workers=1
    )
    assert summary.metric == "average_length" and summary.value == 5.0  # held-out phrasings do not hurt the expert
    assert {task for task, _ in heard} == set(summary.per_task) and len(heard) >= 2 * 5 * 2  # reset + act
    for task, instruction in heard:
        assert instruction not in training, f"{task} was evaluated with the training phrasing {instruction!r}"
        assert instruction in TASKS[task].held_out
    (result,) = evaluate_sequences(
        EnvFactory("calvin", {"render": False}), HoldStill, sample_sequences(1, seed=3), workers=1, max_steps=3
    )
    assert result.instructions == (TASKS[result.tasks[0]].held_out[0],)
    # the environment's own default (a generic evaluator's reset) is held-out too; training phrasings on request
    assert env.reset(0, "open_drawer").instruction in TASKS["open_drawer"].held_out
    assert env.begin("open_drawer", "pull the drawer out").instruction == "pull the drawer out"
    trained = make_env(render=False, instructions="training")
    try:
        assert trained.reset(0, "open_drawer").instruction in TASKS["open_drawer"].annotations
    finally:
        trained.close()


@pytest.mark.sim
def test_bad_task_action_and_annotation_are_named(env):
    with pytest.raises(ValueError, match=r"calvin: unknown task 'open_the_fridge'; expected one of \['open_drawer'"):
        env.reset(0, "open_the_fridge")
    env.reset(0, "open_drawer")
    with pytest.raises(ValueError, match=r"calvin: action must have shape \(7,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match=r"is not an annotation of open_drawer"):
        env.begin("open_drawer", "open sesame")
    assert env.infeasible("open_drawer") is None and "already closed" in env.infeasible("close_drawer")
