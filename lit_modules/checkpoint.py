"""Rebuilding a run from a checkpoint: the model from the configuration stored inside it
(strict keys), the data from the run's stored config."""

from __future__ import annotations

import io
import lzma
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
import yaml

from datamodules.datamodule import LMDriveDataModule
from lit_modules.config import ConfigError, ModelConfig, run_model_section
from lit_modules.interfaces import get_interface
from lit_modules.module import CHECKPOINT_KEY, LadderModule

XZ_MAGIC = b"\xfd7zXZ\x00"


def _load(path: Path) -> dict:
    """``torch.load`` of a checkpoint file, or of the xz-compressed one a results folder
    publishes (``reports.checkpoints``), told apart by its first bytes."""
    with path.open("rb") as f:
        compressed = f.read(len(XZ_MAGIC)) == XZ_MAGIC
    if compressed:
        with lzma.open(path) as f:
            return torch.load(io.BytesIO(f.read()), map_location="cpu", weights_only=True)
    return torch.load(path, map_location="cpu", weights_only=True)


def read_checkpoint(path: Path | str) -> dict:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"checkpoint {path} does not exist")
    try:
        ckpt = _load(path)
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
    # The state dict holds every weight: the pretrained file the run started from is not
    # read again (it need not exist where the checkpoint is used).
    bare = replace(cfg, encoder=replace(cfg.encoder, pretrained_path=None))
    module = LadderModule(bare, lr=hp.get("lr", 2e-4), weight_decay=hp.get("weight_decay", 1e-4))
    module.cfg = module.model.cfg = cfg
    try:
        module.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as exc:
        raise ConfigError(
            f"checkpoint {path} does not match its own config {cfg.config_id!r}: {exc}"
        ) from None
    module.run_config = entry.get("run_config")
    module.eval()
    return module.to(map_location), entry


def stored_run_config(run_config: str | Mapping | None) -> dict:
    """A checkpoint's stored run config as a mapping (it is kept as YAML text)."""
    return yaml.safe_load(run_config) if isinstance(run_config, str) else dict(run_config or {})


def run_seed(run_config: str | Mapping | None) -> int:
    """The seed a run trained with (its ``seed_everything``), which names its records."""
    return int(stored_run_config(run_config).get("seed_everything") or 0)


def run_datamodule(
    run_config: str | dict | None, overrides: Mapping[str, Any] | None = None
) -> LMDriveDataModule:
    """The DataModule a run trained on, with ``overrides`` (dotted ``data.config`` field
    paths; ``None`` values keep the run's); images are read only if its model looks at them."""
    cfg = stored_run_config(run_config)
    interface = run_model_section(cfg).get("interface")
    images = get_interface(interface).looks_at_cameras if interface is not None else None
    return LMDriveDataModule.from_run_config(cfg, {"images": images, **(overrides or {})})
