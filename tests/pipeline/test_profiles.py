"""Profiles: one home per value. experiments/default.yaml is the default, params.yaml its installed copy; the other
profiles hold only what they change of it; policy names agree with the values they state; `dvc exp` works on the
installed default."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from vkt_pipeline.params import OVERRIDES, Params, ParamsError
from vkt_pipeline.profiles import install_profile, load_params, merge_profile, read_profile, render_profile

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENTS = ROOT / "experiments"
OVERRIDING = sorted(p for p in EXPERIMENTS.glob("*.yaml") if OVERRIDES in yaml.safe_load(p.read_text()))


def experiments_copy(root: Path) -> Path:
    shutil.copytree(EXPERIMENTS, root / "experiments")
    return root


def test_params_yaml_is_the_installed_default():
    assert (ROOT / "params.yaml").read_text() == render_profile("default", ROOT), (
        "params.yaml is not what `vkt profile default` writes: edit the default in experiments/default.yaml, "
        "then run `vkt profile default`"
    )
    assert OVERRIDES not in yaml.safe_load((EXPERIMENTS / "default.yaml").read_text())  # the one complete profile


@pytest.mark.parametrize("path", OVERRIDING, ids=lambda p: p.stem)
def test_a_profile_holds_only_what_it_changes_of_the_profile_it_overrides(path):
    changes = yaml.safe_load(path.read_text())
    assert changes["profile"] == path.stem
    default = read_profile(EXPERIMENTS / f"{changes[OVERRIDES]}.yaml")

    def repeated(change, base, where):
        if isinstance(change, dict) and isinstance(base, dict):
            return [r for k, v in change.items() if k in base for r in repeated(v, base[k], f"{where}.{k}")]
        return [where] if change == base and type(change) is type(base) else []

    copies = [r for k, v in changes.items() if k in default for r in repeated(v, default[k], k)]
    assert not copies, f"{path.name} repeats the values of the profile it overrides at {copies}: leave them out"
    params = load_params(path)
    assert params.profile == path.stem and params.raw == read_profile(path) and OVERRIDES not in params.raw


def test_a_run_and_a_policy_added_to_the_default_are_in_every_profile(tmp_path):
    root = experiments_copy(tmp_path)
    default = yaml.safe_load((root / "experiments" / "default.yaml").read_text())
    # on ALOHA, which every profile has (paper-calvin puts calvin_d where the others have calvin)
    default["pretrain"]["runs"]["vkt_new"] = {"variant": "vkt", "envs": ["aloha"]}
    default["policies"]["vkt_new-aloha"] = {"backbone": "vkt_new", "env": "aloha"}
    (root / "experiments" / "default.yaml").write_text(yaml.safe_dump(default, sort_keys=False))
    for name in ("default", *(p.stem for p in OVERRIDING)):
        params = load_params(root / "experiments" / f"{name}.yaml")
        assert params.runs["vkt_new"].envs == ("aloha",) and params.policies["vkt_new-aloha"].backbone == "vkt_new"


def test_merging_merges_mappings_replaces_other_values_and_deletes_with_null():
    base = {"a": {"x": 1, "y": [1, 2], "z": {"deep": 1}}, "b": "keep", "c": {"gone": 1}}
    changes = {"a": {"y": [3], "z": {"more": 2}, "x": None}, "c": None, "d": {"new": True}, "b": {"now": "a map"}}
    merged = merge_profile(base, changes)
    assert merged == {"a": {"y": [3], "z": {"deep": 1, "more": 2}}, "b": {"now": "a map"}, "d": {"new": True}}
    assert base["a"]["x"] == 1 and "c" in base  # neither input is changed
    with pytest.raises(ParamsError, match=r"params policies\.vkt_typo: null deletes a key, but the profile"):
        merge_profile({"policies": {"vkt_general-aloha": {}}}, {"policies": {"vkt_typo": None}})


def test_resolving_a_profile_refuses_what_it_cannot_resolve(tmp_path):
    root = experiments_copy(tmp_path)
    write = lambda name, raw: (root / "experiments" / f"{name}.yaml").write_text(yaml.safe_dump(raw))  # noqa: E731
    write("loop_a", {OVERRIDES: "loop_b", "profile": "loop_a"})
    write("loop_b", {OVERRIDES: "loop_a", "profile": "loop_b"})
    cycle = r"loop_b\.yaml: overrides 'loop_a' makes a cycle \(.*loop_a\.yaml -> .*loop_b\.yaml -> .*loop_a\.yaml\)"
    with pytest.raises(ParamsError, match=cycle):
        load_params(root / "experiments" / "loop_a.yaml")
    write("nameless", {OVERRIDES: "default", "seed": 1})
    with pytest.raises(ParamsError, match=r"nameless\.yaml profile: expected the profile's own name"):
        load_params(root / "experiments" / "nameless.yaml")
    write("mine", {OVERRIDES: "default", "profile": "smoke", "seed": 1})  # its results would be labelled smoke
    with pytest.raises(ParamsError, match=r"mine\.yaml profile: expected the profile's own name 'mine'.*got 'smoke'"):
        load_params(root / "experiments" / "mine.yaml")
    write("default", {**yaml.safe_load((EXPERIMENTS / "default.yaml").read_text()), "profile": "smoke"})
    with pytest.raises(ParamsError, match=r"default\.yaml profile: expected the profile's own name 'default'"):
        install_profile("default", root)
    write("default", yaml.safe_load((EXPERIMENTS / "default.yaml").read_text()))
    (root / "params.yaml").write_text((EXPERIMENTS / "default.yaml").read_text())
    write("outside", {OVERRIDES: "../params", "profile": "outside"})  # merged onto whatever params.yaml holds
    with pytest.raises(ParamsError, match=r"outside\.yaml overrides: expected the name of a profile beside it in "):
        load_params(root / "experiments" / "outside.yaml")
    write("orphan", {OVERRIDES: "defualt", "profile": "orphan"})
    with pytest.raises(FileNotFoundError, match=r"overrides 'defualt', but there is no .*defualt\.yaml"):
        load_params(root / "experiments" / "orphan.yaml")
    write("typo", {OVERRIDES: "default", "profile": "typo", "policies": {"vkt_typo-aloha": None}})
    with pytest.raises(ParamsError, match=r"typo\.yaml: params policies\.vkt_typo-aloha: null deletes a key"):
        load_params(root / "experiments" / "typo.yaml")
    (root / "params.yaml").write_text((EXPERIMENTS / "smoke.yaml").read_text())  # a profile's changes, uninstalled
    with pytest.raises(ParamsError, match=r"DVC reads params\.yaml as it is, so it cannot override a profile"):
        load_params(root / "params.yaml")
    with pytest.raises(ParamsError, match=r"params overrides: 'default' makes this a profile of changes"):
        Params.parse(yaml.safe_load((EXPERIMENTS / "smoke.yaml").read_text()))


def test_installing_writes_the_resolved_profile_and_the_default_restores_it(tmp_path):
    root = experiments_copy(tmp_path)
    for path in OVERRIDING:
        install_profile(path.stem, root)
        installed = yaml.safe_load((root / "params.yaml").read_text())
        assert OVERRIDES not in installed  # complete: what DVC reads, and the profile's parameters again
        assert replace(Params.parse(installed), raw={}) == replace(load_params(path), raw={})
        header = (root / "params.yaml").read_text().splitlines()[0]
        assert f"`vkt profile {path.stem}`" in header and f"{path.name} merged onto " in header
        assert header.endswith("onto experiments/default.yaml.")
    install_profile("default", root)
    assert (root / "params.yaml").read_text() == (ROOT / "params.yaml").read_text()
    with pytest.raises(
        FileNotFoundError,
        match=r"no profile 'papr'.*profiles: \['default', 'paper', 'paper-calvin', 'paper-replicates', 'smoke'\]",
    ):
        install_profile("papr", root)


def test_policy_names_agree_with_the_values_they_state():
    default = read_profile(EXPERIMENTS / "default.yaml")
    policy = default["policies"]["vkt_specialized-calvin-step100"]
    for step in (200, None):  # None: the key deleted, the last step
        raw = merge_profile(default, {"policies": {"vkt_specialized-calvin-step100": {"backbone_step": step}}})
        message = r"policies\.vkt_specialized-calvin-step100\.backbone_step: the name .* says step 100, but "
        with pytest.raises(ParamsError, match=message + rf"backbone_step is {step}$"):
            Params.parse(raw)
    raw = merge_profile(default, {"policies": {"vkt_specialized-calvin-data25": {"data_fraction": 0.5}}})
    message = r"calvin-data25\.data_fraction: the name .* says 25% of the data \(0\.25\), but data_fraction is 0\.5"
    with pytest.raises(ParamsError, match=message):
        Params.parse(raw)
    raw = merge_profile(default, {"pretrain": {"train": {"keep_steps": [200]}}})  # step 100 is no longer kept
    with pytest.raises(ParamsError, match=r"step100\.backbone_step: expected a step whose checkpoint run .* keeps"):
        Params.parse(raw)
    last = dict(policy, backbone_step=300)  # the last step is always kept, whatever the name
    assert Params.parse(merge_profile(default, {"policies": {"vkt_calvin-last": last}})).policies["vkt_calvin-last"]


def test_seeds_train_a_run_once_per_seed_and_fit_its_policies_on_each():
    default = read_profile(EXPERIMENTS / "default.yaml")
    assert default["pretrain"]["runs"]["vkt_general"]["seeds"] == [0, 1] and "vkt_general-seed1" not in default
    params = Params.parse(default)
    assert params.training_seed("vkt_general") == 0 and params.training_seed("vkt_general-seed1") == 1
    replicate = params.policies["vkt_general-aloha-seed1"]
    assert replicate.backbone == "vkt_general-seed1" and replicate.env == "aloha"
    assert "vkt_specialized-calvin-data25-seed1" not in params.policies  # its own seeds: [0] narrows them
    names = list(params.runs)  # the replicates after the runs written, in their order, as params.yaml lists them
    assert names[-8:] == [f"{run}-seed1" for run in names[:8]]
    assert {run for run in params.runs if params.training_seed(run) == 1} == set(names[-8:])
    assert load_params(ROOT / "params.yaml").runs == params.runs  # the installed default holds the expansion


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"pretrain": {"runs": {"vkt_general": {"seeds": [0, 0]}}}}, r"vkt_general\.seeds: expected a list of dis"),
        ({"pretrain": {"runs": {"vkt_general": {"seeds": [], "seed": 3}}}}, r"vkt_general\.seeds: expected a list"),
        ({"pretrain": {"runs": {"vkt_general": {"seed": 3}}}}, r"vkt_general\.seed: expected no seed beside seeds"),
        ({"policies": {"vkt_general-aloha": {"seeds": [0, 2]}}}, r"vkt_general-aloha\.seeds: expected some of its "
         r"backbone's seeds \[0, 1\]"),
        ({"policies": {"vkt_general-aloha": {"seeds": [1]}}}, r"the backbone's first seed 0 first"),
        ({"policies": {"vkt_specialized-kuka": {"seeds": [0]}}}, r"kuka\.seeds: expected none: its backbone "
         r"'vkt_specialized_kuka' has no seeds"),
        ({"pretrain": {"runs": {"vkt_general-seed1": {"variant": "vkt", "envs": ["aloha"]}}}},
         r"pretrain\.runs\.vkt_general-seed1: a replicate seeds derives has this name already"),
    ],
)  # fmt: skip
def test_a_seeds_axis_that_cannot_be_expanded_is_named(change, message):
    with pytest.raises(ParamsError, match=message):
        Params.parse(merge_profile(read_profile(EXPERIMENTS / "default.yaml"), change))


def test_replicate_names_agree_with_their_training_seed():
    default = read_profile(ROOT / "params.yaml")  # replicates spelt out as runs of their own, as DVC reads them
    raw = merge_profile(default, {"pretrain": {"runs": {"vkt_general-seed1": {"seed": 2}}}})
    message = r"pretrain\.runs\.vkt_general-seed1\.seed: the name says seed 1, but the run trains with seed 2"
    with pytest.raises(ParamsError, match=message):
        Params.parse(raw)
    raw = merge_profile(default, {"pretrain": {"runs": {"vkt_general-seed1": {"seed": None}}}})  # the profile's: 0
    with pytest.raises(ParamsError, match=r"says seed 1, but the run trains with seed 0 \(the profile seed\)"):
        Params.parse(raw)
    raw = merge_profile(default, {"policies": {"vkt_general-aloha-seed1": {"backbone": "vkt_general"}}})
    message = r"policies\.vkt_general-aloha-seed1\.backbone: the name .* says seed 1, but its backbone 'vkt_general'"
    with pytest.raises(ParamsError, match=message + " trains with seed 0"):
        Params.parse(raw)


def _repository_copy(folder: Path) -> Path:
    """The working tree's versions of the repository's files that git tracks or would (not the ignored ones)."""
    listed = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        capture_output=True,
        text=True,
    )
    if listed.returncode != 0:
        pytest.skip(f"not a git checkout: {listed.stderr.strip()}")
    for name in filter(None, listed.stdout.split("\0")):
        source = ROOT / name
        if source.is_file():  # a tracked file deleted in the working tree is not copied
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, folder / name)
    return folder


@pytest.mark.slow
@pytest.mark.sim
def test_dvc_exp_runs_an_experiment_of_the_default_profile_and_shows_it(tmp_path):
    """`dvc exp run --set-param` on the installed default (a stage's params of it, one cheap stage) and `dvc exp
    show`, in a committed git copy of the repository."""
    repo = _repository_copy(tmp_path / "repo")
    env = {k: v for k, v in os.environ.items() if not k.startswith("DVC_")}
    env |= {
        "PATH": f"{Path(sys.executable).parent}:{env['PATH']}",
        "PYTHONPATH": os.pathsep.join(sorted(str(p) for p in (repo / "packages").glob("*/src"))),
        "OMP_NUM_THREADS": "1",
        "DVC_NO_ANALYTICS": "1",
        "DVC_SITE_CACHE_DIR": str(tmp_path / "dvc-site"),
        **{f"GIT_{who}_{what}": value for who in ("AUTHOR", "COMMITTER") for what, value in
           (("NAME", "vkt test"), ("EMAIL", "vkt@example.invalid"))},
    }  # fmt: skip

    def run(*command: str) -> str:
        done = subprocess.run(command, cwd=repo, env=env, capture_output=True, text=True)
        assert done.returncode == 0, f"{' '.join(command)} failed:\n{(done.stdout + done.stderr)[-6000:]}"
        return done.stdout

    run("git", "init", "-q")
    run("git", "add", "-A")
    run("git", "commit", "-q", "-m", "the repository")
    baseline = run("git", "rev-parse", "HEAD").strip()
    changes = ["seed=3", "environments.kuka.demos_per_task=1", "environments.kuka.tasks=[cup_into_blue_box]"]
    run("dvc", "exp", "run", *(f"--set-param={c}" for c in changes), "prepare@kuka")
    assert (repo / "data" / "kuka" / "prepare.json").is_file()  # the stage ran, and its outputs are applied
    shown = json.loads(run("dvc", "exp", "show", "--json"))
    (base,) = [entry for entry in shown if entry["rev"] == baseline]
    assert base["data"]["params"]["params.yaml"]["data"]["seed"] == 0
    experiments = [rev for exp in base.get("experiments") or [] for rev in exp["revs"]]
    assert len(experiments) == 1, experiments
    params = experiments[0]["data"]["params"]["params.yaml"]["data"]
    assert params["seed"] == 3 and params["profile"] == "default"
    assert params["environments"]["kuka"]["demos_per_task"] == 1
    assert params["environments"]["kuka"]["tasks"] == ["cup_into_blue_box"]
