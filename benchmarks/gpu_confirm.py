"""What the first GPU must confirm beside the speed (benchmarks/gpu_check.sh runs it; read that file's header first):

    loader       the real data loader's samples/s at the paper's 224 px layout beside the model's training samples/s
    precision    the chain loss under bf16 autocast against float32 on the device: loss and gradient agree
    clip         (hub off) a tiny CLIP cached by `vkt weights --source` and the model built from its hub id; the
                 paper's CLIP ViT-B/16 too where the repository's weights/ holds it

`--mode gpu` (paper size, CUDA) or `--mode cpu` (toy size). Figures are `name: value` lines; a failed check exits
non-zero.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch
from gpu_check import ROOT, _load, show, workspace_params

PRECISION_MAX_REL_DIFF, PRECISION_MIN_COSINE = 0.01, 0.99  # bf16 autocast against float32
TINY_CLIP = "gpu-check/tiny-clip"  # the hub id the clip check's params.yaml names; cached from a local folder
PAPER_CLIP = "openai/clip-vit-base-patch16"


def _device(mode: str) -> torch.device:
    if mode == "gpu" and not torch.cuda.is_available():
        raise SystemExit("gpu_confirm: --mode gpu needs CUDA (torch.cuda.is_available() is False); use --cpu")
    return torch.device("cuda" if mode == "gpu" else "cpu")


# --------------------------------------------------------------------------------------------------------- loader
def loader(args: argparse.Namespace) -> None:
    """Samples/s of vkt_data's loader with the training profile's workers, at the bench's batch; gpu: the paper's
    layout (224 px, 3 views, T=20, N=100), cpu: the smoke layout. The ratio to the model's rate names the
    bottleneck."""
    from data_loader import paper_samples, samples_per_second

    from vkt_data import ChainSamples, EpisodeStore, InstructionTokens, SampleConfig, write_episode
    from vkt_pipeline.profiles import load_params

    gpu = args.mode == "gpu"
    profile = ROOT / ("experiments/paper.yaml" if gpu else "params.yaml")
    workers = load_params(profile).pretrain_train.workers
    batch = args.batch or (48 if gpu else 4)
    with tempfile.TemporaryDirectory() as root:
        if gpu:
            dataset = paper_samples(root, episodes=6)
        else:
            episodes = _load("vkt_test_episodes", ROOT / "tests" / "conftest.py").synthetic_episode
            for i in range(3):
                write_episode(root, i, episodes(seed=i, steps=12, cameras=3, size=48, n_points=16))
            layout = SampleConfig(horizon=4, stride=1, image_size=32, n_points=16, chain="full")
            dataset = ChainSamples(EpisodeStore(root), layout, InstructionTokens())
        rate = samples_per_second(dataset, workers, args.batches, batch)
    show("loader_layout", f"{dataset.config.image_size} px, T={dataset.config.horizon}, N={dataset.config.n_points}")
    show("loader_workers", f"{workers} ({profile.relative_to(ROOT)} pretrain.train.workers)")
    show("loader_batch", batch)
    show("loader_samples_per_s", rate)
    if args.model_samples_per_s is None:
        show("loader_over_model", "n/a (no model rate: the bench step failed)")
        return
    show("model_train_samples_per_s", args.model_samples_per_s)
    show("loader_over_model", rate / args.model_samples_per_s)
    show("train_bottleneck", "loader" if rate < args.model_samples_per_s else "model")


# ------------------------------------------------------------------------------------------------------ precision
def precision(args: argparse.Namespace) -> None:
    """chain_loss of predictions near chain targets, float32 inputs, with bf16 autocast on and off on the device;
    the relative loss difference and the gradient cosine of each EMD backend, failing past the bounds."""
    from vkt_model import chain_loss, preset

    device = _device(args.mode)
    config = preset("paper" if args.mode == "gpu" else "smoke")
    make_batch = _load("vkt_model_test_batches", ROOT / "tests" / "model" / "conftest.py").make_batch
    batch = make_batch(config, batch_size=args.batch or (48 if args.mode == "gpu" else 4), views=3)
    noise = torch.randn(batch.chains.shape, generator=torch.Generator().manual_seed(1))
    target, visible = batch.chains.to(device), batch.chain_visible.to(device)
    pred = target + 0.1 * noise.to(device)
    show("precision_autocast", f"bf16 on {device.type}")
    show("precision_pairs", pred.shape[0] * pred.shape[1] * pred.shape[2])
    show("precision_bounds", f"loss rel diff <= {PRECISION_MAX_REL_DIFF}, grad cosine >= {PRECISION_MIN_COSINE}")
    failed = []
    for backend in ("sinkhorn", "exact"):
        loss_config = replace(config.loss, backend=backend)
        results = []
        for bf16 in (False, True):
            leaf = pred.clone().requires_grad_()
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                loss = chain_loss(leaf, target, visible, loss_config).loss
            loss.backward()
            results.append((float(loss.detach()), leaf.grad.flatten().double()))
        (loss32, grad32), (loss16, grad16) = results
        rel = abs(loss16 - loss32) / abs(loss32)
        cosine = float(torch.nn.functional.cosine_similarity(grad16, grad32, dim=0))
        show(f"precision_{backend}_loss_rel_diff", rel)
        show(f"precision_{backend}_grad_cosine", cosine)
        if not (rel <= PRECISION_MAX_REL_DIFF and cosine >= PRECISION_MIN_COSINE):
            failed.append(backend)
    show("precision_loss_in_float32", "ok" if not failed else f"failed ({', '.join(failed)})")
    if failed:
        sys.exit(1)


# ----------------------------------------------------------------------------------------------------------- clip
def _matching_weights(tower: torch.nn.Module, source: dict[str, torch.Tensor], prefix: str) -> bool:
    """Does the built tower hold the source CLIP's weights (its keys under `prefix`, every one present and equal)?"""
    state = tower.state_dict()
    keys = [key for key in source if key.startswith(prefix)]
    built = [state.get(key.removeprefix(prefix)) for key in keys]
    return bool(keys) and all(
        b is not None and torch.equal(b.cpu(), source[k]) for b, k in zip(built, keys, strict=True)
    )


def clip(args: argparse.Namespace) -> None:
    """In args.workspace (the cache weights/ is relative to the folder a stage runs in, so the repository's stays
    untouched): a tiny CLIP saved into source/ as a downloaded one is laid out, a params.yaml whose model loads both
    towers from the hub id TINY_CLIP, `vkt weights --source source` to cache it, and the model built from that id."""
    import yaml
    from safetensors.torch import load_file

    from vkt_model import VisualKinematicsTransformer, preset
    from vkt_model.weights import cached_folder
    from vkt_pipeline import cli
    from vkt_pipeline.profiles import load_params

    if os.environ.get("HF_HUB_OFFLINE") != "1":
        raise SystemExit("gpu_confirm clip: run it with HF_HUB_OFFLINE=1 (the model must load with no hub)")
    device = _device(args.mode)
    folder = Path(args.workspace).resolve()
    _load("vkt_test_episodes", ROOT / "tests" / "conftest.py").save_tiny_clip(folder / "source")
    params = workspace_params(args.mode, steps=1)
    params["model"] |= {"vision": {"pretrained": TINY_CLIP}, "text": {"pretrained": TINY_CLIP}}
    (folder / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    show("clip_hub_id", TINY_CLIP)
    os.chdir(folder)
    cli.main(["--params", "params.yaml", "weights", "--source", "source"])
    start = time.perf_counter()
    model = VisualKinematicsTransformer(load_params("params.yaml").model).to(device)
    seconds = time.perf_counter() - start
    source = load_file(folder / "source" / "model.safetensors")  # what was cached: source -> weights/ -> towers
    vision = _matching_weights(model.vision_encoder.clip, source, "vision_model.")
    text = _matching_weights(model.text_encoder.clip, source, "text_model.")
    show("clip_cached_in", cached_folder(TINY_CLIP))
    show("clip_weights_match_source", vision and text)
    show("clip_from_cache", "ok" if vision and text else "failed (the towers do not hold the cached weights)")
    show("clip_from_cache_seconds", seconds)
    if not (vision and text):
        sys.exit(1)
    os.chdir(ROOT)  # the repository's cache, which `vkt weights` fills where the hub is reachable
    if not cached_folder(PAPER_CLIP).is_dir():
        show("clip_paper_from_cache", f"skipped ({cached_folder(PAPER_CLIP)} is not cached: `vkt weights` fills it)")
        return
    start = time.perf_counter()
    paper = VisualKinematicsTransformer(preset("paper")).to(device)
    show("clip_paper_from_cache", "ok")
    show("clip_paper_from_cache_seconds", time.perf_counter() - start)
    show("clip_paper_params_total", paper.parameter_counts()["total"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    loading = commands.add_parser("loader")
    loading.add_argument("--model-samples-per-s", type=float, help="the bench's train_samples_per_s")
    loading.add_argument("--batches", type=int, default=10, help="timed batches")
    precise = commands.add_parser("precision")
    for command in (loading, precise):
        command.add_argument("--batch", type=int, default=0, help="samples per batch (default: 48 gpu, 4 cpu)")
    cached = commands.add_parser("clip")
    cached.add_argument("workspace", help="an empty folder")
    for command in (loading, precise, cached):
        command.add_argument("--mode", choices=("gpu", "cpu"), required=True)
    args = parser.parse_args()
    {"loader": loader, "precision": precision, "clip": clip}[args.command](args)


if __name__ == "__main__":
    main()
