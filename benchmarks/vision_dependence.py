"""Does a task need vision? The scripted expert and the image-free reference on never-demonstrated seeds.

    python benchmarks/vision_dependence.py metaworld --tasks push,pick-place --episodes 20
    python benchmarks/vision_dependence.py metaworld --tasks push --demos 30 --option cameras=[front]
    python benchmarks/vision_dependence.py kuka --tasks cup_into_blue_box
    python benchmarks/vision_dependence.py calvin --episodes 10

What it measures, per environment and task: the success rate of the scripted expert and of the image-free
reference (`vkt_pipeline.stages.image_free`: a policy that sees the robot's joint positions and the instruction,
never an image) on `--episodes` evaluation seeds (`vkt_envs.seeds.EVALUATION`, from params' eval_start_seed), which
no demonstration used. A task "needs vision" (`needs_vision: 1`) when the image-free reference succeeds in at most
15% of the episodes and the expert in at least 90%: the expert shows the task is solvable in the step limit, and
joints plus instruction alone do not solve it, so the object or goal positions (which only the cameras show)
matter. A task the image-free reference solves tells nothing about whether a vision policy looked.

How: through the pipeline's own stages on a parameter set composed from params.yaml (the default profile) and
reduced to the one environment and task, as the positive controls (`vkt_pipeline.control`) compose theirs, but with
no VKT or BCT run: `prepare` records `--demos` expert demonstrations of the task (default: the environment's
demos_per_task in params.yaml; more is allowed, and helps the image-free reference most, so a task that only
passes with few demonstrations is weak evidence), `image_free` fits the reference on them (params' image_free.train,
its steps set by `--image-free-steps`), and the environment's own evaluation protocol (`entry.protocol`: one task
per episode for Meta-World and ALOHA, Kuka's trials) runs the reference (`LoadPolicy`, params' execution) and the
expert (`entry.make_expert`) on the same seeds, at most params' eval_max_steps steps (`--max-steps`). Each task
gets its own work folder (OUT/<task>-<demos>demos: data/, runs/, vision_dependence.json with every episode); a
rerun with the same settings keeps the recorded demonstrations, other settings record them again.

Without `--tasks`, one measurement covers the environment's tasks as params.yaml lists them (all of them when it
lists none), with one reference fitted on all their demonstrations (as the pipeline fits it), labelled by the
environment alone. Calvin is measured so: its demonstrations are play (demos = play episodes of 5 subtasks) and
its protocol runs 5-subtask evaluation sequences (episodes = sequences), whose metric is the mean number of
subtasks completed in a row (0-5), not a success rate; it is printed under its own name
(`calvin image_free_sequence_length`, `calvin expert_sequence_length`) and no needs_vision line is printed for it,
since the thresholds are defined for success rates only.

`--option KEY=VALUE` (a YAML value) overrides one of the environment's options. Neither policy reads an image, so
rendering fewer or no views gives the same numbers faster: `--option cameras=[front]` (Meta-World),
`--option render=false` (Calvin, Kuka: black images). The default renders as params.yaml says.

Prints `name: value` lines on stdout, per measurement LABEL (`ENV/TASK`, or `ENV`): `LABEL image_free_success`,
`LABEL expert_success`, `LABEL needs_vision` (1 or 0), `LABEL demos`, `LABEL episodes`, `LABEL minutes` (record,
a fresh fit and both evaluations); with several tasks in one measurement also each task's rates. Progress goes to
stderr. Evaluation runs in `--workers` processes (default 1: inline, no process start-up).
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import time
from pathlib import Path

import yaml

from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.profiles import load_params, narrowed

log = logging.getLogger("vision_dependence")

IMAGE_FREE_AT_MOST = 0.15  # a task needs vision when the image-free reference succeeds in at most this share
EXPERT_AT_LEAST = 0.90  # ... and the expert in at least this share of the evaluation episodes
METRIC_NAMES = {"success_rate": "success", "average_length": "sequence_length"}  # protocol metric -> line name


def needs_vision(image_free: float, expert: float) -> bool:
    """The thresholds: the image-free reference at most 15% and the expert at least 90% successful."""
    return image_free <= IMAGE_FREE_AT_MOST and expert >= EXPERT_AT_LEAST


def task_params(
    base: Params,
    env: str,
    task: str | None,
    demos: int | None = None,
    episodes: int = 20,
    image_free_steps: int | None = None,
    max_steps: int | None = None,
    workers: int = 1,
    options: dict | None = None,
) -> Params:
    """params.yaml reduced to `env` and `task` (None: the environment's tasks as params list them), with no
    pretraining run and no policy but the image-free reference: `demos` demonstrations per task (None: params'),
    one evaluation run of `episodes` episodes in `workers` processes."""
    if base.image_free is None:
        raise ValueError("params.yaml has no image_free section; the image-free reference needs one")
    settings = {"eval_repeats": 1, "eval_episodes": episodes, "eval_workers": workers, "options": options or {}}
    settings |= {} if task is None else {"tasks": [task]}
    settings |= {} if demos is None else {"demos_per_task": demos}
    settings |= {} if max_steps is None else {"eval_max_steps": max_steps}
    changes = {"environments": {env: settings}}
    if image_free_steps is not None:
        changes["image_free"] = {"train": {"steps": image_free_steps}}
    return narrowed(base, env, changes, f"params.yaml reduced to {env}/{task or 'all tasks'}")


def measure(params: Params, env: str, folder: Path, label: str) -> dict:
    """Record the demonstrations, fit the image-free reference, evaluate it and the expert, inside `folder`;
    the record (also written to folder/vision_dependence.json)."""
    from vkt_core.records import write_record
    from vkt_envs.registry import EnvFactory, environment
    from vkt_pipeline.control import _inside
    from vkt_pipeline.policies import LoadPolicy, replicate_folders
    from vkt_pipeline.stages.image_free import image_free
    from vkt_pipeline.stages.prepare import prepare
    from vkt_pipeline.workspace import policy_dir

    settings = params.environments[env]
    entry = environment(settings.env)
    folder = folder.resolve()
    minutes: dict[str, float] = {}
    with _inside(folder):
        started = time.perf_counter()
        try:  # the demonstrations of an earlier run with the same settings are kept
            recorded = prepare(params, env)
        except ValueError as err:
            if "other settings" not in str(err):
                raise
            log.info("%s: recording again (%s)", label, err)
            recorded = prepare(params, env, fresh=True)
        minutes["record"] = (time.perf_counter() - started) / 60
        started = time.perf_counter()
        shutil.rmtree(policy_dir(f"{IMAGE_FREE}-{env}"), ignore_errors=True)  # fitted afresh on these demos
        image_free(params, env)
        minutes["fit_image_free"] = (time.perf_counter() - started) / 60
        make_env = EnvFactory(settings.env, settings.options)
        tasks = list(settings.tasks) or list(_env_tasks(make_env))
        policies = {
            "image_free": LoadPolicy(
                str(replicate_folders(policy_dir(f"{IMAGE_FREE}-{env}"))[0]), params.execution, params.device
            ),
            "expert": entry.make_expert,
        }
        results = {}
        for name, make_policy in policies.items():
            started = time.perf_counter()
            log.info("%s: evaluating %s on %d episodes", label, name, settings.eval_episodes)
            results[name] = entry.protocol(
                make_env,
                make_policy,
                tasks,
                settings.eval_episodes,
                settings.eval_start_seed,
                settings.eval_workers,
                settings.eval_max_steps,
            )
            minutes[f"evaluate_{name}"] = (time.perf_counter() - started) / 60
    record = {
        "label": label,
        "env": env,
        "tasks": tasks,
        "demos_per_task": settings.demos_per_task,
        "demonstrations": recorded,
        "episodes": settings.eval_episodes,
        "evaluation_seeds": [settings.eval_start_seed, settings.eval_start_seed + settings.eval_episodes - 1],
        "max_steps": settings.eval_max_steps,
        "metric": results["expert"].metric,
        **{name: results[name].value for name in results},
        "per_task": {name: dict(results[name].per_task) for name in results},
        "minutes": minutes,
        "results": {name: result.to_json() for name, result in results.items()},
    }
    if record["metric"] == "success_rate":
        record["needs_vision"] = needs_vision(record["image_free"], record["expert"])
    write_record(folder / "vision_dependence.json", record)
    return record


def _env_tasks(make_env) -> tuple[str, ...]:
    env = make_env()
    try:
        return tuple(env.tasks)
    finally:
        env.close()


def summary_lines(record: dict) -> list[str]:
    """The `name: value` lines of one measurement."""
    label, metric = record["label"], METRIC_NAMES.get(record["metric"], record["metric"])
    lines = [f"{label} {name}_{metric}: {record[name]:.2f}" for name in ("image_free", "expert")]
    if record["metric"] == "success_rate":
        per_task = record["per_task"]
        if len(per_task["expert"]) > 1:
            for task in per_task["expert"]:
                lines += [f"{label}/{task} {name}_{metric}: {per_task[name][task]:.2f}" for name in per_task]
                vision = needs_vision(per_task["image_free"][task], per_task["expert"][task])
                lines.append(f"{label}/{task} needs_vision: {int(vision)}")
        lines.append(f"{label} needs_vision: {int(record['needs_vision'])}")
    lines.append(f"{label} demos: {record['demos_per_task']}")
    lines.append(f"{label} episodes: {record['episodes']}")
    lines.append(f"{label} minutes: {sum(record['minutes'].values()):.1f}")
    return lines


def option(text: str) -> tuple[str, object]:
    """`KEY=VALUE`, the value read as YAML (`cameras=[front]`, `render=false`, `width=32`)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key, yaml.safe_load(value)


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("env", help="an environment of params.yaml")
    parser.add_argument("--tasks", default=None, help="comma-separated, one measurement each (default: one over all)")
    parser.add_argument("--demos", type=int, default=None, help="per task (default: params' demos_per_task)")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes per task (Calvin: sequences)")
    parser.add_argument("--out", type=Path, default=None, help="work folder (default: /tmp/vision_dependence/ENV)")
    parser.add_argument("--image-free-steps", type=int, default=None, help="default: params' image_free.train.steps")
    parser.add_argument("--max-steps", type=int, default=None, help="default: params' eval_max_steps")
    parser.add_argument("--workers", type=int, default=1, help="evaluation worker processes (1: inline)")
    parser.add_argument("--option", type=option, action="append", default=[], help="KEY=VALUE: an env option")
    parser.add_argument("--params", type=Path, default=Path("params.yaml"))
    args = parser.parse_args(argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(name)s: %(message)s")
    base = load_params(args.params)
    out = (args.out or Path("/tmp/vision_dependence") / args.env).resolve()
    tasks = args.tasks.split(",") if args.tasks else [None]
    records = []
    for task in tasks:
        params = task_params(
            base,
            args.env,
            task,
            args.demos,
            args.episodes,
            args.image_free_steps,
            args.max_steps,
            args.workers,
            dict(args.option),
        )
        demos = params.environments[args.env].demos_per_task
        label = f"{args.env}/{task}" if task else args.env
        record = measure(params, args.env, out / f"{task or 'all'}-{demos}demos", label)
        for line in summary_lines(record):
            print(line, flush=True)
        records.append(record)
    return records


if __name__ == "__main__":
    main()
