"""Waypoint and actor metrics as torchmetrics ``Metric``s with sum-reduced states (correct
for any batch size and under DDP; inputs are never mutated).

Masks (DESIGN §9): a sample's ADE is the mean L2 over its valid steps and ADE the mean
over samples with at least one valid step; FDE is the L2 at the final horizon over samples
whose final waypoint is valid; the horizon-wise L2 at h averages the samples whose step h
is valid.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric


def _l2(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(pred.float() - target.float(), dim=-1)


class ADE(Metric):
    full_state_update = False
    higher_is_better = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("total", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        err = _l2(pred, target)
        m = mask.to(err.dtype)
        n = m.sum(-1)
        has = n > 0
        per = (err * m).sum(-1)[has] / n[has]
        self.total += per.double().sum()
        self.count += has.sum()

    def compute(self) -> torch.Tensor:
        return (self.total / self.count).float() if self.count > 0 else torch.tensor(float("nan"))


class FDE(Metric):
    full_state_update = False
    higher_is_better = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("total", torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> None:
        err = _l2(pred[:, -1], target[:, -1])
        valid = mask[:, -1].bool()
        self.total += err[valid].double().sum()
        self.count += valid.sum()

    def compute(self) -> torch.Tensor:
        return (self.total / self.count).float() if self.count > 0 else torch.tensor(float("nan"))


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
        err = _l2(pred, target)
        m = mask.bool()
        self.total += (err * m).double().sum(0)
        self.count += m.sum(0)

    def compute(self) -> torch.Tensor:
        out = self.total / self.count.clamp(min=1)
        out[self.count == 0] = float("nan")
        return out.float()


def horizon_names(horizon: int, step_s: float = 0.5) -> list[str]:
    return [f"l2@{step_s * (h + 1):.1f}s" for h in range(horizon)]
