"""Typed, validated configuration of the VKT network, its encoders and its losses, with named presets.

Presets (`preset(name)`):
- "paper": the paper's Implementation Details: CLIP ViT-B/16 at 224 px with LoRA (base frozen), L=8 dual attention
  blocks, T=20 kinematics tokens, N=100 points, D=512. The widths the paper leaves open (8 heads, MLP 1536, inner
  width 128 of the cross-attentions, point head 1024) are chosen to land on the paper's parameter counts; `_paper`
  writes out the arithmetic. (The authors' release is larger: MLP 2048, inner width 256, an 8192-wide point head.)
- "default": the CPU reproduction: tiny CLIP towers built from config and trained from scratch (no pretrained
  weights are reachable), 64 px images, D=128.
- "smoke": smaller still, for CI and tests (seconds per hundred steps on 2 cores).

Every field that a user can get wrong raises a ValueError that names it: `VKTConfig.heads: ...`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

from vkt_core.names import did_you_mean

CLIP_VOCAB_SIZE = 49408  # CLIP's byte-pair vocabulary; vkt_data's tokenizer produces ids in it
CLIP_TEXT_POSITIONS = 77  # CLIP's context length

Variant = Literal["vkt", "single_view", "bct"]
LossBackend = Literal["exact", "sinkhorn", "pot", "chamfer"]
Finetune = Literal["lora", "full", "frozen"]


def _check(owner: str, name: str, ok: bool, expected: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"{owner}.{name}: expected {expected}, got {value!r}")


def _positive(owner: str, obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        _check(owner, name, isinstance(value, int) and value > 0, "a positive integer", value)


@dataclass(frozen=True)
class VisionConfig:
    """The CLIP vision tower. `pretrained` (a local path or a hub id) loads weights; None builds it from these sizes."""

    pretrained: str | None = None
    image_size: int = 64  # images are resized to this square size before the tower
    patch_size: int = 8
    width: int = 128  # hidden size of the tower
    layers: int = 4
    heads: int = 4
    mlp_dim: int = 512
    # "lora": base weights frozen, LoRA adapters trained (the paper, with pretrained weights); "full": every weight
    # trained (what a tower built from scratch needs); "frozen": nothing trained.
    finetune: Finetune = "full"
    lora_rank: int = 8  # the release: peft defaults r=8, alpha=8, dropout 0
    lora_alpha: int = 8
    lora_dropout: float = 0.0
    lora_targets: tuple[str, ...] = ("q_proj", "v_proj", "out_proj")  # the names HF CLIP's attention uses

    def __post_init__(self) -> None:
        owner = "VisionConfig"
        _positive(owner, self, "image_size", "patch_size", "width", "layers", "heads", "mlp_dim", "lora_rank")
        _check(
            owner, "finetune", self.finetune in ("lora", "full", "frozen"), "'lora', 'full' or 'frozen'", self.finetune
        )
        _check(
            owner,
            "image_size",
            self.image_size % self.patch_size == 0,
            f"a multiple of patch_size={self.patch_size}",
            self.image_size,
        )
        _check(owner, "heads", self.width % self.heads == 0, f"a divisor of width={self.width}", self.heads)
        _check(owner, "lora_dropout", 0.0 <= self.lora_dropout < 1.0, "a value in [0, 1)", self.lora_dropout)
        _check(owner, "lora_targets", len(self.lora_targets) > 0, "at least one module name", self.lora_targets)

    @property
    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2


@dataclass(frozen=True)
class TextConfig:
    """The CLIP text tower; its per-token features are frozen (and so cacheable) unless finetune is "full"."""

    pretrained: str | None = None
    vocab_size: int = CLIP_VOCAB_SIZE
    max_length: int = CLIP_TEXT_POSITIONS
    width: int = 128
    layers: int = 2
    heads: int = 4
    mlp_dim: int = 512
    finetune: Literal["frozen", "full"] = "frozen"
    cache_size: int = 4096  # instructions whose features are kept (a benchmark has tens of distinct ones)

    def __post_init__(self) -> None:
        owner = "TextConfig"
        _positive(owner, self, "vocab_size", "max_length", "width", "layers", "heads", "mlp_dim")
        _check(owner, "finetune", self.finetune in ("frozen", "full"), "'frozen' or 'full'", self.finetune)
        _check(owner, "heads", self.width % self.heads == 0, f"a divisor of width={self.width}", self.heads)
        _check(owner, "cache_size", self.cache_size >= 0, "a non-negative integer", self.cache_size)


@dataclass(frozen=True)
class LossConfig:
    """The point-set loss between predicted and rendered chains, EMD(P, Q) = min over plans of sum gamma_ij C_ij."""

    backend: LossBackend = "exact"  # "exact": optimal assignment (CPU default); "sinkhorn": geomloss (the paper's)
    p: int = 1  # cost C_ij = ||p_i - q_j||^p; the paper writes p=1, the release's geomloss call uses p=2
    sinkhorn_blur: float = 0.05  # geomloss defaults, as in the release
    sinkhorn_scaling: float = 0.5
    sinkhorn_debias: bool = True
    threads: int = 0  # workers for the exact assignment; 0 = one per CPU this process may use
    consistency_weight: float = 0.0  # optional epipolar multi-view term (consistency.py); off, as in the release

    def __post_init__(self) -> None:
        owner = "LossConfig"
        backends = ("exact", "sinkhorn", "pot", "chamfer")
        _check(owner, "backend", self.backend in backends, f"one of {backends}", self.backend)
        _check(owner, "p", self.p in (1, 2), "1 or 2", self.p)
        _check(owner, "sinkhorn_blur", self.sinkhorn_blur > 0, "a positive number", self.sinkhorn_blur)
        _check(owner, "sinkhorn_scaling", 0 < self.sinkhorn_scaling < 1, "a value in (0, 1)", self.sinkhorn_scaling)
        _check(owner, "threads", isinstance(self.threads, int) and self.threads >= 0, "an integer >= 0", self.threads)
        _check(owner, "consistency_weight", self.consistency_weight >= 0, "a weight >= 0", self.consistency_weight)


# The convolution head's width (Fig. A1): conv (D -> 62, kernel 3) then conv (62 -> A, kernel 3) along T, 96.8K
# parameters at D=512 with 8-d actions, the paper's "96K (<0.1%)". VKT's deployment head (vkt_heads.paper_head)
# and BCT's heads (action_head_hidden) both: the paper's BCT "shares the same neural architecture with VKT,
# including the convolution head".
PAPER_HEAD_HIDDEN = 62


@dataclass(frozen=True)
class VKTConfig:
    """The Visual Kinematics Transformer (and BCT, the same network trained on actions)."""

    # "vkt": chains from multi-view dual attention; "single_view": the multi-view layers removed (Table A2);
    # "bct": the same network with per-environment conv heads trained end to end on actions (Table 1).
    variant: Variant = "vkt"
    dim: int = 128  # D, width of kinematics, text and vision tokens inside the blocks
    depth: int = 4  # L, multi-view dual attention blocks
    heads: int = 4
    mlp_dim: int = 512
    cross_attention_dim: int = 64  # inner width of every cross-attention (SAM-style downsampling by 2)
    horizon: int = 10  # T, kinematics tokens: token 0 is the current chain, tokens 1..T-1 the future
    n_points: int = 50  # N, points predicted per chain
    point_head_hidden: int = 256  # width of the MLP that maps a kinematics token to N points
    action_dims: tuple[int, ...] = ()  # BCT: action size of each environment (env_id indexes it)
    action_head_hidden: int = PAPER_HEAD_HIDDEN  # BCT's conv heads (ConvActionHead), VKT's deployment head's size
    action_head_kernel: int = 3
    vision: VisionConfig = field(default_factory=VisionConfig)
    text: TextConfig = field(default_factory=TextConfig)
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        owner = "VKTConfig"
        variants = ("vkt", "single_view", "bct")
        _check(owner, "variant", self.variant in variants, f"one of {variants}", self.variant)
        _positive(owner, self, "dim", "depth", "heads", "mlp_dim", "cross_attention_dim", "horizon", "n_points")
        _positive(owner, self, "point_head_hidden", "action_head_hidden", "action_head_kernel")
        _check(owner, "heads", self.dim % self.heads == 0, f"a divisor of dim={self.dim}", self.heads)
        _check(
            owner,
            "cross_attention_dim",
            self.cross_attention_dim % self.heads == 0,
            f"a multiple of heads={self.heads}",
            self.cross_attention_dim,
        )
        _check(
            owner, "action_head_kernel", self.action_head_kernel % 2 == 1, "an odd kernel size", self.action_head_kernel
        )
        if self.variant == "bct":
            _check(owner, "action_dims", len(self.action_dims) > 0, "one action size per environment for BCT", ())
        _check(
            owner,
            "action_dims",
            all(isinstance(a, int) and a > 0 for a in self.action_dims),
            "positive integers",
            self.action_dims,
        )
        for name, kind in (("vision", VisionConfig), ("text", TextConfig), ("loss", LossConfig)):
            _check(owner, name, isinstance(getattr(self, name), kind), f"a {kind.__name__}", getattr(self, name))

    @property
    def multi_view(self) -> bool:
        return self.variant != "single_view"

    @property
    def predicts_chains(self) -> bool:
        return self.variant != "bct"

    @classmethod
    def from_dict(cls, values: dict[str, Any], base: VKTConfig | None = None) -> VKTConfig:
        """Overrides on top of `base` (default: VKTConfig()), nested as in params.yaml; unknown keys raise."""
        base = base or cls()
        return _override(base, values, "VKTConfig")

    def replace(self, **changes: Any) -> VKTConfig:
        return replace(self, **changes)


def _override(obj: Any, values: dict[str, Any], owner: str) -> Any:
    known = {f.name: f for f in fields(obj)}
    changes = {}
    for key, value in values.items():
        if key not in known:
            raise ValueError(f"{owner}.{key}: no such field{did_you_mean(key, known)}")
        current = getattr(obj, key)
        if isinstance(value, dict) and hasattr(current, "__dataclass_fields__"):
            value = _override(current, value, f"{owner}.{key}")
        elif isinstance(current, tuple) and isinstance(value, list):
            value = tuple(value)
        changes[key] = value
    return replace(obj, **changes)


def _paper() -> VKTConfig:
    """The paper's network, with the widths it leaves open chosen to land on its 114.8M / 32.5M parameters.

    Fixed by the paper: CLIP ViT-B/16 at 224 px (LoRA, base frozen), L=8 blocks, T=20, N=100, D=512. Chosen here:
    8 heads; block MLP 1536 (3D); cross-attention inner width 128 (D/4, head width 16, as in SAM's two-way
    transformer); point head 512 -> 1024 -> 1024 -> 2N; the text and vision projections are one Linear + LayerNorm
    to D (the text tower's 512-d per-token features are frozen and precomputed, so the text tower is not counted,
    as in the release; `VisualKinematicsTransformer.parameter_counts`). Counts, weights + biases:

        Linear(a, b) = ab + b;  LayerNorm(D) = 2D = 1,024
        attention, inner width c: 3 Linear(512, c) + Linear(c, 512) = 2051c + 512
            self-attention (c = D = 512)                                              1,050,624
            cross-attention (c = 128)                                                   263,040
        block MLP: Linear(512, 1536) + Linear(1536, 512)                              1,574,912
        dual attention block: self + 4 cross (q->v, 2 cross-view, v->q) + MLP + 6 LN  3,683,840
        8 blocks                                                                     29,470,720
        final query -> vision cross-attention + LayerNorm                               264,064
        point head: Linear(512, 1024) + Linear(1024, 1024) + Linear(1024, 200)        1,779,912
        vision projection: Linear(768, 512) + LN                                        394,752
        text projection: Linear(512, 512) + LN                                          263,680
        kinematics tokens 20 x 512 + vision positional encoding 196 x 512               110,592
        non-ViT                                                                      32,283,720   (paper 32.5M: 0.993)
        CLIP ViT-B/16 vision tower (embeddings 741,888 + 12 layers x 7,087,872
            + pre/post LayerNorms 3,072)                                             85,799,424
        LoRA r=8 on q_proj, v_proj, out_proj: 36 x (768 x 8 + 8 x 768)                  442,368
        total                                                                       118,525,512   (paper 114.8M: 1.032)

    The paper's two figures imply an 82.3M ViT-B, below ViT-B/16's 85.8M, so no width choice makes both ratios 1;
    non-ViT is matched closely and the total lands 3% high. (The release's MLP 2048 and inner width 256, with a
    1024-wide point head, give 45.1M non-ViT and 131.4M total.) tests/model/test_model_config.py checks both ratios.
    """
    clip = "openai/clip-vit-base-patch16"
    return VKTConfig(
        dim=512,
        depth=8,
        heads=8,
        mlp_dim=1536,
        cross_attention_dim=128,
        horizon=20,
        n_points=100,
        point_head_hidden=1024,
        vision=VisionConfig(
            pretrained=clip,
            image_size=224,
            patch_size=16,
            width=768,
            layers=12,
            heads=12,
            mlp_dim=3072,
            finetune="lora",
        ),
        text=TextConfig(pretrained=clip, width=512, layers=12, heads=8, mlp_dim=2048),
        loss=LossConfig(backend="sinkhorn"),
    )


def _default() -> VKTConfig:
    return VKTConfig()


def _smoke() -> VKTConfig:
    return VKTConfig(
        dim=64,
        depth=2,
        heads=4,
        mlp_dim=128,
        cross_attention_dim=32,
        horizon=4,
        n_points=16,
        point_head_hidden=128,
        action_head_hidden=16,
        vision=VisionConfig(image_size=32, patch_size=8, width=64, layers=2, heads=2, mlp_dim=128),
        text=TextConfig(vocab_size=CLIP_VOCAB_SIZE, width=32, layers=1, heads=2, mlp_dim=64),
    )


PRESETS = {"paper": _paper, "default": _default, "smoke": _smoke}


def preset(name: str, **overrides: Any) -> VKTConfig:
    """The named preset, with optional nested overrides (`preset("smoke", variant="bct", action_dims=(7,))`)."""
    if name not in PRESETS:
        raise ValueError(
            f"preset: unknown name {name!r}, expected one of {sorted(PRESETS)}{did_you_mean(name, PRESETS)}"
        )
    config = PRESETS[name]()
    return config.from_dict(overrides, base=config) if overrides else config
