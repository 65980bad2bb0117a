"""Learning works end to end: 200 steps on one batch cut the exact EMD at least tenfold (smoke config, seconds)."""

from __future__ import annotations

import time

import torch

from vkt_model import LossConfig, VisualKinematicsTransformer, chain_loss, training_loss


def test_two_hundred_steps_on_one_batch_reduce_the_emd_tenfold(smoke, batch_factory):
    torch.manual_seed(0)
    model = VisualKinematicsTransformer(smoke).train()
    batch = batch_factory(smoke, batch_size=2, views=2, real_views=[2, 1], seed=1)
    features = model.encode_text(batch.text_tokens, batch.text_mask)  # frozen: computed once, as a trainer caches
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-3, weight_decay=1e-3)
    exact = LossConfig(backend="exact")

    def emd() -> float:
        model.eval()
        with torch.no_grad():
            out = model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
        model.train()
        return chain_loss(out.chains, batch.chains, batch.chain_visible, exact).loss.item()

    start, began = emd(), time.perf_counter()
    for _ in range(200):
        out = model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
        loss, _ = training_loss(out, batch, smoke)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    end = emd()
    assert end < start / 10, f"EMD {start:.4f} -> {end:.4f} after 200 steps ({time.perf_counter() - began:.1f} s)"
