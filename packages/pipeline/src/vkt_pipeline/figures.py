"""The paper's figures from our runs: head loss against pretraining steps (A2), average length against head
data fraction (A3), and predicted chains on frames of every environment (Fig. 5; EMD vs Chamfer side by side);
and ours: learning curves, training loss and held-out error against steps, per environment."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from vkt_chain import PointSet
from vkt_core.atomic_files import atomic_path
from vkt_core.records import read_rows
from vkt_data import EpisodeStore, InstructionTokens
from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, curve
from vkt_pipeline.params import Params
from vkt_pipeline.policies import build_model
from vkt_pipeline.results_csv import Results
from vkt_pipeline.workspace import data_dir, policy_dir, pretrain_dir


def _save(figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(figure)
    return path


def head_loss_curves(params: Params, out: Path) -> Path | None:
    """Fig. A2: the head's behaviour-cloning loss against its backbone's pretraining step, one line per backbone
    (named by its run; a line has a point per kept snapshot the profile fits a head on). The loss is the mean
    over the last tenth of the head's fitting steps (single batches are noisy)."""
    points: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for name, policy in params.policies.items():
        metrics = policy_dir(name) / "metrics.json"
        if params.runs[policy.backbone].variant == "bct" or not metrics.is_file() or policy.data_fraction != 1.0:
            continue
        losses = [r["head_l1"] for r in read_rows(metrics)]
        step = policy.backbone_step or params.runs[policy.backbone].steps or params.pretrain_train.steps
        tail = losses[-max(1, len(losses) // 10) :]
        points.setdefault((policy.env, policy.backbone), []).append((int(step), float(np.mean(tail))))
    envs = sorted({env for (env, _), line in points.items() if len(line) > 1})  # where a backbone has snapshots
    if not envs:
        return None  # no backbone with two snapshots: nothing to plot against the pretraining step
    figure, axes = plt.subplots(1, len(envs), figsize=(4.5 * len(envs), 3.2), squeeze=False)
    for axis, env in zip(axes[0], envs, strict=True):
        for (_, backbone), line in sorted((k, v) for k, v in points.items() if k[0] == env):
            steps, losses = zip(*sorted(line), strict=True)
            axis.plot(steps, losses, marker="o", label=backbone)
        axis.set(title=f"head fitting on {env}", xlabel="backbone pretraining step", ylabel="head L1 (last tenth)")
        axis.legend(fontsize=7)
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


@dataclass(frozen=True)
class Overlay:
    """A policy's forecast on one recorded frame of each view: what `draw_overlays` plots."""

    title: str
    frames: list[np.ndarray]  # per view (H, W, 3) uint8, as recorded
    predicted: list[list[PointSet]]  # per view: the forecast chains at steps 0 and T-1
    recorded: list[PointSet]  # per view: the chain recorded at the frame's step


def chain_overlay(params: Params, name: str, tokens: InstructionTokens) -> Overlay | None:
    """A policy's forecast chains on a frame of its environment (a third into its first demonstration), beside the
    chain recorded there; None for BCT, which predicts no chain."""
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
    with torch.no_grad():
        _, output = model(images[None], views, torch.ones_like(text, dtype=torch.bool), text)
    if output.chains is None:
        return None
    chains = torch.from_numpy(store.array(0, "chains")[step]).float()  # (C, N, 2) pixels
    seen = torch.from_numpy(store.array(0, "chain_visible")[step])
    predicted, recorded = [], []
    for v, frame in enumerate(frames):
        height, width = frame.shape[:2]
        last = output.chains.shape[2] - 1
        predicted.append([PointSet.from_normalised(output.chains[0, v, t], width, height) for t in (0, last)])
        recorded.append(PointSet(chains[v], seen[v], width, height))
    return Overlay(name, frames, predicted, recorded)


def draw_overlays(overlays: list[Overlay], path: Path) -> Path:
    """One row per overlay, one panel per view, the frame scaled up for display (nearest pixels): the recorded
    chain (green), the forecast of the current step (red) and of the last forecast step (blue), with a legend."""
    views = max(len(o.frames) for o in overlays)
    figure, axes = plt.subplots(len(overlays), views, figsize=(3.2 * views, 3.4 * len(overlays)), squeeze=False)
    styles = [("recorded chain", "tab:green", 18), ("forecast, current step", "tab:red", 8),
              ("forecast, last step", "tab:blue", 8)]  # fmt: skip
    for row, overlay in zip(axes, overlays, strict=True):
        for v, axis in enumerate(row):
            axis.axis("off")
            if v >= len(overlay.frames):
                continue
            axis.imshow(overlay.frames[v], interpolation="nearest")
            sets = [overlay.recorded[v], *overlay.predicted[v]]
            for point_set, (label, colour, area) in zip(sets, styles, strict=True):
                xy = point_set.pixels.detach()[point_set.visible].numpy()
                axis.scatter(xy[:, 0], xy[:, 1], s=area, c=colour, label=label, linewidths=0)
            axis.set_title(f"{overlay.title}, view {v}", fontsize=8)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return _save(figure, path)


def predicted_chains(params: Params, out: Path, policies: list[str]) -> list[Path]:
    """Fig. 5: each policy's forecast chains on a frame of its environment."""
    written, tokens = [], InstructionTokens()
    for name in policies:
        overlay = chain_overlay(params, name, tokens)
        if overlay is not None:
            written.append(draw_overlays([overlay], out / f"chains_{name}.png"))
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
            overlays = [chain_overlay(params, twins[0], tokens), chain_overlay(params, name, tokens)]
            return draw_overlays(overlays, out / "emd_vs_chamfer.png")
    return None


def openx_relative_precision(records: list[dict], out: Path) -> Path | None:
    """The paper's Open-X figure (right): per dataset, the validation L1 from scratch (the paper's Open-X "BCT") and
    from VKT's weights, and VKT's relative precision."""
    if not records:
        return None
    names = [r["dataset"] for r in records]
    x = np.arange(len(names))
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.2))
    for shift, method, label in ((-0.2, "scratch", "from scratch"), (0.2, "vkt", "VKT")):
        left.bar(x + shift, [r["l1"][method] for r in records], width=0.4, label=label)
    left.set(xticks=x, xticklabels=names, ylabel="validation action L1", title="full fine-tuning")
    left.legend(fontsize=8)
    signed = [(r["l1"]["scratch"] - r["l1"]["vkt"]) / r["l1"]["vkt"] for r in records]
    right.bar(x, signed, color=["tab:green" if s > 0 else "tab:red" for s in signed])
    right.axhline(0, color="black", linewidth=0.8)
    right.set(xticks=x, xticklabels=names, ylabel="(L_scratch - L_vkt) / L_vkt", title="relative precision of VKT")
    return _save(figure, out / "openx_relative_precision.png")


# the columns of a learning-curve figure: (title, training loss key, held-out key, held-out unit)
CURVES = {
    "vkt": ("VKT pretraining", "chain", CHAIN_EMD, "chain EMD (px)"),
    "bct": ("BCT pretraining", "action_l1", ACTION_L1, "action L1 (z)"),
    "head": ("VKT head fitting", "head_l1", ACTION_L1, "action L1 (z)"),
}


def _curves(params: Params, env: str) -> dict[str, list[tuple[str, list[dict]]]]:
    """Per column of CURVES, (run, its metrics.json rows) of every unablated run on `env`: pretraining runs of
    VKT and BCT, general and specialized, each seed, and the heads fitted on env (whole data, last backbone)."""
    found: dict[str, list[tuple[str, list[dict]]]] = {kind: [] for kind in CURVES}
    for name, run in params.runs.items():
        plain = run.variant in ("vkt", "bct") and run.chain == "full" and run.loss is None and run.targets is None
        if plain and env in run.envs and (pretrain_dir(name) / "metrics.json").is_file():
            found[run.variant].append((name, read_rows(pretrain_dir(name) / "metrics.json")))
    for name, policy in params.policies.items():
        run, metrics = params.runs[policy.backbone], policy_dir(name) / "metrics.json"
        plain = run.variant == "vkt" and policy.data_fraction == 1.0 and policy.backbone_step is None
        if plain and run.chain == "full" and run.loss is None and policy.env == env and metrics.is_file():
            found["head"].append((name, read_rows(metrics)))
    return found


def learning_curves(params: Params, out: Path) -> list[Path]:
    """Per environment: training loss (top) and held-out error at each checkpoint (bottom) against steps, for
    VKT's and BCT's pretraining runs and VKT's heads (one line per run, each seed its own)."""
    written = []
    for env in params.environments:
        found = _curves(params, env)
        if not any(found.values()):
            continue
        figure, axes = plt.subplots(2, len(CURVES), figsize=(4.5 * len(CURVES), 6.4), squeeze=False)
        for column, (kind, (title, loss, held_out, unit)) in enumerate(CURVES.items()):
            key = curve(held_out, None if kind == "head" else env)
            for name, rows in found[kind]:
                for axis, field in ((axes[0][column], loss), (axes[1][column], key)):
                    points = [(r["step"], r[field]) for r in rows if r.get(field) is not None]  # null: unmeasured
                    if points:
                        axis.plot(*zip(*points, strict=True), marker="o" if axis is axes[1][column] else None,
                                  markersize=3, label=name)  # fmt: skip
            axes[0][column].set(title=f"{title} on {env}", ylabel=f"training loss ({loss})")
            axes[1][column].set(xlabel="step", ylabel=f"held-out {unit}, lower better")
            for axis in axes[:, column]:
                if axis.lines:
                    axis.legend(fontsize=6)
        figure.tight_layout()
        written.append(_save(figure, out / f"learning_curves_{env}.png"))
    return written
