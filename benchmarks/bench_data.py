"""The data a benchmark reads: a few generated ``mini`` routes, or the first routes of the
user's ``--data``, with labels and frame cache built into a temporary folder.

``--data`` is never written to: its route folders are symlinked into a temporary root
whose own ``dataset_index.txt`` lists them, and the labels and cache go to
``labels_dir``/``cache_dir`` inside the same temporary folder.
"""

from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from datamodules.frame_cache.build import build_frame_cache
from datamodules.frame_cache.store import CacheKey
from datamodules.lmdrive.reader import list_routes
from datamodules.parallel import Engine
from datamodules.sidecar.build import build_labels
from datamodules.sim.generate import generate
from datamodules.sim.presets import get_preset


@dataclass(frozen=True)
class BenchData:
    root: Path
    labels_dir: Path
    cache_dir: Path
    label_summary: dict
    cache_summary: dict | None


@contextmanager
def bench_data(
    data: Path | None,
    routes: int,
    workers: int,
    cache_key: CacheKey | None = None,
    seed: int = 7,
):
    """Yield a :class:`BenchData`; everything it made is removed afterwards."""
    tmp = Path(tempfile.mkdtemp(prefix="ru-sidecar-bench-"))
    try:
        root = tmp / "data"
        if data is None:
            preset = get_preset("mini").with_overrides(routes=routes)
            generate(root, preset, seed=seed, workers=workers, progress=False)
        else:
            root.mkdir()
            infos = list_routes(data)[:routes]
            for info in infos:
                (root / info.name).symlink_to(info.path.resolve(), target_is_directory=True)
            (root / "dataset_index.txt").write_text(
                "".join(f"{i.name}/ {i.num_frames}\n" for i in infos)
            )
        labels = build_labels(root, workers, tmp / "labels", force=True, progress=False)
        cache = None
        if cache_key is not None:
            cache = build_frame_cache(
                root, cache_key, Engine(workers), tmp / "cache", progress=False
            )
        yield BenchData(root, tmp / "labels", tmp / "cache", labels, cache)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
