"""Whether a run trained to convergence, read from its checkpoints.

The rule, one for every row: a run converged when its best checkpoint (by validation FDE)
is not in the last ``1 - CONVERGED_BEFORE`` of the steps it trained. A run stopped by
the step budget while still improving fails it; one stopped by early stopping after
``patience`` validations without a better FDE passes it as long as its patience is at
least a quarter of its best step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch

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
