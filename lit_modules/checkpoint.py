"""Rebuilding a model from a checkpoint: the configuration stored inside it, strict keys."""

from __future__ import annotations

from pathlib import Path

import torch

from lit_modules.config import ConfigError, ModelConfig
from lit_modules.module import CHECKPOINT_KEY, LadderModule


def read_checkpoint(path: Path | str) -> dict:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise ConfigError(
            f"checkpoint {path} cannot be read ({exc.__class__.__name__}: {exc})"
        ) from None
    if CHECKPOINT_KEY not in ckpt:
        raise ConfigError(f"{path} is not an RU-sidecar checkpoint (no {CHECKPOINT_KEY!r} entry)")
    return ckpt


def load_module(path: Path | str, map_location: str = "cpu") -> tuple[LadderModule, dict]:
    """The LightningModule rebuilt from the config inside the checkpoint, weights loaded
    with strict key matching, in eval mode; and the checkpoint's RU-sidecar entry."""
    ckpt = read_checkpoint(path)
    entry = ckpt[CHECKPOINT_KEY]
    cfg = ModelConfig.from_dict(entry["model_config"])
    hp = ckpt.get("hyper_parameters", {})
    module = LadderModule(
        config_id=cfg.config_id,
        interface=cfg.interface,
        encoder=cfg.encoder,
        planner=cfg.planner,
        losses=cfg.losses,
        n_slots=cfg.n_slots,
        k=cfg.k,
        lr=hp.get("lr", 2e-4),
        weight_decay=hp.get("weight_decay", 1e-4),
    )
    try:
        module.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as exc:
        raise ConfigError(
            f"checkpoint {path} does not match its own config {cfg.config_id!r}: {exc}"
        ) from None
    module.run_config = entry.get("run_config")
    module.eval()
    return module.to(map_location), entry
