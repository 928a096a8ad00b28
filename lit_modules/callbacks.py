"""Training-protocol callbacks: subset validation every M steps; the learning rate cut on
a validation plateau; the periodic checkpoint that a resumed run continues from; the
checkpoint a SIGTERM leaves; the training clock; progress lines without a terminal; and
the checkpoint writer that makes every checkpoint atomic."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.utilities.exceptions import SIGTERMException

from datamodules.files import atomic_write
from datamodules.progress import every_s, on_terminal, progress_line
from lit_modules.metrics import ADE, FDE

STEP_PREFIX = "step-step="  # the periodic checkpoints' names: filename "step-{step}"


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


class PlateauDecay(L.Callback):
    """The learning rate multiplied by ``factor`` after ``patience`` + 1 full validations
    in a row without a better ``monitor``, at most ``decays`` times (torch's
    ``ReduceLROnPlateau``, stepped at each full validation). Lightning's own plateau
    scheduling counts steps within an epoch, which drifts from ``val_check_interval``
    once an epoch ends; this runs where the validation does. It steps before the
    checkpoints of that validation are written (Lightning calls checkpoint callbacks
    last), so a resumed run decays where an uninterrupted one does. The rate each
    validation's steps trained at is logged as ``lr``."""

    KEY = "lr"

    def __init__(self, monitor: str, patience: int, factor: float, decays: int):
        self.monitor, self.patience, self.factor, self.decays = monitor, patience, factor, decays
        self.scheduler: torch.optim.lr_scheduler.ReduceLROnPlateau | None = None
        self._pending: dict | None = None

    def on_train_start(self, trainer, pl_module) -> None:
        # The floor from the module's base rate: a resumed optimizer's rate may be cut.
        floor = pl_module.lr * self.factor**self.decays
        self.scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            trainer.optimizers[0],
            mode="min",
            factor=self.factor,
            patience=self.patience,
            min_lr=floor,
        )
        if self._pending is not None:
            self.scheduler.load_state_dict(self._pending)
            self._pending = None

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if not trainer.sanity_checking and trainer.optimizers:
            pl_module.log(self.KEY, trainer.optimizers[0].param_groups[0]["lr"])

    def on_validation_end(self, trainer, pl_module) -> None:
        score = trainer.callback_metrics.get(self.monitor)
        if trainer.sanity_checking or self.scheduler is None or score is None:
            return
        self.scheduler.step(float(score))

    def state_dict(self) -> dict:
        return self.scheduler.state_dict() if self.scheduler is not None else {}

    def load_state_dict(self, state_dict: dict) -> None:
        self._pending = state_dict or None


def periodic_checkpoints(ckpt_dir: Path) -> list[Path]:
    """A run's ``step-step=<N>.ckpt`` files, newest step first."""
    return sorted(
        ckpt_dir.glob(f"{STEP_PREFIX}*.ckpt"),
        key=lambda p: int(p.stem.removeprefix(STEP_PREFIX)),
        reverse=True,
    )


class StepCheckpoint(ModelCheckpoint):
    """``step-{step}.ckpt`` every N optimizer steps and ``last.ckpt``. At a step that also
    validates, the save waits for the end of that validation: Lightning resumes past the
    validation of the step it resumes from, so the state it restores must already hold it
    (the best checkpoint's score and path, early stopping's count). Only the newest
    ``keep`` periodic files stay (``-1``: all), counted on disk rather than in Lightning's
    top-k state, so a resumed run or one whose ``keep`` changed prunes the same way."""

    def __init__(self, keep: int = -1, **kwargs):
        super().__init__(**kwargs)
        self.keep = keep
        self._after_validation = False

    def _save_checkpoint(self, trainer, filepath: str) -> None:
        super()._save_checkpoint(trainer, filepath)
        if self.keep > 0 and trainer.is_global_zero:
            for old in periodic_checkpoints(Path(filepath).parent)[self.keep :]:
                old.unlink(missing_ok=True)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        every = self._every_n_train_steps
        if every >= 1 and trainer.global_step % every == 0 and _validates_now(trainer):
            self._after_validation = True
            return
        super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)

    def on_validation_end(self, trainer, pl_module) -> None:
        if self._after_validation and not trainer.sanity_checking:
            self._after_validation = False
            candidates = self._monitor_candidates(trainer)
            self._save_topk_checkpoint(trainer, candidates)
            self._save_last_checkpoint(trainer, candidates)
            return
        super().on_validation_end(trainer, pl_module)


def _validates_now(trainer) -> bool:
    """Whether the fit loop validates after the current training batch (its own rule)."""
    loop = trainer.fit_loop
    return bool(trainer.enable_validation) and loop.epoch_loop._should_check_val_fx(
        loop._data_fetcher
    )


class TrainClock(L.Callback):
    """Seconds spent training, full validations excluded (the small subset validations are
    counted), logged as ``time/train_s`` at every
    validation (beside ``val/fde`` at the same step) and kept across a resume: the
    wall-clock a recipe takes to reach a validation FDE (time-to-accuracy)."""

    KEY = "time/train_s"

    def __init__(self):
        self.train_s = 0.0
        self._since: float | None = None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self._since is None:
            self._since = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        now = time.perf_counter()
        self.train_s += now - (self._since or now)
        self._since = now

    def on_validation_start(self, trainer, pl_module) -> None:
        self._since = None

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if not trainer.sanity_checking:
            pl_module.log(self.KEY, self.train_s)

    def state_dict(self) -> dict:
        return {"train_s": self.train_s}

    def load_state_dict(self, state_dict: dict) -> None:
        self.train_s = float(state_dict.get("train_s", 0.0))


class ProgressLog(L.Callback):
    """Without a terminal (output to a file, a ladder's ``fit.log``) or with the progress
    bar off, a line every ``every`` seconds (``RU_SIDECAR_PROGRESS_S``, default 30): steps
    done of the run's total, steps/s, ETA, epoch, loss and samples/s."""

    def __init__(self, every: float | None = None):
        self.every = every
        self.active = False

    def on_train_start(self, trainer, pl_module) -> None:
        self.active = trainer.is_global_zero and (
            trainer.progress_bar_callback is None or not on_terminal()
        )
        self.period = every_s() if self.every is None else self.every
        self.start = self.last = time.monotonic()
        self.first_step, self.samples = trainer.global_step, 0

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if not self.active:
            return
        waypoints = batch.get("targets", {}).get("waypoints") if isinstance(batch, dict) else None
        self.samples += len(waypoints) if waypoints is not None else 0
        now = time.monotonic()
        if now - self.last < self.period:
            return
        self.last = now
        elapsed = max(now - self.start, 1e-9)
        steps = trainer.global_step - self.first_step
        loss = outputs.get("loss") if isinstance(outputs, dict) else outputs
        figures = [f"epoch={trainer.current_epoch}"]
        if loss is not None:
            figures.append(f"loss={float(loss):.4f}")
        figures.append(f"samples/s={self.samples / elapsed:.1f}")
        total = trainer.estimated_stepping_batches
        line = progress_line(
            trainer.global_step,
            total if math.isfinite(total) else None,
            steps / elapsed,
            "steps",
            " ".join(figures),
        )
        print(f"fit: {line}", flush=True)


class SaveOnTerminate(L.Callback):
    """SIGTERM (a scheduler's preemption, ``kill``, the ladder stopping) makes Lightning
    stop after the current step, its validation included; this writes ``last.ckpt`` at that
    step, so the rerun resumes there rather than at the last periodic checkpoint. A SIGTERM
    during a validation stops it half-way: that step's state is not saved (Lightning would
    resume past the unfinished validation) and the previous ``last.ckpt`` stays."""

    def __init__(self, ckpt_dir: Path):
        self.path = Path(ckpt_dir) / "last.ckpt"
        self.saved_step: int | None = None

    def on_exception(self, trainer, pl_module, exception: BaseException) -> None:
        if not isinstance(exception, SIGTERMException):
            return
        if trainer.training and not trainer.sanity_checking:
            trainer.save_checkpoint(self.path)
            self.saved_step = trainer.global_step
        else:
            print(
                f"SIGTERM during validation at step {trainer.global_step}: {self.path} is "
                "left as it was",
                file=sys.stderr,
            )


class AtomicCheckpointIO(TorchCheckpointIO):
    """Checkpoints written whole or not at all: to a temporary sibling, flushed to disk,
    then renamed (a kill or a full disk mid-write leaves the previous file intact)."""

    def save_checkpoint(self, checkpoint: dict, path, storage_options=None) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda tmp: torch.save(checkpoint, tmp))
