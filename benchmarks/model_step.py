"""VKT training and inference speed on this CPU, at the default and the paper configuration, and the paper's counts.

For each configuration: training samples/s (forward + backward + AdamW step; text features precomputed, as the
frozen text tower allows), inference seconds per image, the loss's share of a training step (the configured backend,
its forward and backward), FLOPs per sample (torch's FlopCounterMode: matmuls and convolutions) and achieved FLOP/s.
The paper configuration runs a randomly initialised CLIP ViT-B/16 built from its config (no weights are fetched),
batch 2. Then total and non-ViT parameter counts at the paper configuration, and their ratios to the paper's 114.8M
and 32.5M (`paper_total_params_ratio`, `paper_non_vit_params_ratio`: ours / the paper's).
Prints one `name: value` line per figure.

    .venv/bin/python benchmarks/model_step.py [--batch 16] [--paper-batch 2] [--views 3] [--steps 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from vkt_model import VisualKinematicsTransformer, VKTConfig, chain_loss, preset, training_loss

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "model"))
from conftest import make_batch  # the tests' synthetic batch factory (polyline chains, real or padded views)

PAPER_TOTAL, PAPER_NON_VIT = 114.8e6, 32.5e6


def show(name: str, value: float | int | str) -> None:
    if isinstance(value, float):
        value = f"{value:.4g}"
    print(f"{name}: {value}", flush=True)


def without_weights(config: VKTConfig) -> VKTConfig:
    """The same architecture, randomly initialised (pretrained=None), LoRA kept as configured."""
    return config.replace(vision=replace(config.vision, pretrained=None), text=replace(config.text, pretrained=None))


def bench(name: str, config: VKTConfig, batch_size: int, views: int, steps: int) -> None:
    torch.manual_seed(0)
    model = VisualKinematicsTransformer(config).train()
    batch = make_batch(config, batch_size=batch_size, views=views, m=config.n_points)
    features = model.encode_text(batch.text_tokens, batch.text_mask)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=3e-4, weight_decay=1e-3)

    def train_step() -> None:
        out = model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
        loss, _ = training_loss(out, batch, config)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    train_step()  # warm-up: allocations, lazy imports
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        train_step()
        times.append(time.perf_counter() - start)
    step = statistics.median(times)
    show(f"{name}_train_samples_per_s", batch_size / step)
    show(f"{name}_train_step_s", step)

    # the loss alone, forward and backward, on predictions of the same shape
    chains = model(batch.images, batch.view_mask, batch.text_mask, text_features=features).chains.detach()
    loss_times = []
    for _ in range(steps):
        leaf = chains.clone().requires_grad_()
        start = time.perf_counter()
        chain_loss(leaf, batch.chains, batch.chain_visible, config.loss).loss.backward()
        loss_times.append(time.perf_counter() - start)
    show(f"{name}_loss_backend", config.loss.backend)
    show(f"{name}_loss_share_of_step", statistics.median(loss_times) / step)

    flops = FlopCounterMode(display=False)
    with flops:
        train_step()
    train_flops = flops.get_total_flops()
    show(f"{name}_train_flops_per_sample", train_flops / batch_size)
    show(f"{name}_train_achieved_flop_per_s", train_flops / step)

    model.eval()
    with torch.no_grad():
        model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
        infer = []
        for _ in range(steps):
            start = time.perf_counter()
            model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
            infer.append(time.perf_counter() - start)
    flops = FlopCounterMode(display=False)
    with flops:  # FlopCounterMode's module tracker fails under no_grad; the forward's FLOPs are the same with grad
        model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
    images = int(batch.view_mask.sum())
    show(f"{name}_inference_s_per_image", statistics.median(infer) / images)
    show(f"{name}_inference_flops_per_image", flops.get_total_flops() / images)


def paper_counts() -> None:
    model = VisualKinematicsTransformer(without_weights(preset("paper")))
    counts = model.parameter_counts()
    for key, value in counts.items():
        show(f"paper_params_{key}", value)
    # ours / the paper's; vkt_model.config._paper's docstring sums the components
    show("paper_total_params_ratio", counts["total"] / PAPER_TOTAL)
    show("paper_non_vit_params_ratio", counts["non_vision"] / PAPER_NON_VIT)
    parts = {
        "dual_attention_blocks": model.blocks,
        "point_head": model.point_head,
        "final_query_to_vision": model.final_query_to_vision,
        "vision_and_text_projections": [model.vision_proj, model.text_proj],
    }
    for key, modules in parts.items():
        modules = modules if isinstance(modules, list) else [modules]
        show(f"paper_params_{key}", sum(p.numel() for m in modules for p in m.parameters()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=16, help="samples per step at the default configuration")
    parser.add_argument("--paper-batch", type=int, default=2)
    parser.add_argument("--views", type=int, default=3, help="views per sample (RLBench's three cameras)")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--paper-steps", type=int, default=2)
    parser.add_argument("--skip-paper", action="store_true")
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads; 0 keeps torch's default")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    show("torch_threads", torch.get_num_threads())
    bench("default", preset("default"), args.batch, args.views, args.steps)
    if not args.skip_paper:
        bench("paper", without_weights(preset("paper")), args.paper_batch, args.views, args.paper_steps)
    paper_counts()


if __name__ == "__main__":
    main()
