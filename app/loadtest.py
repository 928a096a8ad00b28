"""``python -m app.loadtest URL [--seconds 60] [--concurrency 16] [--invalid 0.25]
[--multipart 0.3] [--max-body-mb MB] [--pid PID]``:
a bounded loopback load test of a running service.

Clients send ``POST /predict`` for ``--seconds``, each keeping one request in flight; a
share ``--invalid`` of the bodies are hostile on purpose (bad base64, a view missing, an
unknown command, truncated JSON, a wrong content type, a decompression-bomb PNG, a GIF, a
boolean for a number, an extra multipart part, and with ``--max-body-mb`` a body just over
the limit), so the error paths are loaded as well as the forward. Valid bodies are built
from the model's own contract (``/models``), a share ``--multipart`` sent as forms.
The report counts answers by status, 5xx and dropped connections (both must be zero),
latency percentiles of the valid requests, and, given the server's ``--pid``, its resident
memory after a warm-up, every 10 s of the run and after it (its growth: the last third's
median over the first third's). Exit status 1 when any 5xx or dropped connection.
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

# Valid requests come as JSON or multipart; the hostile ones are broken in these ways, each
# with the status the service documents for it.
HOSTILE = {
    "bad_base64": 422,
    "missing_view": 422,
    "bad_command": 422,
    "truncated_json": 422,
    "wrong_type": 415,
    "pixel_bomb": 422,
    "gif_image": 422,
    "bool_number": 422,
    "extra_part": 422,
    "oversize": 413,
}
BOMB_PIXELS = (13000, 13000)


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


def claimed_png(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width x height`` pixels with no pixel data (a
    decompression bomb's shape: a few bytes that would decode to gigabytes)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b""))
        + chunk(b"IEND", b"")
    )


def encoded_image(fmt: str, size=(32, 24)) -> bytes:
    """A small flat image in any format PIL writes (GIF, BMP, ... for the refusals)."""
    buf = io.BytesIO()
    Image.new("RGB", size, (90, 120, 150)).save(buf, format=fmt)
    return buf.getvalue()


def multipart_request(body: dict, extra: dict[str, bytes] | None = None) -> tuple[bytes, str]:
    """``(content, content type)`` of the multipart form equal to a JSON ``body`` (parts
    ``<view>_<h>``, ego fields, command, target), plus ``extra`` image parts."""
    files = [
        (f"{v}_{h}", (f"{v}{h}.jpg", base64.b64decode(frame), "image/jpeg"))
        for v, frames in body["images"].items()
        for h, frame in enumerate(frames)
    ]
    files += [(name, (f"{name}.jpg", data, "image/jpeg")) for name, data in (extra or {}).items()]
    data = {k: str(v) for k, v in body["ego"].items()} | {"command": str(body["command"])}
    data |= {"target_x": str(body["target_point"][0]), "target_y": str(body["target_point"][1])}
    request = httpx.Request("POST", "http://x/predict", files=files, data=data)
    return request.read(), request.headers["content-type"]


def hostile_request(body: dict, kind: str, max_body_bytes: int | None = None) -> tuple[bytes, str]:
    """``(content, content type)`` of a request broken in one named way (:data:`HOSTILE`)."""
    broken = json.loads(json.dumps(body))
    first = next(iter(broken["images"]))
    if kind == "bad_base64":
        broken["images"][first][0] = "not base64!"
    elif kind == "missing_view":
        broken["images"].pop(first)
    elif kind == "bad_command":
        broken["command"] = 99
    elif kind == "truncated_json":
        return json.dumps(body).encode()[:1000], "application/json"
    elif kind == "wrong_type":
        return b"speed=6", "text/plain"
    elif kind == "pixel_bomb":
        broken["images"][first][0] = base64.b64encode(claimed_png(*BOMB_PIXELS)).decode()
    elif kind == "gif_image":
        broken["images"][first][0] = base64.b64encode(encoded_image("GIF")).decode()
    elif kind == "bool_number":
        broken["target_point"] = [False, 0]
    elif kind == "extra_part":
        return multipart_request(body, {f"{first}_9": base64.b64decode(body["images"][first][0])})
    elif kind == "oversize":
        if max_body_bytes is None:
            raise ValueError("an oversize request needs the server's body limit")
        return b'{"images": "' + b"A" * max_body_bytes + b'"}', "application/json"
    else:
        raise ValueError(f"unknown hostile kind {kind!r}; known: {', '.join(HOSTILE)}")
    return json.dumps(broken).encode(), "application/json"


@dataclass
class LoadReport:
    seconds: float
    concurrency: int
    statuses: Counter = field(default_factory=Counter)
    kinds: Counter = field(default_factory=Counter)
    dropped: int = 0
    unexpected: int = 0
    latencies: list[float] = field(default_factory=list)
    rss_before: int | None = None
    rss_after: int | None = None
    rss_samples: list[int] = field(default_factory=list)

    @property
    def rss_growth(self) -> float | None:
        """The median of the last third of the run's memory samples over that of the first
        third: a leak grows it, while one reading's ±1 % swing from the allocator does not
        (the before/after ratio when too few samples were taken)."""
        n = len(self.rss_samples) // 3
        if n:
            first, last = self.rss_samples[:n], self.rss_samples[-n:]
            return float(np.median(last) / np.median(first))
        if self.rss_before and self.rss_after:
            return self.rss_after / self.rss_before
        return None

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
            "kinds": dict(sorted(self.kinds.items())),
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
            out["server_rss_growth"] = round(self.rss_growth, 3)
        return out


def run_load(
    url: str,
    seconds: float = 60.0,
    concurrency: int = 16,
    invalid: float = 0.25,
    pid: int | None = None,
    warmup_s: float = 5.0,
    seed: int = 0,
    multipart: float = 0.3,
    max_body_bytes: int | None = None,
    rss_every_s: float = 10.0,
) -> LoadReport:
    """Load ``url`` for ``seconds`` with ``concurrency`` clients, after a warm-up of the same
    mix (so that the server's memory "before" already holds its batch buffers). A share
    ``invalid`` of the requests is hostile (every kind of :data:`HOSTILE`; ``oversize``
    only given the server's ``max_body_bytes``), a share ``multipart`` of the valid ones
    multipart. With the server's ``pid``, its memory is sampled every ``rss_every_s``."""
    with httpx.Client(base_url=url, timeout=120) as client:
        contract = client.get("/models").raise_for_status().json()["models"][0]["inputs"]
    body = valid_body(contract["views"], contract["history"])
    kinds = [k for k in HOSTILE if k != "oversize" or max_body_bytes is not None]
    requests = {k: (*hostile_request(body, k, max_body_bytes), HOSTILE[k]) for k in kinds}
    requests["json"] = (json.dumps(body).encode(), "application/json", 200)
    requests["multipart"] = (*multipart_request(body), 200)
    mix = Mix(requests, kinds, invalid, multipart)
    _phase(url, mix, LoadReport(warmup_s, concurrency), seed + 1)
    report = LoadReport(seconds=seconds, concurrency=concurrency)
    report.rss_before = rss_bytes(pid) if pid else None
    done = threading.Event()
    sampler = threading.Thread(target=_sample_rss, args=(pid, report, rss_every_s, done))
    if pid:
        sampler.start()
    _phase(url, mix, report, seed)
    done.set()
    if pid:
        sampler.join()
    report.rss_after = rss_bytes(pid) if pid else None
    return report


def _sample_rss(pid: int, report: LoadReport, every_s: float, done: threading.Event) -> None:
    """The server's resident memory every ``every_s`` seconds until ``done``."""
    while not done.wait(every_s):
        report.rss_samples.append(rss_bytes(pid))


@dataclass(frozen=True)
class Mix:
    """The prebuilt requests by kind, ``(content, content type, expected status)``, and
    the shares in which clients draw them."""

    requests: dict[str, tuple[bytes, str, int]]
    hostile: list[str]
    invalid: float
    multipart: float

    def draw(self, rng: random.Random) -> str:
        if rng.random() < self.invalid:
            return rng.choice(self.hostile)
        return "multipart" if rng.random() < self.multipart else "json"


def _phase(url: str, mix: Mix, report: LoadReport, seed: int) -> None:
    """``report.concurrency`` clients for ``report.seconds``, counted into ``report``."""
    lock = threading.Lock()
    deadline = time.perf_counter() + report.seconds

    def client_loop(index: int) -> None:
        rng = random.Random(seed * 1000 + index)
        with httpx.Client(base_url=url, timeout=120) as client:
            while time.perf_counter() < deadline:
                kind = mix.draw(rng)
                data, ctype, expected = mix.requests[kind]
                t0 = time.perf_counter()
                try:
                    r = client.post("/predict", content=data, headers={"content-type": ctype})
                except httpx.TransportError:
                    with lock:
                        report.dropped += 1
                    continue
                elapsed = time.perf_counter() - t0
                with lock:
                    report.statuses[r.status_code] += 1
                    report.kinds[kind] += 1
                    report.unexpected += r.status_code != expected
                    if expected == 200 and r.status_code == 200:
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
    p.add_argument(
        "--multipart", type=float, default=0.3, help="share of valid bodies sent multipart"
    )
    p.add_argument("--pid", type=int, help="the server's process id, to report its memory")
    p.add_argument("--warmup-s", type=float, default=5.0)
    p.add_argument(
        "--max-body-mb", type=float, help="the server's body limit: also send bodies just over it"
    )
    args = p.parse_args(argv)
    limit = int(args.max_body_mb * 2**20) if args.max_body_mb else None
    report = run_load(
        args.url,
        args.seconds,
        args.concurrency,
        args.invalid,
        args.pid,
        args.warmup_s,
        multipart=args.multipart,
        max_body_bytes=limit,
    )
    print(json.dumps(report.summary(), indent=2))
    return int(report.server_errors > 0 or report.dropped > 0)


if __name__ == "__main__":
    sys.exit(main())
