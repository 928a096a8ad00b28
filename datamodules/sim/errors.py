"""The simulator's user-facing errors: each names the problem and the fix."""

from __future__ import annotations

from datamodules.errors import UserError


class SimError(UserError, RuntimeError):
    """A problem the user can fix; printed as one message by the CLI, which exits non-zero."""

    def __init__(self, problem: str, fix: str) -> None:
        super().__init__(f"{problem}\n  fix: {fix}")
        self.problem = problem
        self.fix = fix


class RouteDiscarded(Exception):
    """A route that must not be written (the ego never departs, is teleported, collides, ...)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
