"""The control ladder over seeds (``python -m lit_modules.ladder``, see :mod:`.cli`).

:mod:`.plan` holds what runs and where, :mod:`.runs` one (config, seed) and its
subprocesses, :mod:`.schedule` the pools and the order runs start in, :mod:`.status` the
run states and the printed table, :mod:`.run_all` the whole ladder and its analysis.
"""

from lit_modules.ladder.cli import main
from lit_modules.ladder.plan import (
    DECISIVE,
    DONE,
    GROUPS,
    REFERENCES,
    Plan,
    Resources,
    needs_teacher,
    resolve_configs,
)
from lit_modules.ladder.run_all import Ladder
from lit_modules.ladder.runs import Runs
from lit_modules.ladder.status import RunFailed, RunState, RunStatus

__all__ = [
    "DECISIVE",
    "DONE",
    "GROUPS",
    "REFERENCES",
    "Ladder",
    "Plan",
    "Resources",
    "RunFailed",
    "RunState",
    "RunStatus",
    "Runs",
    "main",
    "needs_teacher",
    "resolve_configs",
]
