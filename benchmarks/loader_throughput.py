"""Training-loader throughput against the raw JPEG decode rate of the same images.

Generates a few ``mini`` routes (or uses ``--data DIR``), builds their labels (timing the
label build per worker), then measures in the same run:

* raw decode: the images of the sampled frames decoded with the loader's own decoder
  (libjpeg-turbo through simplejpeg) in ``--workers`` processes;
* the training loader: ``LMDriveDataModule`` at the ``mini`` resolution and history with
  ``--workers`` DataLoader workers, full batches per the sample contract.

The ratio compares images per second delivered by the loader (history x views per sample)
with images per second of the bare decode; the target is >= 0.8.

    python benchmarks/loader_throughput.py [--data DIR] [--routes 4] [--workers 2] [--batches 40]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import shutil
import tempfile
import time
from pathlib import Path

import simplejpeg

from datamodules.constants import H
from datamodules.datamodule import LMDriveDataModule
from datamodules.dataset import history_frames
from datamodules.sidecar.build import build_labels
from datamodules.sim.generate import generate
from datamodules.sim.presets import get_preset


def _decode(paths: list[str]) -> int:
    for p in paths:
        with open(p, "rb") as f:
            simplejpeg.decode_jpeg(f.read(), colorspace="RGB")
    return len(paths)


def raw_decode_rate(paths: list[str], workers: int) -> float:
    chunks = [paths[i::workers] for i in range(workers)]
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(_decode, [c[:4] for c in chunks])  # warm the workers up
        t0 = time.perf_counter()
        n = sum(pool.map(_decode, chunks))
    return n / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path)
    parser.add_argument("--routes", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batches", type=int, default=40)
    parser.add_argument("--batch-size", type=int, default=16)
    args = parser.parse_args()
    preset = get_preset("mini")
    tmp = None
    root = args.data
    if root is None:
        tmp = Path(tempfile.mkdtemp(prefix="loader-bench-"))
        root = tmp / "mini"
        generate(
            root,
            preset.with_overrides(routes=args.routes),
            seed=7,
            workers=args.workers,
            progress=False,
        )
    try:
        s = build_labels(root, workers=args.workers, force=True, progress=False)
        per_worker = s["frames_per_second"] / args.workers
        print(
            f"label build: {s['frames_labelled']} frames in {s['seconds']:.1f} s with {args.workers} workers "
            f"= {s['frames_per_second']:.1f} samples/s ({per_worker:.1f} per worker)"
        )
        dm = LMDriveDataModule(
            root=str(root),
            image_size=preset.resolution,
            history=H,
            batch_size=args.batch_size,
            num_workers=args.workers,
            split_ratio=(0.8, 0.1, 0.1) if len(list(root.glob("routes_*"))) >= 10 else (1, 0, 0),
        )
        dm.setup("fit")
        ds = dm.datasets["train"]
        n_samples = min(len(ds), args.batches * args.batch_size)
        paths = []
        for ref in ds.refs[:n_samples]:
            route = ds.routes[ref.route]
            for f in history_frames(ref.frame, H):
                paths += [str(p) for p in route.image_files(f)]
        raw = raw_decode_rate(paths, args.workers)
        # Batch assembly in this process alone, against decoding the same files here.
        t0 = time.perf_counter()
        _decode(paths)
        decode_one = len(paths) / (time.perf_counter() - t0)
        n_batches = max(1, n_samples // args.batch_size)
        t0 = time.perf_counter()
        for k in range(n_batches):
            ds.__getitems__(list(range(k * args.batch_size, (k + 1) * args.batch_size)))
        assemble = n_batches * args.batch_size / (time.perf_counter() - t0)
        loader = dm.train_dataloader()
        it = iter(loader)
        next(it)  # worker start-up is not throughput
        t0 = time.perf_counter()
        seen = 0
        for _ in range(args.batches - 1):
            try:
                batch = next(it)
            except StopIteration:
                break
            seen += batch["inputs"]["images"].shape[0]
        dt = time.perf_counter() - t0
        per_sample = H * len(ds.views)
        loader_rate = seen / dt
        w, h = preset.resolution
        print(f"images {w}x{h}, history {H}, {len(ds.views)} views: {per_sample} JPEGs per sample")
        print(f"raw JPEG decode ({args.workers} processes): {raw:8.1f} images/s")
        print(
            f"training loader ({args.workers} workers):  {loader_rate:8.1f} samples/s = {loader_rate * per_sample:8.1f} images/s"
        )
        print(f"ratio loader / raw decode: {loader_rate * per_sample / raw:.2f}  (target >= 0.8)")
        print(
            f"one process: decode {decode_one:.1f} images/s, batch assembly {assemble:.1f} samples/s "
            f"= {assemble * per_sample:.1f} images/s, ratio {assemble * per_sample / decode_one:.2f}"
        )
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
