"""A deployable checkpoint and its input contract: what the service and closed-loop driving
both need to feed a trained model (views, history, image size, the one input builder)."""

from __future__ import annotations

from pathlib import Path

import torch

from datamodules.config import run_data_config
from datamodules.samples import build_inputs
from lit_modules.checkpoint import load_module, run_seed, stored_run_config
from lit_modules.config import ConfigError


class DeployedModel:
    """A deployable checkpoint in eval mode; non-deployable ones are refused."""

    def __init__(self, checkpoint: Path | str):
        self.module, self.entry = load_module(checkpoint)
        self.module.eval()
        cfg = self.module.cfg
        if not cfg.deployable:
            raise ConfigError(
                f"{checkpoint} holds {cfg.config_id!r} ({cfg.interface}), which is not deployable",
                "use a camera model's checkpoint (privileged rows read simulator state)",
            )
        self.cfg = cfg
        self.checkpoint = Path(checkpoint)
        run = self.module.run_config
        self.run_config = stored_run_config(run)
        self.views = run_data_config(self.run_config).views
        self.history = cfg.encoder.history
        self.image_size = tuple(cfg.encoder.image_size)
        self.seed = run_seed(self.run_config)

    @property
    def name(self) -> str:
        return self.cfg.config_id

    def build(self, frames, ego, command, target_point) -> dict[str, torch.Tensor]:
        """The inputs group of one sample (the training input builder)."""
        return build_inputs(
            frames, ego, command, target_point, self.image_size, self.history, self.views
        )
