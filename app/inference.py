"""Serving a checkpoint: its input contract, and one inference worker per model that runs
batched forwards off the event loop.

Request handlers decode images and build inputs in a thread pool, outside any lock, and
hand them to the model's :class:`BatchWorker`. The worker takes whatever is queued, up to
``max_batch``; while more requests are being decoded it waits up to ``max_wait_ms`` for
them, otherwise it runs at once (a lone request never waits). One batched forward, then
each request gets its own rows.

The worker runs torch with ``torch_threads`` intra-op threads (default 1): on two cores an
OpenMP team driven from a thread other than the main one costs more than it gains —
measured forwards of the ``cpu`` preset's ``ru_sidecar`` in the worker thread: 10 ms with
one thread against 36 ms with two at batch 1, 67 against 78 ms at batch 8.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import Counter
from concurrent.futures import Future
from dataclasses import dataclass, field

import torch

from datamodules.constants import CLASSES, HISTORY_STRIDE, WAYPOINT_STEP_S
from datamodules.lmdrive.conventions import RoadOption
from lit_modules.config import ConfigError
from lit_modules.deployment import DeployedModel


class Predictor(DeployedModel):
    """A deployable checkpoint, its input contract and a batched forward."""

    def describe(self) -> dict:
        return {
            "config_id": self.cfg.config_id,
            "interface": self.cfg.interface,
            "checkpoint": self.checkpoint.name,
            "inputs": {
                "views": list(self.views),
                "history": self.history,
                "history_stride_frames": HISTORY_STRIDE,
                "image_size": list(self.image_size),
                "commands": {o.name: int(o) for o in RoadOption if o is not RoadOption.VOID},
            },
            "outputs": {
                "waypoints": self.cfg.horizon,
                "waypoint_spacing_s": WAYPOINT_STEP_S,
                "frame": "ego: x forward, y left, metres",
            },
            "provenance": self.entry.get("provenance", {}),
        }

    @torch.inference_mode()
    def forward(self, inputs: list[dict[str, torch.Tensor]]) -> list[dict]:
        """One batched forward; every request's answer, in order."""
        batch = {k: torch.stack([x[k] for x in inputs]) for k in inputs[0]}
        out = self.module({"inputs": batch})
        return [self._answer(out, i) for i in range(len(inputs))]

    def _answer(self, out, i: int) -> dict:
        result = {
            "waypoints": out["waypoints"][i].tolist(),
            "model": self.cfg.interface,
            "config_id": self.cfg.config_id,
        }
        if self.cfg.capabilities.has_slots:
            s = out["slots"]
            result["slots"] = [
                {
                    "centre": s["centre"][i, j].tolist(),
                    "class": CLASSES[int(s["class"][i, j].argmax())],
                    "objectness": float(torch.sigmoid(s["objectness"][i, j])),
                }
                for j in range(s["centre"].shape[1])
            ]
            result["selected"] = [
                {
                    "slot": int(slot),
                    "score": float(out["scores"][i, slot]),
                    "future": out["futures"][i, k, :, :2].tolist(),
                }
                for k, slot in enumerate(out["selected"][i].tolist())
            ]
        return result


@dataclass
class _Job:
    inputs: dict[str, torch.Tensor]
    future: Future = field(default_factory=Future)


@dataclass(frozen=True)
class Batching:
    """How each model's worker batches: see the module docstring."""

    max_batch: int = 8
    max_wait_ms: float = 5.0
    torch_threads: int = 1
    # Requests admitted per model (being decoded or queued); more get 503 at once rather
    # than waiting behind a queue that only grows.
    max_queue: int = 64
    # A request not answered within this many seconds gets 503 (its queued job is dropped).
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        if self.max_batch < 1 or self.max_wait_ms < 0 or self.torch_threads < 1:
            raise ConfigError("--max-batch and --torch-threads must be >= 1 and --max-wait-ms >= 0")
        if self.max_queue < 1 or not self.timeout_s > 0:
            raise ConfigError("--max-queue must be >= 1 and --request-timeout-s > 0")


class BatchWorker:
    """The one thread that runs a model: micro-batches of queued requests."""

    def __init__(self, predictor: Predictor, batching: Batching = Batching()):
        self.predictor = predictor
        self.batching = batching
        self.max_batch, self.max_wait = batching.max_batch, batching.max_wait_ms / 1000.0
        self.jobs: queue.Queue[_Job | None] = queue.Queue()
        self._preparing = 0  # requests being decoded for this model
        self._running = 0  # requests in the forward now
        self._lock = threading.Lock()
        # How many batches of each size have run (for tests and figures): bounded by
        # max_batch, however long the server runs.
        self.batch_sizes: Counter[int] = Counter()
        self.last_forward_s: float | None = None
        self.thread = threading.Thread(
            target=self._run, name=f"infer-{predictor.name}", daemon=True
        )
        self.thread.start()

    def preparing(self, delta: int) -> None:
        with self._lock:
            self._preparing += delta

    def admit(self) -> bool:
        """Count a new request in (``preparing(+1)``) unless ``max_queue`` are already in."""
        with self._lock:
            if self._preparing + self.jobs.qsize() + self._running >= self.batching.max_queue:
                return False
            self._preparing += 1
            return True

    def retry_after_s(self) -> int:
        """Seconds until the queue has room, from the last forward's time per batch."""
        per_batch = self.last_forward_s or 0.1
        batches = self.jobs.qsize() / self.max_batch + 1
        return max(1, math.ceil(batches * per_batch))

    @property
    def queued(self) -> int:
        return self.jobs.qsize()

    def submit(self, inputs: dict[str, torch.Tensor]) -> Future:
        """Queue a request that was announced with ``preparing(+1)``; in one step with
        ending its preparation, so the worker never waits for a request already queued."""
        job = _Job(inputs)
        with self._lock:
            self._preparing -= 1
            self.jobs.put(job)
        return job.future

    def close(self) -> None:
        self.jobs.put(None)
        self.thread.join(timeout=10)

    def _collect(self, first: _Job) -> list[_Job]:
        batch = [first]
        deadline = time.monotonic() + self.max_wait
        while len(batch) < self.max_batch:
            try:
                job = self.jobs.get_nowait()
            except queue.Empty:
                with self._lock:
                    coming = self._preparing > 0
                left = deadline - time.monotonic()
                if not coming or left <= 0:
                    break
                try:
                    job = self.jobs.get(timeout=min(left, 0.001))
                except queue.Empty:
                    continue
            if job is None:
                self.jobs.put(None)
                break
            batch.append(job)
        return batch

    def _run(self) -> None:
        torch.set_num_threads(self.batching.torch_threads)
        while True:
            first = self.jobs.get()
            if first is None:
                return
            # Jobs whose request timed out were cancelled: skip them.
            batch = [j for j in self._collect(first) if j.future.set_running_or_notify_cancel()]
            if not batch:
                continue
            self.batch_sizes[len(batch)] += 1
            self._running = len(batch)
            t0 = time.perf_counter()
            try:
                answers = self.predictor.forward([j.inputs for j in batch])
                self.last_forward_s = time.perf_counter() - t0
            except Exception as exc:  # answered as an error to every request of the batch
                for j in batch:
                    j.future.set_exception(exc)
                continue
            finally:
                self._running = 0
            for j, a in zip(batch, answers, strict=True):
                j.future.set_result(a)
