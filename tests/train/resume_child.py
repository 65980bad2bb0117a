"""A pretraining run of every sample kind, for tests/train/test_exact_resume.py: run as a script (its own process,
as `vkt pretrain` is) so that the test can kill it and start it again.

    python resume_child.py STORES RUN VARIANT

STORES holds the episode folders `multi` (three views, two tasks) and `single` (one view); RUN is the run folder.
The run mixes both environments, draws random view subsets of the three-view one, augments it, tokenises two
instructions of different lengths, reads through a loader worker and accumulates two micro-batches a step.
After each checkpoint it writes RUN/../progress (the step). With HOLD_IN_WRITE=N in the environment it stops
inside the write of step N's checkpoint (the weights written, the folder not yet renamed), writes
RUN/../writing and waits there to be killed. WORKERS=N changes the loader's worker count (a resume may).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import vkt_train.checkpoint as checkpoint
import vkt_train.trainer as trainer
from vkt_data import AugmentConfig, ChainAugmentation, ChainSamples, EpisodeStore, InstructionTokens, SampleConfig
from vkt_model import preset
from vkt_train import TrainConfig
from vkt_train.pretraining import pretrain

TRAIN = TrainConfig(
    steps=24, batch_size=8, accumulate=2, lr=2e-3, warmup_steps=3, checkpoint_every=4, log_every=4, workers=1
)


def main(stores: Path, run: Path, variant: str) -> None:
    logging.basicConfig(level=logging.INFO)  # the trainer's 'resuming ... from step N'
    hold = int(os.environ.get("HOLD_IN_WRITE", "0"))
    progress, writing = run.parent / "progress", run.parent / "writing"
    saving = checkpoint.save_file

    def save_file(tensors, path, *args, **kwargs):
        saving(tensors, path, *args, **kwargs)
        if hold and Path(path).parent.name.startswith(f".step_{hold:06d}."):
            writing.write_text(str(hold))
            time.sleep(600)  # killed here

    checkpoint.save_file = save_file
    write = trainer._checkpoint

    def checkpointed(run_folder, step, *args, **kwargs):
        path = write(run_folder, step, *args, **kwargs)
        progress.write_text(str(step))
        return path

    trainer._checkpoint = checkpointed
    tokens = InstructionTokens()
    augment = ChainAugmentation(AugmentConfig(flip="swap_words"))
    multi = SampleConfig(horizon=2, image_size=32, n_points=16, min_views=1)
    datasets = [
        ChainSamples(EpisodeStore(stores / "multi"), multi, tokens, env_id=0, augment=augment, seed=5),
        ChainSamples(EpisodeStore(stores / "single"), SampleConfig(horizon=2, image_size=32, n_points=16), tokens,
                     env_id=1, seed=5),
    ]  # fmt: skip
    config = preset("smoke", n_points=16, horizon=2)
    if variant == "bct":
        config = preset("smoke", n_points=16, horizon=2, variant="bct", action_dims=(8, 8))
    workers = int(os.environ.get("WORKERS", TRAIN.workers))  # a resume may change it: the draws do not follow it
    pretrain(config, datasets, [0.6, 0.4], replace(TRAIN, workers=workers), run)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3])
