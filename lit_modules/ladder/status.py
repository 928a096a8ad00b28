"""Each run's state, the status table the ladder prints as the runs go, and the progress
lines of the fits training between two tables."""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

_PRINT = threading.Lock()  # runs on several threads print whole tables, never interleaved
CONFIG_PAD = 2  # spaces after the longest config id
SEED_WIDTH = 33  # characters per seed column


class RunState(StrEnum):
    """Where one (config, seed) stands; code tests this, the table shows the detail."""

    PENDING = "pending"
    SUBMITTED = "submitted"
    TRAINING = "training"
    RESUMING = "resuming"
    EVALUATING = "evaluating"
    DRIVING = "driving"
    DONE = "done"
    STOPPED = "stopped"
    FAILED = "failed"
    SKIPPED = "skipped"


@dataclass(frozen=True)
class RunStatus:
    """A run's state and the text its cell of the table shows (default: the state's name).

    A failed task's status travels back from a Ray worker inside its :class:`RunFailed`,
    so it is plain picklable data."""

    state: RunState
    detail: str = ""

    def __str__(self) -> str:
        return self.detail or str(self.state)

    @property
    def done(self) -> bool:
        return self.state is RunState.DONE

    def clipped(self, n: int) -> RunStatus:
        """The same state with at most the last ``n`` characters of its text."""
        return RunStatus(self.state, str(self)[-n:])


class RunFailed(RuntimeError):
    """A fit or evaluation that did not finish (Ray retries the task once)."""

    def __init__(self, status: RunStatus):
        super().__init__(str(status))
        self.status = status

    def __reduce__(self):
        return type(self), (self.status,)


def format_table(
    configs: Sequence[str], seeds: Sequence[int], status: Mapping[tuple[str, int], RunStatus]
) -> str:
    """One line per config, one column per seed."""
    width = max(len(c) for c in configs) + CONFIG_PAD
    lines = [f"{'config':<{width}}" + "".join(f"seed {s:<{SEED_WIDTH - 5}}" for s in seeds)]
    for c in configs:
        cells = (str(status.get((c, s), "")) for s in seeds)
        lines.append(f"{c:<{width}}" + "".join(f"{cell:<{SEED_WIDTH}}" for cell in cells))
    return "\n".join(lines)


def print_table(
    configs: Sequence[str], seeds: Sequence[int], status: Mapping[tuple[str, int], RunStatus]
) -> None:
    with _PRINT:
        print(format_table(configs, seeds, status), flush=True)


FIT_PROGRESS = "fit: "  # how a fit's progress lines begin (lit_modules.callbacks.ProgressLog)


def last_progress(log: Path) -> str | None:
    """The newest progress line of a fit's log, or ``None`` (no log, no line yet)."""
    try:
        with log.open("rb") as f:
            f.seek(max(0, f.seek(0, 2) - 16384))  # the log's tail: the newest lines
            tail = f.read().decode(errors="replace").splitlines()
    except FileNotFoundError:
        return None
    return next((line for line in reversed(tail) if line.startswith(FIT_PROGRESS)), None)


def progress_lines(
    status: Mapping[tuple[str, int], RunStatus], log_of: Callable[[str, int], Path]
) -> list[str]:
    """``<config> seed <s>: <its fit's newest progress line>`` for every run training now."""
    training = (RunState.TRAINING, RunState.RESUMING)
    lines = []
    for (cid, seed), st in sorted(status.items()):
        line = last_progress(log_of(cid, seed)) if st.state in training else None
        if line is not None:
            lines.append(f"{cid} seed {seed}: {line.removeprefix(FIT_PROGRESS)}")
    return lines
