"""The Python half of benchmarks/gpu_check.sh (read that file's header first; benchmarks/gpu_confirm.py has the
loader, precision and CLIP cache checks). One subcommand per check:

    bench      the model: training samples/s, peak memory, inference s/image, the loss backends and where they run
    workspace  a tiny synthetic workspace (params.yaml, data/synthetic/, its held-out split) for `vkt pretrain`
    ddp        under torchrun: a DDP step of the real pretraining (vkt_train.pretraining) on 2 ranks, weights compared,
               and an all-reduce of the process group (NCCL with a GPU per rank, else gloo) checked
    kill       start `vkt pretrain` in a workspace and SIGKILL it once a checkpoint of the given step exists
    compare    the final weights of two runs: does the killed and resumed run match the uninterrupted one?

`--mode gpu` (paper size, CUDA) or `--mode cpu` (smoke size, about a minute on 2 cores); the bench autocasts to
bf16 on either. Every figure is printed as a `name: value` line; a failed check exits non-zero.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import time
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
PAPER_SAMPLES_PER_S = 50_000 * 96 / (22 * 3600)  # the paper: 50k steps of batch 96 in about 22 h on 2x A6000
TRAIN_TARGET = 3 * PAPER_SAMPLES_PER_S  # on one H100
INFERENCE_TARGET_S = 5e-3  # per image
PRETRAIN_RUN, DDP_RUN = "resume_check", "ddp_check"


def show(name: str, value: object) -> None:
    if isinstance(value, bool):
        value = str(value).lower()
    elif isinstance(value, float):
        value = f"{value:.4g}"
    print(f"{name}: {value}", flush=True)


def _load(name: str, path: Path):
    """A tests/ helper module under its own name (tests/conftest.py and tests/model/conftest.py share one)."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _timed(fn, device: torch.device, repeats: int) -> float:
    """Median seconds of `fn` over `repeats` calls."""
    times = []
    for _ in range(repeats):
        _sync(device)
        start = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


# ---------------------------------------------------------------------------------------------------------- bench
def bench(args: argparse.Namespace) -> None:
    from vkt_model import LossConfig, VisualKinematicsTransformer, chain_loss, preset, training_loss

    gpu = args.mode == "gpu"
    if gpu and not torch.cuda.is_available():
        raise SystemExit("gpu_check: --mode gpu needs CUDA (torch.cuda.is_available() is False); use --cpu")
    device = torch.device("cuda" if gpu else "cpu")
    name = args.preset or ("paper" if gpu else "smoke")
    config = preset(name)
    config = config.replace(  # randomly initialised towers: no weights are fetched
        vision=replace(config.vision, pretrained=None), text=replace(config.text, pretrained=None)
    )
    batch_size, views = args.batch or (48 if gpu else 4), args.views
    # bf16 autocast on the CPU too (slower there, but the same mixed-precision code path as on the GPU); --fp32 off
    precision = "float32" if args.fp32 else f"bf16 autocast on {device.type}"
    autocast = nullcontext() if args.fp32 else torch.autocast(device.type, dtype=torch.bfloat16)
    show("device", torch.cuda.get_device_name(device) if gpu else f"cpu ({torch.get_num_threads()} threads)")
    show("torch", torch.__version__)
    show("model_preset", name)
    show("model_image_size", config.vision.image_size)
    show("model_views", views)
    show("model_batch", batch_size)
    show("model_precision", precision)

    torch.manual_seed(0)
    model = VisualKinematicsTransformer(config).to(device).train()
    show("model_params_total", model.parameter_counts()["total"])
    make_batch = _load("vkt_model_test_batches", ROOT / "tests" / "model" / "conftest.py").make_batch
    batch = make_batch(config, batch_size=batch_size, views=views, m=config.n_points).to(device)
    with torch.no_grad():
        features = model.encode_text(batch.text_tokens, batch.text_mask)  # frozen: precomputed, as in training
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=3e-4, weight_decay=1e-3)

    def train_step() -> None:
        with autocast:
            out = model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
            loss, _ = training_loss(out, batch, config)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    for _ in range(args.warmup):
        train_step()
    if gpu:
        torch.cuda.reset_peak_memory_stats(device)
    step = _timed(train_step, device, args.steps)
    rate = batch_size / step
    show("train_step_s", step)
    show("train_samples_per_s", rate)
    if gpu:
        show("train_peak_memory_gib", torch.cuda.max_memory_allocated(device) / 2**30)
    else:  # the process's peak resident memory (Linux reports KiB)
        show("train_peak_memory_gib", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20)
    show("train_peak_memory_kind", "cuda max_memory_allocated" if gpu else "cpu max rss")

    model.eval()
    images = int(batch.view_mask.sum())
    one = make_batch(config, batch_size=1, views=1, m=config.n_points).to(device)
    with torch.no_grad():
        one_features = model.encode_text(one.text_tokens, one.text_mask)
    with torch.inference_mode(), autocast:

        def infer() -> None:
            model(batch.images, batch.view_mask, batch.text_mask, text_features=features)

        def infer_one() -> None:
            model(one.images, one.view_mask, one.text_mask, text_features=one_features)

        infer(), infer_one()
        per_image = _timed(infer, device, args.steps) / images
        latency = _timed(infer_one, device, args.steps)
        chains = model(batch.images, batch.view_mask, batch.text_mask, text_features=features).chains.float()
    show("inference_s_per_image", per_image)  # batch x views images per forward
    show("inference_latency_s_one_image", latency)  # batch 1, one view

    # the loss on the device: the configured backend, then each EMD backend; where each one computes
    show("loss_backend", config.loss.backend)
    show("loss_pairs", chains.shape[0] * chains.shape[1] * chains.shape[2])
    where = {
        "sinkhorn": f"{device.type} (geomloss, tensorized)",
        "exact": "cpu (vkt_model.assignment, numba; gather on device)",
    }
    timings = {}
    for backend in ("sinkhorn", "exact"):
        loss_config = LossConfig(**{**config.loss.__dict__, "backend": backend})

        def loss_step(loss_config: LossConfig = loss_config) -> None:
            leaf = chains.clone().requires_grad_()
            chain_loss(leaf, batch.chains, batch.chain_visible, loss_config).loss.backward()

        loss_step()
        timings[backend] = _timed(loss_step, device, args.steps)
        show(f"loss_{backend}_s", timings[backend])
        show(f"loss_{backend}_runs_on", where[backend])
    show("loss_share_of_step", timings[config.loss.backend] / step if config.loss.backend in timings else "n/a")

    show("train_samples_per_s_target", TRAIN_TARGET)
    show("inference_s_per_image_target", INFERENCE_TARGET_S)
    if gpu:
        show("train_target_met", rate >= TRAIN_TARGET)
        show("inference_target_met", per_image <= INFERENCE_TARGET_S)
    else:
        show("train_target_met", "skipped (cpu)")
        show("inference_target_met", "skipped (cpu)")


# ------------------------------------------------------------------------------------------------------ workspace
WORKSPACE_IMAGE_SIZE = 32  # the smoke preset's input size


def workspace_params(mode: str, steps: int) -> dict:
    """The params.yaml of a tiny workspace: the smoke preset trained `steps` steps on data/synthetic/."""
    gpu = mode == "gpu"
    return {
        "profile": "gpu_check",
        "seed": 0,
        "environments": {"synthetic": {"env": "metaworld", "demos_per_task": 1}},  # data/synthetic is written here
        "samples": {"horizon": 4, "stride": 1, "image_size": WORKSPACE_IMAGE_SIZE, "n_points": 16},
        "model": {"preset": "smoke", "loss": {"backend": "sinkhorn" if gpu else "exact"}},
        "pretrain": {
            "train": {
                "steps": steps,
                "batch_size": 8 if gpu else 4,
                "lr": 1e-3,
                "warmup_steps": 5,
                "checkpoint_every": 10,
                "log_every": 10,
                "workers": 0,
            },
            "runs": {
                PRETRAIN_RUN: {"variant": "vkt", "envs": ["synthetic"]},
                DDP_RUN: {"variant": "vkt", "envs": ["synthetic"], "steps": 3},
            },
        },
        "heads": {"train": {}},
        "policies": {},
    }


def workspace(args: argparse.Namespace) -> None:
    """params.yaml, data/synthetic/ and its held-out split data/validation/synthetic/ (synthetic Panda episodes, 3
    views, rendered chains) in each folder given."""
    import yaml

    from vkt_data import write_episode

    episodes = _load("vkt_test_episodes", ROOT / "tests" / "conftest.py").synthetic_episode
    params, size = workspace_params(args.mode, args.steps), WORKSPACE_IMAGE_SIZE
    for folder in args.folders:
        folder = Path(folder)
        data = folder / "data"
        if folder == Path(args.folders[0]):
            for i in range(3):
                write_episode(data / "synthetic", i, episodes(seed=i, steps=12, cameras=3, size=size, n_points=16))
            # the held-out split that pretraining's learning curve measures (prepare's data/validation/<env>)
            write_episode(
                data / "validation" / "synthetic", 0, episodes(seed=3, steps=12, cameras=3, size=size, n_points=16)
            )
            first = data
        else:
            shutil.copytree(first, data)
        (folder / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    show("workspace_episodes", 3)
    show("workspace_image_size", size)


# ------------------------------------------------------------------------------------------------------------ ddp
def ddp(args: argparse.Namespace) -> None:
    """One rank of a torchrun job: the pipeline's pretraining (DDP by vkt_train.distributed) for a few steps."""
    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    backend = "gloo" if not torch.cuda.is_available() else "nccl"
    if torch.cuda.is_available() and torch.cuda.device_count() < world:
        # more ranks than GPUs: vkt_train.distributed maps LOCAL_RANK to a device and chooses NCCL, which refuses
        # two ranks on one GPU. Every rank takes GPU 0 and the group is gloo (it all-reduces CUDA tensors).
        os.environ["LOCAL_RANK"] = "0"
        dist.init_process_group("gloo")
        backend = "gloo (ranks share one GPU)"
    os.chdir(args.workspace)
    import vkt_pipeline.stages.pretrain as stage
    from vkt_pipeline.profiles import load_params
    from vkt_train.distributed import init_distributed

    context = init_distributed()  # torchrun's RANK and WORLD_SIZE; the group above when it is already up
    trained = {}

    def keep(*args, **kwargs):  # the stage's own call of vkt_train's pretrain, its model kept for the comparison
        trained["model"], trained["result"] = backbone(*args, **kwargs)
        return trained["model"], trained["result"]

    backbone, stage.pretrain_backbone = stage.pretrain_backbone, keep
    params = load_params("params.yaml")
    start = time.perf_counter()
    stage.pretrain(params, DDP_RUN)  # the `vkt pretrain` stage itself, in every rank
    seconds = time.perf_counter() - start
    model, result = trained["model"], trained["result"]
    steps = params.runs[DDP_RUN].steps
    flat = torch.cat([p.detach().float().flatten().cpu() for p in model.parameters()])
    fingerprint = torch.stack([flat.double().sum(), flat.double().abs().sum()])
    if dist.get_backend() == "nccl":  # one GPU per rank: NCCL gathers GPU tensors only (gloo: CPU ones)
        fingerprint = fingerprint.to(context.device)
    gathered = [torch.zeros_like(fingerprint) for _ in range(context.world_size)]
    dist.all_gather(gathered, fingerprint)
    in_sync = all(torch.equal(g, gathered[0]) for g in gathered)
    total = torch.tensor([context.rank + 1.0], device=fingerprint.device)  # the group's own all-reduce, checked
    dist.all_reduce(total)
    expected = context.world_size * (context.world_size + 1) / 2
    reduced = float(total) == expected
    if context.main:
        show("ddp_world_size", context.world_size)
        show("ddp_backend", backend)
        show("ddp_device", str(context.device))
        show("ddp_steps", result.steps)
        show("ddp_train_seconds", seconds)
        show("ddp_samples_per_s", result.samples_per_second)
        show("ddp_final_loss", result.final_loss)
        show("ddp_weights_in_sync", in_sync)
        show("allreduce_sum", f"{float(total):g} (expected {expected:g})")
        show(f"{dist.get_backend()}_allreduce", "ok" if reduced else "failed")
        if dist.get_backend() != "nccl":
            gpus = torch.cuda.device_count()
            why = f"{gpus} GPU, NCCL needs one per rank" if torch.cuda.is_available() else "no GPU"
            show("nccl_allreduce", f"skipped ({why}: the ranks all-reduce over gloo)")
    dist.barrier()
    dist.destroy_process_group()
    if not in_sync or not reduced or result.steps != steps:
        sys.exit(1)


# ----------------------------------------------------------------------------------------------------------- kill
def _cli() -> list[str]:
    return [sys.executable, "-m", "vkt_pipeline.cli", "--params", "params.yaml", "pretrain", PRETRAIN_RUN]


def _checkpoints(folder: Path) -> list[int]:
    root = folder / "runs" / "pretrain" / PRETRAIN_RUN / "checkpoints"
    return sorted(int(p.name.split("_")[1]) for p in root.glob("step_*")) if root.is_dir() else []


def kill(args: argparse.Namespace) -> None:
    """`vkt pretrain` in args.workspace, killed (SIGKILL, as an out-of-time job is) once step `args.at` is saved."""
    folder = Path(args.workspace)
    log = (folder / "killed_run.log").open("w")
    process = subprocess.Popen(_cli(), cwd=folder, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + args.timeout
    while process.poll() is None and args.at not in _checkpoints(folder):
        if time.monotonic() > deadline:
            process.kill()
            raise SystemExit(f"gpu_check: no checkpoint of step {args.at} after {args.timeout} s (see {log.name})")
        time.sleep(0.005)
    if process.poll() is None:
        process.send_signal(signal.SIGKILL)
    rc = process.wait()
    saved = _checkpoints(folder)
    show("resume_killed_run_rc", rc)
    if rc == 0 or (saved and saved[-1] >= args.steps):  # it finished before the kill landed: resume from `at`
        for step in saved:
            if step > args.at:
                shutil.rmtree(folder / "runs" / "pretrain" / PRETRAIN_RUN / "checkpoints" / f"step_{step:06d}")
        show("resume_kill_missed", True)
    elif not saved:
        raise SystemExit(f"gpu_check: the killed run left no checkpoint (rc {rc}, see {log.name})")
    show("resume_from_step", _checkpoints(folder)[-1])


# -------------------------------------------------------------------------------------------------------- compare
def compare(args: argparse.Namespace) -> None:
    import json

    from safetensors.torch import load_file

    def final(folder: str) -> tuple[dict[str, torch.Tensor], list[dict]]:
        run = Path(folder) / "runs" / "pretrain" / PRETRAIN_RUN
        steps = _checkpoints(Path(folder))
        if not steps or steps[-1] != args.steps:
            raise SystemExit(f"gpu_check: {run} ended at checkpoints {steps}, not at step {args.steps}")
        weights = load_file(run / "checkpoints" / f"step_{args.steps:06d}" / "model.safetensors")
        return weights, json.loads((run / "metrics.json").read_text())

    def max_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
        if a.keys() != b.keys():
            return float("inf")
        return max(float((a[k].double() - b[k].double()).abs().max()) for k in a)

    (a, rows_a), (b, rows_b) = final(args.uninterrupted), final(args.resumed)
    diff = max_diff(a, b)
    # The CPU is deterministic: the resumed weights must equal the uninterrupted ones to the bit. CUDA's backward
    # kernels (atomic adds) are not, and 50 AdamW steps carry that along, so there a second uninterrupted run
    # measures the noise between two identical runs and the resumed run may differ by up to 3x that.
    tolerance = 0.0
    if args.reference:
        noise = max_diff(a, final(args.reference)[0])
        show("resume_run_to_run_max_abs_weight_diff", noise)
        tolerance = 3 * noise
    show("pretrain_steps", rows_a[-1]["step"])
    show("pretrain_final_loss", rows_a[-1]["loss"])
    show("pretrain_samples_per_s", rows_a[-1]["samples_per_second"])
    show("resume_final_loss", rows_b[-1]["loss"])
    show("resume_max_abs_weight_diff", diff)
    show("resume_tolerance", tolerance)
    show("resume_matches_uninterrupted", diff <= tolerance)
    if not diff <= tolerance:
        sys.exit(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    b = commands.add_parser("bench")
    b.add_argument("--mode", choices=("gpu", "cpu"), required=True)
    b.add_argument("--preset", help="model preset (default: paper on the GPU, smoke on the CPU)")
    b.add_argument("--batch", type=int, default=0, help="samples per step (default: 48 on the GPU, 4 on the CPU)")
    b.add_argument("--views", type=int, default=3)
    b.add_argument("--fp32", action="store_true", help="no bf16 autocast")
    b.add_argument("--warmup", type=int, default=2)
    b.add_argument("--steps", type=int, default=5, help="timed repeats of each figure")
    w = commands.add_parser("workspace")
    w.add_argument("folders", nargs="+")
    w.add_argument("--mode", choices=("gpu", "cpu"), required=True)
    w.add_argument("--steps", type=int, default=50)
    d = commands.add_parser("ddp")
    d.add_argument("workspace")
    k = commands.add_parser("kill")
    k.add_argument("workspace")
    k.add_argument("--at", type=int, default=20, help="kill once the checkpoint of this step exists")
    k.add_argument("--steps", type=int, default=50)
    k.add_argument("--timeout", type=float, default=240)
    c = commands.add_parser("compare")
    c.add_argument("uninterrupted")
    c.add_argument("resumed")
    c.add_argument("--reference", help="a second uninterrupted run: the run-to-run noise (CUDA) is the tolerance")
    c.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    {"bench": bench, "workspace": workspace, "ddp": ddp, "kill": kill, "compare": compare}[args.command](args)


if __name__ == "__main__":
    main()
