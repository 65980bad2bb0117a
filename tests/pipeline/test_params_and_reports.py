"""Parameters and profiles, statistics, aggregation rows and tables, and the instant CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from vkt_model.config import preset
from vkt_pipeline.params import Params, ParamsError
from vkt_pipeline.profiles import install_profile, load_params, read_profile
from vkt_pipeline.stages import pretrain as pretrain_stage
from vkt_pipeline.stages.aggregate import aggregate, policy_columns, record_rows
from vkt_pipeline.statistics import difference, summarize
from vkt_pipeline.workspace import RESULTS_CSV, eval_record, held_out_record, pretrain_dir

ROOT = Path(__file__).resolve().parents[2]
PROFILES = [ROOT / "params.yaml", *sorted((ROOT / "experiments").glob("*.yaml"))]


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.name)
def test_every_profile_validates(path):
    params = load_params(path)
    assert set(params.runs) and set(params.policies)
    for policy in params.policies.values():
        assert policy.env in params.runs[policy.backbone].envs


def test_profiles_run_the_same_stages_up_to_their_figure_variants_and_replicates():
    default, paper = load_params(ROOT / "params.yaml"), load_params(ROOT / "experiments" / "paper.yaml")
    replicates = {run for run in default.runs if default.training_seed(run) != default.seed}
    assert replicates and set(default.runs) - replicates == set(paper.runs)
    assert set(default.environments) == set(paper.environments)
    assert paper.raw["model"] == {"preset": "paper"} and paper.model == preset("paper")  # its own sizes
    assert len(paper.environments["metaworld"].tasks) == 17


def test_the_paper_profile_trains_one_seed_per_cell_and_its_replicates_are_the_defaults():
    default, paper = load_params(ROOT / "params.yaml"), load_params(ROOT / "experiments" / "paper.yaml")
    assert {paper.training_seed(run) for run in paper.runs} == {paper.seed}  # as the paper reports
    assert {s for p in [*paper.policies, *paper.image_free_policies] for s in paper.replicates(p)} == {paper.seed}
    assert paper.image_free_seeds == (paper.seed,)
    replicates = {run for run in default.runs if default.training_seed(run) != default.seed}
    with_replicates = load_params(ROOT / "experiments" / "paper-replicates.yaml")
    assert set(with_replicates.runs) - set(paper.runs) == replicates  # the default's replicates, as it has them
    assert all(with_replicates.runs[run] == default.runs[run] for run in replicates)
    added = set(with_replicates.policies) - set(paper.policies)
    assert added == {p for p in default.policies if default.replicates(p) != (default.seed,)}
    assert all(with_replicates.policies[p] == default.policies[p] for p in added)
    assert with_replicates.image_free_seeds == default.image_free_seeds


def test_ablations_evaluate_fewer_runs_than_table_1s_cells_and_the_paper_all():
    default, paper = load_params(ROOT / "params.yaml"), load_params(ROOT / "experiments" / "paper.yaml")
    assert default.eval_repeats("vkt_general-metaworld") == default.environments["metaworld"].eval_repeats == 2
    assert default.eval_repeats("vkt_single_view-metaworld") == 1  # its own eval_repeats
    assert default.eval_repeats("image_free-calvin") == 2
    assert paper.eval_repeats("vkt_single_view-metaworld") == paper.environments["metaworld"].eval_repeats == 5
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["policies"]["vkt_chamfer-metaworld"]["eval_repeats"] = 0
    with pytest.raises(
        ParamsError, match=r"policies\.vkt_chamfer-metaworld\.eval_repeats: expected a positive integer"
    ):
        Params.parse(raw)


def test_errors_name_the_field():
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["pretrain"]["runs"]["vkt_general"]["envs"] = ["aloha", "rlbench"]
    with pytest.raises(ParamsError, match=r"pretrain\.runs\.vkt_general\.envs: expected names from environments"):
        Params.parse(raw)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["environments"]["aloha"]["demos"] = 3
    with pytest.raises(ParamsError, match=r"environments\.aloha\.demos: no such field; did you mean 'demos_per_task'"):
        Params.parse(raw)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["policies"]["vkt_general-aloha"]["env"] = "kuka"
    with pytest.raises(ParamsError, match=r"policies\.vkt_general-aloha\.env: expected an environment backbone"):
        Params.parse(raw)


def test_forecast_targets_augmentation_and_mixing_are_per_environment():
    paper = load_params(ROOT / "experiments" / "paper.yaml")
    assert paper.targets == {"aloha": "stride", "metaworld": "keyframes", "calvin": "subtask", "kuka": "stride"}
    assert set(paper.augment) == {"kuka"} and paper.mix_weights == dict.fromkeys(paper.environments, 1.0)
    default = load_params(ROOT / "params.yaml")
    assert set(default.targets.values()) == {"stride"}
    assert default.runs["vkt_specialized_metaworld_targets"].targets == "keyframes"
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["samples"]["targets"] = {"metaworld": "keyframe"}
    with pytest.raises(ParamsError, match=r"samples\.targets\.metaworld: expected one of \('stride', 'keyframes'"):
        Params.parse(raw)
    raw["samples"]["targets"] = {"rlbench": "keyframes"}
    with pytest.raises(ParamsError, match=r"samples\.targets: expected environments of"):
        Params.parse(raw)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["pretrain"]["mix_weights"] = {"calvin": 0}
    with pytest.raises(ParamsError, match=r"pretrain\.mix_weights\.calvin: expected a number > 0"):
        Params.parse(raw)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["pretrain"]["augmentation"] = {}
    with pytest.raises(ParamsError, match=r"pretrain\.augmentation: no such field; did you mean 'augment'"):
        Params.parse(raw)
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["augment"] = {"degrees": 5}  # the old global section: refused, pointing at its new home
    with pytest.raises(ParamsError, match=r"augment: expected no section \(it is per environment: pretrain\.augment"):
        Params.parse(raw)


def test_a_general_run_draws_its_environments_by_their_mix_weights(tmp_path, monkeypatch, make_episode):
    """pretrain hands the mixture each environment's weight (1 unless listed); only the listed one augments."""
    from vkt_data.store import write_episode
    from vkt_pipeline.stages import pretrain as stage

    monkeypatch.chdir(tmp_path)
    raw = read_profile(ROOT / "experiments" / "smoke.yaml")
    raw["pretrain"] |= {"mix_weights": {"aloha": 3.0}, "augment": {"calvin": {"degrees": 5.0}}}
    params = Params.parse(raw)
    for env in ("aloha", "metaworld", "calvin"):
        write_episode(Path("data") / env, 0, make_episode(env=env))
        write_episode(Path("data") / "validation" / env, 0, make_episode(env=env))  # its learning curve's
    seen = {}
    monkeypatch.setattr(stage, "pretrain_backbone", lambda config, samples, probabilities, *a, **k: seen.update(
        probabilities=probabilities, augment=[s.augment is not None for s in samples]))  # fmt: skip
    stage.pretrain(params, "vkt_general")
    assert seen == {"probabilities": [3.0, 1.0, 1.0], "augment": [False, False, True]}


def test_forecast_targets_table_sets_the_profiles_targets_against_the_runs_override(tmp_path):
    from vkt_pipeline.latex import render
    from vkt_pipeline.results_csv import Results
    from vkt_pipeline.stages.aggregate import COLUMNS
    from vkt_pipeline.tables import table_forecast_targets

    rows = []
    for index, (targets, value) in enumerate([("", 0.2), ("", 0.4), ("keyframes", 0.6), ("keyframes", 0.8)]):
        base = dict.fromkeys(COLUMNS, "") | {
            "method": "vkt",
            "variant": "vkt",
            "agent": "specialized",
            "env": "metaworld",
        }
        rows.append(base | {"chain": "full", "loss": "exact", "data_fraction": 1.0, "targets": targets, "repeat": index,
                            "metric": "success_rate", "value": value})  # fmt: skip
    with open(tmp_path / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    table = render(table_forecast_targets(Results(tmp_path / "results.csv"), "stride"))
    assert "stride (samples.targets) & 30.0 $\\pm$ 14.1" in table
    assert "keyframes (the run's targets) & 70.0 $\\pm$ 14.1" in table


def test_install_profile_installs_a_validated_profile(tmp_path):
    (tmp_path / "experiments").mkdir()
    for name in ("default", "smoke"):  # smoke overrides the default
        (tmp_path / "experiments" / f"{name}.yaml").write_text((ROOT / "experiments" / f"{name}.yaml").read_text())
    install_profile("smoke", tmp_path)
    assert load_params(tmp_path / "params.yaml").profile == "smoke"
    with pytest.raises(FileNotFoundError, match=r"no profile 'papr'.*profiles: \['default', 'smoke'\]"):
        install_profile("papr", tmp_path)
    (tmp_path / "experiments" / "bad.yaml").write_text("overrides: default\nprofile: bad\nseed: '1'\n")
    with pytest.raises(ParamsError, match=r"params seed: expected an integer, got '1'"):
        install_profile("bad", tmp_path)  # refused, and params.yaml kept
    assert load_params(tmp_path / "params.yaml").profile == "smoke"


def test_bootstrap_interval_brackets_the_mean():
    s = summarize([0.2, 0.4, 0.6, 0.8, 0.5])
    assert s.mean == pytest.approx(0.5) and s.std == pytest.approx(np.std([0.2, 0.4, 0.6, 0.8, 0.5], ddof=1))
    assert s.low < s.mean < s.high and s.repeats == 5
    assert summarize([0.3]).latex(scale=100) == "30.0" and summarize([]).latex() == "--"


def test_the_interval_carries_training_variance_and_a_gap_excludes_zero_only_when_resolved():
    seeds = {0: [0.1, 0.1, 0.1], 1: [0.9, 0.9, 0.9]}  # two training seeds that disagree, each evaluation exact
    nested, pooled = summarize(seeds), summarize([0.1, 0.1, 0.1, 0.9, 0.9, 0.9])
    assert nested.mean == pytest.approx(0.5) and (nested.seeds, nested.repeats) == (2, 6) and pooled.seeds == 1
    assert (nested.low, nested.high) == pytest.approx((0.1, 0.9))  # one seed drawn twice is as likely as both
    assert nested.high - nested.low > pooled.high - pooled.low  # repeats alone hide the training variance
    unequal = summarize({0: [0.2], 1: [0.4, 0.4, 0.4]})  # each seed weighs the same, whatever its repeats
    assert unequal.mean == pytest.approx(0.3) and unequal.repeats == 4
    apart = difference({0: [0.8, 0.9], 1: [0.85, 0.9]}, {0: [0.1, 0.2], 1: [0.15, 0.1]})
    assert apart.mean == pytest.approx(0.725) and apart.excludes_zero and apart.low > 0.5
    mixed = difference(seeds, {0: [0.5, 0.5, 0.5]})
    assert mixed.mean == pytest.approx(0.0) and not mixed.excludes_zero
    assert difference([], [0.5]) is None


def test_the_interval_resamples_episodes_where_the_records_give_them():
    # one seed, 3 repeats of 4 episodes, 2 successes in each: the repeats agree (0.5, 0.5, 0.5), so resampling
    # repeats gives a zero-width interval, though 12 episodes say far less than that
    repeats, episodes = [0.5, 0.5, 0.5], {0: [1, 1, 0, 0] * 3}
    by_repeats, by_episodes = summarize(repeats), summarize({0: repeats}, episodes)
    assert by_episodes.mean == by_repeats.mean == pytest.approx(0.5)
    assert by_episodes.std == by_repeats.std == 0 and (by_episodes.repeats, by_episodes.seeds) == (
        3,
        1,
    )  # the paper's ±
    assert (by_repeats.low, by_repeats.high) == (0.5, 0.5)
    draws = np.random.default_rng(0).binomial(12, 0.5, size=100_000) / 12  # the binomial spread of 12 episodes
    assert (by_episodes.low, by_episodes.high) == pytest.approx(tuple(np.quantile(draws, [0.025, 0.975])), abs=0.09)


def test_aggregate_writes_every_episode_under_its_headline_metric():
    from vkt_pipeline.stages.aggregate import episode_rows

    columns = {"policy": "p", "train_seed": 0}
    tasks = {"repeat": 1, "metric": "success_rate", "value": 0.5, "episodes": [
        {"seed": 7, "success": True, "task": "push"}, {"seed": 8, "success": False, "task": "reach"}]}  # fmt: skip
    assert [(r["task"], r["value"], r["repeat"]) for r in episode_rows(tasks, columns)] == [
        ("push", 1.0, 1),
        ("reach", 0.0, 1),
    ]
    sequences = {
        "repeat": 0,
        "metric": "average_length",
        "value": 3.0,
        "episodes": [
            {"seed": 3, "successes": [True, False], "length": 1},
            {"seed": 4, "successes": [True] * 5, "length": 5},
        ],
    }
    assert [(r["metric"], r["task"], r["value"]) for r in episode_rows(sequences, columns)] == [
        ("average_length", "", 1),
        ("average_length", "", 5),
    ]


def test_cells_say_how_many_training_seeds_they_hold(tmp_path):
    from vkt_pipeline.latex import ONE_SEED, render
    from vkt_pipeline.results_csv import Results
    from vkt_pipeline.stages.aggregate import COLUMNS
    from vkt_pipeline.summary import comparisons
    from vkt_pipeline.tables import table_1

    rows = []
    for policy, method, seeds in (
        ("vkt_specialized-metaworld", "vkt", (0, 1)),
        ("bct_specialized-metaworld", "bct", (0,)),
    ):
        for seed in seeds:
            for repeat, value in enumerate((0.8, 0.9) if method == "vkt" else (0.1, 0.2)):
                rows.append(dict.fromkeys(COLUMNS, "") | {
                    "policy": policy, "method": method, "variant": method, "agent": "specialized", "chain": "full",
                    "loss": "exact", "data_fraction": 1.0, "train_seed": seed, "env": "metaworld", "repeat": repeat,
                    "metric": "success_rate", "value": value + 0.02 * seed,
                })  # fmt: skip
    with open(tmp_path / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    results = Results(tmp_path / "results.csv")
    table = render(
        table_1(results, yaml.safe_load((ROOT / "packages/pipeline/src/vkt_pipeline/paper_results.yaml").read_text()))
    )
    vkt_row = next(line for line in table.splitlines() if line.startswith(" & VKT"))
    bct_row = next(line for line in table.splitlines() if line.startswith("specialized & BCT"))
    assert "86.0 $\\pm$ 5.9 &" in vkt_row and ONE_SEED not in vkt_row  # the mean of the seeds' means: 85 and 87
    assert f"15.0 $\\pm$ 7.1{ONE_SEED}" in bct_row and f"{ONE_SEED}: one training seed" in table
    gap = next(line for line in comparisons(results) if line.startswith("| VKT vs BCT (specialized) | rlbench"))
    assert "| +71.0 |" in gap and gap.endswith("| VKT | yes |")


def test_a_summary_cell_of_one_run_shows_no_spread():
    from vkt_pipeline.statistics import summarize
    from vkt_pipeline.summary import _cells

    one = summarize([0.1], episodes={0: [0.0] * 9 + [1.0]})
    assert _cells(one, 1.0, 2) == ["0.10", "[0.00, 0.30] (one seed)", "1 × 1"]
    two = summarize({0: [0.1], 1: [0.3]})
    assert _cells(two, 100.0, 1)[0] == "20.0 ± 14.1"


def test_a_run_trained_from_another_seed_is_a_replicate_of_its_cell():
    raw = read_profile(ROOT / "params.yaml")  # the default's Table 1 runs each have a -seed1 replicate
    params = Params.parse(raw)
    assert params.training_seed("vkt_specialized_metaworld-seed1") == 1
    assert params.training_seed("vkt_specialized_metaworld") == params.seed == 0
    replicate, first = (policy_columns(params, f"vkt_specialized-metaworld{s}") for s in ("-seed1", ""))
    assert replicate.pop("train_seed") == 1 and first.pop("train_seed") == params.seed
    assert {k: v for k, v in replicate.items() if k != "policy"} == {k: v for k, v in first.items() if k != "policy"}
    raw["pretrain"]["runs"]["vkt_specialized_metaworld-seed1"]["seed"] = -1
    with pytest.raises(
        ParamsError, match=r"pretrain.runs.vkt_specialized_metaworld-seed1.seed: expected null or an integer >= 0"
    ):
        Params.parse(raw)


def test_calvin_and_kuka_records_become_rows():
    calvin = {"repeat": 0, "metric": "average_length", "value": 1.5, "success_at_length": [0.8, 0.5, 0.2, 0.0, 0.0],
              "per_task": {"open_drawer": 0.9}, "episodes": []}  # fmt: skip
    rows = record_rows(calvin, {"policy": "p"})
    assert [(r["metric"], r["task"], r["value"]) for r in rows] == [
        ("average_length", "", 1.5), ("success_rate", "open_drawer", 0.9), ("success_step_1", "", 0.8),
        ("success_step_2", "", 0.5), ("success_step_3", "", 0.2), ("success_step_4", "", 0.0),
        ("success_step_5", "", 0.0),
    ]  # fmt: skip
    groups = {"cup": {"successes": 3, "trials": 4}}
    kuka = record_rows({"repeat": 0, "metric": "success_rate", "value": 0.5, "groups": groups, "episodes": []}, {})
    assert kuka[-1] == {"repeat": 0, "metric": "success_rate", "task": "cup", "value": 0.75}
    with pytest.raises(ValueError, match=r"groups\.cup: expected 0 <= successes <= trials, got 5 of 4"):
        record_rows({"repeat": 0, "metric": "success_rate", "value": 0.5, "episodes": [],
                     "groups": {"cup": {"successes": 5, "trials": 4}}}, {})  # fmt: skip
    with pytest.raises(ValueError, match=r"episodes: missing; an evaluation record has 'episodes'"):
        record_rows({"repeat": 0, "metric": "success_rate", "value": 0.5}, {})


def write_pretrain_record(run: str, step: int, **model) -> None:
    """The checkpoint.json of pretraining run `run`'s checkpoint `step`, as the trainer writes it (no weights): the
    train config and the run's record, whose "model" is the VKTConfig it trained (the smoke preset with `model`)."""
    folder = pretrain_dir(run) / "checkpoints" / f"step_{step:06d}"
    folder.mkdir(parents=True)
    config = {"train": {"steps": step}, "model": asdict(preset("smoke", **model)), "run": run}
    (folder / "checkpoint.json").write_text(json.dumps({"step": step, "config": config}))


def test_the_loss_column_says_what_each_backbone_trained_with(tmp_path, monkeypatch):
    (tmp_path / "default").mkdir()
    monkeypatch.chdir(tmp_path / "default")
    params = load_params(ROOT / "params.yaml")  # its model.loss.backend is "exact"
    write_pretrain_record("vkt_general", 300, variant="vkt", loss={"backend": "sinkhorn"})  # the record, not params
    write_pretrain_record("vkt_general_chamfer", 300, variant="vkt", loss={"backend": "chamfer"})
    write_pretrain_record("bct_general", 300, variant="bct", action_dims=(14, 4, 7, 7))  # its point loss is unused
    write_pretrain_record("vkt_specialized_calvin", 100, variant="vkt", loss={"backend": "pot"})
    write_pretrain_record("vkt_specialized_calvin", 300, variant="vkt", loss={"backend": "sinkhorn"})
    for name in [*params.policies, *params.image_free_policies]:
        repeats = params.eval_repeats(name)
        for index, seed in enumerate(s for s in params.replicates(name) for _ in range(repeats)):  # as evaluate does
            record = {"repeat": index, "train_seed": seed, "metric": "success_rate", "value": 0.5, "episodes": []}
            eval_record(name, index).parent.mkdir(parents=True, exist_ok=True)
            eval_record(name, index).write_text(json.dumps(record))
        replicates = [{"train_seed": seed, "episodes": []} for seed in params.replicates(name)]
        held_out_record(name).write_text(json.dumps({"replicates": replicates}))
    aggregate(params)
    with RESULTS_CSV.open() as f:
        loss = {row["policy"]: row["loss"] for row in csv.DictReader(f)}
    assert loss["vkt_general-aloha"] == loss["vkt_general-calvin"] == "sinkhorn"
    assert loss["vkt_chamfer-metaworld"] == "chamfer"
    assert loss["bct_general-aloha"] == "l1 (actions)"  # BCT regresses actions: no point loss
    assert loss["bct_specialized-kuka"] == "l1 (actions)"  # no record on disk: from params, BCT all the same
    assert loss["vkt_specialized-calvin-step100"] == "pot" and loss["vkt_specialized-calvin"] == "sinkhorn"
    assert loss["vkt_specialized-aloha"] == "exact"  # no record: params.yaml's model.loss.backend
    assert loss["image_free-calvin"] == ""
    (tmp_path / "paper").mkdir()
    monkeypatch.chdir(tmp_path / "paper")  # no records: resolved from params as `pretrain` resolves them
    paper = load_params(ROOT / "experiments" / "paper.yaml")  # the paper preset trains with Sinkhorn
    assert policy_columns(paper, "vkt_general-aloha")["loss"] == preset("paper").loss.backend == "sinkhorn"
    assert policy_columns(paper, "vkt_chamfer-metaworld")["loss"] == "chamfer"
    assert policy_columns(paper, "bct_general-aloha")["loss"] == "l1 (actions)"


def test_vkt_help_imports_no_heavy_module():
    out = subprocess.run(
        [sys.executable, "-m", "vkt_pipeline.cli", "--help"], capture_output=True, text=True, check=True
    )
    assert "vkt prepare aloha" in out.stdout
    modules = subprocess.run(
        [sys.executable, "-c", "import sys, vkt_pipeline.cli; print('torch' in sys.modules)"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert modules.stdout.strip() == "False"  # heavy imports wait for the subcommand that needs them


def test_the_vision_towers_input_size_has_one_home_samples_image_size():
    """The images are resized to samples.image_size before the tower: the tower's size follows it and cannot be
    set a second time (a mismatch used to surface only as a shape error in training)."""
    from vkt_pipeline.stages.pretrain import model_config

    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["samples"]["image_size"] = 64
    params = Params.parse(raw)

    class Samples:  # what model_config reads of the datasets
        config = type("C", (), {"horizon": 8, "n_points": 32, "image_size": 64})()

    assert model_config(params, params.runs["vkt_general"], [Samples()]).vision.image_size == 64
    raw["model"]["vision"]["image_size"] = 48
    with pytest.raises(ParamsError, match=r"model\.vision\.image_size: expected no value \(samples\.image_size"):
        Params.parse(raw)


def test_a_run_that_learns_actions_gets_no_augmentation_that_moves_the_image(monkeypatch):
    """The Kuka's 2D augmentation moves the image and its chains; BCT's targets (3D poses) it would not move."""
    paper = replace(load_params(ROOT / "experiments" / "paper.yaml"), device="cpu")  # no GPU here; no network runs
    augmentation = pretrain_stage.augmentation
    chains = augmentation(paper, "kuka")
    assert chains is not None and chains.config.degrees > 0  # VKT learns chains: the paper's augmentation
    assert augmentation(paper, "kuka", learns_actions=True) is None  # its colour jitter is off: nothing is left
    assert augmentation(paper, "metaworld", learns_actions=True) is None  # not augmented at all
    asked = {}

    def datasets(params, envs, seed, **options):
        asked[envs] = options["learns_actions"]
        raise StopIteration  # the samples are all this test needs of the stage

    monkeypatch.setattr(pretrain_stage, "datasets", datasets)
    for run in ("bct_specialized_kuka", "vkt_specialized_kuka"):
        with pytest.raises(StopIteration):
            pretrain_stage.pretrain(paper, run)
        assert asked.pop(("kuka",)) is (run == "bct_specialized_kuka")
