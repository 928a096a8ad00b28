"""The deterministic greedy nearest-centre matcher of slots to sidecar actors.

Valid (slot, actor) pairs are sorted by (distance, slot index, actor index) and accepted
when both are still unused; there is no distance cutoff (τ_match = ∞). Taking, at each
round, the first minimum of the row-major cost matrix and retiring its row and column is
exactly that order, and runs on the whole batch at once.
"""

from __future__ import annotations

import torch


@torch.no_grad()
def greedy_match(
    pred_xy: torch.Tensor, actor_xy: torch.Tensor, actor_mask: torch.Tensor
) -> torch.Tensor:
    """The actor index matched to every slot (-1 if unmatched).

    ``pred_xy [B, N, 2]``, ``actor_xy [B, A, 2]``, ``actor_mask [B, A]`` → ``[B, N]`` int64.
    """
    b, n, _ = pred_xy.shape
    a = actor_xy.shape[1]
    out = torch.full((b, n), -1, dtype=torch.int64, device=pred_xy.device)
    if a == 0 or n == 0:
        return out
    cost = torch.cdist(pred_xy.double(), actor_xy.double())
    cost = cost.masked_fill(~actor_mask[:, None, :], float("inf"))
    rows = torch.arange(b, device=cost.device)
    for _ in range(min(n, a)):
        flat = cost.view(b, -1)
        best = flat.argmin(dim=1)  # first minimum: lowest cost, then slot, then actor
        ok = torch.isfinite(flat[rows, best])
        if not ok.any():
            break
        s, t = best // a, best % a
        out[rows[ok], s[ok]] = t[ok]
        cost[rows[ok], s[ok], :] = float("inf")
        cost[rows[ok], :, t[ok]] = float("inf")
    return out
