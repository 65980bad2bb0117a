"""The Visual Kinematics Transformer (VKT), read top-down like the paper's Figure 3.

    images (B, V, 3, H, W) --CLIP vision--> vision tokens (B, V, P, D)   + one image positional encoding, all views
    instruction (B, L)     --CLIP text----> text tokens (B, L, D)
    queries = [kinematics_tokens (T, D) ; text tokens]                    (B, V, Q = T + L, D), the same in every view
    L x DualAttentionBlock:
        (1) query self-attention                                         (orange)
        (2) query -> vision cross-attention within each view, then MLP   (green)
        (3) multi-view attention: queries and vision tokens each attend  (blue)
            to the other views' tokens (own view and padded views masked)
        (4) vision -> query cross-attention within each view             (green)
    final query -> vision attention; the T kinematics tokens (B, V, T, D) --MLP--> T point sets (B, V, T, N, 2)

Post-LayerNorm residuals throughout, as in the release. There is no camera embedding, so any number of views in any
order works, and a batch may mix environments with different view counts (`view_mask`). Variants: "single_view"
removes step (3) (actions are then averaged over views at deployment); "bct" is the same network whose kinematics
tokens feed per-environment conv heads trained end to end on actions, with no point head.

Multi-view consistency: the paper says the future point sets of different views are trained to be consistent; the
authors' release relies on the cross-view attention alone and has no such loss term. Here the cross-view attention
is always there and an epipolar consistency term (`vkt_model.consistency`) is available, off by default
(`LossConfig.consistency_weight = 0`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from vkt_model.action_head import ConvActionHead
from vkt_model.config import VKTConfig
from vkt_model.encoders import TextEncoder, VisionEncoder


class Attention(nn.Module):
    """Multi-head attention with queries, keys and values projected to `inner` channels (inner < dim: downsampled).

    `allowed` (N, Lq or 1, Lk) bool says which keys each query may see; a query that may see none gets a zero
    update, so its residual passes through unchanged (a sample with one view has no other view to attend to).
    """

    def __init__(self, dim: int, heads: int, inner: int):
        super().__init__()
        self.heads = heads
        self.q_proj = nn.Linear(dim, inner)
        self.k_proj = nn.Linear(dim, inner)
        self.v_proj = nn.Linear(dim, inner)
        self.out_proj = nn.Linear(inner, dim)

    def forward(
        self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, allowed: torch.Tensor | None = None
    ) -> torch.Tensor:
        N, Lq, _ = q.shape
        q = self.q_proj(q).unflatten(-1, (self.heads, -1)).transpose(1, 2)  # (N, h, Lq, inner / h)
        k = self.k_proj(k).unflatten(-1, (self.heads, -1)).transpose(1, 2)  # (N, h, Lk, inner / h)
        v = self.v_proj(v).unflatten(-1, (self.heads, -1)).transpose(1, 2)  # (N, h, Lk, inner / h)
        mask = seen = None
        if allowed is not None:
            seen = allowed.any(-1, keepdim=True)  # (N, Lq or 1, 1)
            mask = (allowed | ~seen).unsqueeze(1)  # (N, 1, Lq or 1, Lk); blind rows attend anywhere, zeroed below
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (N, h, Lq, inner / h)
        out = self.out_proj(out.transpose(1, 2).reshape(N, Lq, -1))  # (N, Lq, D)
        return out if seen is None else out * seen


class MLP(nn.Module):
    def __init__(self, dim: int, hidden: int, out: int | None = None, layers: int = 2):
        super().__init__()
        widths = [dim] + [hidden] * (layers - 1) + [out or dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x) if i == 0 else layer(F.gelu(x))
        return x


def per_view(x: torch.Tensor) -> torch.Tensor:
    """(B, V, S, D) -> (B * V, S, D): one attention problem per view."""
    return x.flatten(0, 1)


def cross_view_attention(attn: Attention, x: torch.Tensor, pe: torch.Tensor, key_ok: torch.Tensor) -> torch.Tensor:
    """Each token of each view attends to the tokens of the *other* real views. x (B, V, S, D) -> (B, V, S, D)."""
    B, V, S, D = x.shape
    view = torch.arange(V, device=x.device).repeat_interleave(S)  # (V * S,) the view of each token
    other_view = view[:, None] != view[None, :]  # (VS, VS): a token's own view is masked
    allowed = other_view & key_ok.reshape(B, 1, V * S)  # (B, VS, VS): padded views and padded text masked
    q = (x + pe).reshape(B, V * S, D)
    return attn(q, q, x.reshape(B, V * S, D), allowed).reshape(B, V, S, D)


class DualAttentionBlock(nn.Module):
    """The multi-view dual attention block of Fig. 3, steps (1)-(4); `multi_view=False` drops step (3)."""

    def __init__(self, config: VKTConfig):
        super().__init__()
        D, H, C = config.dim, config.heads, config.cross_attention_dim
        self.self_attn = Attention(D, H, D)
        self.norm_self = nn.LayerNorm(D)
        self.query_to_vision = Attention(D, H, C)
        self.norm_query_to_vision = nn.LayerNorm(D)
        self.mlp = MLP(D, config.mlp_dim)
        self.norm_mlp = nn.LayerNorm(D)
        self.multi_view = config.multi_view
        if self.multi_view:
            self.cross_view_queries = Attention(D, H, C)
            self.norm_cross_view_queries = nn.LayerNorm(D)
            self.cross_view_vision = Attention(D, H, C)
            self.norm_cross_view_vision = nn.LayerNorm(D)
        self.vision_to_query = Attention(D, H, C)
        self.norm_vision_to_query = nn.LayerNorm(D)

    def forward(
        self,
        queries: torch.Tensor,  # (B, V, Q, D)
        vision: torch.Tensor,  # (B, V, P, D)
        query_pe: torch.Tensor,  # (B, 1, Q, D): the initial queries, re-added at every attention (SAM-style)
        vision_pe: torch.Tensor,  # (1, 1, P, D): one image positional encoding shared by all views
        query_ok: torch.Tensor,  # (B, V, Q) bool: real text tokens of real views (kinematics tokens always)
        view_mask: torch.Tensor,  # (B, V) bool
    ) -> tuple[torch.Tensor, torch.Tensor]:
        B, V, Q, D = queries.shape
        P = vision.shape[2]
        q_keys = per_view(query_ok).unsqueeze(1)  # (BV, 1, Q)

        # (1) query self-attention, within each view
        q = per_view(queries + query_pe)  # (BV, Q, D)
        x = per_view(queries) + self.self_attn(q, q, per_view(queries), q_keys)
        queries = self.norm_self(x).view(B, V, Q, D)

        # (2) query -> vision cross-attention within each view, then the MLP on the queries
        x = self.query_to_vision(per_view(queries + query_pe), per_view(vision + vision_pe), per_view(vision))
        queries = self.norm_query_to_vision(queries + x.view(B, V, Q, D))
        queries = self.norm_mlp(queries + self.mlp(queries))

        # (3) multi-view attention: query tokens and vision tokens each attend to the other views' tokens
        if self.multi_view:
            x = cross_view_attention(self.cross_view_queries, queries, query_pe, query_ok)
            vision_ok = view_mask.unsqueeze(-1).expand(B, V, P)  # (B, V, P)
            y = cross_view_attention(self.cross_view_vision, vision, vision_pe, vision_ok)
            queries = self.norm_cross_view_queries(queries + x)
            vision = self.norm_cross_view_vision(vision + y)

        # (4) vision -> query cross-attention within each view
        y = self.vision_to_query(per_view(vision + vision_pe), per_view(queries + query_pe), per_view(queries), q_keys)
        vision = self.norm_vision_to_query(vision + y.view(B, V, P, D))
        return queries, vision


@dataclass(frozen=True)
class VKTOutput:
    kinematics_tokens: torch.Tensor  # (B, V, T, D); zeros for padded views
    chains: torch.Tensor | None  # (B, V, T, N, 2) in [-1, 1]; zeros for padded views; None for BCT
    actions: torch.Tensor | None  # (B, T, A) BCT only: per-view head outputs averaged over real views, zero-padded


class VisualKinematicsTransformer(nn.Module):
    """VKT (and BCT and single-view VKT, by `config.variant`). See the module docstring for the data flow."""

    def __init__(self, config: VKTConfig):
        super().__init__()
        self.config = config
        D, T = config.dim, config.horizon
        self.vision_encoder = VisionEncoder(config.vision)
        self.text_encoder = TextEncoder(config.text)
        self.vision_proj = nn.Sequential(nn.Linear(self.vision_encoder.width, D), nn.LayerNorm(D))
        self.text_proj = nn.Sequential(nn.Linear(self.text_encoder.width, D), nn.LayerNorm(D))
        self.kinematics_tokens = nn.Parameter(torch.randn(T, D))  # learned; token 0 = the current chain
        self.vision_pe = nn.Parameter(torch.randn(config.vision.num_patches, D))  # one for all views
        self.blocks = nn.ModuleList(DualAttentionBlock(config) for _ in range(config.depth))
        self.final_query_to_vision = Attention(D, config.heads, config.cross_attention_dim)
        self.norm_final = nn.LayerNorm(D)
        if config.predicts_chains:
            self.point_head = MLP(D, config.point_head_hidden, 2 * config.n_points, layers=3)
        if config.variant == "bct":
            self.action_heads = nn.ModuleList(
                ConvActionHead(D, a, config.action_head_hidden, config.action_head_kernel) for a in config.action_dims
            )

    def encode_text(self, text_tokens: torch.Tensor, text_mask: torch.Tensor) -> torch.Tensor:
        """Per-token CLIP text features (B, L, text width): frozen and cached, so a data pipeline may precompute."""
        return self.text_encoder(text_tokens, text_mask)

    def forward(
        self,
        images: torch.Tensor,  # (B, V, 3, H, W) in [0, 1]
        view_mask: torch.Tensor,  # (B, V) bool
        text_mask: torch.Tensor,  # (B, L) bool
        text_tokens: torch.Tensor | None = None,  # (B, L) int64, or
        text_features: torch.Tensor | None = None,  # (B, L, text width) from encode_text
        env_id: torch.Tensor | None = None,  # (B,) int64, BCT only: which conv head
    ) -> VKTOutput:
        B, V = view_mask.shape
        T, D = self.config.horizon, self.config.dim
        view_mask = view_mask.bool()
        if not view_mask.any(-1).all():
            raise ValueError("view_mask: every sample needs at least one real view")
        if text_features is None:
            if text_tokens is None:
                raise ValueError("forward needs text_tokens or text_features")
            text_features = self.encode_text(text_tokens, text_mask)

        # vision tokens of the real views only; padded views stay zero
        real = view_mask.flatten()  # (B * V,)
        tokens = self.vision_proj(self.vision_encoder(images.flatten(0, 1)[real]))  # (R, P, D)
        vision = tokens.new_zeros(B * V, *tokens.shape[1:]).index_put((real.nonzero()[:, 0],), tokens)
        vision = vision.view(B, V, -1, D)  # (B, V, P, D)
        vision_pe = self.vision_pe[None, None]  # (1, 1, P, D)

        # queries: [kinematics tokens ; text tokens], identical in every view
        text = self.text_proj(text_features)  # (B, L, D)
        query0 = torch.cat([self.kinematics_tokens.expand(B, T, D), text], dim=1)  # (B, Q, D)
        query_pe = query0.unsqueeze(1)  # (B, 1, Q, D)
        queries = query_pe.expand(B, V, *query0.shape[1:])  # (B, V, Q, D)
        token_ok = torch.cat([text_mask.new_ones(B, T), text_mask], dim=1).bool()  # (B, Q)
        query_ok = token_ok.unsqueeze(1) & view_mask.unsqueeze(-1)  # (B, V, Q)

        for block in self.blocks:
            queries, vision = block(queries, vision, query_pe, vision_pe, query_ok, view_mask)

        x = self.final_query_to_vision(per_view(queries + query_pe), per_view(vision + vision_pe), per_view(vision))
        queries = self.norm_final(queries + x.view_as(queries))
        real_view = view_mask[..., None, None].to(queries.dtype)  # (B, V, 1, 1)
        kinematics = queries[:, :, :T] * real_view  # (B, V, T, D)

        chains = actions = None
        if self.config.predicts_chains:
            points = torch.tanh(self.point_head(kinematics))  # (B, V, T, 2N)
            chains = points.unflatten(-1, (self.config.n_points, 2)) * real_view.unsqueeze(-1)  # (B, V, T, N, 2)
        if self.config.variant == "bct":
            actions = self._actions(kinematics, view_mask, env_id)
        return VKTOutput(kinematics_tokens=kinematics, chains=chains, actions=actions)

    def _actions(self, kinematics: torch.Tensor, view_mask: torch.Tensor, env_id: torch.Tensor | None) -> torch.Tensor:
        """BCT: each environment's conv head on every real view's tokens, averaged over views -> (B, T, A_max)."""
        if env_id is None:
            raise ValueError("the BCT variant needs env_id to choose each sample's action head")
        B, V, T, _ = kinematics.shape
        if int(env_id.min()) < 0 or int(env_id.max()) >= len(self.action_heads):
            raise ValueError(f"env_id {env_id.tolist()} out of range for {len(self.action_heads)} action heads")
        A = max(self.config.action_dims)
        actions = kinematics.new_zeros(B, T, A)
        weights = view_mask.to(kinematics.dtype) / view_mask.sum(-1, keepdim=True)  # (B, V)
        for env in env_id.unique().tolist():
            rows = (env_id == env).nonzero()[:, 0]  # samples of this environment
            head = self.action_heads[env]
            per_view_actions = head(kinematics[rows].flatten(0, 1)).view(len(rows), V, T, -1)  # (b, V, T, A_env)
            mean = (per_view_actions * weights[rows, :, None, None]).sum(1)  # (b, T, A_env)
            actions = actions.index_put((rows,), F.pad(mean, (0, A - head.action_dim)))  # zero-padded to A
        return actions

    def parameter_counts(self) -> dict[str, int]:
        """total = everything but the text tower (its features are frozen and precomputable, as in the release)."""

        def count(module: nn.Module, trainable_only: bool = False) -> int:
            return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)

        text = count(self.text_encoder)
        vision = count(self.vision_encoder)
        total = count(self) - text
        lora = sum(p.numel() for n, p in self.vision_encoder.named_parameters() if "lora_" in n)
        return {
            "total": total,
            "vision_encoder": vision,
            "vision_lora": lora,
            "non_vision": total - vision,
            "text_encoder": text,
            "trainable": count(self, trainable_only=True),
        }
