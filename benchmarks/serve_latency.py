"""``POST /predict`` latency and throughput against the bare model forward on the same inputs.

Starts the service (uvicorn, a real HTTP server in a subprocess, micro-batching with its
defaults) on a ``cpu`` preset checkpoint, sends JSON requests with four views x history
base64 JPEGs at the ``mini`` resolution from 1, 4, 8 and 16 concurrent clients, and reports
p50/p99 latency and requests/s at each; then times the bare model forward (input builder
excluded) on the same decoded inputs in this process. Ratios: p50 at concurrency 1 / bare
forward (the service's overhead, target <= 1.2) and requests/s at concurrency 8 / at
concurrency 1 (what micro-batching buys, target >= 1.5).

    python benchmarks/serve_latency.py [--checkpoint runs/cpu/ru_sidecar/seed0/checkpoints/best.ckpt]
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import torch
from PIL import Image

from app.loadtest import valid_body
from datamodules.samples import build_inputs
from lit_modules.checkpoint import load_module

DEFAULT = Path("runs/cpu/ru_sidecar/seed0/checkpoints/best.ckpt")
CONCURRENCY = (1, 4, 8, 16)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def decoded(body: dict, views) -> list[list[Image.Image]]:
    history = len(body["images"][views[0]])
    return [
        [
            Image.open(io.BytesIO(base64.b64decode(body["images"][v][h]))).convert("RGB")
            for v in views
        ]
        for h in range(history)
    ]


def load(url: str, content: bytes, clients: int, requests: int) -> tuple[list[float], float]:
    """Latencies of ``requests`` POSTs from ``clients`` threads, and requests/s."""
    with httpx.Client(timeout=120, limits=httpx.Limits(max_connections=clients)) as shared:

        def one(_):
            t0 = time.perf_counter()
            shared.post(
                f"{url}/predict", content=content, headers={"content-type": "application/json"}
            ).raise_for_status()
            return time.perf_counter() - t0

        with ThreadPoolExecutor(clients) as pool:
            list(pool.map(one, range(clients)))  # warm-up: connections and the first batches
            t0 = time.perf_counter()
            lat = list(pool.map(one, range(requests)))
        return lat, len(lat) / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--checkpoint", type=Path, default=DEFAULT)
    p.add_argument("--requests", type=int, default=80, help="requests per concurrency level")
    args = p.parse_args()
    if not args.checkpoint.exists():
        sys.exit(f"error: {args.checkpoint} not found; train one first (python -m lit_modules.fit)")
    module, _ = load_module(args.checkpoint)
    cfg = module.cfg
    views = ("front", "left", "right", "rear")[: cfg.encoder.views]
    body = valid_body(list(views), cfg.encoder.history)
    content = json.dumps(body).encode()
    port = _port()
    server = subprocess.Popen(
        [sys.executable, "-m", "app", "--checkpoint", str(args.checkpoint), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    results = {}
    try:
        with httpx.Client(timeout=60) as c:
            for _ in range(300):
                try:
                    if c.get(f"{url}/healthz").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.1)
        for clients in CONCURRENCY:
            results[clients] = load(url, content, clients, max(args.requests, 4 * clients))
    finally:
        server.terminate()
        server.wait(timeout=30)
    inputs = build_inputs(
        decoded(body, views),
        [6.0, 0.1, 0.0],
        4,
        [20.0, 0.0],
        tuple(cfg.encoder.image_size),
        cfg.encoder.history,
        views,
    )
    batch = {"inputs": {k: v[None] for k, v in inputs.items()}}
    with torch.inference_mode():
        for _ in range(3):
            module(batch)
        t0 = time.perf_counter()
        for _ in range(args.requests):
            module(batch)
        bare = (time.perf_counter() - t0) / args.requests
    print(
        f"checkpoint {args.checkpoint} ({cfg.config_id}, {cfg.interface}); "
        f"{len(views)} views x {cfg.encoder.history} frames of 256x192 JPEG"
    )
    for clients, (lat, rps) in results.items():
        a = np.array(lat) * 1000
        print(
            f"concurrency {clients:2d}: p50 {np.percentile(a, 50):7.1f} ms  "
            f"p99 {np.percentile(a, 99):7.1f} ms  {rps:6.1f} requests/s"
        )
    p50_1 = np.percentile(results[1][0], 50)
    print(f"bare model forward (batch 1): {bare * 1000:.1f} ms")
    print(f"overhead ratio p50(c=1) / forward: {p50_1 / bare:.2f}  (target <= 1.2)")
    print(
        f"throughput ratio req/s(c=8) / req/s(c=1): {results[8][1] / results[1][1]:.2f}  (target >= 1.5)"
    )


if __name__ == "__main__":
    main()
