"""What the models return, declared once (dicts, as torch and Lightning pass them around)."""

from __future__ import annotations

from typing import NotRequired, TypedDict

import torch


class WaypointOutput(TypedDict):
    """Every model: ``waypoints [B, T, 2]`` (ego frame, metres), and the planner's
    ``latent [B, d]`` where there is a planner."""

    waypoints: torch.Tensor
    latent: NotRequired[torch.Tensor]


class SlotPredictions(TypedDict):
    """The student interface's per-slot heads, ``[B, N, ...]``."""

    objectness: torch.Tensor  # [B, N] logits
    # `class` is a keyword: the key is read as slots["class"].
    centre: torch.Tensor  # [B, N, 2] metres, ego frame
    size: torch.Tensor  # [B, N, 3] length, width, height, metres
    heading: torch.Tensor  # [B, N, 2] sin, cos
    velocity: torch.Tensor  # [B, N, 2] m/s, ego frame
    depth: torch.Tensor  # [B, N] metres along the best view's axis
    view: torch.Tensor  # [B, N, 4] logits
    box: torch.Tensor  # [B, N, 4] normalised image box


class StudentOutput(WaypointOutput):
    """The student interface adds its slots, the selector's scores ``[B, N]``, the hard
    top-K ``selected [B, K]`` and the selected slots' ``futures [B, K, T_a, 6]``."""

    slots: SlotPredictions
    scores: torch.Tensor
    selected: torch.Tensor
    futures: torch.Tensor
