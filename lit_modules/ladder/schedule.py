"""Where and in which order the ladder's runs execute: a thread pool on this machine or Ray
tasks, the teacher's run first and the rows needing its export once it exists."""

from __future__ import annotations

import sys
from concurrent import futures
from concurrent.futures import ThreadPoolExecutor

from datamodules.progress import every_s
from lit_modules.ladder.plan import Resources, needs_teacher
from lit_modules.ladder.runs import Runs
from lit_modules.ladder.status import RunFailed, RunState, RunStatus
from lit_modules.presets import TEACHER_CONFIG

TEACHER_SKIPPED = RunStatus(RunState.SKIPPED, "skipped (no teacher)")


def _task_run_one(ladder: Runs, cid: str, seed: int) -> RunStatus:
    status = ladder.run_one(cid, seed)
    if not status.done:
        raise RunFailed(status)
    return status


def _task_teacher(ladder: Runs) -> RunStatus:
    if not ladder.teacher():
        raise RunFailed(ladder.status[(TEACHER_CONFIG, ladder.seeds[0])])
    return ladder.status[(TEACHER_CONFIG, ladder.seeds[0])]


class _Pool:
    """Where the ladder's runs execute: submit, wait for one, take its result; at most
    ``capacity`` submitted at a time."""

    capacity: int

    def submit(self, fn, *args): ...
    def wait_one(self, handles: list, timeout: float | None = None):
        """The first handle to finish, or ``None`` when none does within ``timeout``."""

    def result(self, handle) -> RunStatus: ...
    def cancel(self) -> None:
        """Stop the submitted runs that this process cannot signal itself."""


class _Threads(_Pool):
    """``jobs`` runs at a time on this machine (each run is its own subprocesses)."""

    def __init__(self, jobs: int):
        self.capacity = jobs
        self.executor = ThreadPoolExecutor(max_workers=jobs)

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def wait_one(self, handles: list, timeout: float | None = None):
        done = futures.wait(handles, timeout, return_when=futures.FIRST_COMPLETED).done
        return next(iter(done), None)

    def result(self, handle) -> RunStatus:
        return handle.result()


class _RayTasks(_Pool):
    """Ray tasks declaring the run's CPUs and GPUs, each retried once on failure."""

    def __init__(self, address: str, r: Resources):
        from datamodules.parallel import init_ray

        self.ray = init_ray(address)
        self.capacity = sys.maxsize  # every run at once: Ray places them by their resources
        self.options = {
            "num_cpus": r.cpus,
            "num_gpus": r.gpus * (r.devices or 1),
            "max_retries": 1,
            "retry_exceptions": True,
        }
        self.submitted: list = []

    def submit(self, fn, *args):
        handle = self.ray.remote(fn).options(**self.options).remote(*args)
        self.submitted.append(handle)
        return handle

    def wait_one(self, handles: list, timeout: float | None = None):
        done = self.ray.wait(handles, num_returns=1, timeout=timeout)[0]
        return done[0] if done else None

    def cancel(self) -> None:
        for handle in self.submitted:
            self.ray.cancel(handle)  # a no-op for finished tasks

    def result(self, handle) -> RunStatus:
        return self.ray.get(handle)


def _failure(exc: Exception) -> RunStatus:
    """A failed task's status (after Ray's retry): its own, or the error's text."""
    cause = getattr(exc, "cause", exc)
    status = (
        cause.status if isinstance(cause, RunFailed) else RunStatus(RunState.FAILED, str(cause))
    )
    return status.clipped(300)


def schedule(ladder: Runs, pool: _Pool) -> None:
    """Train the teacher first; keep ``pool.capacity`` runs going, each time starting the
    first run in :meth:`~lit_modules.ladder.plan.Plan.order` that can start (those needing
    the teacher's export once it exists, the teacher's own row once it is trained); record
    each status as it ends, and between two ends each training fit's progress line at the
    progress cadence (``RU_SIDECAR_PROGRESS_S``)."""
    ladder._pool = pool
    teacher_key = (TEACHER_CONFIG, ladder.seeds[0])
    queue = ladder.order()
    gated = {k for k in queue if needs_teacher(k[0])}
    if gated and teacher_key in queue:
        gated.add(teacher_key)  # the teacher's own run: evaluated once it is trained
    pending, teacher_handle = {}, None
    if gated:
        teacher_handle = pool.submit(_task_teacher, ladder)
        pending[teacher_handle] = teacher_key

    def fill() -> None:
        while len(pending) < pool.capacity and not ladder.stopping.is_set():
            key = next((k for k in queue if k not in gated), None)
            if key is None:
                return
            queue.remove(key)
            pending[pool.submit(_task_run_one, ladder, *key)] = key
            ladder.status[key] = RunStatus(RunState.SUBMITTED)

    fill()
    ladder.print_table()
    while pending:
        handle = pool.wait_one(list(pending), timeout=max(every_s(), 1.0))
        if handle is None:  # nothing ended: say how far the running fits are
            ladder.print_progress()
            continue
        key = pending.pop(handle)
        try:
            ladder.status[key] = pool.result(handle)
        except Exception as exc:
            ladder.status[key] = _failure(exc)
        if teacher_handle is not None and key == teacher_key:
            teacher_handle = None
            if ladder.status[key].done:
                gated = set()
            else:
                detail = f"teacher failed: {ladder.status[key]}"
                ladder.status[key] = RunStatus(RunState.FAILED, detail)
                for k in gated - {key}:
                    ladder.status[k] = TEACHER_SKIPPED
                queue = [k for k in queue if k not in gated]
        fill()
        ladder.print_table()
