"""The thin LightningModule: it steps, logs and configures; the model computes; the losses
are their own functions."""

from __future__ import annotations

import lightning as L
import torch
from torchmetrics import MetricCollection

from lit_modules.config import ConfigError, EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.losses import compute_losses
from lit_modules.metrics import ADE, FDE, HorizonL2, horizon_names
from lit_modules.models import build_model, privileged_inputs
from lit_modules.provenance import provenance

CHECKPOINT_KEY = "ru_sidecar"


class LadderModule(L.LightningModule):
    """One configuration of the control ladder.

    Args:
        config_id: the ladder row (``ru_sidecar``, ``plain_wp``, ...).
        interface: ``plain``, ``student``, ``sim_state``, ``sim_state_dyn``, ``oracle``,
            ``ego_status`` or ``const_vel``.
        encoder, planner: sizes of the shared modules.
        losses: λ of every term; 0 disables a term, never a module.
        n_slots, k: actor slots N and selected actors K.
        lr, weight_decay: AdamW.
    """

    def __init__(
        self,
        config_id: str = "ru_sidecar",
        interface: str = "student",
        encoder: EncoderConfig = EncoderConfig(),  # noqa: B008 - frozen dataclass default
        planner: PlannerConfig = PlannerConfig(),  # noqa: B008
        losses: LossWeights = LossWeights(),  # noqa: B008
        n_slots: int = 16,
        k: int = 5,
        lr: float = 2e-4,
        weight_decay: float = 1e-4,
    ):
        super().__init__()
        self.cfg = ModelConfig(
            config_id=config_id,
            interface=interface,
            encoder=encoder if isinstance(encoder, EncoderConfig) else EncoderConfig(**encoder),
            planner=planner if isinstance(planner, PlannerConfig) else PlannerConfig(**planner),
            losses=losses if isinstance(losses, LossWeights) else LossWeights(**losses),
            n_slots=n_slots,
            k=k,
        )
        self.lr, self.weight_decay = lr, weight_decay
        self.model = build_model(self.cfg)
        self.save_hyperparameters(
            {"model_config": self.cfg.to_dict(), "lr": lr, "weight_decay": weight_decay}
        )
        self.val_metrics = self._metrics("val/")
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
        teacher = getattr(dm, "teacher", "none")
        if self.cfg.losses.uses_teacher() and teacher == "none":
            raise ConfigError(
                f"config {self.cfg.config_id!r} has teacher losses (λ_wpd/λ_final/λ_fwdT/λ_lat) but the data "
                "provides no teacher targets: set data.teacher to valid or shuffled and data.teacher_file "
                "to the export of python -m lit_modules.export_teacher"
            )
        if not self.cfg.losses.uses_teacher() and teacher != "none":
            raise ConfigError(
                f"data.teacher={teacher!r} but config {self.cfg.config_id!r} has no teacher loss; "
                "set data.teacher to none or use a teacher-aligned configuration"
            )
        if self.cfg.losses.lat > 0:
            raise ConfigError(
                "λ_lat > 0 needs teacher latents, which the teacher export does not provide; set losses.lat to 0"
            )
        if not self.cfg.deployable and not getattr(dm, "sidecar_in_eval", True):
            raise ConfigError(
                f"{self.cfg.interface} reads the actor table at evaluation: set data.sidecar_in_eval=true"
            )

    # --- steps ---------------------------------------------------------------------------

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        priv = (
            privileged_inputs(self.cfg, batch.get("sidecar", {})) if not self.cfg.deployable else {}
        )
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

    def on_validation_epoch_end(self) -> None:
        values = self.val_metrics.compute()
        self.log("val/ade", values["val/ade"], prog_bar=True)
        self.log("val/fde", values["val/fde"], prog_bar=True)
        for name, v in zip(horizon_names(self.cfg.horizon), values["val/horizon"], strict=True):
            self.log(f"val/{name}", v)
        self.val_metrics.reset()

    def configure_optimizers(self):
        return torch.optim.AdamW(self.parameters(), lr=self.lr, weight_decay=self.weight_decay)

    # --- checkpoints ---------------------------------------------------------------------

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[CHECKPOINT_KEY] = {
            "model_config": self.cfg.to_dict(),
            "run_config": self.run_config,
            "provenance": provenance(self.trainer if self._trainer is not None else None),
        }

    def on_load_checkpoint(self, checkpoint: dict) -> None:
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
