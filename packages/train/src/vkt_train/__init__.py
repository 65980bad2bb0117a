"""vkt_train: the training loop shared by VKT pretraining, BCT and head fitting.

    result = train(model, loss_fn, datasets, probabilities, TrainConfig(steps=1000), "runs/vkt_general", collate)

`loss_fn(model, batch) -> (loss, logs)`; only parameters that require gradients are trained (freeze a backbone
by turning its gradients off). A run folder holds `checkpoints/step_XXXXXX/` and `metrics.json`; restarting the
same call resumes from the newest intact checkpoint. A checkpoint made with another config is refused
(ResumeMismatch, naming every changed field) unless `fresh=True` deletes the run's checkpoints and starts again;
an unreadable or non-finite checkpoint (UnusableCheckpoint) is set aside and the one before it resumed; a run
stops without writing once its loss (NonFiniteLoss) or weights (NonFiniteWeights) turn non-finite.
"""

from vkt_train.checkpoint import UnusableCheckpoint, latest_checkpoint, load_weights
from vkt_train.config import TrainConfig
from vkt_train.trainer import NonFiniteLoss, NonFiniteWeights, ResumeMismatch, TrainResult, train, warmup_cosine

__all__ = [
    "NonFiniteLoss",
    "NonFiniteWeights",
    "ResumeMismatch",
    "TrainConfig",
    "TrainResult",
    "UnusableCheckpoint",
    "latest_checkpoint",
    "load_weights",
    "train",
    "warmup_cosine",
]
