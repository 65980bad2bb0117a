"""vkt: the pipeline's command line. `dvc repro` calls one subcommand per stage; every one reads params.yaml.

    vkt weights                       copy the pretrained weights params.yaml's model names into weights/, once
    vkt prepare aloha                 record demonstrations into data/aloha/
    vkt import-dataset my_robot       import params.yaml's imports.my_robot (a real dataset): data/imported/my_robot/
    vkt import lerobot SOURCE my_robot --option robot=panda ...   the same without a params entry
    vkt pretrain vkt_general          pretrain a backbone into runs/pretrain/vkt_general/
    vkt fit-head vkt_general-aloha    deploy it: fit the conv head (VKT) into runs/policies/vkt_general-aloha/
    vkt fit-image-free aloha          the image-free baseline: runs/policies/image_free-aloha/
    vkt evaluate vkt_general-aloha    run the environment's protocol: results/eval/<policy>/repeat_<k>.json
    vkt rollout vkt_general-aloha --episodes 20    ad hoc: any policy, seeds and tasks, outside DVC
    vkt aggregate                     results/results.csv from every record
    vkt openx-prepare aloha           annotate an Open-X stand-in with 2D keypoints: data/openx/aloha/
    vkt openx-pretrain                one VKT on every stand-in's keypoint chains: runs/openx/vkt/
    vkt openx-finetune aloha          fine-tune VKT and BCT on its actions: results/openx/aloha.json
    vkt report                        reports/tables/*.tex, reports/figures/*.png, reports/SUMMARY.md
    vkt profile smoke                 install experiments/smoke.yaml as params.yaml (git restores the default)
    vkt overlay vkt_general-aloha     draw a policy's predicted chains on frames of its environment
    vkt sweep --cluster example       submit every stage as Slurm job arrays (slurm/example.yaml, slurm/README.md)
    vkt control metaworld             positive control: one task, BCT / VKT / image-free / expert in closed loop
    vkt chain-check my_robot.yaml     a robot spec's chain over its simulator's render: the share on robot pixels

Heavy libraries (torch, simulators) are imported by the subcommand that needs them, so
`vkt --help` is instant.

Resuming: prepare, import, pretrain, fit-head and evaluate continue from what a killed run of theirs left (finished
episodes, the last checkpoint, finished evaluation repeats) when it was made with the same settings, and refuse work
made with other settings, naming what changed; `--fresh` deletes it and starts again. Under `dvc repro` (DVC sets
DVC_STAGE for the commands it runs; their outputs are persistent, so DVC no longer empties them) such work is
started again instead of refused, and so is a finished stage's, since DVC reruns one only when its code, inputs or
parameters changed: only an interrupted run with the same settings is resumed. A command that DVC runs also ends
when DVC does (Linux: the parent-death signal), so a killed `dvc repro` leaves no stage running.

One run at a time: each of these commands holds the lock of its output folder while it runs (vkt_pipeline.locks), so
a second one on the same folder refuses, naming the first; the lock of a run that died is taken over.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path

# the subcommands with --fresh
RESUMABLE = ("prepare", "import-dataset", "pretrain", "fit-head", "fit-image-free", "evaluate")


def _params(args):
    from vkt_pipeline.profiles import load_params

    return load_params(args.params)


def under_dvc() -> bool:
    """Whether DVC runs this command (`dvc repro` sets DVC_STAGE to the stage's name for every command it runs)."""
    return bool(os.environ.get("DVC_STAGE"))


def _resuming(args) -> dict:
    """The resume options of a stage: --fresh, and under DVC, start again rather than refuse (see above)."""
    return {"fresh": args.fresh, "restart_if_changed": under_dvc()}


def _locked(folder: Path, args, *words: str):
    """The lock of a stage's output folder, held while the stage runs (vkt_pipeline.locks): one run at a time."""
    from vkt_pipeline.locks import output_lock

    return output_lock(folder, " ".join(["vkt", args.command, *words]))


def _weights(args) -> None:
    from vkt_model.weights import cache_weights

    model = _params(args).model
    ids = sorted({s for s in (model.vision.pretrained, model.text.pretrained) if s and not Path(s).is_dir()})
    if args.source is not None and len(ids) != 1:
        raise ValueError(f"--source {args.source}: copies one model, but params.yaml's model names the hub ids {ids}")
    for hub_id in ids:
        print(f"{hub_id}: {cache_weights(hub_id, args.source)}")
    if not ids:
        print("params.yaml's model loads no weights from the hub (none, or local folders): nothing to fetch")


def _prepare(args) -> None:
    from vkt_pipeline.stages.prepare import prepare
    from vkt_pipeline.workspace import data_dir

    with _locked(data_dir(args.env), args, args.env):
        prepare(_params(args), args.env, **_resuming(args))


def _import_dataset(args) -> None:
    from vkt_pipeline.stages.imports import import_named
    from vkt_pipeline.workspace import imported_dir

    with _locked(imported_dir(args.name), args, args.name):
        import_named(_params(args), args.name, **_resuming(args))


def _import(args) -> None:
    import yaml

    from vkt_pipeline.entries import parse_import
    from vkt_pipeline.stages.imports import import_entry
    from vkt_pipeline.workspace import imported_dir

    options = {}
    for option in args.option:
        key, equals, value = option.partition("=")
        if not equals or not key:
            raise ValueError(f"--option {option!r}: expected KEY=VALUE (VALUE in YAML)")
        options[key] = yaml.safe_load(value)
    params = _params(args)
    entry = parse_import(args.name, {"format": args.format, "source": args.source, **options}, params.environments)
    with _locked(imported_dir(args.name), args, args.format, args.source, args.name):
        import_entry(entry, args.name, params.samples.n_points, **_resuming(args))


def _pretrain(args) -> None:
    from vkt_pipeline.stages.pretrain import pretrain
    from vkt_pipeline.workspace import pretrain_dir

    with _locked(pretrain_dir(args.run), args, args.run):
        pretrain(_params(args), args.run, **_resuming(args))


def _fit_head(args) -> None:
    from vkt_pipeline.stages.fit_head import fit_head
    from vkt_pipeline.workspace import policy_dir

    with _locked(policy_dir(args.policy), args, args.policy):
        fit_head(_params(args), args.policy, **_resuming(args))


def _image_free(args) -> None:
    from vkt_pipeline.params import IMAGE_FREE
    from vkt_pipeline.stages.image_free import image_free
    from vkt_pipeline.workspace import policy_dir

    with _locked(policy_dir(f"{IMAGE_FREE}-{args.env}"), args, args.env):
        image_free(_params(args), args.env, **_resuming(args))


def _evaluate(args) -> None:
    from vkt_pipeline.stages.evaluate import evaluate
    from vkt_pipeline.workspace import eval_record

    with _locked(eval_record(args.policy, 0).parent, args, args.policy):
        evaluate(_params(args), args.policy, workers=args.workers, **_resuming(args))


def _openx_prepare(args) -> None:
    from vkt_pipeline.stages.openx import openx_prepare

    openx_prepare(_params(args), args.dataset)


def _openx_pretrain(args) -> None:
    from vkt_pipeline.stages.openx import openx_pretrain

    openx_pretrain(_params(args))


def _openx_finetune(args) -> None:
    from vkt_pipeline.stages.openx import openx_finetune

    openx_finetune(_params(args), args.dataset)


def _rollout(args) -> None:
    from vkt_pipeline.stages.evaluate import ADHOC_START_SEED, evaluate_adhoc

    record = evaluate_adhoc(
        _params(args),
        args.policy,
        env=args.env,
        episodes=args.episodes,
        start_seed=ADHOC_START_SEED if args.start_seed is None else args.start_seed,
        workers=args.workers,
        tasks=args.tasks,
        max_steps=args.max_steps,
        out=args.out,
    )
    print(f"{record['policy']} on {record['env']}: {record['metric']} = {record['value']:.3f}")
    for task, value in record.get("per_task", {}).items():
        print(f"  {task}: {value:.3f}")


def _aggregate(args) -> None:
    from vkt_pipeline.stages.aggregate import aggregate

    aggregate(_params(args))


def _report(args) -> None:
    from vkt_pipeline.stages.report import report

    for path in report(_params(args)):
        logging.getLogger("vkt").info("wrote %s", path)


def _profile(args) -> None:
    from vkt_pipeline.profiles import install_profile

    logging.getLogger("vkt").info("installed %s", install_profile(args.name, Path(args.params).parent))


def _overlay(args) -> None:
    from vkt_pipeline.figures import predicted_chains

    for path in predicted_chains(_params(args), Path(args.out), args.policies):
        logging.getLogger("vkt").info("wrote %s", path)


def _sweep(args) -> None:
    from vkt_pipeline.sweep import sweep

    for line in sweep(args.cluster, args.profile, args.params, args.stages, args.dry_run, run=run_command):
        print(line)


def _plan(args) -> None:
    from vkt_pipeline.plan import plan

    print(plan(args.cluster, args.profile, args.params, args.gpus), end="")


def _control(args) -> None:
    from vkt_pipeline.control import run_control, summary_lines

    record = run_control(args.env, args.out, Path(args.params), args.controls)
    print("\n".join(summary_lines(record)))


def _chain_check(args) -> None:
    from vkt_chain.check import run_check

    print("\n".join(run_check(args.spec, args.camera, args.out, args.points, args.tolerance)))


def parser() -> argparse.ArgumentParser:
    main = argparse.ArgumentParser(
        prog="vkt", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    main.add_argument("--params", default="params.yaml", help="parameter file (default: params.yaml)")
    commands = main.add_subparsers(dest="command", required=True)
    for name, function, argument, text in (
        ("prepare", _prepare, "env", "record an environment's demonstrations"),
        ("import-dataset", _import_dataset, "name", "import a real dataset of params.yaml's imports"),
        ("pretrain", _pretrain, "run", "pretrain one backbone"),
        ("fit-head", _fit_head, "policy", "deploy a backbone on an environment"),
        ("fit-image-free", _image_free, "env", "fit an environment's image-free baseline (joints + instruction)"),
        ("openx-prepare", _openx_prepare, "dataset", "annotate an Open-X stand-in with 2D keypoints"),
        ("openx-finetune", _openx_finetune, "dataset", "fine-tune VKT and BCT on an Open-X stand-in's actions"),
    ):
        command = commands.add_parser(name, help=text)
        command.add_argument(argument)
        command.set_defaults(function=function)
        if name in RESUMABLE:
            _fresh_option(command)
    weights = commands.add_parser(
        "weights", help="fill weights/ with the pretrained weights params.yaml's model names (hub reachable)"
    )
    weights.add_argument("--source", type=Path, help="copy them from this local model folder instead of the hub")
    weights.set_defaults(function=_weights)
    evaluate = commands.add_parser("evaluate", help="evaluate a policy under its environment's protocol")
    evaluate.add_argument("policy")
    evaluate.add_argument("--workers", type=int, default=None, help="worker processes (default: one per usable CPU)")
    _fresh_option(evaluate)
    evaluate.set_defaults(function=_evaluate)
    imported = commands.add_parser(
        "import", help="import a real dataset into data/imported/NAME (docs/your-data.md), without a params entry"
    )
    imported.add_argument("format", help="calvin_dataset, rlbench_dataset, aloha_act, lerobot or keypoints")
    imported.add_argument("source", help="the dataset's folder")
    imported.add_argument("name", help="its name: the folder data/imported/NAME, and a pretrain run's envs entry")
    imported.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the format's importer, VALUE in YAML (robot=panda, 'joint_map={panda_joint1: 0}'): "
        "the keys of a params.yaml imports entry",
    )
    _fresh_option(imported)
    imported.set_defaults(function=_import)
    openx = commands.add_parser("openx-pretrain", help="pretrain one VKT on every Open-X stand-in")
    openx.set_defaults(function=_openx_pretrain)
    adhoc = commands.add_parser("rollout", help="roll out any policy on seeds of your choosing, outside DVC")
    adhoc.add_argument("policy", help="a policy of params.yaml (vkt_general-aloha) or a policy folder")
    adhoc.add_argument("--env", help="environment of params.yaml (default: the policy's own)")
    adhoc.add_argument("--episodes", type=int, default=10, help="episodes per task (default: 10)")
    adhoc.add_argument("--start-seed", type=int, help="seed of the first episode (default: an evaluation seed)")
    adhoc.add_argument("--tasks", nargs="+", help="tasks to run (default: the environment's list)")
    adhoc.add_argument("--max-steps", type=int, help="step limit per episode (default: the environment's)")
    adhoc.add_argument("--workers", type=int, help="worker processes (default: params.yaml's or one per usable CPU)")
    adhoc.add_argument("--out", type=Path, help="also write the record (every episode) as JSON here")
    adhoc.set_defaults(function=_rollout)
    commands.add_parser("aggregate", help="collect every evaluation record").set_defaults(function=_aggregate)
    commands.add_parser("report", help="write the tables, figures and summary").set_defaults(function=_report)
    profile = commands.add_parser("profile", help="install experiments/NAME.yaml as params.yaml")
    profile.add_argument("name")
    profile.set_defaults(function=_profile)
    overlay = commands.add_parser("overlay", help="draw policies' predicted chains on frames")
    overlay.add_argument("policies", nargs="+")
    overlay.add_argument("--out", default="reports/figures")
    overlay.set_defaults(function=_overlay)
    sweep = commands.add_parser("sweep", help="submit the pipeline's stages as Slurm job arrays (submitit)")
    sweep.add_argument("--cluster", required=True, help="cluster profile: slurm/NAME.yaml, or NAME")
    sweep.add_argument("--profile", help="run experiments/NAME.yaml instead of --params")
    sweep.add_argument("--stages", nargs="+", help="submit only these stages (default: all, in dvc.yaml's order)")
    sweep.add_argument("--dry-run", action="store_true", help="print what would be submitted, submit nothing")
    sweep.set_defaults(function=_sweep)
    estimate = commands.add_parser("plan", help="GPU-hours, core-hours, wall time and disk of a profile on a cluster")
    estimate.add_argument("--cluster", required=True, help="cluster profile: slurm/NAME.yaml, or NAME")
    estimate.add_argument("--profile", help="plan experiments/NAME.yaml instead of --params")
    estimate.add_argument("--gpus", type=int, default=8, help="GPUs the sweep shares (default: 8)")
    estimate.set_defaults(function=_plan)
    control = commands.add_parser("control", help="positive control: can a learned policy succeed in closed loop")
    control.add_argument("env")
    control.add_argument("--controls", type=Path, default=Path("controls.yaml"), help="control settings")
    control.add_argument("--out", type=Path, help="work folder (default: controls/ENV)")
    control.set_defaults(function=_control)
    check = commands.add_parser("chain-check", help="hold a robot spec's chain against its simulator's own render")
    check.add_argument("spec", help="a shipped robot's name or a robot spec YAML file")
    check.add_argument("--camera", nargs="+", default=[], help="cameras to check (default: the spec's gallery view)")
    check.add_argument("--out", type=Path, help="picture to write (default: chain-check-ROBOT.png)")
    check.add_argument("--points", type=int, default=100, help="points per chain (N)")
    check.add_argument("--tolerance", type=int, default=1, help="pixels a point may lie off the robot (default: 1)")
    check.set_defaults(function=_chain_check)
    return main


def _fresh_option(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--fresh",
        action="store_true",
        help="delete what an earlier run of this stage left (finished or not) and start again; without it, work "
        "made with the same settings is resumed and work made with other settings refused",
    )


def end_with_parent() -> None:
    """Linux: have the kernel send this process SIGTERM when its parent ends (PR_SET_PDEATHSIG), so a stage
    command does not outlive a killed `dvc repro`, and end now if the parent is already gone. dvc.yaml's commands
    are `exec vkt ...`, so the parent is DVC itself, not the shell it starts. Only under DVC: elsewhere the parent
    may rightly end first (a shell that started `nohup vkt ... &` and logged out)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, signal.SIGTERM, 0, 0, 0) != 0:  # 1: PR_SET_PDEATHSIG
            return
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the signal was asked for: none will come
        os.kill(os.getpid(), signal.SIGTERM)


def run_command(argv: list[str]) -> None:
    """One `vkt` command line in this process, its errors propagating: what each task of `vkt sweep` runs
    (submitit records the trace and the job fails)."""
    args = parser().parse_args(argv)
    args.function(args)


def main(argv: list[str] | None = None) -> None:
    if under_dvc():
        end_with_parent()
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # not its "No OpenGL_accelerate module" on every import
    try:
        args.function(args)
    # the user's mistake (settings, names, files: ParamsError, CorruptDataset, JSON records are ValueErrors) or what
    # the run met (a missing, unreadable or full file: OSError; a diverged training: FloatingPointError): one line
    # naming the command, no traceback. Anything else (KeyError, TypeError, ...) is a bug: its traceback shows.
    except (ValueError, OSError, FloatingPointError) as err:
        logging.getLogger("vkt").error("vkt %s: %s", args.command, " ".join(_message(err).split()))
        sys.exit(2)


def _message(err: Exception) -> str:
    """What went wrong, in words: a folder the command makes or writes in that is a file is named as such (not
    "[Errno 17] File exists", "[Errno 20] Not a directory")."""
    if isinstance(err, FileExistsError | NotADirectoryError) and err.filename is not None:
        found = next((p for p in (Path(err.filename), *Path(err.filename).parents) if p.is_file()), None)
        if found is not None:
            return f"expected a folder, found a file: {found}"
    return str(err) or type(err).__name__


if __name__ == "__main__":
    main()
