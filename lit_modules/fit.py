"""``python -m lit_modules.fit [--config configs/<preset>/<id>.yaml] [overrides]``: train one
ladder configuration with LightningCLI.

With no arguments it trains ``ru_sidecar`` (``cpu`` preset) on the embedded ``quick``
dataset, generating the data and its labels first when they are absent. The protocol:
AdamW, gradient clipping, bf16 where the device has it, max steps, a checkpoint every N
steps plus ``last.ckpt``, subset validation every M steps, full validation, an epoch
limit, plateau early stopping that waits for the convergence rule, the best checkpoint by
validation FDE, and resuming from ``last.ckpt`` when the run directory has one (from the
newest readable periodic checkpoint when ``last.ckpt`` was cut short). SIGTERM stops the
fit after the current step with a ``last.ckpt`` there and exit code 143; every checkpoint
is written atomically.
"""

from __future__ import annotations

import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.utilities import rank_zero_only
from lightning.pytorch.utilities.exceptions import SIGTERMException

from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import EXIT_TERMINATED, command
from lit_modules.callbacks import (
    AtomicCheckpointIO,
    PlateauDecay,
    ProgressLog,
    SaveOnTerminate,
    StepCheckpoint,
    SubsetValidation,
    TrainClock,
    periodic_checkpoints,
)
from lit_modules.config import ConfigError
from lit_modules.convergence import ConvergenceStopping
from lit_modules.frozen_features import build_frozen_features
from lit_modules.models import looks_at_cameras
from lit_modules.module import LadderModule

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_CONFIG = CONFIGS / "cpu" / "ru_sidecar.yaml"
MONITOR = "val/fde"


@dataclass(frozen=True)
class RunOptions:
    """Checkpointing and validation cadence of a run.

    Args:
        checkpoint_every_n_steps: a periodic checkpoint every N optimizer steps.
        subset_val_every_n_steps: subset validation every M steps (0 disables it).
        early_stop_patience: full validations without a better FDE before stopping (and
            no sooner than the convergence rule allows, ``lit_modules/convergence.py``).
        resume: continue from ``<run>/checkpoints/last.ckpt`` when it exists.
        keep_step_checkpoints: the newest K periodic checkpoints are kept, the older ones
            deleted (-1 keeps every one): a long budget would otherwise fill the disk, and
            a ``last.ckpt`` cut short needs only the newest readable one to fall back on.
        lr_decays: how many times the learning rate may be cut on a validation plateau
            (0: never, the constant rate). Each cut multiplies it by ``lr_decay_factor``
            after ``lr_decay_patience`` + 1 full validations without a better FDE
            (``callbacks.PlateauDecay``).
        lr_decay_factor: the factor of each cut, in (0, 1).
        lr_decay_patience: validations without a better FDE that a cut waits beyond the
            first.
    """

    checkpoint_every_n_steps: int = 1000
    subset_val_every_n_steps: int = 2000
    early_stop_patience: int = 4
    resume: bool = True
    keep_step_checkpoints: int = 3
    lr_decays: int = 0
    lr_decay_factor: float = 0.5
    lr_decay_patience: int = 1

    def __post_init__(self) -> None:
        if self.lr_decays < 0 or self.lr_decay_patience < 0:
            raise ConfigError(
                f"run.lr_decays ({self.lr_decays}) and run.lr_decay_patience "
                f"({self.lr_decay_patience}) count validations and cuts: give 0 or more"
            )
        if not 0.0 < self.lr_decay_factor < 1.0:
            raise ConfigError(
                f"run.lr_decay_factor is {self.lr_decay_factor}: a cut multiplies the rate "
                "by a factor strictly between 0 and 1 (e.g. 0.5)"
            )
        if self.keep_step_checkpoints == 0 or self.keep_step_checkpoints < -1:
            raise ConfigError(
                f"run.keep_step_checkpoints is {self.keep_step_checkpoints}: keep at least "
                "one periodic checkpoint (a cut-short last.ckpt falls back on it), or -1 for all"
            )


def bf16_supported() -> bool:
    return torch.cuda.is_available() and torch.cuda.is_bf16_supported()


class LadderCLI(LightningCLI):
    """LightningCLI with the ladder's links, callbacks, logger and precision rule."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.add_class_arguments(RunOptions, "run")
        enc, data = "model.config.encoder", "data.config"
        parser.link_arguments(f"{data}.image_size", f"{enc}.image_size", apply_on="parse")
        parser.link_arguments(f"{data}.history", f"{enc}.history", apply_on="parse")
        parser.link_arguments(f"{data}.views", f"{enc}.views", compute_fn=len, apply_on="parse")
        parser.link_arguments(
            "model.config.interface",
            f"{data}.images",
            compute_fn=looks_at_cameras,
            apply_on="parse",
        )

    def before_instantiate_classes(self) -> None:
        trainer = self.config["trainer"]
        # The DataModule shards every split across ranks itself (no padding, no repeats).
        trainer["use_distributed_sampler"] = False
        precision = str(trainer.get("precision"))
        if "bf16" in precision and not bf16_supported():
            print(
                f"precision {precision} needs a bf16-capable GPU; using 32-true on this device",
                file=sys.stderr,
            )
            trainer["precision"] = "32-true"

    def instantiate_trainer(self, **kwargs):
        cfg = dict(self.config_init.get("trainer") or {})
        run: RunOptions = self.config_init["run"]
        root = Path(cfg.get("default_root_dir") or "runs/default")
        ckpt_dir = root / "checkpoints"
        callbacks = [
            # Overwritten in place: a best.ckpt newer than the last.ckpt a run resumes from
            # is replaced by the resumed run's next best, never left beside a best-v1.ckpt.
            ModelCheckpoint(
                dirpath=ckpt_dir,
                filename="best",
                monitor=MONITOR,
                mode="min",
                save_top_k=1,
                enable_version_counter=False,
            ),
            # In place too: a run resumed from an older periodic checkpoint (its last.ckpt
            # cut short) writes the same step names again, not step-…-v1.ckpt beside them.
            StepCheckpoint(
                keep=run.keep_step_checkpoints,
                dirpath=ckpt_dir,
                filename="step-{step}",
                every_n_train_steps=run.checkpoint_every_n_steps,
                save_top_k=-1,
                save_last=True,
                enable_version_counter=False,
            ),
            ConvergenceStopping(
                monitor=MONITOR, mode="min", patience=run.early_stop_patience, check_finite=False
            ),
            TrainClock(),
            ProgressLog(),
            SaveOnTerminate(ckpt_dir),
        ]
        if run.subset_val_every_n_steps > 0:
            callbacks.append(SubsetValidation(run.subset_val_every_n_steps))
        if run.lr_decays > 0:
            callbacks.append(
                PlateauDecay(MONITOR, run.lr_decay_patience, run.lr_decay_factor, run.lr_decays)
            )
        # Chosen once, here, for the logger's kept rows and for fit's ckpt_path alike.
        self.resume_from = resume_point(ckpt_dir) if run.resume else None
        if cfg.get("logger") in (None, True):
            kwargs["logger"] = CSVLogger(str(root), name="", version="")
            if rank_zero_only.rank == 0:  # the logger writes on rank zero only
                kwargs["logger"].experiment.metrics[:0] = _rows_before_resume(
                    root, self.resume_from
                )
        plugins = cfg.get("plugins") or []
        plugins = list(plugins) if isinstance(plugins, list | tuple) else [plugins]
        kwargs["plugins"] = [*plugins, AtomicCheckpointIO()]
        # The protocol's callbacks join those given with --trainer.callbacks (after them)
        # through LightningCLI's trainer defaults.
        self.trainer_defaults = {**self.trainer_defaults, "callbacks": callbacks}
        return super().instantiate_trainer(**kwargs)


def _readable_step(path: Path) -> int:
    """The optimizer step a checkpoint holds; raises when it cannot be read whole."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    if "state_dict" not in ckpt or "global_step" not in ckpt:
        raise ValueError("it holds no training state")
    return int(ckpt["global_step"])


def resume_point(ckpt_dir: Path) -> tuple[Path, int] | None:
    """The checkpoint a run resumes from and its step: ``last.ckpt`` when it exists, or,
    when it cannot be read (a kill or a full disk during its write), the newest readable
    periodic checkpoint, with a warning; ``None`` for a fresh run."""
    last = ckpt_dir / "last.ckpt"
    if not last.exists():
        return None
    periodic = periodic_checkpoints(ckpt_dir)
    failures = []
    for path in (last, *periodic):
        try:
            step = _readable_step(path)
        except Exception as exc:  # torch raises several types for truncated files
            failures.append(f"{path.name} ({exc.__class__.__name__}: {str(exc)[:120]})")
            continue
        if failures:
            print(
                f"warning: cannot read {', '.join(failures)} in {ckpt_dir}; resuming from "
                f"{path.name} (step {step}) instead",
                file=sys.stderr,
            )
        return path, step
    print(
        f"warning: no checkpoint in {ckpt_dir} can be read ({', '.join(failures)}); "
        "training from the start",
        file=sys.stderr,
    )
    return None


def _rows_before_resume(root: Path, resume_from: tuple[Path, int] | None) -> list[dict]:
    """The ``metrics.csv`` rows a resumed run keeps (those logged before the step of the
    checkpoint it resumes from; the later ones it logs again): the CSV logger starts the
    file afresh."""
    logged = root / "metrics.csv"
    if resume_from is None or not logged.exists():
        return []
    step = resume_from[1]
    with logged.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: v for k, v in r.items() if v != ""} for r in rows if int(r["step"]) < step]


def build_cli(args: list[str] | None = None) -> LadderCLI:
    return LadderCLI(
        LadderModule,
        LMDriveDataModule,
        run=False,
        args=args,
        seed_everything_default=0,
        parser_kwargs={"default_config_files": [str(DEFAULT_CONFIG)]},
        save_config_kwargs={"overwrite": True},
    )


@command
def main(args: list[str] | None = None) -> int:
    cli = build_cli(args)
    model, trainer, dm = cli.model, cli.trainer, cli.datamodule
    if not model.cfg.capabilities.trainable:
        raise ConfigError(
            f"{model.cfg.config_id} has no parameters to train; evaluate it with "
            "python -m lit_modules.evaluate --config"
        )
    if cli.config_init["run"].lr_decays > 0 and model.lr_schedule != "constant":
        raise ConfigError(
            f"run.lr_decays cuts a constant rate on plateaus; model.lr_schedule is "
            f"{model.lr_schedule!r}: set it to constant, or run.lr_decays to 0"
        )
    model.run_config = cli.parser.dump(cli.config, format="yaml", skip_none=False)
    encoder = getattr(model.model, "encoder", None)
    if dm.config.cache.frozen_features and encoder is not None:
        # The frozen stages' output, computed once per frame before training reads it.
        dm.prepare_data()
        dm.setup("fit")
        print(f"frozen features: {build_frozen_features(dm, encoder)}")
        dm.use_frozen_features(encoder.feature_set_name())
    ckpt = str(cli.resume_from[0]) if cli.resume_from else None
    if ckpt:
        print(f"resuming from {ckpt}")
    try:
        trainer.fit(model, datamodule=dm, ckpt_path=ckpt)
    except SIGTERMException:
        saved = next(c for c in trainer.callbacks if isinstance(c, SaveOnTerminate))
        where = (
            f"checkpoint saved at step {saved.saved_step}: {saved.path}"
            if saved.saved_step is not None
            else f"stopped during a validation; {saved.path} is the previous checkpoint"
        )
        print(f"stopped by SIGTERM; {where}; rerun the same command to resume", flush=True)
        return EXIT_TERMINATED
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
    score = trainer.checkpoint_callback.best_model_score if trainer.checkpoint_callback else None
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    print(
        f"validation: ADE {metrics.get('val/ade', float('nan')):.3f} m  FDE {metrics.get('val/fde', float('nan')):.3f} m"
    )
    print(
        f"best checkpoint (val FDE {float(score) if score is not None else float('nan'):.3f} m): {best}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
