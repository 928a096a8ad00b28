"""The server's allocator setting: glibc's malloc gives each thread that contends for the
heap an arena of its own (up to eight per core), and the request threads' arenas each keep
freed memory, so a busy server's resident memory creeps up for minutes (3.5 % in ten
minutes of the soak's load) without leaking. Two arenas keep it flat (within 1 %)."""

from __future__ import annotations

import ctypes
import ctypes.util
import os

M_ARENA_MAX = -8  # glibc's mallopt parameter number (malloc.h)
SERVER_ARENAS = 2


def cap_malloc_arenas(arenas: int = SERVER_ARENAS) -> bool:
    """Cap glibc's malloc arenas for this process unless ``MALLOC_ARENA_MAX`` is set (the
    user's choice, applied by glibc at start-up); called before the server starts its
    threads. True when the cap is in force; a C library without ``mallopt`` keeps its own
    policy."""
    if "MALLOC_ARENA_MAX" in os.environ:
        return True
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        return bool(libc.mallopt(M_ARENA_MAX, arenas))
    except (OSError, AttributeError, TypeError):
        return False
