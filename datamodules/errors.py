"""Errors about a dataset: each names the file or setting at fault and the fix."""

from __future__ import annotations

from pathlib import Path


class DataError(RuntimeError):
    """Bad or inconsistent data; the message names the path and says what to do."""

    def __init__(self, problem: str, fix: str, path: Path | str | None = None) -> None:
        where = f"{path}: " if path is not None else ""
        super().__init__(f"{where}{problem}\n  fix: {fix}")
        self.problem = problem
        self.fix = fix
        self.path = None if path is None else Path(path)
