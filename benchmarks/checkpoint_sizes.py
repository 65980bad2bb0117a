"""What a paper-profile checkpoint stores: a pretraining checkpoint and a head's, whole and without the tensors a
frozen base gives back (vkt_train.checkpoint). Counted on the paper preset built at random (nothing downloaded):
its towers are given the preset's `pretrained` afterwards, which is all `frozen_base` reads. Prints `name: value`
lines: tensors' numbers and megabytes (float32, as checkpoints store them).

    .venv/bin/python benchmarks/checkpoint_sizes.py [--action-dim 8]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import torch

from vkt_data import ActionNormalisation
from vkt_heads import DeployedVKT, paper_head
from vkt_model import VisualKinematicsTransformer, preset
from vkt_train.checkpoint import frozen_bases


def sizes(name: str, model: torch.nn.Module) -> None:
    state = model.state_dict()
    left_out = {key for _, keys in frozen_bases(model).values() for key in keys}
    whole = sum(t.numel() * t.element_size() for t in state.values())
    stored = sum(t.numel() * t.element_size() for k, t in state.items() if k not in left_out)
    print(f"{name}_whole_parameters: {sum(t.numel() for t in state.values())}")
    print(f"{name}_stored_parameters: {sum(t.numel() for k, t in state.items() if k not in left_out)}")
    print(f"{name}_whole_mb: {whole / 1e6:.1f}")
    print(f"{name}_stored_mb: {stored / 1e6:.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--action-dim", type=int, default=8)
    args = parser.parse_args()
    paper = preset("paper")
    model = VisualKinematicsTransformer(
        paper.replace(vision=replace(paper.vision, pretrained=None), text=replace(paper.text, pretrained=None))
    )
    model.vision_encoder.config, model.text_encoder.config = paper.vision, paper.text  # as built from the hub id
    sizes("pretrain", model)
    normalisation = ActionNormalisation(mean=((0.0,) * args.action_dim,), std=((1.0,) * args.action_dim,))
    sizes("head", DeployedVKT(model, paper_head(paper.dim, args.action_dim, paper.horizon), normalisation))


if __name__ == "__main__":
    main()
