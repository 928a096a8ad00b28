"""Whether a run trained to convergence, read from its checkpoints.

The rule, one for every row: a run converged when its best checkpoint (by validation FDE)
is not in the last ``1 - CONVERGED_BEFORE`` of the steps it trained. A run stopped by
the step budget while still improving fails it; one stopped by early stopping after
``patience`` validations without a better FDE passes it as long as its patience is at
least a quarter of its best step. :class:`ConvergenceStopping` is the early stopping that
waits that long, so that a run it stops has converged by the rule.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from lightning.pytorch.callbacks import EarlyStopping
from lightning.pytorch.callbacks.early_stopping import EarlyStoppingReason

CONVERGED_BEFORE = 0.8


@dataclass(frozen=True)
class Convergence:
    best_step: int
    last_step: int

    @property
    def converged(self) -> bool:
        return self.best_step <= CONVERGED_BEFORE * self.last_step

    def to_dict(self) -> dict:
        return {**asdict(self), "converged": self.converged}


def _global_step(path: Path) -> int:
    return int(torch.load(path, map_location="cpu", weights_only=True, mmap=True)["global_step"])


def run_convergence(best: Path | str) -> Convergence | None:
    """The convergence of the run whose ``best.ckpt`` this is (``last.ckpt`` beside it
    holds the run's final step), or ``None`` when it has no ``last.ckpt``."""
    best = Path(best)
    last = best.with_name("last.ckpt")
    if not (best.exists() and last.exists()):
        return None
    return Convergence(_global_step(best), _global_step(last))


class ConvergenceStopping(EarlyStopping):
    """Early stopping that ends a run only when it has converged by the rule above: after
    ``patience`` validations without a better score it also waits until the best step is
    at most ``CONVERGED_BEFORE`` of the steps trained. A late best (a slow learner) thus
    gets a patience of a quarter of its best step; an early one stops exactly as plain
    early stopping would. The best step travels in the checkpoint, so a resumed run
    stops where an uninterrupted one does."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.best_step = 0
        self._step = 0

    def _run_early_stopping_check(self, trainer) -> None:
        self._step = trainer.global_step
        super()._run_early_stopping_check(trainer)

    def _evaluate_stopping_criteria(self, current) -> tuple[bool, str | None]:
        should_stop, reason = super()._evaluate_stopping_criteria(current)
        if self.wait_count == 0:
            self.best_step = self._step
        patience_only = self.stopping_reason == EarlyStoppingReason.PATIENCE_EXHAUSTED
        if should_stop and patience_only and not Convergence(self.best_step, self._step).converged:
            self.stopping_reason = EarlyStoppingReason.NOT_STOPPED
            return False, None
        return should_stop, reason

    def state_dict(self) -> dict:
        return {**super().state_dict(), "best_step": self.best_step}

    def load_state_dict(self, state_dict: dict) -> None:
        super().load_state_dict(state_dict)
        # Checkpoints written by plain early stopping lack it: stop as it would have.
        self.best_step = int(state_dict.get("best_step", 0))
