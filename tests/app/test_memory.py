"""The server's malloc-arena cap (app/memory.py)."""

from __future__ import annotations

import subprocess
import sys


def _cap(env: dict[str, str]) -> str:
    code = "from app.memory import cap_malloc_arenas; print(cap_malloc_arenas())"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


def test_the_cap_is_set_on_glibc_and_the_environment_wins():
    import os

    base = {k: v for k, v in os.environ.items() if k != "MALLOC_ARENA_MAX"}
    if sys.platform.startswith("linux"):
        assert _cap(base) == "True"
    assert _cap({**base, "MALLOC_ARENA_MAX": "4"}) == "True"
