"""The paper's figures from our runs: head loss against pretraining steps (A2), average length against head
data fraction (A3), and predicted chains on frames of every environment (Fig. 5; EMD vs Chamfer side by side)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from vkt_chain import PointSet, draw_point_sets, save_png
from vkt_data import EpisodeStore, InstructionTokens
from vkt_pipeline.params import Params
from vkt_pipeline.policies import build_model
from vkt_pipeline.tables import Results
from vkt_pipeline.workspace import data_dir, policy_dir


def _save(figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}")
    figure.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(figure)
    tmp.replace(path)
    return path


def head_loss_curves(params: Params, out: Path) -> Path | None:
    """Fig. A2: the head's behaviour-cloning loss while fitting, one curve per backbone pretraining step."""
    curves = []
    for name, policy in params.policies.items():
        metrics = policy_dir(name) / "metrics.json"
        if params.runs[policy.backbone].variant == "bct" or not metrics.is_file() or policy.data_fraction != 1.0:
            continue
        rows = json.loads(metrics.read_text())
        step = policy.backbone_step or params.runs[policy.backbone].steps or params.pretrain_train.get("steps")
        curves.append((policy.env, step, [r["step"] for r in rows], [r["head_l1"] for r in rows]))
    envs = sorted({c[0] for c in curves if sum(1 for d in curves if d[0] == c[0]) > 1})
    if not envs:
        return None
    figure, axes = plt.subplots(1, len(envs), figsize=(4.5 * len(envs), 3.2), squeeze=False)
    for axis, env in zip(axes[0], envs, strict=True):
        for _, step, x, y in sorted((c for c in curves if c[0] == env), key=lambda c: c[1]):
            axis.plot(x, y, label=f"backbone at step {step}")
        axis.set(title=f"head fitting on {env}", xlabel="head step", ylabel="behaviour-cloning L1")
        axis.legend(fontsize=8)
    return _save(figure, out / "head_loss_vs_pretraining_steps.png")


def length_vs_fraction(results: Results, out: Path) -> Path | None:
    """Fig. A3: Calvin-protocol average length against the fraction of demonstrations the head saw."""
    points = {}
    for r in results.rows:
        if (
            r["env"] == "calvin"
            and r["metric"] == "average_length"
            and r["method"] == "vkt"
            and r["backbone_step"] == ""
        ):
            points.setdefault(float(r["data_fraction"]), []).append(float(r["value"]))
    if len(points) < 2:
        return None
    fractions = sorted(points)
    means = [np.mean(points[f]) for f in fractions]
    stds = [np.std(points[f]) for f in fractions]
    figure, axis = plt.subplots(figsize=(4.5, 3.2))
    axis.errorbar([100 * f for f in fractions], means, yerr=stds, marker="o", capsize=3)
    axis.set(xscale="log", xlabel="head training data (%)", ylabel="average length", title="Calvin protocol")
    return _save(figure, out / "average_length_vs_data_fraction.png")


def chain_overlay(params: Params, name: str, tokens: InstructionTokens) -> np.ndarray | None:
    """A policy's predicted chains (red: current, blue: next step) on a frame of its environment, all views
    side by side; None for BCT, which predicts no chain."""
    policy = params.policies[name]
    store = EpisodeStore(data_dir(policy.env))
    attrs = store.attributes(0)
    step = store.array(0, "actions").shape[0] // 3
    frames = [store.images(0, c, step) for c in attrs["camera_names"]]
    model = build_model(policy_dir(name)).eval()
    size = model.backbone.config.vision.image_size
    images = torch.stack([torch.from_numpy(f).permute(2, 0, 1).float() / 255 for f in frames])
    images = torch.nn.functional.interpolate(images, size=(size, size), mode="bilinear", antialias=True)
    text = tokens(attrs["instruction"])[None]
    views = torch.ones(1, len(frames), dtype=torch.bool)
    _, output = model(images[None], views, text, torch.ones_like(text, dtype=torch.bool))
    if output.chains is None:
        return None
    tiles = []
    for v, frame in enumerate(frames):
        height, width = frame.shape[:2]
        sets = [PointSet.from_normalised(output.chains[0, v, t], width, height) for t in (0, 1)]
        tiles.append(draw_point_sets(frame, sets))
    return np.concatenate(tiles, axis=1)


def predicted_chains(params: Params, out: Path, policies: list[str]) -> list[Path]:
    """Fig. 5: each policy's predicted chains on a frame of its environment."""
    written, tokens = [], InstructionTokens()
    for name in policies:
        overlay = chain_overlay(params, name, tokens)
        if overlay is not None:
            written.append(save_png(overlay, out / f"chains_{name}.png"))
    return written


def emd_vs_chamfer(params: Params, out: Path) -> Path | None:
    """The paper's EMD vs Chamfer figure: chains of a Chamfer-trained backbone (bottom) under those of the EMD
    backbone trained on the same environments (top), on the same frame."""
    tokens = InstructionTokens()
    for name, policy in params.policies.items():
        run = params.runs[policy.backbone]
        if run.loss != "chamfer":
            continue
        twins = [
            n for n, p in params.policies.items()
            if p.env == policy.env and params.runs[p.backbone].envs == run.envs and params.runs[p.backbone].loss is None
            and params.runs[p.backbone].variant == run.variant and params.runs[p.backbone].chain == run.chain
            and p.data_fraction == 1.0 and p.backbone_step is None
        ]  # fmt: skip
        if twins:
            top, bottom = chain_overlay(params, twins[0], tokens), chain_overlay(params, name, tokens)
            return save_png(np.concatenate([top, bottom], axis=0), out / "emd_vs_chamfer.png")
    return None


def openx_relative_precision(records: list[dict], out: Path) -> Path | None:
    """The paper's Open-X figure (right): per dataset, BCT's and VKT's validation L1 and VKT's relative precision."""
    if not records:
        return None
    names = [r["dataset"] for r in records]
    x = np.arange(len(names))
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.2))
    for shift, method in ((-0.2, "bct"), (0.2, "vkt")):
        left.bar(x + shift, [r["l1"][method] for r in records], width=0.4, label=method.upper())
    left.set(xticks=x, xticklabels=names, ylabel="validation action L1", title="full fine-tuning")
    left.legend(fontsize=8)
    signed = [(r["l1"]["bct"] - r["l1"]["vkt"]) / r["l1"]["vkt"] for r in records]
    right.bar(x, signed, color=["tab:green" if s > 0 else "tab:red" for s in signed])
    right.axhline(0, color="black", linewidth=0.8)
    right.set(xticks=x, xticklabels=names, ylabel="(L_bct - L_vkt) / L_vkt", title="relative precision of VKT")
    return _save(figure, out / "openx_relative_precision.png")
