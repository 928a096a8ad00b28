"""Atomic writes: an output is complete or absent, never half-written, and on disk (fsynced)
before it takes its name."""

from __future__ import annotations

import ctypes
import errno
import fcntl
import glob
import hashlib
import os
import re
import shutil
import sys
import threading
import uuid
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path


def temp_sibling(path: Path) -> Path:
    """A hidden name beside ``path``: same filesystem, so the final rename is atomic; unique per
    call, so two processes writing the same output never share (or delete) a temporary."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.tmp$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove the temporaries that interrupted atomic writes of ``path`` left beside it
    (their process is gone); those of live writers stay. Returns what was removed."""
    path = Path(path)
    removed = []
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        m = _TEMPORARY.match(tmp.name)
        if m is None or m["name"] != path.name or _alive(int(m["pid"])):
            continue
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


def fsync_path(path: Path) -> None:
    """Flush a file's (or a folder's entries') data to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` on a temporary sibling, flush it to disk, then rename it over
    ``path`` (and flush the folder, so the new name survives a power cut too)."""
    path = Path(path)
    remove_stale_temporaries(path)
    tmp = temp_sibling(path)
    try:
        write(tmp)
        fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_path(path.parent)


_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``), so that
    neither name is ever missing; ``False`` where the system or filesystem cannot."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextmanager
def atomic_directory(path: Path):
    """Yield an empty temporary folder; on success it takes ``path``'s place, flushed to
    disk, in one step where the system can swap two folders (never a moment without
    ``path``), else in two renames."""
    path = Path(path)
    if path.parent.exists():
        remove_stale_temporaries(path)
    tmp = temp_sibling(path)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for folder, _dirs, files in os.walk(tmp):
        for name in files:
            fsync_path(Path(folder) / name)
        fsync_path(Path(folder))
    if path.exists() and exchange(tmp, path):
        shutil.rmtree(tmp, ignore_errors=True)  # now the old folder
    else:
        old = temp_sibling(path) if path.exists() else None
        if old is not None:
            path.rename(old)  # readers holding the old files keep them until they close them
        tmp.rename(path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    fsync_path(path.parent)


@contextmanager
def exclusive_lock(path: Path):
    """Hold an exclusive advisory lock on ``path`` (created if absent): processes preparing
    the same dataset at once (a ladder's parallel fits) take turns instead of racing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


LOCK_NAME = ".ru-sidecar.lock"
_held = threading.local()  # the output locks this thread holds: {lock path: depth}


@contextmanager
def output_lock(folder: Path, what: str):
    """Hold ``folder``'s lock while ``what`` (a command) writes there: a second command on
    the same folder says whom it waits for and waits, so neither deletes or overwrites
    the other's work. Reentrant within a thread (``prepare`` calls the builders)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = str((folder / LOCK_NAME).resolve())
    held = _held.__dict__.setdefault("locks", {})
    if held.get(path):
        held[path] += 1
        try:
            yield
        finally:
            held[path] -= 1
        return
    with os.fdopen(os.open(path, os.O_RDWR | os.O_CREAT, 0o644), "r+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = handle.read().strip() or "another process"
            print(
                f"{what}: waiting for {holder}, which is writing {folder}",
                file=sys.stderr,
                flush=True,
            )
            fcntl.flock(handle, fcntl.LOCK_EX)
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} ({what})")
        handle.flush()
        held[path] = 1
        try:
            yield
        finally:
            held.pop(path, None)
            handle.seek(0)
            handle.truncate()
            handle.flush()
            fcntl.flock(handle, fcntl.LOCK_UN)


def reserve(path: Path, fix: str, shown: Path | None = None) -> None:
    """Allocate a (memory-mapped, still sparse) file's blocks now: a full disk is then a
    clear error naming the file (``shown``: the name it is being written for) and the space
    it needs, not a SIGBUS at some later write."""
    from datamodules.errors import DataError

    size = os.path.getsize(path)
    fd = os.open(path, os.O_RDWR)
    try:
        os.posix_fallocate(fd, 0, size)
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        free = shutil.disk_usage(Path(path).parent).free
        raise DataError(
            f"no space left on its disk: it needs {size / 1e6:.1f} MB, {free / 1e6:.1f} MB "
            "are free",
            fix,
            shown or path,
        ) from None
    finally:
        os.close(fd)
