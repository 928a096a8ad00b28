"""Frame-cache formats compared on the same frames: the project's per-route numpy memmap
shards against litdata's ``optimize`` chunks read through ``StreamingDataset``.

Both hold every frame's views at the model's size as raw ``uint8`` (no compression). The
figures: build time (from already-decoded frames, so only the format's own cost), size on
disk, and the read rate of the loader's access pattern: a random training sample's
history (``--history`` frames 5 apart on one route), one process, page cache warm.

    python benchmarks/cache_formats.py [--data DIR] [--routes 4] [--samples 2000] [--image-size 128x96]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_data import bench_data

from datamodules.cli import image_size
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir
from datamodules.lmdrive.reader import list_routes


def _frames(item):
    """litdata's ``optimize`` worker: one frame's views, from the memmap shard."""
    folder, t = item
    return {"views": np.array(RouteFrames(Path(folder)).frames[t])}


def folder_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--data", type=Path, help="an existing dataset root (read only)")
    p.add_argument("--routes", type=int, default=4)
    p.add_argument("--samples", type=int, default=2000)
    p.add_argument("--image-size", type=image_size, default=(128, 96))
    p.add_argument("--history", type=int, default=2)
    args = p.parse_args()
    try:
        import litdata
    except ImportError:
        raise SystemExit("this comparison needs litdata: pip install litdata") from None
    key = CacheKey(args.image_size)
    with bench_data(args.data, args.routes, 2, key) as bd:
        infos = list_routes(bd.root)
        folders = [str(cache_dir(i.path, key, bd.cache_dir)) for i in infos]
        shards = [RouteFrames(Path(f)) for f in folders]
        items = [
            (f, t) for f, s in zip(folders, shards, strict=True) for t in range(len(s.frame_ok))
        ]
        rng = np.random.default_rng(0)
        span = 5 * (args.history - 1)
        picks = []
        for _ in range(args.samples):
            r = int(rng.integers(len(shards)))
            t = int(rng.integers(span, len(shards[r].frame_ok)))
            picks.append((r, [t - 5 * k for k in range(args.history)]))
        # numpy memmap shards, as the DataModule reads them.
        t0 = time.perf_counter()
        for r, frames in picks:
            for t in frames:
                np.array(shards[r].frames[t])
        memmap_rate = args.samples / (time.perf_counter() - t0)
        memmap_bytes = folder_size(bd.cache_dir)
        memmap_build = bd.cache_summary["seconds"]
        # litdata chunks from the same frames.
        out = Path(tempfile.mkdtemp(prefix="ru-sidecar-litdata-"))
        try:
            t0 = time.perf_counter()
            litdata.optimize(
                fn=_frames,
                inputs=items,
                output_dir=str(out / "chunks"),
                chunk_bytes="64MB",
                num_workers=2,
                reorder_files=False,
                verbose=False,
            )
            lit_build = time.perf_counter() - t0
            ds = litdata.StreamingDataset(str(out / "chunks"), cache_dir=str(out / "cache"))
            assert len(ds) == len(items)
            order = {item: i for i, item in enumerate(items)}
            ds[0]
            t0 = time.perf_counter()
            for r, frames in picks:
                for t in frames:
                    ds[order[(folders[r], t)]]["views"]
            lit_rate = args.samples / (time.perf_counter() - t0)
            lit_bytes = folder_size(out / "chunks")
        finally:
            shutil.rmtree(out, ignore_errors=True)
    w, h = args.image_size
    print(
        f"{len(items)} frames x 4 views at {w}x{h}; {args.samples} random samples of {args.history} frames"
    )
    print(f"{'format':<22}{'build s':>9}{'MiB':>9}{'samples/s':>12}")
    print(
        f"{'numpy memmap shards':<22}{memmap_build:9.1f}{memmap_bytes / 2**20:9.0f}{memmap_rate:12.0f}"
    )
    print(f"{'litdata chunks':<22}{lit_build:9.1f}{lit_bytes / 2**20:9.0f}{lit_rate:12.0f}")
    print(f"memmap / litdata read rate: {memmap_rate / lit_rate:.2f}")
    print("(the memmap build time includes JPEG decoding; litdata's starts from decoded frames)")


if __name__ == "__main__":
    main()
