"""The ladder's models as plain ``nn.Module``s.

Deployable models (plain, student, ego-status, constant velocity) take exactly the inputs
group as keyword arguments (``images, ego, command, target_point``): passing a sidecar key
is a TypeError. Non-deployable models additionally take the simulator actor table.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from datamodules.constants import (
    ACTOR_FEATURES,
    CENTRE_SCALE_M,
    DEPTH_SCALE_M,
    FUTURE_FEATURES,
    LIGHT_FEATURES,
    N_CLASSES,
    ROUTE_POINTS,
    ROUTE_SCALARS,
    VELOCITY_SCALE_MPS,
    WAYPOINT_STEP_S,
)
from datamodules.samples import INPUT_KEYS
from lit_modules.blocks import (
    ACTOR_SCALE,
    EGO_ROUTE_DIM,
    FUTURE_SCALE,
    LIGHT_SCALE,
    ROUTE_SCALAR_SCALE,
    ROUTE_SCALE,
    Conditioning,
    Planner,
    decoder_stack,
    ego_route_features,
    gather_rows,
    mlp,
)
from lit_modules.config import ModelConfig
from lit_modules.encoder import ImageEncoder
from lit_modules.interfaces import get_interface
from lit_modules.outputs import StudentOutput, WaypointOutput

N_VIEWS = 4


_MODELS: dict[str, Callable[[ModelConfig], WaypointModel]] = {}


def register_model(interface: str, **kwargs):
    """Bind a model class to an interface of :mod:`lit_modules.interfaces` (timm-style);
    ``kwargs`` go to its constructor after the config."""

    def register(cls):
        get_interface(interface)
        _MODELS[interface] = lambda cfg: cls(cfg, **kwargs)
        return cls

    return register


class WaypointModel(nn.Module):
    """Common interface: ``predict(inputs)`` checks the keys, then calls ``forward``."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.deployable = cfg.deployable

    def predict(self, inputs: dict[str, torch.Tensor], **privileged) -> WaypointOutput:
        extra = set(inputs) - set(INPUT_KEYS)
        if extra:
            raise TypeError(
                f"{type(self).__name__} takes only {INPUT_KEYS}; got also {sorted(extra)}"
            )
        if self.deployable and privileged:
            raise TypeError(
                f"{type(self).__name__} is deployable and takes no privileged inputs ({sorted(privileged)})"
            )
        return self(**inputs, **privileged)


@register_model("plain")
class PlainModel(WaypointModel):
    """The plain waypoint-only RGB baseline: ρ(e, r) attends to the visual tokens."""

    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        d = cfg.planner.hidden
        self.encoder = ImageEncoder(cfg.encoder, d)
        self.rho = Conditioning(d, cfg.planner.dropout)
        self.planner = Planner(cfg.planner, cfg.horizon)

    def forward(self, images, ego, command, target_point) -> WaypointOutput:
        tokens = self.encoder(images)
        q = self.rho(ego, command, target_point)
        wp, c = self.planner(q, tokens)
        return {"waypoints": wp, "latent": c}


@register_model("student")
class StudentModel(WaypointModel):
    """The student interface: slots, their heads, the selector's hard TopK, the dynamics
    head, η, and the planner over the selected actor-future tokens."""

    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        p = cfg.planner
        d = p.hidden
        self.encoder = ImageEncoder(cfg.encoder, d)
        self.rho = Conditioning(d, p.dropout)
        self.slot_queries = nn.Parameter(torch.randn(cfg.n_slots, d) * 0.02)
        self.slot_decoder = decoder_stack(p, p.slot_layers)
        self.heads = nn.ModuleDict(
            {
                "objectness": nn.Linear(d, 1),
                "class": nn.Linear(d, N_CLASSES),
                "centre": mlp([d, d, 2]),
                "size": nn.Linear(d, 3),
                "heading": nn.Linear(d, 2),
                "velocity": nn.Linear(d, 2),
                "depth": nn.Linear(d, 1),
                "view": nn.Linear(d, N_VIEWS),
                "box": nn.Linear(d, 4),
            }
        )
        self.selector = mlp([2 * d, d, 1], p.dropout)
        fut = cfg.actor_horizon * FUTURE_FEATURES
        self.dynamics = mlp([2 * d, d, fut], p.dropout)
        self.eta = mlp([d + fut, d, d], p.dropout)
        self.planner = Planner(p, cfg.horizon)

    def forward(self, images, ego, command, target_point) -> StudentOutput:
        cfg = self.cfg
        tokens = self.encoder(images)
        q = self.rho(ego, command, target_point)
        b = q.shape[0]
        queries = self.slot_queries[None].expand(b, -1, -1) + q[:, None]
        o = self.slot_decoder(queries, tokens)  # O: [B, N, d]
        h = self.heads
        slots = {
            "objectness": h["objectness"](o).squeeze(-1),
            "class": h["class"](o),
            "centre": h["centre"](o) * CENTRE_SCALE_M,
            "size": nn.functional.softplus(h["size"](o)),
            "heading": h["heading"](o),
            "velocity": h["velocity"](o) * VELOCITY_SCALE_MPS,
            "depth": nn.functional.softplus(h["depth"](o)).squeeze(-1) * DEPTH_SCALE_M,
            "view": h["view"](o),
            "box": torch.sigmoid(h["box"](o)),
        }
        qn = q[:, None].expand(-1, o.shape[1], -1)
        scores = self.selector(torch.cat([o, qn], dim=-1)).squeeze(-1)  # ŝ: [B, N]
        selected = scores.topk(cfg.k, dim=1).indices  # hard TopK of the model's own scores
        o_k = o.gather(1, selected[..., None].expand(-1, -1, o.shape[-1]))
        qk = q[:, None].expand(-1, cfg.k, -1)
        futures = self.dynamics(torch.cat([o_k, qk], dim=-1))
        z_dyn = self.eta(torch.cat([o_k, futures], dim=-1))
        wp, c = self.planner(q, z_dyn)
        return {
            "waypoints": wp,
            "latent": c,
            "slots": slots,
            "scores": scores,
            "selected": selected,
            "futures": futures.view(b, cfg.k, cfg.actor_horizon, FUTURE_FEATURES),
        }


@register_model("sim_state", use_lights=True, use_route=True)
@register_model("sim_state_ru")
@register_model("sim_state_dyn", use_futures=True, use_lights=True, use_route=True)
class SimStateModel(WaypointModel):
    """φ_obj(A_t): the exact actor table as tokens for the same conditioning and planner
    (non-deployable). With ``use_lights`` the privileged table also holds the traffic
    lights (stop line, state, whether it governs the ego), as LMDrive logs them; with
    ``use_route`` the route ahead the cameras see (its points, the distances to the next
    junction and to the governing stop line); with ``use_futures`` the actors' true
    futures (the actor-dynamics diagnostic).

    The route is one token, from the whole normalised route (points zeroed past its end,
    beside the mask) and its distances: the waypoints follow the route's shape, which one
    token hands the planner whole, where per-point tokens would reach it only as an
    attention-weighted average. It is never padded: a frame without a route (all points
    invalid, both distances "none ahead") says so in the token itself.
    """

    def __init__(
        self,
        cfg: ModelConfig,
        use_futures: bool = False,
        use_lights: bool = False,
        use_route: bool = False,
    ):
        super().__init__(cfg)
        d = cfg.planner.hidden
        self.use_futures, self.use_lights, self.use_route = use_futures, use_lights, use_route
        extra = cfg.actor_horizon * (FUTURE_FEATURES + 1) if use_futures else 0
        self.phi = mlp([ACTOR_FEATURES + N_CLASSES + extra, d, d], cfg.planner.dropout)
        if use_lights:
            self.phi_light = mlp([LIGHT_FEATURES, d, d], cfg.planner.dropout)
        if use_route:
            route_dim = 3 * ROUTE_POINTS + len(ROUTE_SCALARS)
            self.phi_route = mlp([route_dim, d, d], cfg.planner.dropout)
        self.rho = Conditioning(d, cfg.planner.dropout)
        self.planner = Planner(cfg.planner, cfg.horizon)

    def tokens(
        self, actors, actor_class, actor_future=None, actor_future_mask=None
    ) -> torch.Tensor:
        feats = [
            actors / actors.new_tensor(ACTOR_SCALE),
            nn.functional.one_hot(actor_class.clamp(0, N_CLASSES - 1), N_CLASSES).to(actors.dtype),
        ]
        if self.use_futures:
            m = actor_future_mask.to(actors.dtype)
            future = actor_future / actors.new_tensor(FUTURE_SCALE)
            feats += [(future * m[..., None]).flatten(2), m]
        return self.phi(torch.cat(feats, dim=-1))

    def route_token(self, route, route_mask, route_scalars) -> torch.Tensor:
        """``[B, 1, d]``: the route ahead as one token (see the class docstring)."""
        m = route_mask.to(route.dtype)
        points = route / route.new_tensor(ROUTE_SCALE) * m[..., None]
        scalars = route_scalars / route.new_tensor(ROUTE_SCALAR_SCALE)
        return self.phi_route(torch.cat([points.flatten(1), m, scalars], dim=-1))[:, None]

    def forward(
        self,
        images,
        ego,
        command,
        target_point,
        actors,
        actor_class,
        actor_mask,
        actor_future=None,
        actor_future_mask=None,
        lights=None,
        light_mask=None,
        route=None,
        route_mask=None,
        route_scalars=None,
    ) -> WaypointOutput:
        del images  # the simulator-state path does not look at the cameras
        q = self.rho(ego, command, target_point)
        tok = self.tokens(actors, actor_class, actor_future, actor_future_mask)
        pad = ~actor_mask
        if self.use_lights:
            tok = torch.cat([tok, self.phi_light(lights / lights.new_tensor(LIGHT_SCALE))], dim=1)
            pad = torch.cat([pad, ~light_mask], dim=1)
        if self.use_route:
            tok = torch.cat([tok, self.route_token(route, route_mask, route_scalars)], dim=1)
            pad = torch.cat([pad, pad.new_zeros(pad.shape[0], 1)], dim=1)
        wp, c = self.planner(q, tok, pad=pad)
        return {"waypoints": wp, "latent": c}


@register_model("oracle")
class OracleSelectedModel(SimStateModel):
    """The oracle sidecar-selected actor diagnostic: the planner sees the exact current
    states of the sidecar's top-K actors instead of model-selected slots."""

    def forward(
        self, images, ego, command, target_point, actors, actor_class, actor_mask, selected
    ):
        del images, actor_mask
        q = self.rho(ego, command, target_point)
        tok = self.tokens(gather_rows(actors, selected), gather_rows(actor_class, selected))
        wp, c = self.planner(q, tok, pad=selected < 0)
        return {"waypoints": wp, "latent": c}


@register_model("ego_status")
class EgoStatusModel(WaypointModel):
    """The "blind" reference: waypoints from ego state and route alone."""

    def __init__(self, cfg: ModelConfig):
        super().__init__(cfg)
        d = cfg.planner.hidden
        self.net = mlp([EGO_ROUTE_DIM, d, d, 2 * cfg.horizon], cfg.planner.dropout)

    def forward(self, images, ego, command, target_point) -> WaypointOutput:
        del images
        wp = self.net(ego_route_features(ego, command, target_point)).view(
            ego.shape[0], self.cfg.horizon, 2
        )
        return {"waypoints": wp}


@register_model("const_vel")
class ConstantVelocityModel(WaypointModel):
    """The constant-velocity reference: straight ahead at the current speed; no parameters."""

    def forward(self, images, ego, command, target_point) -> WaypointOutput:
        del images, command, target_point
        t = torch.arange(1, self.cfg.horizon + 1, device=ego.device, dtype=ego.dtype)
        t = t * WAYPOINT_STEP_S
        x = ego[:, :1] * t[None]
        return {"waypoints": torch.stack([x, torch.zeros_like(x)], dim=-1)}


def looks_at_cameras(interface: str) -> bool:
    """Whether the interface's model reads ``images`` (the others never get them decoded)."""
    return get_interface(interface).looks_at_cameras


def build_model(cfg: ModelConfig) -> WaypointModel:
    return _MODELS[cfg.interface](cfg)


def privileged_inputs(
    cfg: ModelConfig, sidecar: dict[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """The simulator-state keys a non-deployable model takes (empty for deployable ones)."""
    return {k: sidecar[k] for k in cfg.capabilities.privileged_keys}
