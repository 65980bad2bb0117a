"""The image-free baseline: it learns an action rule of joint state and instruction through the shared trainer,
saves and loads exactly, resumes, is deterministic, acts in an environment without looking at images, and names
what is wrong with its inputs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from helpers.toy_env import ToyReach, write_robot
from vkt_baselines import (
    ImageFreeConfig,
    ImageFreeModel,
    ImageFreePolicy,
    fit_image_free,
    image_free,
    image_free_metadata,
    image_free_samples,
    load_image_free,
)
from vkt_core.interfaces import Observation
from vkt_data import Episode, EpisodeStore, Segment, write_episode
from vkt_envs.evaluation import rollout
from vkt_heads import ExecutionConfig
from vkt_train import TrainConfig

TASKS = ("open the drawer", "press the button")
J, S, HORIZON = 4, 20, 4
CONFIG = ImageFreeConfig(horizon=HORIZON, hidden=64, layers=2)
TRAINING = TrainConfig(steps=1500, batch_size=128, lr=3e-3, warmup_steps=0, grad_clip=None, checkpoint_every=500)


def _rules() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per instruction, the expert's action a = W q + b (an absolute joint target)."""
    rng = np.random.default_rng(123)
    rules = {}
    for task in TASKS:
        W = np.linalg.qr(rng.normal(size=(J, J)))[0] * 0.9
        rules[task] = (W, rng.uniform(-1, 1, size=J))
    return rules


RULES = _rules()


def rule_episode(seed: int, tasks: list[str], actions: int = J) -> Episode:
    """Joint positions move a fifth of the way to the target each step; the instruction of a step picks the rule.
    One tiny camera, so the episode holds images the baseline must not need. With several tasks the episode is
    play data: one segment per task, and an episode-level instruction no step uses."""
    rng = np.random.default_rng(seed)
    q = np.zeros((S, J))
    a = np.zeros((S, J))
    q[0] = rng.uniform(-1, 1, size=J)
    bounds = np.linspace(0, S, len(tasks) + 1).astype(int)
    step_task = np.repeat(tasks, np.diff(bounds))
    for t in range(S):
        W, b = RULES[step_task[t]]
        a[t] = W @ q[t] + b
        if t + 1 < S:
            q[t + 1] = q[t] + 0.2 * (a[t] - q[t])
    segments = tuple(Segment(int(s), int(e), task) for s, e, task in zip(bounds[:-1], bounds[1:], tasks, strict=True))
    return Episode(
        env="rules",
        robot="",
        task=tasks[0],
        instruction=tasks[0] if len(tasks) == 1 else "play freely",
        camera_names=("cam",),
        images={"cam": rng.integers(0, 255, size=(S, 4, 4, 3), dtype=np.uint8)},
        joint_positions=q,
        actions=a[:, :actions].astype(np.float32),
        intrinsics=np.tile(np.eye(3), (S, 1, 1, 1)),
        world_to_camera=np.tile(np.eye(4), (S, 1, 1, 1)),
        chains=np.zeros((S, 1, 2, 2), dtype=np.float32),
        chain_visible=np.zeros((S, 1, 2), dtype=bool),
        segments=segments if len(tasks) > 1 else (),
    )


def make_store(root: Path, seeds, play: int = 0, actions: int = J) -> EpisodeStore:
    for i, seed in enumerate(seeds):
        write_episode(root, i, rule_episode(seed, [TASKS[seed % 2]], actions))
    for k in range(play):
        write_episode(root, len(seeds) + k, rule_episode(1000 + k, list(TASKS), actions))
    return EpisodeStore(root)


@pytest.fixture(scope="module")
def train_store(tmp_path_factory) -> EpisodeStore:
    return make_store(tmp_path_factory.mktemp("train"), range(16), play=2)


@pytest.fixture(scope="module")
def fitted(train_store, tmp_path_factory) -> tuple[ImageFreeModel, Path]:
    run = tmp_path_factory.mktemp("run")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # module fixtures run before the per-test one; two threads thrash on a shared machine
    try:
        return fit_image_free(image_free_samples([train_store], HORIZON), CONFIG, TRAINING, run), run
    finally:
        torch.set_num_threads(threads)


def test_the_data_follows_the_segments_and_clamps_the_next_actions_at_the_episode_end(train_store):
    data = image_free_samples(train_store, HORIZON)
    assert data.vocabulary == TASKS  # "play freely" covers no step: every play step has a segment
    assert data.joints.shape == (18 * S, J) and data.actions.shape == (18 * S, HORIZON, J)
    play = 16 * S  # the first play episode: first half one task, second half the other
    assert data.instructions[play : play + S].tolist() == [0] * (S // 2) + [1] * (S // 2)
    actions = train_store.array(0, "actions")
    assert np.array_equal(data.actions[S - 3].numpy(), actions[[S - 3, S - 2, S - 1, S - 1]])
    assert np.array_equal(data.actions[S - 1].numpy(), np.repeat(actions[-1:], HORIZON, axis=0))


def test_the_fitted_model_learns_the_rule_far_better_than_the_mean_action(fitted, train_store, tmp_path):
    model, run = fitted
    held_out = image_free_samples(make_store(tmp_path / "held_out", range(100, 108)), HORIZON)
    train = image_free_samples(train_store, HORIZON)
    ids = torch.tensor([model.instruction_id(held_out.vocabulary[i]) for i in held_out.instructions])
    with torch.no_grad():
        predicted = model(held_out.joints, ids)
    assert predicted.shape == held_out.actions.shape
    l1 = float((predicted - held_out.actions).abs().mean())
    mean_action = train.actions.mean(0)  # the best constant (T, A) in the L2 sense; close to it in L1
    baseline = float((mean_action - held_out.actions).abs().mean())
    print(f"held-out L1 {l1:.4f}, mean-action L1 {baseline:.4f}, ratio {l1 / baseline:.3f}")
    assert l1 < 0.3 * baseline
    with torch.no_grad():  # the instruction matters: the other task's rule is far off
        swapped = float((model(held_out.joints, 1 - ids) - held_out.actions).abs().mean())
    print(f"held-out L1 with the other instruction {swapped:.4f}")
    assert swapped > 5 * l1
    meta = image_free_metadata(run)
    assert meta["vocabulary"] == list(TASKS) and meta["joint_count"] == J and meta["action_size"] == J
    assert meta["config"]["horizon"] == HORIZON and meta["samples"] == 18 * S
    curve = [row["loss"] for row in json.loads((run / "metrics.json").read_text())]  # the trainer's log
    assert len(curve) == TRAINING.steps // TRAINING.log_every and curve[-1] < 0.25 * curve[0]
    assert meta["final_loss"] < 0.25 * curve[0]


def test_save_and_load_round_trip_the_same_seed_gives_the_same_model_and_a_kill_resumes(
    fitted, train_store, tmp_path, monkeypatch
):
    model, run = fitted
    loaded = load_image_free(run)
    q, ids = torch.randn(32, J), torch.randint(0, 2, (32,))
    with torch.no_grad():
        assert torch.equal(model(q, ids), loaded(q, ids))
    assert loaded.vocabulary == TASKS and loaded.config == CONFIG and loaded.normalisation == model.normalisation
    data, quick = image_free_samples(train_store, HORIZON), ImageFreeConfig(horizon=HORIZON, hidden=32, layers=2)
    training = TrainConfig(steps=60, batch_size=64, seed=7, checkpoint_every=20, log_every=10)
    first = fit_image_free(data, quick, training, tmp_path / "a")
    second = fit_image_free(data, quick, training, tmp_path / "b")
    other = fit_image_free(data, quick, TrainConfig(**{**vars(training), "seed": 8}), tmp_path / "c")
    for name, value in first.state_dict().items():
        assert torch.equal(value, second.state_dict()[name]), name
    assert not torch.equal(first.mlp[0].weight, other.mlp[0].weight)
    # killed at step 30 and started again: it resumes from its checkpoint and ends with the same weights
    calls, loss = [], image_free.image_free_loss

    def killed_at_step_30(model, batch):
        calls.append(1)
        if len(calls) > 30:
            raise KeyboardInterrupt  # as a kill would: mid-run, after the checkpoint of step 20
        return loss(model, batch)

    monkeypatch.setattr(image_free, "image_free_loss", killed_at_step_30)
    with pytest.raises(KeyboardInterrupt):
        fit_image_free(data, quick, training, tmp_path / "killed")
    monkeypatch.undo()
    assert not (tmp_path / "killed" / "image_free.json").exists()  # an unfinished fit is no baseline
    resumed = fit_image_free(data, quick, training, tmp_path / "killed")
    for name, value in first.state_dict().items():
        assert torch.equal(value, resumed.state_dict()[name]), name


def test_loading_refuses_a_missing_or_mismatched_save(fitted, tmp_path):
    with pytest.raises(FileNotFoundError, match="no image-free baseline"):
        load_image_free(tmp_path)
    _, run = fitted
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    meta = json.loads((run / "image_free.json").read_text())
    (copy / "image_free.json").write_text(json.dumps(dict(meta, joint_count=J + 1)))
    with pytest.raises(ValueError, match="joint_mean"):  # the weights are not this model's
        load_image_free(copy)
    assert not list(run.glob(".*"))  # no temporary file left behind


class NoImages(dict):
    """An images dict that fails on any read."""

    def _fail(self, *args, **kwargs):
        raise AssertionError("the image-free policy read observation.images")

    __getitem__ = __iter__ = __len__ = __contains__ = get = items = keys = values = _fail


def test_the_policy_acts_in_an_environment_in_chunks_and_never_reads_images(tmp_path):
    env = ToyReach(str(write_robot(tmp_path / "robot")))
    config = ImageFreeConfig(horizon=5, hidden=16, layers=1)
    torch.manual_seed(0)
    model = ImageFreeModel(config, ["fold the goal", "reach the goal"], joint_count=2, action_size=2)
    policy = ImageFreePolicy(model, ExecutionConfig(execute=3))
    assert rollout(env, policy, seed=0, task="reach", max_steps=7).steps == 7
    observation = env.reset(1, "fold")
    policy.reset(observation.instruction)
    chunk = policy.act(observation)
    assert chunk.shape == (3, 2) and chunk.dtype == np.float64 and np.all(np.isfinite(chunk))
    blind = Observation(NoImages(), {}, observation.joint_positions, observation.instruction, 0)
    assert np.array_equal(policy.act(blind), chunk)
    assert np.array_equal(policy.act(Observation({}, {}, observation.joint_positions, "", 0)), chunk)
    full = ImageFreePolicy(model)
    full.reset("reach the goal")
    assert full.act(blind).shape == (5, 2)
    ensembled = ImageFreePolicy(model, ExecutionConfig(ensemble=True, ensemble_decay=0.5))
    ensembled.reset("reach the goal")
    first, second = ensembled.act(blind), ensembled.act(blind)
    predicted = ensembled.predict(blind)
    expected = (predicted[1] + np.exp(-0.5) * predicted[0]) / (1 + np.exp(-0.5))
    assert first.shape == (1, 2) and np.allclose(second[0], expected, atol=1e-6)


def test_clear_errors_for_instructions_joints_and_datasets(tmp_path):
    model = ImageFreeModel(ImageFreeConfig(horizon=3, hidden=8, layers=1), list(TASKS), joint_count=J, action_size=J)
    policy = ImageFreePolicy(model)
    observation = Observation({}, {}, np.zeros(J), TASKS[0], 0)
    with pytest.raises(RuntimeError, match="before reset"):
        policy.act(observation)
    with pytest.raises(ValueError, match=r"unknown instruction 'fly away'.*'open the drawer', 'press the button'"):
        policy.reset("fly away")
    assert model.instruction_id("press that button") == 1  # an unseen phrasing: the most words in common
    assert model.instruction_id("drawer: open it") == 0
    policy.reset(TASKS[1])
    with pytest.raises(ValueError, match=r"joint positions of shape \(3,\); the model was trained on \(4,\)"):
        policy.act(Observation({}, {}, np.zeros(3), TASKS[1], 0))
    with pytest.raises(ValueError, match="execute=4 exceeds the model's horizon T=3"):
        ImageFreePolicy(model, ExecutionConfig(execute=4))
    for bad in ({"horizon": 0}, {"layers": -1}, {"hidden": 2.5}):
        with pytest.raises(ValueError, match=f"ImageFreeConfig.{next(iter(bad))}"):
            ImageFreeConfig(**bad)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="holds no episodes"):
        image_free_samples(EpisodeStore(empty), HORIZON)
    with pytest.raises(ValueError, match="no dataset given"):
        image_free_samples([], HORIZON)
    four, three = make_store(tmp_path / "four", [0]), make_store(tmp_path / "three", [1], actions=3)
    with pytest.raises(ValueError, match=r"action size 3, but episode 0 of .*four has 4 joints and action size 4"):
        image_free_samples([four, three], HORIZON)
    other = tmp_path / "five_joints"
    episode = rule_episode(2, [TASKS[0]])
    write_episode(other, 0, Episode(**{**vars(episode), "joint_positions": np.zeros((S, 5))}))
    with pytest.raises(ValueError, match="has 5 joints"):
        image_free_samples([four, EpisodeStore(other)], HORIZON)
    with pytest.raises(ValueError, match=r"the config's horizon is 3; make them with image_free_samples\(stores, 3\)"):
        fit_image_free(image_free_samples(four, HORIZON), ImageFreeConfig(horizon=3), TRAINING, tmp_path / "run")
    assert not (tmp_path / "run").exists()
