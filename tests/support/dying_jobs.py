"""Jobs for the local pool's tests, importable by its spawned workers."""

from __future__ import annotations

import os
import signal


def square_or_die(x: int) -> int:
    """``x * x``; a negative ``x`` kills its own process (as a native crash would), zero
    raises an ordinary Python error."""
    if x < 0:
        os.kill(os.getpid(), signal.SIGKILL)
    if x == 0:
        raise ValueError("zero is refused")
    return x * x
