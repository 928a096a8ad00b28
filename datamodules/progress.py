"""Progress that reads well on a terminal and in a log file: a tqdm bar on a terminal;
without one, a line at a steady cadence (done of total, rate, ETA and the job's own
figures), so a job whose output goes to a file is never silent for long."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from datetime import timedelta

# Seconds between two progress lines when the output is not a terminal.
EVERY_S_ENV = "RU_SIDECAR_PROGRESS_S"
DEFAULT_EVERY_S = 30.0


def every_s() -> float:
    return float(os.environ.get(EVERY_S_ENV, DEFAULT_EVERY_S))


def on_terminal(stream=None) -> bool:
    stream = stream if stream is not None else sys.stderr
    return bool(getattr(stream, "isatty", lambda: False)())


def clock_text(seconds: float) -> str:
    """``H:MM:SS`` (rounded to the second); ``?`` when unknown."""
    if seconds != seconds or seconds in (float("inf"), float("-inf")):
        return "?"
    return str(timedelta(seconds=round(max(seconds, 0.0))))


def progress_line(done: float, total: float | None, rate: float, unit: str, extra: str = "") -> str:
    """``120/400 routes (30 %), 2.10 routes/s, ETA 0:02:13`` plus the job's own figures."""
    if total:
        head = f"{done:g}/{total:g} {unit} ({100 * done / total:.0f} %)"
        eta = clock_text((total - done) / rate) if rate > 0 else "?"
        tail = f", {rate:.2f} {unit}/s, ETA {eta}"
    else:
        head, tail = f"{done:g} {unit}", f", {rate:.2f} {unit}/s"
    return head + tail + (f", {extra}" if extra else "")


class ProgressLines:
    """tqdm's ``update``/``set_postfix``/``close`` as a line every ``every`` seconds (and
    one at the end) on ``stream``."""

    def __init__(
        self,
        total: int | None,
        desc: str,
        unit: str,
        every: float | None = None,
        stream=None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.total, self.desc, self.unit = total, desc, unit
        self.every = every_s() if every is None else every
        self.stream, self.clock = stream, clock
        self.done, self.postfix = 0, ""
        self.start = self.last = clock()

    def update(self, n: int = 1) -> None:
        self.done += n
        if self.clock() - self.last >= self.every:
            self.emit()

    def set_postfix(self, **fields) -> None:
        self.postfix = " ".join(f"{k}={v}" for k, v in fields.items())

    def emit(self) -> None:
        self.last = now = self.clock()
        rate = self.done / (now - self.start) if now > self.start else 0.0
        line = progress_line(self.done, self.total, rate, self.unit, self.postfix)
        print(f"{self.desc}: {line}", file=self.stream or sys.stderr, flush=True)

    def close(self) -> None:
        self.emit()


def progress_bar(total: int | None, desc: str, unit: str, enabled: bool = True):
    """A tqdm bar on a terminal, :class:`ProgressLines` otherwise, nothing when disabled."""
    from tqdm import tqdm

    if not enabled:
        return tqdm(total=total, disable=True)
    if on_terminal():
        return tqdm(total=total, desc=desc, unit=unit)
    return ProgressLines(total, desc, unit)
