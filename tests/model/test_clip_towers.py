"""vkt_model.clip against transformers' CLIP: the same checkpoint gives the same outputs, a tower built at random
is initialised as transformers initialises one, a checkpoint that does not fit is refused naming what is wrong, and
a config.json that leaves a field out means what transformers reads it to mean."""

from __future__ import annotations

import json

import pytest
import torch

from tests.conftest import save_tiny_clip
from vkt_model.clip import TextTransformer, TowerShape, VisionTransformer, load_tower, tower_shape


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    from transformers import CLIPModel

    folder = save_tiny_clip(tmp_path_factory.mktemp("clip"))
    return folder, CLIPModel.from_pretrained(folder).eval()


def test_the_vision_tower_gives_transformers_tokens_on_the_same_checkpoint(saved):
    folder, clip = saved
    ours = load_tower(folder, "vision").eval()
    pixels = torch.randn(3, 3, ours.shape.image_size, ours.shape.image_size, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        expected = clip.vision_model(pixel_values=pixels).last_hidden_state
        tokens = ours(pixels)
        torch.testing.assert_close(tokens, expected, atol=1e-5, rtol=1e-5)
        pooled = clip.vision_model(pixel_values=pixels).pooler_output  # CLIP's final LayerNorm on the class token
        torch.testing.assert_close(ours.post_layernorm(tokens[:, 0]), pooled, atol=1e-5, rtol=1e-5)


def test_the_text_tower_gives_transformers_features_on_padded_rows(saved):
    folder, clip = saved
    ours = load_tower(folder, "text").eval()
    g = torch.Generator().manual_seed(1)
    ids = torch.randint(0, ours.shape.vocab_size, (3, 9), generator=g)
    mask = torch.arange(9)[None] < torch.tensor([9, 4, 1])[:, None]
    with torch.no_grad():
        expected = clip.text_model(input_ids=ids, attention_mask=mask.long()).last_hidden_state
        features = ours(ids, mask)
    torch.testing.assert_close(features[mask], expected[mask], atol=1e-5, rtol=1e-5)
    assert torch.isfinite(ours(ids, torch.zeros_like(mask))).all()  # an empty row: padding, not NaN


def test_a_tower_saved_on_its_own_loads_too(tmp_path, saved):
    from transformers import CLIPVisionModel

    folder, _ = saved
    CLIPVisionModel.from_pretrained(folder).save_pretrained(tmp_path)
    assert "vision_config" not in json.loads((tmp_path / "config.json").read_text())
    alone, whole = load_tower(tmp_path, "vision"), load_tower(folder, "vision")
    for (name, a), b in zip(alone.state_dict().items(), whole.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


def test_a_random_tower_is_initialised_as_transformers_initialises_clip():
    """Each weight's standard deviation (and every bias and LayerNorm) against transformers' random CLIP."""
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPVisionConfig, CLIPVisionModel

    sizes = {"hidden_size": 128, "intermediate_size": 512, "num_hidden_layers": 2, "num_attention_heads": 4}
    torch.manual_seed(0)
    theirs = {
        "vision": CLIPVisionModel(CLIPVisionConfig(**sizes, image_size=64, patch_size=8)).state_dict(),
        "text": CLIPTextModel(CLIPTextConfig(**sizes, vocab_size=4096, max_position_embeddings=77)).state_dict(),
    }
    ours = {
        "vision": VisionTransformer(TowerShape(**sizes, image_size=64, patch_size=8)).state_dict(),
        "text": TextTransformer(TowerShape(**sizes, vocab_size=4096)).state_dict(),
    }
    for tower in ("vision", "text"):
        reference = {k.split("_model.", 1)[-1]: v for k, v in theirs[tower].items() if "position_ids" not in k}
        assert ours[tower].keys() == reference.keys(), tower
        for name, weight in ours[tower].items():
            expected = reference[name]
            if expected.std() == 0:  # biases, LayerNorms
                assert torch.equal(weight, expected), (tower, name)
            else:
                assert weight.std() / expected.std() == pytest.approx(1.0, abs=0.1), (tower, name)


def test_a_checkpoint_without_a_towers_weights_or_without_weights_is_refused_naming_them(tmp_path, saved):
    folder, _ = saved
    from safetensors.torch import load_file, save_file

    weights = {k: v for k, v in load_file(folder / "model.safetensors").items() if "layers.0.mlp" not in k}
    other = tmp_path / "other"
    other.mkdir()
    (other / "config.json").write_text((folder / "config.json").read_text())
    save_file(weights, other / "model.safetensors")
    with pytest.raises(ValueError, match=r"the text tower's \['encoder\.layers\.0\.mlp\..*'\] \(of 4\) are missing"):
        load_tower(other, "text")
    (tmp_path / "config.json").write_text((folder / "config.json").read_text())
    with pytest.raises(FileNotFoundError, match=r"none of \['model\.safetensors', 'pytorch_model\.bin'\]"):
        load_tower(tmp_path, "text")


def test_a_config_that_leaves_fields_out_is_read_as_transformers_reads_it(tmp_path, saved):
    """Older checkpoints' config.json may omit a field whose value is the default: it means CLIP's default."""
    from transformers import CLIPConfig

    folder, _ = saved
    config = json.loads((folder / "config.json").read_text())
    for tower, omitted in (("vision", ("num_hidden_layers", "image_size", "hidden_act")), ("text", ("vocab_size",))):
        for field in omitted:
            del config[f"{tower}_config"][field]
    (tmp_path / "config.json").write_text(json.dumps(config))
    theirs = CLIPConfig.from_pretrained(tmp_path)
    for tower, reference in (("vision", theirs.vision_config), ("text", theirs.text_config)):
        shape = tower_shape(tmp_path, tower)
        for field in ("hidden_size", "intermediate_size", "num_hidden_layers", "num_attention_heads", "hidden_act"):
            assert getattr(shape, field) == getattr(reference, field), (tower, field)
    assert (tower_shape(tmp_path, "vision").image_size, tower_shape(tmp_path, "text").vocab_size) == (224, 49408)
