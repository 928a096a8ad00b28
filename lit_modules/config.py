"""Typed, frozen configuration of a model and its losses, validated at construction.

A configuration is one row of the control ladder: an interface (which model), its sizes,
and the weight of every loss term. A weight of 0 disables a term without removing a
module, so all student-interface rows have identical parameter counts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from datamodules.constants import N_SLOTS, T_A, H, K, T
from lit_modules.errors import ConfigError
from lit_modules.interfaces import TEACHER_TERMS, Interface, get_interface

# Fields of LossWeights that modify terms rather than weigh one.
MODIFIERS = ("sel_rank", "scaled")


@dataclass(frozen=True)
class EncoderConfig:
    """The shared image encoder: any timm backbone, weights only from a local file.

    ``history_grad``: whether the gradient flows through the older history frames too.
    With ``False`` they are encoded without it (as BEVFormer encodes its history), so the
    backward pass covers the newest frame only; every frame of a route is the newest
    frame of some training sample, so the encoder still learns from all of them.

    ``frozen_stages``: the backbone's stem and first stages (timm's feature stages, from
    the highest resolution) kept fixed, BatchNorm included, as detectron2 freezes the stem
    and first stage of pretrained backbones: no backward at the resolutions where a step
    costs most. Meant for a ``pretrained_path``; 0 trains every stage."""

    backbone: str = "mobilenetv3_small_050"
    pretrained_path: str | None = None
    image_size: tuple[int, int] = (128, 96)
    views: int = 4
    history: int = H
    history_grad: bool = True
    frozen_stages: int = 0


@dataclass(frozen=True)
class PlannerConfig:
    """Transformer sizes shared by the slot decoder and the waypoint planner."""

    hidden: int = 128
    layers: int = 2
    heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.1
    slot_layers: int = 1


@dataclass(frozen=True)
class LossWeights:
    """λ of every term (DESIGN §7). ``sel_rank`` weighs the ranking part of L_sel.
    ``scaled`` measures each sidecar regression term in its head's output unit (centre and
    future positions in 20 m, velocities in 5 m/s, depth in 10 m, sizes in 2 m) instead
    of metres, so that every term starts near 1 beside L_wp; the λ stay the paper's."""

    wp: float = 1.0
    obj: float = 0.0
    attr: float = 0.0
    sel: float = 0.0
    dyn: float = 0.0
    fwd: float = 0.0
    wpd: float = 0.0
    final: float = 0.0
    fwdT: float = 0.0
    sel_rank: float = 0.0
    scaled: bool = False

    def active(self) -> set[str]:
        return {k for k, v in asdict(self).items() if k not in MODIFIERS and v > 0}

    def uses_teacher(self) -> bool:
        return any(getattr(self, t) > 0 for t in TEACHER_TERMS)


@dataclass(frozen=True)
class ModelConfig:
    """One ladder configuration."""

    config_id: str = "ru_sidecar"
    interface: str = "student"
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    losses: LossWeights = field(default_factory=LossWeights)
    n_slots: int = N_SLOTS
    k: int = K
    horizon: int = T
    actor_horizon: int = T_A

    def __post_init__(self) -> None:
        allowed = get_interface(self.interface).loss_terms
        extra = sorted(self.losses.active() - allowed)
        if extra:
            raise ConfigError(
                f"config {self.config_id!r}: the {self.interface} interface has no "
                f"{', '.join('λ_' + t for t in extra)} term; set "
                f"{', '.join('losses.' + t for t in extra)} to 0 or use the student interface"
            )
        if self.capabilities.trainable and self.losses.wp <= 0 and self.losses.fwd <= 0:
            raise ConfigError(
                f"config {self.config_id!r} trains no waypoint loss (losses.wp and losses.fwd are 0)"
            )
        if self.k > self.n_slots:
            raise ConfigError(f"k={self.k} exceeds n_slots={self.n_slots}")
        if self.planner.hidden % self.planner.heads:
            raise ConfigError(
                f"planner.hidden={self.planner.hidden} is not divisible by planner.heads={self.planner.heads}"
            )

    @property
    def capabilities(self) -> Interface:
        return get_interface(self.interface)

    @property
    def deployable(self) -> bool:
        return self.capabilities.deployable

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> ModelConfig:
        """The config a checkpoint or YAML stored; fields this version does not know are
        refused by name (a checkpoint of another version of the code)."""
        d = dict(d)
        enc = dict(d.pop("encoder", {}))
        if "image_size" in enc:
            enc["image_size"] = tuple(enc["image_size"])
        parts = {
            "encoder": (EncoderConfig, enc),
            "planner": (PlannerConfig, dict(d.pop("planner", {}))),
            "losses": (LossWeights, dict(d.pop("losses", {}))),
            "": (ModelConfig, d),
        }
        unknown = [
            f"{part + '.' if part else ''}{k}"
            for part, (cls, values) in parts.items()
            for k in values
            if k not in {f.name for f in fields(cls)}
        ]
        if unknown:
            raise ConfigError(
                f"unknown model config fields {unknown}: written by another version of the code",
                "retrain with this version, or load it with the version that wrote it "
                "(its git revision is in the checkpoint's provenance)",
            )
        return ModelConfig(
            encoder=EncoderConfig(**enc),
            planner=PlannerConfig(**parts["planner"][1]),
            losses=LossWeights(**parts["losses"][1]),
            **d,
        )


def run_model_section(run_config: dict) -> dict:
    """The model fields of a resolved run config (``model.config``); run configs written
    before the module took one typed config held the same fields directly under ``model``."""
    model = run_config.get("model") or {}
    return model.get("config", model)
