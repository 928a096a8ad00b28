"""Embedded simulator throughput at the ``mini`` preset's resolution.

Generates a few ``mini`` routes with one worker, then the same number with two, and
prints frames per second per worker with the split between SUMO stepping (demand, warm-up
and the recorded steps), rendering (four views plus instance masks) and encoding/writing.
The baseline in the same run is SUMO alone: frames/s if nothing were rendered or written.

    python benchmarks/sim_throughput.py [--routes 6] [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

from datamodules.sim.generate import generate
from datamodules.sim.presets import get_preset


def run(routes: int, workers: int, out: Path, seed: int) -> dict:
    preset = get_preset("mini").with_overrides(routes=routes)
    return generate(out, preset, seed=seed, workers=workers, progress=False)


def report(label: str, s: dict, workers: int) -> None:
    t = s["timing_s"]
    busy = t.get("sumo_s", 0) + t.get("render_s", 0) + t.get("write_s", 0)
    frames = s["frames_generated"]
    print(f"\n{label}: {s['routes_kept']} routes, {frames} frames in {s['seconds']:.1f} s wall")
    print(f"  frames/s total            {s['frames_per_second']:8.1f}")
    print(f"  frames/s per worker       {s['frames_per_second'] / workers:8.1f}")
    for key, name in (
        ("sumo_s", "SUMO stepping"),
        ("render_s", "rendering"),
        ("write_s", "encode+write"),
    ):
        ms = 1000 * t.get(key, 0) / max(frames, 1)
        print(f"  {name:<24}  {ms:6.2f} ms/frame  ({100 * t.get(key, 0) / max(busy, 1e-9):4.1f} %)")
    sumo_only = frames / max(t.get("sumo_s", 1e-9), 1e-9)
    print(
        f"  SUMO-only baseline        {sumo_only:8.1f} frames/s  (pipeline / baseline = "
        f"{(frames / max(busy, 1e-9)) / sumo_only:.2f})"
    )
    print(f"  shares: {json.dumps(s['shares'])}")
    print(f"  actors per frame (50 m): {json.dumps(s['actors_per_frame'])}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--routes", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1234)
    parser.add_argument("--keep", type=Path, help="keep the generated routes here")
    args = parser.parse_args()
    w, h = get_preset("mini").resolution
    print(f"mini resolution {w}x{h}, four views + instance masks; cores: {os.cpu_count()}")
    base = args.keep or Path(tempfile.mkdtemp(prefix="sim-bench-"))
    try:
        one = run(args.routes, 1, base / "one", args.seed)
        report("1 worker", one, 1)
        if args.workers > 1:
            many = run(args.routes * args.workers, args.workers, base / "many", args.seed + 1)
            report(f"{args.workers} workers", many, args.workers)
            print(
                f"\n  scaling: {many['frames_per_second'] / one['frames_per_second']:.2f}x with {args.workers} workers"
            )
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
