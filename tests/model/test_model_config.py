"""Config validation names the field; presets and overrides."""

from __future__ import annotations

from dataclasses import replace

import pytest

from vkt_model import LossConfig, TextConfig, VisionConfig, VKTConfig, preset


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: VKTConfig(heads=3), "VKTConfig.heads"),
        (lambda: VKTConfig(dim=0), "VKTConfig.dim"),
        (lambda: VKTConfig(cross_attention_dim=30), "VKTConfig.cross_attention_dim"),
        (lambda: VKTConfig(variant="multi"), "VKTConfig.variant"),
        (lambda: VKTConfig(variant="bct"), "VKTConfig.action_dims"),
        (lambda: VKTConfig(action_dims=(7, 0)), "VKTConfig.action_dims"),
        (lambda: VKTConfig(action_head_kernel=2), "VKTConfig.action_head_kernel"),
        (lambda: VKTConfig(vision={"width": 64}), "VKTConfig.vision"),
        (lambda: VisionConfig(image_size=60, patch_size=8), "VisionConfig.image_size"),
        (lambda: VisionConfig(finetune="qlora"), "VisionConfig.finetune"),
        (lambda: VisionConfig(width=100, heads=3), "VisionConfig.heads"),
        (lambda: VisionConfig(lora_dropout=1.5), "VisionConfig.lora_dropout"),
        (lambda: TextConfig(finetune="lora"), "TextConfig.finetune"),
        (lambda: TextConfig(cache_size=-1), "TextConfig.cache_size"),
        (lambda: LossConfig(backend="emd"), "LossConfig.backend"),
        (lambda: LossConfig(p=3), "LossConfig.p"),
        (lambda: LossConfig(sinkhorn_scaling=1.0), "LossConfig.sinkhorn_scaling"),
        (lambda: LossConfig(consistency_weight=-1), "LossConfig.consistency_weight"),
    ],
)
def test_validation_errors_name_the_field(build, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        build()


def test_presets_and_nested_overrides():
    config = preset("smoke", variant="bct", action_dims=[7, 14], loss={"backend": "sinkhorn"})
    assert config.variant == "bct" and config.action_dims == (7, 14) and config.loss.backend == "sinkhorn"
    assert config.vision == preset("smoke").vision
    assert preset("default").multi_view and not preset("default", variant="single_view").multi_view
    with pytest.raises(ValueError, match="did you mean 'smoke'"):
        preset("smok")
    with pytest.raises(ValueError, match=r"VKTConfig.loss.blur: no such field; did you mean 'sinkhorn_blur'"):
        preset("default", loss={"blur": 0.1})
    with pytest.raises(ValueError, match=r"VisionConfig.image_size: expected a multiple of patch_size=7"):
        preset("default", vision={"patch_size": 7})


def test_the_paper_preset_lands_on_the_papers_parameter_counts():
    """114.8M in total and 32.5M without the ViT-B vision encoder (the paper); within 5%, built without weights."""
    from vkt_model import VisualKinematicsTransformer

    paper = preset("paper")
    config = paper.replace(vision=replace(paper.vision, pretrained=None), text=replace(paper.text, pretrained=None))
    counts = VisualKinematicsTransformer(config).parameter_counts()
    assert counts["vision_encoder"] > 85e6 and counts["vision_lora"] > 0  # the ViT-B/16 tower, LoRA on it
    total, non_vit = counts["total"] / 114.8e6, counts["non_vision"] / 32.5e6
    assert 0.95 <= total <= 1.05, f"total {counts['total']:,} is {total:.3f} of the paper's 114.8M"
    assert 0.95 <= non_vit <= 1.05, f"non-ViT {counts['non_vision']:,} is {non_vit:.3f} of the paper's 32.5M"
