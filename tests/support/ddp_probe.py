"""A callback for the DDP test: which samples each rank trained and validated on."""

from __future__ import annotations

import json
from pathlib import Path

import lightning as L


class RecordSamples(L.Callback):
    """Writes ``<out>/rank<r>.json``: the sample ids of every training batch, and of each
    validation pass."""

    def __init__(self, out: str):
        self.out = Path(out)
        self.train: list[list[str]] = []
        self.val: list[list[str]] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        self.train.append(list(batch["meta"]["sample_id"]))

    def on_validation_epoch_start(self, trainer, pl_module) -> None:
        if not trainer.sanity_checking:
            self.val.append([])

    def on_validation_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0):
        if not trainer.sanity_checking:
            self.val[-1] += list(batch["meta"]["sample_id"])

    def on_train_end(self, trainer, pl_module) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        data = {"world_size": trainer.world_size, "train": self.train, "val": self.val}
        (self.out / f"rank{trainer.global_rank}.json").write_text(json.dumps(data))
