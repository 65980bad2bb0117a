"""vkt_train: the training loop shared by VKT pretraining, BCT and head fitting.

    result = train(model, loss_fn, datasets, probabilities, TrainConfig(steps=1000), "runs/vkt_general", collate)

`loss_fn(model, batch) -> (loss, logs)`; only parameters that require gradients are trained (freeze a backbone
by turning its gradients off). A run folder holds `checkpoints/step_XXXXXX/` and `metrics.json`; restarting the
same call resumes from the last checkpoint.
"""

from vkt_train.checkpoint import latest_checkpoint, load_weights
from vkt_train.config import TrainConfig
from vkt_train.trainer import NonFiniteLoss, TrainResult, train, warmup_cosine

__all__ = ["NonFiniteLoss", "TrainConfig", "TrainResult", "latest_checkpoint", "load_weights", "train", "warmup_cosine"]
