"""Building blocks shared by every model: the ego/route conditioning ρ(e, r), MLPs, and the
actor-conditioned Transformer planner with its waypoint decoder d([q, c])."""

from __future__ import annotations

import torch
from torch import nn

from datamodules.constants import EGO_FEATURES, NUM_COMMANDS
from lit_modules.config import PlannerConfig

# Input scales: speed, acceleration, yaw rate, then the target point.
EGO_SCALE = (10.0, 5.0, 0.5)
TARGET_SCALE = 25.0
# The privileged tables' features in the units of the slot heads' outputs (positions and
# distances / 20 m, velocities / 5 m/s, sizes / 2 m), so every input starts near 1 as the
# ego features do: actors (x, y, sin, cos, length, width, height, vx, vy, distance),
# their futures (x, y, sin, cos, vx, vy per step) and lights (x, y, sin, cos, states).
ACTOR_SCALE = (20.0, 20.0, 1.0, 1.0, 2.0, 2.0, 2.0, 5.0, 5.0, 20.0)
FUTURE_SCALE = (20.0, 20.0, 1.0, 1.0, 5.0, 5.0)
LIGHT_SCALE = (20.0, 20.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
# The route ahead: its points' x, y, then the junction and stop-line distances beside their
# "none ahead" flags (ROUTE_SCALARS).
ROUTE_SCALE = (20.0, 20.0)
ROUTE_SCALAR_SCALE = (20.0, 1.0, 20.0, 1.0)


def gather_rows(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows of ``x [B, A, ...]`` at ``idx [B, N]``, -1 clamped to 0 (callers mask those)."""
    i = idx.clamp(min=0)
    return x.gather(1, i.view(*i.shape, *([1] * (x.dim() - 2))).expand(-1, -1, *x.shape[2:]))


def mlp(sizes: list[int], dropout: float = 0.0) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers += [nn.GELU(), nn.Dropout(dropout)]
    return nn.Sequential(*layers)


def ego_route_features(
    ego: torch.Tensor, command: torch.Tensor, target_point: torch.Tensor
) -> torch.Tensor:
    """The normalised (e, r) vector: ego state, one-hot RoadOption, target point."""
    scale = ego.new_tensor(EGO_SCALE)
    onehot = nn.functional.one_hot((command - 1).clamp(0, NUM_COMMANDS - 1), NUM_COMMANDS).to(
        ego.dtype
    )
    return torch.cat([ego / scale, onehot, target_point / TARGET_SCALE], dim=-1)


EGO_ROUTE_DIM = EGO_FEATURES + NUM_COMMANDS + 2


class Conditioning(nn.Module):
    """ρ(e, r): the ego query from ego state and route (command and target point)."""

    def __init__(self, dim: int, dropout: float):
        super().__init__()
        self.net = mlp([EGO_ROUTE_DIM, dim, dim], dropout)

    def forward(self, ego, command, target_point) -> torch.Tensor:
        return self.net(ego_route_features(ego, command, target_point))


def decoder_stack(cfg: PlannerConfig, layers: int) -> nn.TransformerDecoder:
    layer = nn.TransformerDecoderLayer(
        cfg.hidden,
        cfg.heads,
        int(cfg.hidden * cfg.mlp_ratio),
        cfg.dropout,
        activation="gelu",
        batch_first=True,
        norm_first=True,
    )
    return nn.TransformerDecoder(layer, layers)


class Planner(nn.Module):
    """The ego query cross-attends to context tokens (visual tokens, actor-future tokens or
    actor tokens); the waypoint decoder maps [q, c] to T waypoints in metres.

    A learned null token is always among the keys, so a sample without actors still has
    something to attend to.
    """

    def __init__(self, cfg: PlannerConfig, horizon: int):
        super().__init__()
        self.decoder = decoder_stack(cfg, cfg.layers)
        self.null = nn.Parameter(torch.zeros(1, 1, cfg.hidden))
        self.head = mlp([2 * cfg.hidden, cfg.hidden, 2 * horizon], cfg.dropout)
        self.horizon = horizon

    def forward(self, query: torch.Tensor, tokens: torch.Tensor, pad: torch.Tensor | None = None):
        b = query.shape[0]
        memory = torch.cat([self.null.expand(b, -1, -1), tokens], dim=1)
        if pad is not None:
            pad = torch.cat([torch.zeros(b, 1, dtype=torch.bool, device=pad.device), pad], dim=1)
        c = self.decoder(query[:, None], memory, memory_key_padding_mask=pad)[:, 0]
        waypoints = self.head(torch.cat([query, c], dim=-1)).view(b, self.horizon, 2)
        return waypoints, c
