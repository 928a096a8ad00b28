"""Training-loader throughput with and without the frame cache, against the bare work.

Builds a few ``mini`` routes (or symlinks the first routes of ``--data``; its folders are
never written to), their labels and their frame cache at the model's input size into a
temporary folder, then measures in the same run, over the same samples (the first
``batches x batch_size`` training samples, in order):

* raw decode: the JPEGs of those samples decoded at the model size (libjpeg-turbo's DCT
  scaling, the loader's own decoder) in ``--workers`` processes;
* cache read: the same frames copied out of the memory-mapped cache in ``--workers``
  processes;
* the training loader from JPEGs and from the cache: ``LMDriveDataModule`` batches of the
  sample contract with ``--workers`` DataLoader workers and a sequential batch sampler;
  the first batches (worker start-up and everything prefetched meanwhile) are discarded.

    python benchmarks/loader_throughput.py [--data DIR] [--routes 4] [--workers 2] [--batches 40] [--image-size 128x96]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_data import bench_data
from torch.utils.data import DataLoader, Subset

from datamodules.cli import image_size
from datamodules.config import CacheConfig, DataConfig, LabelConfig, LoaderConfig, SplitConfig
from datamodules.datamodule import LMDriveDataModule
from datamodules.dataset import history_frames
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir
from datamodules.images import read_jpeg
from datamodules.samples import collate
from datamodules.sampling import ShardedBatchSampler

PREFETCH = 2  # the DataLoader's prefetch_factor


def _decode(job: tuple[list[str], tuple[int, int]]) -> int:
    paths, size = job
    for p in paths:
        read_jpeg(p, size)
    return len(paths)


def _read_cache(job: list[tuple[str, int]]) -> int:
    shards: dict[str, RouteFrames] = {}
    n = 0
    for folder, frame in job:
        shard = shards.setdefault(folder, RouteFrames(Path(folder)))
        n += np.array(shard.frames[frame]).shape[0]
    return n


def pool_rate(fn, items: list, workers: int, extra=None) -> float:
    """Items per second of ``fn`` over ``items`` split across ``workers`` warm processes."""
    chunks = [items[i::workers] for i in range(workers)]
    wrap = (lambda c: (c, extra)) if extra is not None else (lambda c: c)
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(fn, [wrap(c[:4]) for c in chunks])  # start-up is not throughput
        t0 = time.perf_counter()
        n = sum(pool.map(fn, [wrap(c) for c in chunks]))
    return n / (time.perf_counter() - t0)


def loader_rate(ds, n: int, batch_size: int, workers: int, warmup: int) -> float:
    """Samples per second of the DataLoader once start-up and prefetch are behind it."""
    loader = DataLoader(
        Subset(ds, range(n)),
        batch_sampler=ShardedBatchSampler(n, batch_size, shuffle=False),
        num_workers=workers,
        collate_fn=collate,
        prefetch_factor=PREFETCH if workers else None,
    )
    it = iter(loader)
    for _ in range(warmup):
        next(it)
    t0 = time.perf_counter()
    seen = sum(batch["inputs"]["images"].shape[0] for batch in it)
    return seen / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, help="an existing dataset root (read only)")
    parser.add_argument("--routes", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batches", type=int, default=40, help="timed batches")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--image-size", type=image_size, default=(128, 96))
    parser.add_argument("--history", type=int, default=2)
    args = parser.parse_args()
    key = CacheKey(args.image_size)
    warmup = args.workers * PREFETCH + 1
    with bench_data(args.data, args.routes, args.workers, key) as bd:
        ls, cs = bd.label_summary, bd.cache_summary
        print(
            f"label build: {ls['frames_labelled']} frames in {ls['seconds']:.1f} s "
            f"({ls['frames_per_second']:.1f} frames/s, {args.workers} workers)"
        )
        print(
            f"cache build: {cs['frames_cached']} frames in {cs['seconds']:.1f} s "
            f"({cs['frames_per_second']:.1f} frames/s, {cs['bytes_cached'] / 2**20:.0f} MiB)"
        )
        common = DataConfig(
            root=str(bd.root),
            labels=LabelConfig(dir=str(bd.labels_dir)),
            splits=SplitConfig(ratio=(1.0, 0.0, 0.0)),
            image_size=args.image_size,
            history=args.history,
            loader=LoaderConfig(num_workers=0),
        )
        plain = LMDriveDataModule(common)
        cached = LMDriveDataModule(
            replace(common, cache=CacheConfig(enabled=True, dir=str(bd.cache_dir)))
        )
        plain.setup("fit")
        cached.setup("fit")
        ds, ds_cached = plain.datasets["train"], cached.datasets["train"]
        n = min(len(ds), (args.batches + warmup) * args.batch_size)
        timed = n - warmup * args.batch_size
        if timed <= 0:
            raise SystemExit(f"only {len(ds)} samples: use more --routes")
        refs = ds.refs[warmup * args.batch_size : n]
        frames = [
            (ds.routes[r.route], f) for r in refs for f in history_frames(r.frame, args.history)
        ]
        paths = [str(route.image_file(v, f)) for route, f in frames for v in ds.views]
        folders = [(str(cache_dir(route.path, key, bd.cache_dir)), f) for route, f in frames]
        per_sample = args.history * len(ds.views)
        raw = pool_rate(_decode, paths, args.workers, args.image_size)
        cache_read = pool_rate(_read_cache, folders, args.workers)
        jpeg_loader = loader_rate(ds, n, args.batch_size, args.workers, warmup) * per_sample
        cache_loader = loader_rate(ds_cached, n, args.batch_size, args.workers, warmup) * per_sample
    w, h = args.image_size
    print(
        f"{timed} samples x {per_sample} images ({args.history} history x {len(ds.views)} views) "
        f"at {w}x{h}, {args.workers} processes each, batch {args.batch_size}"
    )
    print(f"raw JPEG decode         {raw:10.1f} images/s")
    print(
        f"cache read              {cache_read:10.1f} images/s   {cache_read / raw:6.2f} x raw decode"
    )
    print(
        f"loader from JPEGs       {jpeg_loader:10.1f} images/s = {jpeg_loader / per_sample:7.1f} samples/s"
        f"   {jpeg_loader / raw:6.2f} x raw decode"
    )
    print(
        f"loader from the cache   {cache_loader:10.1f} images/s = {cache_loader / per_sample:7.1f} samples/s"
        f"   {cache_loader / cache_read:6.2f} x cache read, {cache_loader / jpeg_loader:6.2f} x loader from JPEGs"
    )


if __name__ == "__main__":
    main()
