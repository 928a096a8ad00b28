"""Callbacks for the resume tests: the process is killed after a step, with SIGKILL (no
cleanup at all) or SIGTERM (what a scheduler sends before it kills)."""

from __future__ import annotations

import os
import signal

import lightning as L


class KillAtStep(L.Callback):
    SIGNAL = signal.SIGKILL

    def __init__(self, step: int):
        self.step = step

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            os.kill(os.getpid(), self.SIGNAL)


class TermAtStep(KillAtStep):
    SIGNAL = signal.SIGTERM
