"""vkt_data: episodes on disk, training samples, environment mixing and chain-consistent augmentation.

store = EpisodeStore("data/metaworld")                       # a folder of episode_XXXXXX.h5 files
samples = ChainSamples(store, SampleConfig(horizon=10), InstructionTokens())
batch = collate([samples[i] for i in range(8)])              # a vkt_data.batch.Batch
"""

from vkt_data.augment import AugmentConfig, ChainAugmentation
from vkt_data.batch import Batch
from vkt_data.cpus import usable_cpus
from vkt_data.episode import Episode, Segment
from vkt_data.normalisation import ActionNormalisation
from vkt_data.samples import ChainSamples, SampleConfig, collate, keyframes
from vkt_data.store import CorruptDataset, EpisodeStore, TooManyOpenFiles, finished_episodes, write_episode
from vkt_data.tokenizer import InstructionTokens

__all__ = [
    "ActionNormalisation",
    "AugmentConfig",
    "Batch",
    "ChainAugmentation",
    "ChainSamples",
    "CorruptDataset",
    "Episode",
    "EpisodeStore",
    "InstructionTokens",
    "SampleConfig",
    "Segment",
    "TooManyOpenFiles",
    "collate",
    "finished_episodes",
    "keyframes",
    "usable_cpus",
    "write_episode",
]
