"""CLIP towers: LoRA trains only adapters, loading from a saved checkpoint, size checks, the text feature cache."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from vkt_model import TextEncoder, VisionEncoder, VisualKinematicsTransformer, training_loss


def lora_config(config):
    return config.replace(vision=replace(config.vision, finetune="lora"))


def test_with_lora_only_adapters_get_gradients_in_the_vision_tower(smoke, batch_factory):
    config = lora_config(smoke)
    torch.manual_seed(0)
    model = VisualKinematicsTransformer(config).train()
    batch = batch_factory(config, batch_size=2, views=2)
    out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    training_loss(out, batch, config)[0].backward()
    vision = dict(model.vision_encoder.named_parameters())
    adapters = {n: p for n, p in vision.items() if "lora_" in n}
    assert len(adapters) == 2 * 3 * smoke.vision.layers  # A and B on q, v and out of every layer
    assert all(p.grad is None and not p.requires_grad for n, p in vision.items() if n not in adapters)
    # lora_B starts at zero, so only it gets a gradient on the first step; lora_A follows once B moves
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for n, p in adapters.items() if "lora_B" in n)
    assert model.point_head.layers[0].weight.grad is not None  # the rest of VKT trains
    counts = model.parameter_counts()
    rest = counts["total"] - counts["vision_encoder"] + counts["vision_lora"]
    assert counts["trainable"] == rest


def test_lora_starts_as_the_base_model(smoke):
    torch.manual_seed(0)
    base = VisionEncoder(smoke.vision).eval()
    torch.manual_seed(0)
    adapted = VisionEncoder(replace(smoke.vision, finetune="lora")).eval()
    images = torch.rand(2, 3, 32, 32)
    torch.testing.assert_close(base(images), adapted(images))


def test_lora_targets_that_match_nothing_are_an_error(smoke):
    with pytest.raises(ValueError, match="lora_targets"):
        VisionEncoder(replace(smoke.vision, finetune="lora", lora_targets=("query", "value")))
    with pytest.raises(ValueError, match=r"\['value'\] match none"):
        VisionEncoder(replace(smoke.vision, finetune="lora", lora_targets=("q_proj", "value")))


def test_frozen_vision_tower_gets_no_gradient(smoke):
    encoder = VisionEncoder(replace(smoke.vision, finetune="frozen"))
    out = encoder(torch.rand(1, 3, 32, 32))
    assert not out.requires_grad


def test_images_of_another_size_are_resized(smoke):
    encoder = VisionEncoder(smoke.vision).eval()
    assert encoder(torch.rand(2, 3, 48, 40)).shape == (2, smoke.vision.num_patches, smoke.vision.width)


@pytest.fixture
def saved_clip(tmp_path, smoke):
    """A tiny CLIP (both towers) saved the way a downloaded checkpoint is laid out."""
    from transformers import CLIPConfig, CLIPModel, CLIPTextConfig, CLIPVisionConfig

    v, t = smoke.vision, smoke.text
    vision = CLIPVisionConfig(
        hidden_size=v.width,
        intermediate_size=v.mlp_dim,
        num_hidden_layers=v.layers,
        num_attention_heads=v.heads,
        image_size=v.image_size,
        patch_size=v.patch_size,
    )
    text = CLIPTextConfig(
        vocab_size=t.vocab_size,
        hidden_size=t.width,
        intermediate_size=t.mlp_dim,
        num_hidden_layers=t.layers,
        num_attention_heads=t.heads,
        max_position_embeddings=t.max_length,
    )
    torch.manual_seed(1)
    clip = CLIPModel(CLIPConfig(vision_config=vision.to_dict(), text_config=text.to_dict()))
    clip.save_pretrained(tmp_path)
    return tmp_path, clip


def test_from_pretrained_loads_both_towers(smoke, saved_clip, batch_factory):
    path, clip = saved_clip
    config = smoke.replace(
        vision=replace(smoke.vision, pretrained=str(path), finetune="lora"),
        text=replace(smoke.text, pretrained=str(path)),
    )
    model = VisualKinematicsTransformer(config).eval()
    ours = model.vision_encoder.clip.embeddings.patch_embedding.weight
    torch.testing.assert_close(ours, clip.vision_model.embeddings.patch_embedding.weight)
    q_proj = model.vision_encoder.clip.encoder.layers[0].self_attn.q_proj.weight
    torch.testing.assert_close(q_proj, clip.vision_model.encoder.layers[0].self_attn.q_proj.weight)
    token_embedding = model.text_encoder.clip.embeddings.token_embedding.weight
    torch.testing.assert_close(token_embedding, clip.text_model.embeddings.token_embedding.weight)
    batch = batch_factory(config, batch_size=1, views=2)
    tokens = batch.text_tokens
    expected = clip.text_model(input_ids=tokens, attention_mask=batch.text_mask.long()).last_hidden_state
    torch.testing.assert_close(model.encode_text(tokens, batch.text_mask), expected, atol=1e-5, rtol=1e-5)
    out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=tokens)
    assert out.chains.shape == (1, 2, smoke.horizon, smoke.n_points, 2)


def test_a_checkpoint_of_another_size_names_the_field(smoke, saved_clip):
    path, _ = saved_clip
    with pytest.raises(ValueError, match=r"VisionConfig.width=96 but .* hidden_size=64"):
        VisionEncoder(replace(smoke.vision, pretrained=str(path), width=96, heads=2))


def test_text_cache_returns_the_uncached_features(smoke):
    encoder = TextEncoder(smoke.text)
    uncached = TextEncoder(replace(smoke.text, cache_size=0))
    uncached.load_state_dict(encoder.state_dict())
    tokens = torch.randint(1, 1000, (4, 7))
    mask = torch.arange(7)[None, :] < torch.tensor([7, 3, 5, 3])[:, None]
    tokens[3, :3] = tokens[1, :3]  # rows 1 and 3 are one instruction
    first = encoder(tokens * mask, mask)
    assert len(encoder._cache) == 3
    torch.testing.assert_close(first, uncached(tokens * mask, mask), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(encoder(tokens * mask, mask), first)  # from the cache
    assert first[1, 3:].abs().max() == 0  # padding carries no feature
    encoder.load_state_dict(uncached.state_dict())
    assert len(encoder._cache) == 0  # new weights invalidate the cache


def test_an_instructions_cached_features_do_not_depend_on_what_came_with_it(smoke):
    """A resumed run starts with an empty cache: an instruction first met beside a longer one must get the very
    bits it gets when met alone, or the resumed run drifts from the uninterrupted one (it did: 177 of 197 tensors)."""
    torch.manual_seed(0)
    together, alone = TextEncoder(smoke.text), TextEncoder(smoke.text)
    alone.load_state_dict(together.state_dict())
    tokens = torch.randint(1, 1000, (2, 9))
    mask = torch.arange(9)[None, :] < torch.tensor([9, 4])[:, None]
    both = together(tokens * mask, mask)  # the short one, first met beside a long one
    single = alone(tokens[1:, :4], mask[1:, :4])  # the short one met alone
    assert torch.equal(both[1, :4], single[0])


def test_text_mask_must_be_a_prefix(smoke):
    encoder = TextEncoder(smoke.text)
    tokens = torch.randint(1, 1000, (1, 4))
    with pytest.raises(ValueError, match="prefix"):
        encoder(tokens, torch.tensor([[True, False, True, True]]))


def test_the_paper_profile_asks_for_clip_vit_b16_with_lora():
    """The preset's sizes against transformers' own description of CLIP's ViT-B (its CLIPVisionConfig defaults are
    ViT-B/32's; ViT-B/16 differs in the patch alone), not against a copy of the preset."""
    from transformers import CLIPVisionConfig

    from vkt_model import preset

    paper, vit_b16 = preset("paper"), CLIPVisionConfig(patch_size=16)
    assert paper.vision.pretrained == "openai/clip-vit-base-patch16" and paper.vision.finetune == "lora"
    ours = (paper.vision.image_size, paper.vision.patch_size, paper.vision.width, paper.vision.layers)
    assert ours == (vit_b16.image_size, vit_b16.patch_size, vit_b16.hidden_size, vit_b16.num_hidden_layers)
    assert (paper.vision.heads, paper.vision.mlp_dim) == (vit_b16.num_attention_heads, vit_b16.intermediate_size)
    assert (paper.depth, paper.horizon, paper.n_points, paper.dim) == (8, 20, 100, 512)  # the paper's L, T, N, D
    assert preset("default").vision.pretrained is None and preset("default").vision.finetune == "full"
