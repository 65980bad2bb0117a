"""CLIP's vision and text transformers in plain torch, laid out as CLIP's released checkpoints are.

The parameters carry the names of CLIP's checkpoints in Hugging Face's layout (`embeddings.patch_embedding`,
`encoder.layers.N.self_attn.q_proj`, `pre_layrnorm`, ...), so a downloaded model folder (config.json and
model.safetensors of a CLIPModel, CLIPVisionModel or CLIPTextModel) loads into them as it is (`load_tower`), and
a tower built at random is initialised as CLIP is. Only the towers' per-token outputs are built: VKT uses the vision
tower's patch tokens and the text tower's token features, never CLIP's pooled embeddings or projections.

Built here rather than taken from transformers, whose import costs every stage process 4 to 6 s on 2 CPU cores (the
smoke profile runs 50 such processes); tests/model/test_clip_towers.py checks that both towers give transformers'
outputs on the same checkpoint.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")  # a model folder's weights, in order of preference
ACTIVATIONS = {
    "quick_gelu": lambda x: x * torch.sigmoid(1.702 * x),  # CLIP's own
    "gelu": F.gelu,
}


@dataclass(frozen=True)
class TowerShape:
    """A tower's sizes, in the names of CLIP's config.json."""

    hidden_size: int
    intermediate_size: int
    num_hidden_layers: int
    num_attention_heads: int
    hidden_act: str = "quick_gelu"
    layer_norm_eps: float = 1e-5
    image_size: int = 224  # vision
    patch_size: int = 16  # vision
    vocab_size: int = 49408  # text
    max_position_embeddings: int = 77  # text

    def __post_init__(self):
        if self.hidden_act not in ACTIVATIONS:
            raise ValueError(f"CLIP hidden_act {self.hidden_act!r}: expected one of {sorted(ACTIVATIONS)}")
        if self.hidden_size % self.num_attention_heads:
            raise ValueError(
                f"CLIP hidden_size={self.hidden_size} is not a multiple of num_attention_heads="
                f"{self.num_attention_heads}"
            )


class Attention(nn.Module):
    def __init__(self, shape: TowerShape):
        super().__init__()
        width = shape.hidden_size
        self.heads = shape.num_attention_heads
        self.q_proj, self.k_proj, self.v_proj, self.out_proj = (nn.Linear(width, width) for _ in range(4))

    def forward(self, x: torch.Tensor, allowed: torch.Tensor | None) -> torch.Tensor:
        B, L, D = x.shape
        q, k, v = (p(x).view(B, L, self.heads, D // self.heads).transpose(1, 2) for p in self.split())
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed)  # (B, heads, L, D / heads)
        return self.out_proj(out.transpose(1, 2).reshape(B, L, D))

    def split(self) -> tuple[nn.Linear, nn.Linear, nn.Linear]:
        return self.q_proj, self.k_proj, self.v_proj


class MLP(nn.Module):
    def __init__(self, shape: TowerShape):
        super().__init__()
        self.activation = ACTIVATIONS[shape.hidden_act]
        self.fc1 = nn.Linear(shape.hidden_size, shape.intermediate_size)
        self.fc2 = nn.Linear(shape.intermediate_size, shape.hidden_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.activation(self.fc1(x)))


class EncoderLayer(nn.Module):
    """Pre-norm: x + attention(norm(x)), then x + MLP(norm(x))."""

    def __init__(self, shape: TowerShape):
        super().__init__()
        self.self_attn = Attention(shape)
        self.layer_norm1 = nn.LayerNorm(shape.hidden_size, eps=shape.layer_norm_eps)
        self.mlp = MLP(shape)
        self.layer_norm2 = nn.LayerNorm(shape.hidden_size, eps=shape.layer_norm_eps)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor | None = None) -> torch.Tensor:
        x = x + self.self_attn(self.layer_norm1(x), allowed)
        return x + self.mlp(self.layer_norm2(x))


class Encoder(nn.Module):
    def __init__(self, shape: TowerShape):
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(shape) for _ in range(shape.num_hidden_layers))

    def forward(self, x: torch.Tensor, allowed: torch.Tensor | None = None) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, allowed)
        return x


class VisionEmbeddings(nn.Module):
    def __init__(self, shape: TowerShape):
        super().__init__()
        width, patch = shape.hidden_size, shape.patch_size
        self.class_embedding = nn.Parameter(torch.empty(width))
        self.patch_embedding = nn.Conv2d(3, width, kernel_size=patch, stride=patch, bias=False)
        self.position_embedding = nn.Embedding((shape.image_size // patch) ** 2 + 1, width)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        patches = self.patch_embedding(pixels.to(self.patch_embedding.weight.dtype)).flatten(2).transpose(1, 2)
        first = self.class_embedding.expand(len(pixels), 1, -1)
        return torch.cat([first, patches], dim=1) + self.position_embedding.weight


class VisionTransformer(nn.Module):
    """Normalised pixels (N, 3, S, S) -> the encoder's tokens (N, 1 + P, width), class token first, before CLIP's
    final LayerNorm (`post_layernorm`, which CLIP applies to the class token alone)."""

    def __init__(self, shape: TowerShape):
        super().__init__()
        self.shape = shape
        self.embeddings = VisionEmbeddings(shape)
        self.pre_layrnorm = nn.LayerNorm(shape.hidden_size, eps=shape.layer_norm_eps)  # CLIP's spelling
        self.encoder = Encoder(shape)
        self.post_layernorm = nn.LayerNorm(shape.hidden_size, eps=shape.layer_norm_eps)
        _initialise(self, shape)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.pre_layrnorm(self.embeddings(pixels)))


class TextEmbeddings(nn.Module):
    def __init__(self, shape: TowerShape):
        super().__init__()
        self.token_embedding = nn.Embedding(shape.vocab_size, shape.hidden_size)
        self.position_embedding = nn.Embedding(shape.max_position_embeddings, shape.hidden_size)

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        return self.token_embedding(ids) + self.position_embedding.weight[: ids.shape[1]]


class TextTransformer(nn.Module):
    """Token ids (B, L) and their mask of real tokens -> per-token features (B, L, width) after the final LayerNorm.
    Attention is causal and skips padding; a row with no real token attends to all (its features are padding)."""

    def __init__(self, shape: TowerShape):
        super().__init__()
        self.shape = shape
        self.embeddings = TextEmbeddings(shape)
        self.encoder = Encoder(shape)
        self.final_layer_norm = nn.LayerNorm(shape.hidden_size, eps=shape.layer_norm_eps)
        _initialise(self, shape)

    def forward(self, ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        L = ids.shape[1]
        causal = torch.ones(L, L, dtype=torch.bool, device=ids.device).tril()
        allowed = causal & mask.bool()[:, None, None, :]  # (B, 1, L, L): query row, key column
        allowed = allowed | ~allowed.any(-1, keepdim=True)
        return self.final_layer_norm(self.encoder(self.embeddings(ids), allowed))


def _initialise(tower: nn.Module, shape: TowerShape) -> None:
    """CLIP's initialisation: normal weights of standard deviation 0.02 (embeddings), width^-0.5 (the class
    embedding, attention outputs), scaled by depth for the attention inputs and second MLP layers; zero biases."""
    width, depth = shape.hidden_size, shape.num_hidden_layers
    inner = width**-0.5 * (2 * depth) ** -0.5
    for module in tower.modules():
        if isinstance(module, nn.LayerNorm):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
        elif isinstance(module, nn.Linear):
            nn.init.zeros_(module.bias)
        elif isinstance(module, nn.Embedding):
            nn.init.normal_(module.weight, std=0.02)
        elif isinstance(module, Attention):
            for projection in module.split():
                nn.init.normal_(projection.weight, std=inner)
            nn.init.normal_(module.out_proj.weight, std=width**-0.5)
        elif isinstance(module, MLP):
            nn.init.normal_(module.fc1.weight, std=(2 * width) ** -0.5)
            nn.init.normal_(module.fc2.weight, std=inner)
        elif isinstance(module, VisionEmbeddings):
            nn.init.normal_(module.class_embedding, std=width**-0.5)
            nn.init.normal_(module.patch_embedding.weight, std=0.02)


# what a config.json that leaves a field out means by it: CLIP's config defaults (ViT-B/32's vision tower; the text
# tower of every released CLIP of that width), as transformers fills them in when it reads such a file
CONFIG_DEFAULTS = {
    "vision": {
        "hidden_size": 768,
        "intermediate_size": 3072,
        "num_hidden_layers": 12,
        "num_attention_heads": 12,
        "image_size": 224,
        "patch_size": 32,
    },
    "text": {
        "hidden_size": 512,
        "intermediate_size": 2048,
        "num_hidden_layers": 12,
        "num_attention_heads": 8,
        "vocab_size": 49408,
        "max_position_embeddings": 77,
    },
}
# each tower: its key prefix in a CLIPModel's weights, its entry in a CLIPModel's config.json, its module
TOWERS = {
    "vision": ("vision_model", "vision_config", VisionTransformer),
    "text": ("text_model", "text_config", TextTransformer),
}


def tower_shape(folder: Path, tower: str) -> TowerShape:
    """The sizes in a model folder's config.json: a CLIPModel's (both towers' configs nested) or one tower's; a
    field it leaves out has CLIP's default value."""
    path = Path(folder) / "config.json"
    try:
        config = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"CLIP config {path}: not readable JSON ({err})") from err
    config = CONFIG_DEFAULTS[tower] | config.get(TOWERS[tower][1], config)
    return TowerShape(**{f.name: config[f.name] for f in fields(TowerShape) if f.name in config})


def read_weights(folder: Path) -> dict[str, torch.Tensor]:
    folder = Path(folder)
    for name in WEIGHT_FILES:
        path = folder / name
        if path.is_file():
            if name.endswith(".safetensors"):
                from safetensors.torch import load_file

                return load_file(path)
            return torch.load(path, map_location="cpu", weights_only=True)
    raise FileNotFoundError(f"CLIP weights: none of {list(WEIGHT_FILES)} in {folder}")


def load_tower(folder: Path, tower: str) -> VisionTransformer | TextTransformer:
    """The `tower` ("vision" or "text") of the CLIP checkpoint in `folder`, every parameter from its file; a
    weight the file lacks, or one of another shape, is an error naming it."""
    prefix, _, build = TOWERS[tower]
    shape = tower_shape(folder, tower)
    with torch.device("meta"):
        model = build(shape)
    weights = read_weights(folder)
    state = {k.removeprefix(f"{prefix}."): v for k, v in weights.items() if k.startswith(f"{prefix}.")}
    if not state:  # a tower saved on its own, without the prefix
        state = dict(weights)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    if missing:
        raise ValueError(f"CLIP weights in {folder}: the {tower} tower's {missing[:5]} (of {len(missing)}) are missing")
    wrong = [
        f"{key}: {tuple(state[key].shape)}, expected {tuple(value.shape)}"
        for key, value in expected.items()
        if state[key].shape != value.shape
    ]
    if wrong:
        raise ValueError(f"CLIP weights in {folder}: " + "; ".join(wrong[:5]))
    model.load_state_dict({k: state[k].float() for k in expected}, assign=True)
    return model
