"""Recording and evaluation through the interfaces and evaluation protocols, on the simulator-free toy env."""

from __future__ import annotations

import json
import os

import imageio.v2 as imageio
import numpy as np
import pytest
import torch

from helpers.toy_env import SIZE, GoalExpert, MakeToy, StandStill, ToyReach, overhead, write_robot
from vkt_chain import load_robot_spec, render_chain
from vkt_core.evaluation import EvaluationRecord
from vkt_core.records import write_record
from vkt_envs.evaluation import evaluate_tasks, rollout, run_in_workers, shared_workers
from vkt_envs.recording import expert_rollout, record_tasks, rollout_expert
from vkt_envs.seeds import ATTEMPTS


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> str:
    return str(write_robot(tmp_path_factory.mktemp("robot")))


def test_recorded_episode_holds_the_chain_of_every_step(spec):
    env = ToyReach(spec)
    ((index, episode),) = record_tasks(env, expert_rollout(GoalExpert), ("reach",), 1, seed=4, n_points=40)
    assert index == 0 and episode.metadata == {"seed": 4, "success": True}
    assert episode.camera_names == ("top",) and episode.images["top"].shape[1:] == (SIZE, SIZE, 3)
    assert episode.actions.shape == (episode.length, 2) and episode.joint_positions.shape == (episode.length, 2)
    chain = load_robot_spec(spec).chain()
    for step in (0, episode.length - 1):
        expected = render_chain(chain, torch.from_numpy(episode.joint_positions[step]), overhead(), n_points=40)
        np.testing.assert_allclose(episode.chains[step, 0], expected.pixels.numpy(), atol=1e-5)
        lit = episode.images["top"][step, :, :, 0] > 0  # the image is the chain itself
        uv = np.round(episode.chains[step, 0][episode.chain_visible[step, 0]]).astype(int)
        assert lit[uv[:, 1], uv[:, 0]].all()
    # the expert reaches the goal: the last recorded joints are within one step of it
    assert np.abs(episode.actions[-1] - episode.joint_positions[-1]).max() <= 0.2 + 1e-6


def test_failed_rollouts_are_skipped_or_reported(spec):
    """A demonstration tries its own seeds in turn and keeps the first success; one that fails all of them is
    reported, naming them."""
    env = ToyReach(spec)
    tried = []

    def succeeds_at_its_third_seed(env, seed, task, chain, n_points):
        tried.append(seed)
        return rollout_expert(
            env, GoalExpert if len(tried) % 3 == 0 else lambda env: StandStill(), seed, task, chain, n_points
        )

    kept = list(record_tasks(env, succeeds_at_its_third_seed, ("reach",), 2, seed=0, n_points=10))
    assert [(i, e.metadata["seed"]) for i, e in kept] == [(0, 2), (1, ATTEMPTS + 2)]
    assert tried == [0, 1, 2, ATTEMPTS, ATTEMPTS + 1, ATTEMPTS + 2]
    with pytest.raises(
        RuntimeError, match=rf"toy/reach: demonstration 1 failed all its seeds {ATTEMPTS + 7}\.\.{2 * ATTEMPTS + 6}"
    ):
        list(record_tasks(env, expert_rollout(lambda env: StandStill()), ("reach",), 2, seed=7, n_points=10, skip=1))


def test_evaluator_in_worker_processes_reproduces_the_expert(spec, tmp_path):
    parallel = evaluate_tasks(MakeToy(spec), GoalExpert, ["reach"], episodes=4, start_seed=10, workers=2)
    results = parallel.episodes
    assert [r["seed"] for r in results] == [10, 11, 12, 13] and all(r["success"] for r in results)
    assert all(0 < r["steps"] < ToyReach.max_steps for r in results) and parallel.value == 1.0
    serial = evaluate_tasks(MakeToy(spec), GoalExpert, ["reach"], episodes=4, start_seed=10, workers=1)
    assert [(r["seed"], r["steps"]) for r in serial.episodes] == [(r["seed"], r["steps"]) for r in results]
    env = ToyReach(spec)
    filmed = rollout(env, GoalExpert(env), 11, "reach", ToyReach.max_steps, tmp_path / "video" / "reach_11.mp4")
    assert filmed.steps == results[1]["steps"] and len(imageio.mimread(filmed.video)) == filmed.steps
    still = evaluate_tasks(MakeToy(spec), lambda env: StandStill(), ["reach"], episodes=2, start_seed=0, workers=1)
    assert still.value == 0.0 and all(r["steps"] == ToyReach.max_steps for r in still.episodes)
    write_record(tmp_path / "run.json", parallel.to_json())
    assert EvaluationRecord.from_json(json.loads((tmp_path / "run.json").read_text())) == parallel


def _threads(env, policy, _):
    return torch.get_num_threads(), os.environ.get("LP_NUM_THREADS")


def test_workers_share_the_cores_instead_of_each_taking_all(spec):
    # torch and Mesa's llvmpipe would each start a thread per core in every worker: oversubscribed
    seen = run_in_workers(MakeToy(spec), GoalExpert, _threads, [(i,) for i in range(4)], workers=2)
    share = max(1, (os.cpu_count() or 1) // 2)
    assert seen == [(share, str(share))] * 4


def test_workers_share_the_allocated_cpus_not_the_nodes_cores(spec, monkeypatch):
    # 8 CPUs allocated on a 64-core node: 2 workers take 4 threads each, not 32
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    seen = run_in_workers(MakeToy(spec), GoalExpert, _threads, [(i,) for i in range(4)], workers=2)
    assert seen == [(4, "4")] * 4


def test_default_workers_are_one_per_allocated_cpu(spec, monkeypatch):
    from vkt_envs import evaluation

    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    pools, real = [], evaluation._pool
    monkeypatch.setattr(evaluation, "_pool", lambda workers: pools.append(workers) or real(1))
    run_in_workers(MakeToy(spec), GoalExpert, _who, [(i,) for i in range(8)])
    assert pools == [3]


def _who(env, policy, _):
    return os.getpid(), id(env), type(policy).__name__


def stand_still(env):
    return StandStill()


def test_a_shared_pool_builds_each_workers_environment_and_policy_once_for_every_run(spec):
    jobs = [(i,) for i in range(4)]
    separate = [set(run_in_workers(MakeToy(spec), GoalExpert, _who, jobs, workers=2)) for _ in range(2)]
    assert not {pid for pid, _, _ in separate[0]} & {pid for pid, _, _ in separate[1]}  # a pool per run
    with shared_workers(2):
        runs = [set(run_in_workers(MakeToy(spec), GoalExpert, _who, jobs, workers=2)) for _ in range(2)]
        other = set(run_in_workers(MakeToy(spec), stand_still, _who, jobs, workers=2))
    seen = runs[0] | runs[1]  # (worker, its environment) pairs; the pool starts its workers as jobs need them
    pids = {pid for pid, _, _ in seen}
    assert len(pids) <= 2 and len(seen) == len(pids)  # the same workers, each with the one env it built
    assert {policy for _, _, policy in other} == {"StandStill"}  # another policy: built anew, never a stale one
    assert len(pids | {pid for pid, _, _ in other}) <= 2  # all three calls ran on one pool of two workers


def test_bad_task_and_action_are_named(spec):
    env = ToyReach(spec)
    with pytest.raises(ValueError, match=r"toy: unknown task 'jump'; expected one of \['reach', 'fold'\]"):
        env.reset(0, "jump")
    env.reset(0)
    with pytest.raises(ValueError, match=r"toy: action must have shape \(2,\) for \['shoulder', 'elbow'\], got \(3,\)"):
        env.step(np.zeros(3))


def test_record_tasks_indexes_task_major_and_skips_without_simulating(spec, monkeypatch):
    from vkt_envs import recording

    env = ToyReach(spec)
    rollout = recording.expert_rollout(GoalExpert)
    full = [(i, e.task, e.metadata["seed"]) for i, e in recording.record_tasks(env, rollout, ("reach", "fold"), 2)]
    assert full == [(0, "reach", 0), (1, "reach", ATTEMPTS), (2, "fold", 2 * ATTEMPTS), (3, "fold", 3 * ATTEMPTS)]
    calls = []
    real = recording.rollout_expert
    monkeypatch.setattr(recording, "rollout_expert", lambda *a: calls.append(a[2]) or real(*a))
    resumed = [(i, e.metadata["seed"]) for i, e in recording.record_tasks(env, rollout, ("reach", "fold"), 2, skip=3)]
    assert resumed == [(3, 3 * ATTEMPTS)] and calls == [3 * ATTEMPTS]


def test_evaluate_tasks_reports_each_task_and_their_mean(spec):
    from vkt_envs.evaluation import evaluate_tasks

    record_ = evaluate_tasks(MakeToy(spec), GoalExpert, ["reach", "fold"], episodes=2, start_seed=5, workers=1)
    assert record_.metric == "success_rate" and record_.per_task == {"reach": 1.0, "fold": 1.0}
    assert [e["seed"] for e in record_.episodes] == [5, 6, 5, 6] and record_.value == 1.0
