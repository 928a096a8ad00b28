"""``POST /predict`` latency against the bare model forward on the same inputs.

Starts the service (uvicorn, a real HTTP server in a subprocess) on a ``cpu`` preset
checkpoint, sends JSON requests with four views x history base64 JPEGs at the ``mini``
resolution, and reports p50/p99 latency at concurrency 1 and 8 and requests/s; then times
the bare model forward (input builder excluded) on the same decoded inputs in this
process. Overhead ratio = p50 latency at concurrency 1 / bare forward.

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

from datamodules.samples import build_inputs
from lit_modules.checkpoint import load_module

DEFAULT = Path("runs/cpu/ru_sidecar/seed0/checkpoints/best.ckpt")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def payload(views, history, size=(256, 192)) -> tuple[dict, list[list[Image.Image]]]:
    rng = np.random.default_rng(0)
    frames, images = [], {v: [] for v in views}
    for _h in range(history):
        row = []
        for v in views:
            im = Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8))
            buf = io.BytesIO()
            im.save(buf, format="JPEG", quality=90)
            images[v].append(base64.b64encode(buf.getvalue()).decode())
            row.append(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
        frames.append(row)
    body = {
        "images": images,
        "ego": {"speed": 6.0, "accel": 0.1, "yaw_rate": 0.0},
        "command": 4,
        "target_point": [20.0, 0.0],
    }
    return body, frames


def stats(lat: list[float]) -> str:
    a = np.array(lat) * 1000
    return f"p50 {np.percentile(a, 50):7.1f} ms  p99 {np.percentile(a, 99):7.1f} ms"


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--checkpoint", type=Path, default=DEFAULT)
    p.add_argument("--requests", type=int, default=60)
    args = p.parse_args()
    if not args.checkpoint.exists():
        sys.exit(f"error: {args.checkpoint} not found; train one first (python -m lit_modules.fit)")
    module, _ = load_module(args.checkpoint)
    cfg = module.cfg
    views = ("front", "left", "right", "rear")[: cfg.encoder.views]
    body, frames = payload(views, cfg.encoder.history)
    port = _port()
    server = subprocess.Popen(
        [sys.executable, "-m", "app", "--checkpoint", str(args.checkpoint), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(timeout=60) as c:
            for _ in range(200):
                try:
                    if c.get(f"{url}/healthz").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.1)
            for _ in range(3):
                c.post(f"{url}/predict", json=body).raise_for_status()
            lat1 = []
            for _ in range(args.requests):
                t0 = time.perf_counter()
                c.post(f"{url}/predict", json=body).raise_for_status()
                lat1.append(time.perf_counter() - t0)

        shared = httpx.Client(timeout=120, limits=httpx.Limits(max_connections=8))
        content = json.dumps(body).encode()

        def one(_):
            t0 = time.perf_counter()
            shared.post(
                f"{url}/predict", content=content, headers={"content-type": "application/json"}
            ).raise_for_status()
            return time.perf_counter() - t0

        t0 = time.perf_counter()
        with ThreadPoolExecutor(8) as pool:
            lat8 = list(pool.map(one, range(args.requests * 2)))
        rps8 = len(lat8) / (time.perf_counter() - t0)
        shared.close()
    finally:
        server.terminate()
        server.wait(timeout=30)
    inputs = build_inputs(
        frames,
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
        f"checkpoint {args.checkpoint} ({cfg.config_id}, {cfg.interface}); {len(views)} views x {cfg.encoder.history} frames of 256x192 JPEG"
    )
    print(f"concurrency 1: {stats(lat1)}  {1 / np.mean(lat1):6.1f} requests/s")
    print(f"concurrency 8: {stats(lat8)}  {rps8:6.1f} requests/s")
    print(
        f"bare model forward: {bare * 1000:.1f} ms; overhead ratio (p50 at concurrency 1 / forward) {np.percentile(lat1, 50) / bare:.2f}"
    )


if __name__ == "__main__":
    main()
