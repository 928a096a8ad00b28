"""One way to run independent per-route jobs: in this process, a local process pool, or Ray.

Generation, the label build, the frame cache and the closed loop all map a pure function
over routes; the result of a route never depends on where it ran, so the three engines give
byte-identical outputs. Ray (``pip install -e .[cluster]``) is the engine past one machine:
each job is a task with declared CPUs, retried once when it fails, then reported as failed.

A local worker that dies (a signal, or a crash in native code such as the simulator) loses
only its own job: the jobs it may have held are run again, each alone in a fresh process,
and the one that dies again is reported as failed with the worker's exit code; the others
go on in a fresh pool. A job's own Python exception still propagates, as in this process.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from datamodules.errors import DataError

LOCAL_RAY = "local"  # ``--ray`` without an address: start a local cluster
RAY_RETRIES = 1


@dataclass(frozen=True)
class Engine:
    """Where jobs run: ``workers`` local processes, or Ray at ``ray`` (an address, ``auto``
    or :data:`LOCAL_RAY`) with ``cpus_per_job`` CPUs per task. ``isolate`` runs even a
    single worker's jobs in a child process, so a native crash costs one job, not the run."""

    workers: int = 1
    ray: str | None = None
    cpus_per_job: float = 1.0
    isolate: bool = False

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise DataError(
                f"--workers must be at least 1, got {self.workers}", "pass --workers N with N >= 1"
            )

    @property
    def label(self) -> str:
        if self.ray:
            return f"ray ({self.ray})"
        return f"{self.workers} worker{'s' if self.workers > 1 else ''}"


def init_ray(address: str, num_cpus: int | None = None):
    """Connect to (or start) a Ray cluster; a clear error when Ray is not installed."""
    try:
        import ray
    except ImportError:
        raise DataError(
            "--ray needs Ray, which is not installed",
            "pip install -e '.[cluster]' (or run without --ray)",
        ) from None
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address == LOCAL_RAY:
            kwargs["num_cpus"] = num_cpus or os.cpu_count()
        else:
            kwargs["address"] = address
        ray.init(**kwargs)
    return ray


def map_jobs(
    fn: Callable[[Any], dict],
    jobs: Iterable[Any],
    engine: Engine,
    initializer: Callable[[], None] | None = None,
) -> Iterator[dict]:
    """Results of ``fn(job)`` in completion order. ``initializer`` prepares each worker
    process (never this one). A job whose Ray task still fails after its retry, or whose
    local worker died twice, yields ``{"status": "failed", "error": ..., "job": job}``."""
    jobs = list(jobs)
    if engine.ray:
        yield from _ray_map(fn, jobs, engine, initializer)
    elif not engine.isolate and (engine.workers == 1 or len(jobs) <= 1):
        for job in jobs:
            yield fn(job)
    else:
        check_spawnable(fn)
        yield from _pool_map(fn, jobs, min(engine.workers, max(len(jobs), 1)), initializer)


def _pool_map(fn, jobs: list, workers: int, initializer) -> Iterator[dict]:
    """At most ``workers`` jobs in flight, so that when the pool breaks the jobs a dead
    worker may have held are exactly those in flight."""
    todo = jobs[::-1]
    context = mp.get_context("spawn")
    while todo:
        suspects = []
        with ProcessPoolExecutor(workers, mp_context=context, initializer=initializer) as pool:
            running: dict = {}
            while todo or running:
                while todo and len(running) < workers:
                    job = todo.pop()
                    running[pool.submit(fn, job)] = job
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                try:
                    for future in done:
                        result = future.result()
                        del running[future]
                        yield result
                except BrokenProcessPool:
                    suspects = list(running.values())
                    break
                except BaseException:  # a job raised, or the caller stopped: as Pool does
                    _terminate(pool)
                    raise
        for job in suspects:
            yield _alone(fn, job, initializer, context)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now (Python 3.14's ``terminate_workers``, by hand)."""
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _alone(fn, job, initializer, context) -> dict:
    """``fn(job)`` in a fresh process of its own: its result, its exception re-raised here,
    or a failed row when the process dies."""
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_send_result, args=(fn, job, initializer, send))
    child.start()
    send.close()
    try:
        kind, value = receive.recv()
    except EOFError:  # the process died before it could answer
        child.join()
        return {"status": "failed", "error": _death(child.exitcode), "job": job}
    child.join()
    if kind == "raised":
        raise value
    return value


def _send_result(fn, job, initializer, send) -> None:
    try:
        send.send(("result", _call(fn, job, initializer)))
    except BaseException as exc:
        send.send(("raised", exc))


def _death(code: int | None) -> str:
    """How a worker process ended, for the failed row."""
    if code is not None and code < 0:
        return f"its worker process was killed by {signal.Signals(-code).name}, also run alone"
    return f"its worker process exited with code {code} without a result, also run alone"


def check_spawnable(fn: Callable) -> None:
    """Refuse a job function that spawned workers cannot import: one defined in a package's
    ``__main__`` run with ``python -m`` (multiprocessing re-imports a plain script's main
    module in its workers, but never a package's ``__main__``, so every worker would fail)."""
    main = getattr(sys.modules.get("__main__"), "__spec__", None)
    if fn.__module__ == "__main__" and main is not None and main.name.endswith(".__main__"):
        raise DataError(
            f"{fn.__qualname__} is defined in {main.name}, which worker processes cannot import",
            "define the job function in an importable module of the package",
        )


def _call(fn: Callable[[Any], dict], job: Any, initializer: Callable[[], None] | None) -> dict:
    if initializer is not None:
        initializer()
    return fn(job)


def _ray_map(fn, jobs: list, engine: Engine, initializer) -> Iterator[dict]:
    ray = init_ray(engine.ray, num_cpus=engine.workers if engine.workers > 1 else None)
    task = ray.remote(_call).options(
        num_cpus=engine.cpus_per_job, max_retries=RAY_RETRIES, retry_exceptions=True
    )
    pending = {task.remote(fn, job, initializer): job for job in jobs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        ref = done[0]
        job = pending.pop(ref)
        try:
            yield ray.get(ref)
        except Exception as exc:  # the task's own error, after its retry
            yield {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "job": job}
