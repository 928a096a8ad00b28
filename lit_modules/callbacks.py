"""Training-protocol callbacks: subset validation every M steps."""

from __future__ import annotations

import lightning as L
import torch

from lit_modules.metrics import ADE, FDE


class SubsetValidation(L.Callback):
    """Every ``every_n_steps`` optimizer steps, ADE/FDE on the DataModule's fixed validation
    subset, logged as ``val_subset/ade`` and ``val_subset/fde`` (full validation runs at
    the epoch end or at the trainer's ``val_check_interval``)."""

    def __init__(self, every_n_steps: int):
        self.every = every_n_steps

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        step = trainer.global_step
        if self.every <= 0 or step == 0 or step % self.every or trainer.sanity_checking:
            return
        loader = trainer.datamodule.subset_val_dataloader()
        ade, fde = ADE().to(pl_module.device), FDE().to(pl_module.device)
        was_training = pl_module.training
        pl_module.eval()
        with torch.no_grad():
            for b in loader:
                b = pl_module.transfer_batch_to_device(b, pl_module.device, 0)
                out = pl_module(b)
                t = b["targets"]
                ade.update(out["waypoints"], t["waypoints"], t["waypoint_mask"])
                fde.update(out["waypoints"], t["waypoints"], t["waypoint_mask"])
        pl_module.train(was_training)
        values = {"val_subset/ade": ade.compute(), "val_subset/fde": fde.compute()}
        # Straight to the logger at this step (a hook-level self.log would repeat the value).
        for logger in trainer.loggers:
            logger.log_metrics({k: float(v) for k, v in values.items()}, step=step)
        trainer.callback_metrics.update(values)
        trainer.progress_bar_metrics["val_subset/fde"] = float(values["val_subset/fde"])
