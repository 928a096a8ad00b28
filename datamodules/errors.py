"""The project's user-facing errors and the one way command lines report them.

Every error a user can fix (bad data, a bad configuration, unusable records, a simulator
problem) derives from :class:`UserError`; a command line wrapped in :func:`command`
prints it as one ``error:`` message naming the file or setting and the fix, and exits 2.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path


class UserError(Exception):
    """A problem the user can fix; the message says what and how (``fix``, when given,
    on its own line)."""

    def __init__(self, problem: str, fix: str | None = None) -> None:
        super().__init__(problem if fix is None else f"{problem}\n  fix: {fix}")


class ConfigError(UserError, ValueError):
    """A configuration that cannot be built; the message names the setting and the fix."""


class DataError(UserError, RuntimeError):
    """Bad or inconsistent data; the message names the path and says what to do."""

    def __init__(self, problem: str, fix: str, path: Path | str | None = None) -> None:
        where = f"{path}: " if path is not None else ""
        super().__init__(f"{where}{problem}\n  fix: {fix}")
        self.problem = problem
        self.fix = fix
        self.path = None if path is None else Path(path)


EXIT_TERMINATED = 128 + 15  # the shell's code for a process ended by SIGTERM


def command(main: Callable[..., int]) -> Callable[..., int]:
    """A command line's ``main``: a :class:`UserError` becomes one message and exit code 2."""

    @functools.wraps(main)
    def run(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except UserError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run
