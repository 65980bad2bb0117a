"""The image-free baseline through the pipeline (fit, evaluate, aggregate) and `vkt rollout`, on the toy planar arm:
without an image the baseline solves the task whose goal is fixed and fails the one whose goal it cannot see."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_data.store import write_episode
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_envs.seeds import VALIDATION
from vkt_pipeline.cli import main
from vkt_pipeline.params import Params
from vkt_pipeline.results_csv import Results
from vkt_pipeline.stages.aggregate import aggregate
from vkt_pipeline.stages.evaluate import evaluate, evaluate_adhoc
from vkt_pipeline.stages.image_free import image_free


@pytest.fixture
def toy_workspace(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = register_toy(monkeypatch, tmp_path / "robot")()
    for index, episode in record_tasks(env, expert_rollout(GoalExpert), env.tasks, 6, seed=0, n_points=20):
        write_episode(Path("data/toy"), index, episode)
    for index, episode in record_tasks(
        env, expert_rollout(GoalExpert), env.tasks, 1, seed=0, n_points=20, seeds=VALIDATION
    ):
        write_episode(Path("data/validation/toy"), index, episode)  # the held-out split
    raw = toy_params(
        {"eval_repeats": 2, "eval_episodes": 8, "eval_workers": 1},
        execution={"execute": 2},
        image_free={
            "model": {"hidden": 64, "layers": 2},
            "train": {"steps": 600, "batch_size": 64, "lr": 0.003, "warmup_steps": 0, "grad_clip": None},
        },
    )
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    return Params.parse(raw)


def test_image_free_baseline_solves_what_needs_no_vision_and_no_more(toy_workspace):
    params = toy_workspace
    assert params.image_free_policies == {"image_free-toy": "toy"}
    image_free(params, "toy")
    records = evaluate(params, "image_free-toy")
    assert [r["repeat"] for r in records] == [0, 1] and all(len(r["episodes"]) == 16 for r in records)
    for record in records:  # "fold" has one goal for every seed; "reach" draws its goal, which only the image shows
        assert record["per_task"]["fold"] >= 0.75 and record["per_task"]["reach"] <= 0.25, record["per_task"]
    with pytest.raises(FileNotFoundError, match="vkt-toy"):  # the VKT policy was never fitted
        aggregate(params)
    params = Params.parse({**params.raw, "policies": {}})
    assert aggregate(params) == 2 * 3 + 3  # 2 runs x (headline + 2 tasks), held-out action L1 (env + 2 tasks)
    rows = Results(Path("results/results.csv")).rows
    assert {r["method"] for r in rows} == {"image_free"} and {r["env"] for r in rows} == {"toy"}


def test_vkt_rollout_runs_any_policy_on_chosen_seeds(toy_workspace, capsys, tmp_path):
    params = toy_workspace
    image_free(params, "toy")
    out = tmp_path / "adhoc.json"
    record = evaluate_adhoc(params, "image_free-toy", episodes=3, start_seed=77, tasks=["fold"], out=out)
    assert [e["seed"] for e in record["episodes"]] == [77, 78, 79] and list(record["per_task"]) == ["fold"]
    assert json.loads(out.read_text())["value"] == record["value"]
    same = evaluate_adhoc(params, "runs/policies/image_free-toy", episodes=3, start_seed=77, tasks=["fold"])
    assert same["episodes"] == record["episodes"]  # a folder or a name: the same policy, the same seeds
    main(["rollout", "image_free-toy", "--episodes", "2", "--tasks", "reach", "fold"])
    printed = capsys.readouterr().out
    assert "image_free-toy on toy: success_rate = " in printed and "  fold: " in printed
    with pytest.raises(ValueError, match=r"toy: unknown tasks \['swim'\]"):
        evaluate_adhoc(params, "image_free-toy", tasks=["swim"])
    with pytest.raises(FileNotFoundError, match="no policy 'nothing'"):
        evaluate_adhoc(params, "nothing")


def test_image_free_replicates_are_one_fit_per_seed_pooled_by_training_seed(toy_workspace):
    from vkt_pipeline.results_csv import image_free as image_free_rows

    raw = {**toy_workspace.raw, "policies": {}}
    raw["environments"] = {"toy": {**raw["environments"]["toy"], "eval_repeats": 1, "eval_episodes": 4}}
    raw["image_free"] = {**raw["image_free"], "seeds": [0, 3]}
    params = Params.parse(raw)
    assert params.replicates("image_free-toy") == (0, 3)
    image_free(params, "toy")
    folder = Path("runs/policies/image_free-toy")
    assert json.loads((folder / "policy.json").read_text())["replicates"] == [0, 3]
    weights = [json.loads((folder / f"seed_{s}" / "image_free.json").read_text()) for s in (0, 3)]
    assert weights[0]["final_loss"] != weights[1]["final_loss"]  # two fits, not one copied
    records = evaluate(params, "image_free-toy")
    assert [(r["repeat"], r["train_seed"]) for r in records] == [(0, 0), (1, 3)]
    assert records[0]["start_seed"] == records[1]["start_seed"]  # each replicate on the same evaluation seeds
    aggregate(params)
    results = Results(Path("results/results.csv"))
    assert sorted(results.values(image_free_rows, "success_rate")) == ["0", "3"]
    assert results.summary(image_free_rows, "success_rate").seeds == 2
    evaluated = [r for r in results.episode_rows if r["metric"] == "success_rate"]
    held_out = [r for r in results.episode_rows if r["metric"] == "held_out_action_l1"]
    assert len(evaluated) == 2 * 2 * 4 and len(held_out) == 2 * 2  # per seed: 2 held-out episodes (one a task)
    assert results.summary(image_free_rows, "held_out_action_l1").seeds == 2
    image_free(Params.parse({**raw, "image_free": {**raw["image_free"], "seeds": [3]}}), "toy")
    assert sorted(p.name for p in folder.glob("seed_*")) == ["seed_3"]  # a seed no longer listed is removed
    with pytest.raises(ValueError, match=r"image_free\.seeds: expected a list of distinct integers >= 0"):
        Params.parse({**raw, "image_free": {**raw["image_free"], "seeds": [1, 1]}})


def test_a_run_stopped_midway_resumes_after_its_finished_episodes_to_the_same_record(toy_workspace, monkeypatch):
    """A repeat writes its finished episodes as it goes (repeat_<k>.partial.pkl); an evaluate stopped in the middle of a
    run (Ctrl-C here; SIGTERM's SystemExit alike) goes on from them to the records of an uninterrupted one, bytes
    and all; other settings throw the episodes away with the runs."""
    from vkt_envs import evaluation

    params = toy_workspace
    image_free(params, "toy")
    folder = Path("results/eval/image_free-toy")
    evaluate(params, "image_free-toy")
    uninterrupted = {p.name: p.read_bytes() for p in folder.glob("repeat_*.json")}
    assert sorted(uninterrupted) == ["repeat_0.json", "repeat_1.json"]
    rollout, played = evaluation.rollout_job, []

    def stopping_at(n: int):
        def episode(env, policy, seed, *job):
            if len(played) == n:
                raise KeyboardInterrupt
            played.append(seed)
            return rollout(env, policy, seed, *job)

        return episode

    monkeypatch.setattr(evaluation, "rollout_job", stopping_at(16 + 5))  # run 1's sixth episode of 16
    with pytest.raises(KeyboardInterrupt):
        evaluate(params, "image_free-toy", fresh=True)
    assert (folder / "repeat_0.json").read_bytes() == uninterrupted["repeat_0.json"]
    assert not (folder / "repeat_1.json").exists()
    assert len(pickle.loads((folder / "repeat_1.partial.pkl").read_bytes())["results"]) == 5
    played.clear()
    monkeypatch.setattr(evaluation, "rollout_job", stopping_at(10**6))
    evaluate(params, "image_free-toy")
    assert len(played) == 16 - 5  # only the episodes the repeat lacked
    assert {p.name: p.read_bytes() for p in folder.glob("repeat_*.json")} == uninterrupted
    files = ["evaluate.json", "held_out.json", "repeat_0.json", "repeat_1.json"]
    assert sorted(p.name for p in folder.iterdir()) == files

    played.clear()
    monkeypatch.setattr(evaluation, "rollout_job", stopping_at(5))
    with pytest.raises(KeyboardInterrupt):
        evaluate(params, "image_free-toy", fresh=True)
    assert (folder / "repeat_0.partial.pkl").is_file()
    played.clear()
    monkeypatch.setattr(evaluation, "rollout_job", stopping_at(10**6))
    changed = Params.parse({**params.raw, "execution": {"execute": 1}})
    evaluate(changed, "image_free-toy", restart_if_changed=True)  # other settings: every episode again
    assert len(played) == 2 * 16 and not list(folder.glob("*.partial.pkl"))
