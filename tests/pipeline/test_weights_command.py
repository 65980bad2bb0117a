"""`vkt weights`: fills weights/ with the hub id params.yaml's model names, once; with no pretrained weights (the
default profile) it has nothing to do."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vkt_pipeline.cli import main

ROOT = Path(__file__).resolve().parents[2]
CLIP = "openai/clip-vit-base-patch16"


def write_params(folder: Path, model: dict | None) -> Path:
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    if model is not None:
        raw["model"] = model
    (folder / "params.yaml").write_text(yaml.safe_dump(raw))
    return folder / "params.yaml"


def test_vkt_weights_caches_the_model_s_hub_id_once(tmp_path, monkeypatch, capsys, tiny_clip):
    source = tiny_clip(tmp_path / "copy")
    monkeypatch.chdir(tmp_path)
    model = {"preset": "smoke", "vision": {"pretrained": CLIP, "finetune": "lora"}, "text": {"pretrained": CLIP}}
    params = write_params(tmp_path, model)
    main(["--params", str(params), "weights", "--source", str(source)])
    folder = Path("weights") / "openai--clip-vit-base-patch16"
    assert capsys.readouterr().out == f"{CLIP}: {folder}\n"
    assert (folder / "model.safetensors").read_bytes() == (source / "model.safetensors").read_bytes()
    main(["--params", str(params), "weights"])  # cached: no download is tried
    assert capsys.readouterr().out == f"{CLIP}: {folder}\n"


def test_vkt_weights_has_nothing_to_do_without_pretrained_weights(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    main(["--params", str(write_params(tmp_path, None)), "weights"])
    assert "nothing to fetch" in capsys.readouterr().out and not Path("weights").exists()


def test_vkt_weights_from_a_source_needs_one_hub_id(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    model = {"vision": {"pretrained": CLIP, "finetune": "lora"}, "text": {"pretrained": "openai/other"}}
    with pytest.raises(SystemExit):
        main(["--params", str(write_params(tmp_path, model)), "weights", "--source", str(tmp_path)])
    assert not Path("weights").exists()
    assert "copies one model, but params.yaml's model names the hub ids ['openai/clip" in caplog.text
