"""CLIP vision and text towers (vkt_model.clip), LoRA on the vision tower (vkt_model.lora).

The paper uses CLIP ViT-B/16 for both, inputs resized to 224x224, LoRA on the vision encoder with its original weights
frozen. With no pretrained weights (the CPU profiles) the towers are built from the config at random, initialised as
CLIP is, and the vision tower trains fully. The text tower's per-token features are frozen, so each instruction is
encoded once and cached. A hub id in `pretrained` loads from its copy in the local cache (vkt_model.weights; `vkt
weights` fills it), never from the hub. The frozen weights a tower takes from its base are what `frozen_base` names:
checkpoints leave them out and rebuild them from the base.
"""

from __future__ import annotations

import logging
from collections import OrderedDict

import torch
import torch.nn.functional as F
from torch import nn

from vkt_model.clip import TextTransformer, TowerShape, VisionTransformer, load_tower
from vkt_model.config import TextConfig, VisionConfig
from vkt_model.lora import add_lora
from vkt_model.weights import resolve

log = logging.getLogger(__name__)

# The normalisation CLIP was trained with (its image processor's defaults).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def _check_sizes(owner: str, source: str, loaded: TowerShape, expected: dict[str, tuple[str, int]]) -> None:
    wrong = [
        f"{owner}.{field}={value} but {source} has {attr}={getattr(loaded, attr)}"
        for attr, (field, value) in expected.items()
        if getattr(loaded, attr) != value
    ]
    if wrong:
        raise ValueError("pretrained tower does not match the config: " + "; ".join(wrong))


class VisionEncoder(nn.Module):
    """Images (N, 3, H, W) in [0, 1] -> patch tokens (N, P, width) after CLIP's final LayerNorm; no class token."""

    def __init__(self, config: VisionConfig):
        super().__init__()
        self.config = config
        sizes = {
            "image_size": ("image_size", config.image_size),
            "patch_size": ("patch_size", config.patch_size),
            "hidden_size": ("width", config.width),
            "num_hidden_layers": ("layers", config.layers),
            "num_attention_heads": ("heads", config.heads),
            "intermediate_size": ("mlp_dim", config.mlp_dim),
        }
        if config.pretrained:
            log.info("loading the CLIP vision tower from %s", config.pretrained)
            self.clip = load_tower(resolve(config.pretrained), "vision")
            _check_sizes("VisionConfig", config.pretrained, self.clip.shape, sizes)
        else:
            self.clip = VisionTransformer(TowerShape(**{attr: value for attr, (_, value) in sizes.items()}))
        self.register_buffer("mean", torch.tensor(CLIP_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(CLIP_STD).view(1, 3, 1, 1), persistent=False)
        if config.finetune == "lora":
            self._add_lora()
        elif config.finetune == "frozen":
            self.clip.requires_grad_(False)
        if config.finetune == "frozen" and config.pretrained is None:
            log.warning("VisionConfig.finetune=%r on a randomly initialised tower", config.finetune)

    def _add_lora(self) -> None:
        c = self.config
        try:
            adapted = add_lora(self.clip, c.lora_targets, c.lora_rank, c.lora_alpha, c.lora_dropout)
        except ValueError as error:
            raise ValueError(
                f"VisionConfig.lora_targets: {c.lora_targets} must each name linear layers of the CLIP vision tower; "
                f"{error}"
            ) from error
        for name, param in self.clip.named_parameters():
            param.requires_grad_("lora_" in name)
        if c.pretrained is None:
            log.warning("LoRA on a randomly initialised vision tower: its frozen base weights are random")
        log.info("LoRA r=%d alpha=%d on %d modules of the vision tower", c.lora_rank, c.lora_alpha, len(adapted))

    def frozen_base(self) -> tuple[str, list[str]] | None:
        """The pretrained source and the state-dict keys of the tower's weights that stay as the base gave them (all
        but LoRA's with "lora", all with "frozen"); None when the tower has no pretrained base or trains fully."""
        if not self.config.pretrained or self.config.finetune == "full":
            return None
        return self.config.pretrained, [f"clip.{key}" for key in self.clip.state_dict() if "lora_" not in key]

    @property
    def width(self) -> int:
        return self.clip.shape.hidden_size

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        size = self.config.image_size
        if images.shape[-2:] != (size, size):
            images = F.interpolate(images, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        pixels = (images - self.mean) / self.std  # (N, 3, S, S)
        with torch.set_grad_enabled(torch.is_grad_enabled() and self.config.finetune != "frozen"):
            hidden = self.clip(pixels)  # (N, 1 + P, width)
            # CLIP's final LayerNorm, which it applies to the class token only, on every patch token
            return self.clip.post_layernorm(hidden[:, 1:])  # (N, P, width)


class TextEncoder(nn.Module):
    """Token ids (B, L) with a mask of real tokens (a prefix of each row) -> per-token features (B, L, width).

    Frozen (the default): always in eval mode, run without gradients, and each distinct instruction's features are
    cached (CLIP's text attention is causal, so a sentence's features do not depend on the padding after it).
    """

    def __init__(self, config: TextConfig):
        super().__init__()
        self.config = config
        sizes = {
            "vocab_size": ("vocab_size", config.vocab_size),
            "max_position_embeddings": ("max_length", config.max_length),
            "hidden_size": ("width", config.width),
            "num_hidden_layers": ("layers", config.layers),
            "num_attention_heads": ("heads", config.heads),
            "intermediate_size": ("mlp_dim", config.mlp_dim),
        }
        if config.pretrained:
            log.info("loading the CLIP text tower from %s", config.pretrained)
            self.clip = load_tower(resolve(config.pretrained), "text")
            _check_sizes("TextConfig", config.pretrained, self.clip.shape, sizes)
        else:
            self.clip = TextTransformer(TowerShape(**{attr: value for attr, (_, value) in sizes.items()}))
        self.frozen = config.finetune == "frozen"
        if self.frozen:
            self.clip.requires_grad_(False)
            self.clip.eval()
        self._cache: OrderedDict[tuple[int, ...], torch.Tensor] = OrderedDict()
        self.register_load_state_dict_post_hook(lambda module, _keys: module.clear_cache())

    def frozen_base(self) -> tuple[str, list[str]] | None:
        """The pretrained source and the state-dict keys of the frozen tower; None without a base or when trained."""
        if not self.config.pretrained or not self.frozen:
            return None
        return self.config.pretrained, [f"clip.{key}" for key in self.clip.state_dict()]

    @property
    def width(self) -> int:
        return self.clip.shape.hidden_size

    def train(self, mode: bool = True) -> TextEncoder:
        super().train(mode)
        if self.frozen:
            self.clip.eval()
        return self

    def clear_cache(self) -> None:
        self._cache.clear()

    def _encode(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        out = self.clip(tokens, mask)  # (B, L, width)
        return out * mask.unsqueeze(-1)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B, L = tokens.shape
        if self.config.max_length < L:
            raise ValueError(f"text has {L} tokens; TextConfig.max_length is {self.config.max_length}")
        lengths = mask.sum(-1)  # (B,)
        prefix = torch.arange(L, device=mask.device) < lengths.unsqueeze(-1)
        if not torch.equal(prefix, mask.bool()):
            raise ValueError("text_mask must mark a prefix of each row (real tokens first, padding after)")
        if not self.frozen:
            return self._encode(tokens, mask)
        with torch.no_grad():
            if self.config.cache_size == 0:
                return self._encode(tokens, mask)
            keys = [tuple(row[:n].tolist()) for row, n in zip(tokens, lengths.tolist(), strict=True)]
            for key in dict.fromkeys(k for k in keys if k and k not in self._cache):
                self._cache[key] = self._encode_alone(key, tokens.device)
                if len(self._cache) > self.config.cache_size:
                    self._cache.popitem(last=False)
            dtype = self.clip.embeddings.token_embedding.weight.dtype
            out = torch.zeros(B, L, self.width, dtype=dtype, device=tokens.device)
            for b, key in enumerate(keys):
                if not key:  # an empty instruction: no features
                    continue
                feats = self._cache.get(key)
                if feats is None:  # evicted within this batch (more distinct rows than the cache holds)
                    feats = self._encode_alone(key, tokens.device)
                else:
                    self._cache.move_to_end(key)
                out[b, : len(key)] = feats
            return out

    def _encode_alone(self, key: tuple[int, ...], device: torch.device) -> torch.Tensor:
        """One instruction's features (n, width), encoded on its own: the same numbers whichever instructions are
        new in the batch that first meets it (encoded together, padded to the longest, they differ in the last
        bits, and a resumed run, whose cache starts empty, would drift from the uninterrupted one)."""
        ids = torch.tensor([key], dtype=torch.int64, device=device)
        return self._encode(ids, torch.ones_like(ids, dtype=torch.bool))[0]
