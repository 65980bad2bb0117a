"""Checkpoints store what training made, not what a base gives back: a pretrained CLIP tower's frozen weights and a
head's frozen backbone are left out and rebuilt from their base at load, which gives the same network tensor for
tensor; another base is refused; a tower built at random is stored whole."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from safetensors.torch import load_file

from vkt_data import ActionNormalisation
from vkt_heads import DeployedVKT, paper_head
from vkt_model import VisualKinematicsTransformer, preset
from vkt_train import load_weights
from vkt_train.checkpoint import read_checkpoint, restore, save_checkpoint


def on_clip(source) -> object:
    config = preset("smoke")
    return config.replace(
        vision=replace(config.vision, pretrained=str(source), finetune="lora"),
        text=replace(config.text, pretrained=str(source)),
    )


def trained(model: torch.nn.Module, seed: int = 5) -> torch.nn.Module:
    """As if trained: every trainable tensor moved (LoRA's B too, which starts at zero)."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            if p.requires_grad:
                p.add_(torch.randn(p.shape, generator=generator) * 0.1)
    return model


def save(model, folder, step=3):
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: 1.0)
    return save_checkpoint(folder, step, model, optimizer, scheduler, {"run": "test"}), optimizer, scheduler


def assert_same_network(a: torch.nn.Module, b: torch.nn.Module) -> None:
    ours, theirs = a.state_dict(), b.state_dict()
    assert ours.keys() == theirs.keys()
    different = [k for k in ours if not torch.equal(ours[k], theirs[k])]
    assert different == []


@pytest.fixture
def clip(tmp_path, tiny_clip):
    return tiny_clip(tmp_path / "clip", seed=1)


def test_a_pretrain_checkpoint_leaves_the_frozen_towers_out_and_rebuilds_the_same_network(tmp_path, clip):
    torch.manual_seed(0)
    model = trained(VisualKinematicsTransformer(on_clip(clip)))
    path, _, _ = save(model, tmp_path / "run")
    stored = load_file(path / "model.safetensors")
    full = model.state_dict()
    tower = [k for k in full if k.startswith(("vision_encoder.clip.", "text_encoder.clip."))]
    assert not any(k.startswith("text_encoder.") for k in stored)  # the frozen text tower: none of it
    assert {k for k in stored if k.startswith("vision_encoder.")} == {k for k in tower if "lora_" in k}
    assert stored.keys() == {k for k in full if k not in tower or "lora_" in k}  # everything else: all of it
    frozen = sum(full[k].numel() for k in tower if "lora_" not in k)
    assert sum(v.numel() for v in stored.values()) == sum(v.numel() for v in full.values()) - frozen
    base = json.loads((path / "checkpoint.json").read_text())["base"]
    assert base["vision_encoder"]["source"] == str(clip) and base["text_encoder"]["tensors"] > 0
    torch.manual_seed(1)  # another process: other random initial weights
    reloaded = VisualKinematicsTransformer(on_clip(clip))
    load_weights(reloaded, path)
    assert_same_network(reloaded, model)
    torch.manual_seed(2)
    resumed = VisualKinematicsTransformer(on_clip(clip))
    assert restore(read_checkpoint(path), resumed, *save(resumed, tmp_path / "other")[1:]) == 3
    assert_same_network(resumed, model)


def test_a_head_checkpoint_holds_the_head_alone(tmp_path, clip):
    torch.manual_seed(0)
    backbone = trained(VisualKinematicsTransformer(on_clip(clip)))
    backbone_path, _, _ = save(backbone, tmp_path / "pretrain")
    normalisation = ActionNormalisation(mean=((0.0,) * 4,), std=((1.0,) * 4,))
    model = trained(DeployedVKT(backbone, paper_head(backbone.config.dim, 4, backbone.config.horizon), normalisation))
    path, _, _ = save(model, tmp_path / "head")
    stored = load_file(path / "model.safetensors")
    assert stored.keys() == {k for k in model.state_dict() if k.startswith("head.")}
    torch.manual_seed(1)
    rebuilt = VisualKinematicsTransformer(on_clip(clip))
    load_weights(rebuilt, backbone_path)
    reloaded = DeployedVKT(rebuilt, paper_head(rebuilt.config.dim, 4, rebuilt.config.horizon), normalisation)
    load_weights(reloaded, path)
    assert_same_network(reloaded, model)
    other = DeployedVKT(VisualKinematicsTransformer(on_clip(clip)), paper_head(64, 4, 4), normalisation)
    with pytest.raises(ValueError, match=r"trained on another base for the model: it records the backbone checkpoint"):
        load_weights(other, path)  # a backbone other than the one the head was fitted on


def test_a_checkpoint_on_another_base_is_refused(tmp_path, clip, tiny_clip):
    torch.manual_seed(0)
    path, _, _ = save(trained(VisualKinematicsTransformer(on_clip(clip))), tmp_path / "run")
    other = tiny_clip(tmp_path / "other_clip", seed=2)
    with pytest.raises(ValueError, match=r"trained on another base for (vision|text)_encoder: it records .*/clip "):
        load_weights(VisualKinematicsTransformer(on_clip(other)), path)


def test_a_tower_built_at_random_is_stored_whole(tmp_path):
    torch.manual_seed(0)
    config = preset("smoke")
    model = VisualKinematicsTransformer(config.replace(vision=replace(config.vision, finetune="lora")))
    path, _, _ = save(trained(model), tmp_path / "run")
    assert load_file(path / "model.safetensors").keys() == model.state_dict().keys()
    assert json.loads((path / "checkpoint.json").read_text())["base"] == {}
