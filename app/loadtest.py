"""``python -m app.loadtest URL [--seconds 60] [--concurrency 16] [--invalid 0.25] [--pid PID]``:
a bounded loopback load test of a running service.

Clients send ``POST /predict`` for ``--seconds``, each keeping one request in flight; a
share ``--invalid`` of the bodies are broken on purpose (bad base64, a view missing, an
unknown command, truncated JSON, a wrong content type), so the error paths are loaded as
well as the forward. Valid bodies are built from the model's own contract (``/models``).
The report counts answers by status, 5xx and dropped connections (both must be zero),
latency percentiles of the valid requests, and, given the server's ``--pid``, its resident
memory after a warm-up and after the run. Exit status 1 when any 5xx or dropped connection.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import random
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

INVALID_KINDS = ("bad_base64", "missing_view", "bad_command", "truncated_json", "wrong_type")


def rss_bytes(pid: int) -> int:
    """Resident memory of a process (Linux ``/proc``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def valid_body(views: list[str], history: int, size=(256, 192), seed: int = 0) -> dict:
    """A /predict JSON body with random JPEG views of the given contract."""
    rng = np.random.default_rng(seed)
    images = {}
    for view in views:
        frames = []
        for _ in range(history):
            buf = io.BytesIO()
            pixels = rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
            Image.fromarray(pixels).save(buf, format="JPEG", quality=90)
            frames.append(base64.b64encode(buf.getvalue()).decode())
        images[view] = frames
    return {
        "images": images,
        "ego": {"speed": 6.0, "accel": 0.1, "yaw_rate": 0.0},
        "command": 4,
        "target_point": [20.0, 0.0],
    }


def invalid_request(body: dict, kind: str) -> tuple[bytes, str]:
    """``(content, content type)`` of a request broken in one named way."""
    broken = json.loads(json.dumps(body))
    if kind == "bad_base64":
        first = next(iter(broken["images"]))
        broken["images"][first][0] = "not base64!"
    elif kind == "missing_view":
        broken["images"].pop(next(iter(broken["images"])))
    elif kind == "bad_command":
        broken["command"] = 99
    elif kind == "truncated_json":
        return json.dumps(body).encode()[:1000], "application/json"
    elif kind == "wrong_type":
        return b"speed=6", "text/plain"
    return json.dumps(broken).encode(), "application/json"


@dataclass
class LoadReport:
    seconds: float
    concurrency: int
    statuses: Counter = field(default_factory=Counter)
    dropped: int = 0
    unexpected: int = 0
    latencies: list[float] = field(default_factory=list)
    rss_before: int | None = None
    rss_after: int | None = None

    @property
    def server_errors(self) -> int:
        return sum(n for s, n in self.statuses.items() if s >= 500)

    @property
    def requests(self) -> int:
        return sum(self.statuses.values()) + self.dropped

    def percentile(self, q: float) -> float:
        return float(np.percentile(np.array(self.latencies) * 1000, q)) if self.latencies else 0.0

    def summary(self) -> dict:
        out = {
            "seconds": round(self.seconds, 1),
            "concurrency": self.concurrency,
            "requests": self.requests,
            "requests_per_s": round(self.requests / self.seconds, 1),
            "statuses": {str(k): v for k, v in sorted(self.statuses.items())},
            "server_errors": self.server_errors,
            "dropped_connections": self.dropped,
            "unexpected_status": self.unexpected,
            "valid_p50_ms": round(self.percentile(50), 1),
            "valid_p99_ms": round(self.percentile(99), 1),
        }
        if self.rss_before and self.rss_after:
            out["server_rss_mb_before"] = round(self.rss_before / 2**20, 1)
            out["server_rss_mb_after"] = round(self.rss_after / 2**20, 1)
            out["server_rss_ratio"] = round(self.rss_after / self.rss_before, 3)
        return out


def run_load(
    url: str,
    seconds: float = 60.0,
    concurrency: int = 16,
    invalid: float = 0.25,
    pid: int | None = None,
    warmup_s: float = 5.0,
    seed: int = 0,
) -> LoadReport:
    """Load ``url`` for ``seconds`` with ``concurrency`` clients, after a warm-up of the same
    mix (so that the server's memory "before" already holds its batch buffers)."""
    with httpx.Client(base_url=url, timeout=120) as client:
        contract = client.get("/models").raise_for_status().json()["models"][0]["inputs"]
    body = valid_body(contract["views"], contract["history"])
    _phase(url, body, LoadReport(warmup_s, concurrency), invalid, seed + 1)
    report = LoadReport(seconds=seconds, concurrency=concurrency)
    report.rss_before = rss_bytes(pid) if pid else None
    _phase(url, body, report, invalid, seed)
    report.rss_after = rss_bytes(pid) if pid else None
    return report


def _phase(url: str, body: dict, report: LoadReport, invalid: float, seed: int) -> None:
    """``report.concurrency`` clients for ``report.seconds``, counted into ``report``."""
    content = json.dumps(body).encode()
    broken = {kind: invalid_request(body, kind) for kind in INVALID_KINDS}  # built once
    lock = threading.Lock()
    deadline = time.perf_counter() + report.seconds

    def client_loop(index: int) -> None:
        rng = random.Random(seed * 1000 + index)
        with httpx.Client(base_url=url, timeout=120) as client:
            while time.perf_counter() < deadline:
                kind = rng.choice(INVALID_KINDS) if rng.random() < invalid else None
                data, ctype = broken[kind] if kind else (content, "application/json")
                t0 = time.perf_counter()
                try:
                    r = client.post("/predict", content=data, headers={"content-type": ctype})
                except httpx.TransportError:
                    with lock:
                        report.dropped += 1
                    continue
                elapsed = time.perf_counter() - t0
                expected = 200 if kind is None else 415 if kind == "wrong_type" else 422
                with lock:
                    report.statuses[r.status_code] += 1
                    report.unexpected += r.status_code != expected
                    if kind is None and r.status_code == 200:
                        report.latencies.append(elapsed)

    threads = [threading.Thread(target=client_loop, args=(i,)) for i in range(report.concurrency)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    report.seconds = time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app.loadtest", description=__doc__)
    p.add_argument("url", help="the service, e.g. http://127.0.0.1:8000")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--concurrency", type=int, default=16)
    p.add_argument("--invalid", type=float, default=0.25, help="share of broken bodies")
    p.add_argument("--pid", type=int, help="the server's process id, to report its memory")
    args = p.parse_args(argv)
    report = run_load(args.url, args.seconds, args.concurrency, args.invalid, args.pid)
    print(json.dumps(report.summary(), indent=2))
    return int(report.server_errors > 0 or report.dropped > 0)


if __name__ == "__main__":
    sys.exit(main())
