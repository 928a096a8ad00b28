"""The thin LightningModule: it steps, logs and configures; the model computes; the losses
are their own functions."""

from __future__ import annotations

import math

import lightning as L
import torch
from torchmetrics import MetricCollection

from lit_modules.config import ConfigError, ModelConfig
from lit_modules.diagnostics import ActorInterfaceHealth, slot_report
from lit_modules.encoder import resolve_weights
from lit_modules.losses import compute_losses
from lit_modules.metrics import ADE, FDE, HorizonL2, horizon_names
from lit_modules.models import build_model, privileged_inputs
from lit_modules.pretrain_data import check_disjoint
from lit_modules.provenance import provenance

CHECKPOINT_KEY = "ru_sidecar"
RNG_KEY = "ru_sidecar_rng"
LR_SCHEDULES = ("constant", "cosine")
OPTIMISATION_KEYS = ("lr", "weight_decay", "lr_schedule", "warmup_steps", "fused_adamw")


class LadderModule(L.LightningModule):
    """One configuration of the control ladder.

    Args:
        config: the model (ladder row id, interface, encoder and planner sizes, λ of every
            term, slots N and selected actors K); LightningCLI fills it from ``model.config``.
        lr, weight_decay: AdamW.
        lr_schedule: ``constant`` (the paper) or ``cosine``: linear warm-up over
            ``warmup_steps``, then cosine decay to 0 at ``trainer.max_steps``.
        warmup_steps: warm-up steps of the cosine schedule.
        fused_adamw: one fused AdamW kernel over all parameters (the default), or the
            per-parameter loop (the same update, slower; fp16 AMP always takes the loop).
    """

    def __init__(
        self,
        config: ModelConfig = ModelConfig(),  # noqa: B008 - frozen dataclass default
        lr: float = 2e-4,
        weight_decay: float = 1e-4,
        lr_schedule: str = "constant",
        warmup_steps: int = 0,
        fused_adamw: bool = True,
    ):
        super().__init__()
        self.cfg = config if isinstance(config, ModelConfig) else ModelConfig.from_dict(config)
        if lr_schedule not in LR_SCHEDULES:
            raise ConfigError(
                f"unknown lr_schedule {lr_schedule!r}; choose one of {', '.join(LR_SCHEDULES)}"
            )
        self.lr, self.weight_decay = lr, weight_decay
        self.lr_schedule, self.warmup_steps = lr_schedule, warmup_steps
        self.fused_adamw = fused_adamw
        self.model = build_model(self.cfg)
        self.save_hyperparameters(
            {
                "model_config": self.cfg.to_dict(),
                "lr": lr,
                "weight_decay": weight_decay,
                "lr_schedule": lr_schedule,
                "warmup_steps": warmup_steps,
                "fused_adamw": fused_adamw,
            }
        )
        self.val_metrics = self._metrics("val/")
        # The actor interface's health, logged at every validation (student interface).
        self.val_health = (
            ActorInterfaceHealth(self.cfg.k) if self.cfg.capabilities.has_slots else None
        )
        self.run_config: dict | None = None

    def _metrics(self, prefix: str) -> MetricCollection:
        return MetricCollection(
            {"ade": ADE(), "fde": FDE(), "horizon": HorizonL2(self.cfg.horizon)}, prefix=prefix
        )

    # --- build-time checks against the data ----------------------------------------------

    def setup(self, stage: str) -> None:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if dm is None:
            return
        data = getattr(dm, "config", None)
        teacher = data.teacher.mode if data is not None else "none"
        if self.cfg.losses.uses_teacher() and teacher == "none":
            raise ConfigError(
                f"config {self.cfg.config_id!r} has teacher losses (λ_wpd/λ_final/λ_fwdT) but the data "
                "provides no teacher targets: set data.config.teacher.mode to valid or shuffled and "
                "data.config.teacher.file to the export of python -m lit_modules.export_teacher"
            )
        if not self.cfg.losses.uses_teacher() and teacher != "none":
            raise ConfigError(
                f"data.config.teacher.mode={teacher!r} but config {self.cfg.config_id!r} has no "
                "teacher loss; set data.config.teacher.mode to none or use a teacher-aligned "
                "configuration"
            )
        if self.cfg.encoder.pretrained_path and stage == "fit":
            # The pretraining routes must be none of the training data's (any split).
            routes = [r.path for ds in getattr(dm, "datasets", {}).values() for r in ds.routes]
            check_disjoint(resolve_weights(self.cfg.encoder.pretrained_path), routes)
        if not self.cfg.deployable and data is not None and not data.sidecar_in_eval:
            raise ConfigError(
                f"{self.cfg.interface} reads the actor table at evaluation: "
                "set data.config.sidecar_in_eval=true"
            )

    # --- steps ---------------------------------------------------------------------------

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        priv = (
            privileged_inputs(self.cfg, batch.get("sidecar", {})) if not self.cfg.deployable else {}
        )
        if "frozen" not in batch:
            return self.model.predict(batch["inputs"], **priv)
        # Training batches of the frozen-feature cache: the frozen stages' output, computed
        # once per frame, stands in for their forward over the (black) images.
        with self.model.encoder.precomputed(batch["frozen"]["features"]):
            return self.model.predict(batch["inputs"], **priv)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        out = self(batch)
        terms = compute_losses(out, batch, self.cfg.losses)
        bs = batch["inputs"]["ego"].shape[0]
        self.log("train/loss", terms["total"], prog_bar=True, batch_size=bs)
        for name, value in terms.items():
            if name != "total":
                self.log(f"train/{name}", value, batch_size=bs)
        return terms["total"]

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        out = self(batch)
        t = batch["targets"]
        self.val_metrics.update(out["waypoints"], t["waypoints"], t["waypoint_mask"])
        if self.val_health is not None and "sidecar" in batch:
            self.val_health.update(slot_report(out, batch["sidecar"]))

    def on_validation_epoch_end(self) -> None:
        values = self.val_metrics.compute()
        self.log("val/ade", values["val/ade"], prog_bar=True)
        self.log("val/fde", values["val/fde"], prog_bar=True)
        for name, v in zip(horizon_names(self.cfg.horizon), values["val/horizon"], strict=True):
            self.log(f"val/{name}", v)
        self.val_metrics.reset()
        if self.val_health is not None and self.val_health.update_count:
            for name, v in self.val_health.compute().items():
                self.log(f"val_actor/{name}", v.float())
            self.val_health.reset()

    def configure_optimizers(self):
        # fp16 AMP unscales gradients before clipping, which a fused step cannot take.
        fp16 = self._trainer is not None and str(self.trainer.precision).startswith("16")
        opt = adamw(self.parameters(), self.lr, self.weight_decay, self.fused_adamw and not fp16)
        if self.lr_schedule == "constant":
            return opt
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warm = max(0, min(self.warmup_steps, total - 1))

        def factor(step: int) -> float:
            if step < warm:
                return (step + 1) / warm
            return 0.5 * (1.0 + math.cos(math.pi * min(1.0, (step - warm) / max(1, total - warm))))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    # --- checkpoints ---------------------------------------------------------------------

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[CHECKPOINT_KEY] = {
            "model_config": self.cfg.to_dict(),
            "run_config": self.run_config,
            "provenance": provenance(self.trainer if self._trainer is not None else None),
        }
        # With the loader's position (ResumableLoader), the random streams make a resumed
        # fit continue exactly where the interrupted one was (dropout masks included).
        checkpoint[RNG_KEY] = rng_states()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        if RNG_KEY in checkpoint:
            set_rng_states(checkpoint[RNG_KEY])
        saved = (checkpoint.get(CHECKPOINT_KEY) or {}).get("model_config")
        if saved is None:
            raise ConfigError(
                "the checkpoint was not written by RU-sidecar (it has no ru_sidecar entry)"
            )
        if saved != self.cfg.to_dict():
            diff = sorted(k for k in saved if saved.get(k) != self.cfg.to_dict().get(k))
            raise ConfigError(
                f"the checkpoint holds config {saved.get('config_id')!r} ({saved.get('interface')}), which differs "
                f"from this run's {self.cfg.config_id!r} in {', '.join(diff)}; resume with the same --config or "
                "start a new run directory"
            )


def adamw(params, lr: float, weight_decay: float, fused: bool = True) -> torch.optim.AdamW:
    """AdamW with one fused kernel over all parameters (CPU and CUDA): the same update as
    the per-parameter loop, without its ~10 small tensor ops per parameter per step."""
    return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, fused=fused)


def rng_states() -> dict:
    """Python's, NumPy's and torch's (CPU and every CUDA device) random states."""
    import random

    import numpy as np

    name, keys, pos, has_gauss, cached = np.random.get_state()
    states = {
        "python": random.getstate(),
        # Tensors and plain numbers only: checkpoints load with torch's weights_only.
        "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached],
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def set_rng_states(states: dict) -> None:
    import random

    import numpy as np

    random.setstate(states["python"])
    name, keys, pos, has_gauss, cached = states["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(states["torch"])
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])
