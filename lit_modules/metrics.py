"""Waypoint metrics as torchmetrics ``Metric``s with sum-reduced states (correct for any
batch size and under DDP; inputs are never mutated), and the per-sample selector counts and
actor-future errors that :mod:`lit_modules.diagnostics` turns into Recall@K and Dyn-FDE.

Masks (DESIGN §9): a sample's ADE is the mean L2 over its valid steps and ADE the mean
over samples with at least one valid step; FDE is the L2 at the final horizon over samples
whose final waypoint is valid; the horizon-wise L2 at h averages the samples whose step h
is valid.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric

from datamodules.constants import WAYPOINT_STEP_S


def displacement(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Euclidean distance over the last axis, in float32: the one definition of a waypoint's
    (and an actor future's) error behind ADE, FDE, horizon L2 and Dyn-FDE, in validation
    and in the records alike."""
    return torch.linalg.vector_norm(pred.float() - target.float(), dim=-1)


def waypoint_errors(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-sample, per-horizon displacement ``[B, T]``, NaN where the target is masked: the
    records' ``ade`` (its mean over T), ``fde`` (its last column) and ``l2_h*``."""
    return displacement(pred, target).masked_fill(~mask.bool(), float("nan"))


class _Mean(Metric):
    """A mean of per-sample values: a float64 sum and an integer count, both sum-reduced."""

    full_state_update = False
    higher_is_better = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("total", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def compute(self) -> torch.Tensor:
        return (self.total / self.count).float() if self.count > 0 else torch.tensor(float("nan"))


class ADE(_Mean):
    def update(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        err = displacement(pred, target)
        m = mask.to(err.dtype)
        n = m.sum(-1)
        has = n > 0
        per = (err * m).sum(-1)[has] / n[has]
        self.total += per.double().sum()
        self.count += has.sum()


class FDE(_Mean):
    def update(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        err = displacement(pred[:, -1], target[:, -1])
        valid = mask[:, -1].bool()
        self.total += err[valid].double().sum()
        self.count += valid.sum()


class HorizonL2(Metric):
    """L2 at each horizon ``[T]`` (named ``l2@0.5s`` ... by :func:`horizon_names`)."""

    full_state_update = False
    higher_is_better = False

    def __init__(self, horizon: int, **kwargs):
        super().__init__(**kwargs)
        self.horizon = horizon
        self.add_state("total", torch.zeros(horizon, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros(horizon, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        err = displacement(pred, target)
        m = mask.bool()
        self.total += (err * m).double().sum(0)
        self.count += m.sum(0)

    def compute(self) -> torch.Tensor:
        out = self.total / self.count.clamp(min=1)
        out[self.count == 0] = float("nan")
        return out.float()


def horizon_names(horizon: int, step_s: float = WAYPOINT_STEP_S) -> list[str]:
    return [f"l2@{step_s * (h + 1):.1f}s" for h in range(horizon)]


def _topk_matched(scores: torch.Tensor, matched: torch.Tensor, k: int) -> torch.Tensor:
    """``[B, N]`` bool: the top-``k`` slots by score among the matched ones."""
    masked = scores.masked_fill(matched < 0, float("-inf"))
    top = masked.topk(min(k, scores.shape[1]), dim=1).indices
    chosen = torch.zeros_like(matched, dtype=torch.bool).scatter_(1, top, True)
    return chosen & (matched >= 0)


def selector_counts(
    scores, matched, relevant, k: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per sample: relevant matched slots in the top ``k`` (hits), top-``k`` matched slots,
    and relevant matched slots. ``scores [B, N]``, ``matched [B, N]``, ``relevant [B, A]``."""
    rel = relevant.gather(1, matched.clamp(min=0)) & (matched >= 0)
    top = _topk_matched(scores, matched, k)
    return (top & rel).sum(1), top.sum(1), rel.sum(1)


def dynamics_errors(futures, selected, matched, actor_future, actor_future_mask):
    """Per sample: the summed per-slot mean L2 over valid steps and its slot count (Dyn-ADE),
    the summed final-step L2 and its count (Dyn-FDE), over selected slots matched to an actor."""
    actor = matched.gather(1, selected)
    ok = actor >= 0
    idx = actor.clamp(min=0)
    tgt = actor_future.gather(1, idx[..., None, None].expand(-1, -1, *actor_future.shape[2:]))
    mask = (
        actor_future_mask.gather(1, idx[..., None].expand(-1, -1, actor_future_mask.shape[2]))
        & ok[..., None]
    )
    err = displacement(futures[..., :2], tgt[..., :2])  # [B, K, T_a]
    n = mask.sum(-1)
    per_slot = torch.where(
        n > 0, (err * mask).sum(-1) / n.clamp(min=1), torch.zeros_like(err[..., 0])
    )
    last = mask[..., -1]
    return per_slot.sum(1), (n > 0).sum(1), (err[..., -1] * last).sum(1), last.sum(1)
