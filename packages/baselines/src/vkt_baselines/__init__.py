"""vkt_baselines: the references a VKT or BCT result is read against, beside the paper's BCT (a variant of the
VKT network, in vkt_model).

    data = image_free_samples([EpisodeStore("data/metaworld")], horizon=10)
    model = fit_image_free(data, ImageFreeConfig(horizon=10), TrainConfig(steps=1500), "runs/policies/image_free-x")
    policy = ImageFreePolicy(load_image_free("runs/policies/image_free-x"), ExecutionConfig(execute=5))
"""

from vkt_baselines.image_free import (
    ImageFreeConfig,
    ImageFreeModel,
    ImageFreePolicy,
    ImageFreeSamples,
    fit_image_free,
    image_free_metadata,
    image_free_samples,
    load_image_free,
)

__all__ = [
    "ImageFreeConfig",
    "ImageFreeModel",
    "ImageFreePolicy",
    "ImageFreeSamples",
    "fit_image_free",
    "image_free_metadata",
    "image_free_samples",
    "load_image_free",
]
