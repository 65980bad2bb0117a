"""The local cache of pretrained weights: `vkt weights` fills it once (from the hub or a local copy), atomically,
and every build resolves a hub id to it with the hub switched off; an id not cached fails naming the command."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest
import torch

from vkt_model import VisualKinematicsTransformer, preset
from vkt_model.weights import cache_weights, cached_folder

CLIP = "openai/clip-vit-base-patch16"


def on_clip(config, source: str):
    return config.replace(
        vision=replace(config.vision, pretrained=source, finetune="lora"), text=replace(config.text, pretrained=source)
    )


def test_a_hub_id_builds_offline_from_the_cache(tmp_path, monkeypatch, tiny_clip):
    source = tiny_clip(tmp_path / "copy", seed=3)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    folder = cache_weights(CLIP, source=source)
    assert folder.resolve() == tmp_path / "weights" / "openai--clip-vit-base-patch16"
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "model.safetensors"]
    stamp = os.stat(folder / "model.safetensors").st_mtime_ns
    assert cache_weights(CLIP, source=tmp_path / "elsewhere") == folder  # cached: left as it is, source unread
    assert os.stat(folder / "model.safetensors").st_mtime_ns == stamp
    model = VisualKinematicsTransformer(on_clip(preset("smoke"), CLIP))
    from transformers import CLIPModel

    clip = CLIPModel.from_pretrained(source)
    q_proj = model.vision_encoder.clip.encoder.layers[0].self_attn.q_proj.weight
    assert torch.equal(q_proj, clip.vision_model.encoder.layers[0].self_attn.q_proj.weight)
    embedding = clip.text_model.embeddings.token_embedding.weight
    assert torch.equal(model.text_encoder.clip.embeddings.token_embedding.weight, embedding)


def test_a_hub_id_not_cached_fails_naming_the_command(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(FileNotFoundError, match=r"'openai/clip-vit-base-patch16'.*not cached in .*run `vkt weights`"):
        VisualKinematicsTransformer(on_clip(preset("smoke"), CLIP))


def test_the_download_fills_the_cache_whole_or_not_at_all(tmp_path, monkeypatch, tiny_clip):
    import shutil

    import huggingface_hub

    source = tiny_clip(tmp_path / "hub", seed=3)
    calls = []

    def snapshot_download(repo_id, local_dir, allow_patterns):
        calls.append((repo_id, allow_patterns))
        if fail:
            (local_dir / "config.json").write_text("{}")
            raise ConnectionError("the hub is unreachable")
        shutil.copytree(source, local_dir, dirs_exist_ok=True)

    monkeypatch.setattr(huggingface_hub, "snapshot_download", snapshot_download)
    fail = True
    with pytest.raises(ConnectionError):
        cache_weights(CLIP, cache=tmp_path / "weights")
    assert list((tmp_path / "weights").iterdir()) == []  # no half-written folder, no temporary one
    fail = False
    folder = cache_weights(CLIP, cache=tmp_path / "weights")
    assert calls[-1] == (CLIP, ["*.json", "model.safetensors"])
    assert (folder / "model.safetensors").is_file() and [p.name for p in (tmp_path / "weights").iterdir()] == [
        folder.name
    ]


def test_a_local_source_that_is_no_model_folder_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"expected a CLIP model folder, missing \['config.json', 'model"):
        cache_weights(CLIP, source=tmp_path / "empty", cache=tmp_path / "weights")
    assert not cached_folder(CLIP, tmp_path / "weights").exists()
