"""The model-resolution frame cache of one route: every frame's views, decoded and resized
once, as one memory-mapped ``uint8`` array ``[frames, views, h, w, 3]`` (channels-last).

One ``.npy`` shard per route, beside the labels (``<route>/frame_cache/<WxH>_v<views>/``,
or ``<cache_dir>/<route>/<WxH>_v<views>/``): a loader worker reads a sample's history as a
few contiguous slices of the page cache, with no decode and no resize. The pixels are
exactly those of the decoding path (:func:`datamodules.images.frame_views_at`), so training with and
without the cache sees the same batches. ``header.json`` names the route, its fingerprint
and the cache key hash (image size, views, resize filter, format version); it is written
last and the folder renamed into place, so a shard is complete or absent.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from datamodules.errors import DataError
from datamodules.files import atomic_directory, reserve
from datamodules.images import frame_views_at, read_jpeg
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route
from datamodules.sidecar.generator import (
    header_identity,
    jpeg_ok,
    read_header,
    route_fingerprint,
)

CACHE_DIR = "frame_cache"
FRAMES = "frames.npy"
SPACE_FIX = (
    "free space on that disk or build the cache on a larger one "
    "(data.config.cache.dir, --cache-dir)"
)
FRAME_OK = "frame_ok.npy"
HEADER = "header.json"
CACHE_VERSION = 1
# libjpeg-turbo's DCT scaling to the smallest size at or above the target, then an
# antialiased bilinear resize (:func:`datamodules.samples.resize_view`).
RESIZE_FILTER = "jpeg-dct-scale+bilinear-antialias"


@dataclass(frozen=True)
class CacheKey:
    """What a cache holds: per-view ``(width, height)``, the views in order, the filter."""

    image_size: tuple[int, int]
    views: tuple[str, ...] = VIEWS
    resize: str = RESIZE_FILTER
    version: int = CACHE_VERSION

    def __post_init__(self) -> None:
        unknown = [v for v in self.views if v not in VIEWS]
        if unknown or not self.views:
            raise DataError(f"unknown views {unknown}", f"choose among {', '.join(VIEWS)}")
        w, h = self.image_size
        if w < 1 or h < 1:
            raise DataError(f"image size {w}x{h} is empty", "pass --image-size WxH, e.g. 128x96")

    @property
    def name(self) -> str:
        w, h = self.image_size
        return f"{w}x{h}_v{''.join(str(VIEWS.index(v)) for v in self.views)}"

    @property
    def hash(self) -> str:
        d = {**asdict(self), "image_size": list(self.image_size), "views": list(self.views)}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def shape(self, frames: int) -> tuple[int, ...]:
        w, h = self.image_size
        return (frames, len(self.views), h, w, 3)


def cache_dir(route_path: Path, key: CacheKey, cache_root: Path | None = None) -> Path:
    base = cache_root / route_path.name if cache_root else route_path / CACHE_DIR
    return base / key.name


def cache_status(route: Route, key: CacheKey, cache_root: Path | None = None) -> str:
    """``ok``, ``missing``, ``stale`` (another filter or format version) or ``foreign``
    (built for other data)."""
    header = read_header(cache_dir(route.path, key, cache_root))
    if (identity := header_identity(header, route)) is not None:
        return identity
    if header.get("key_hash") != key.hash:
        return "stale"
    return "ok"


def frame_files_ok(route: Route, frame: int) -> bool:
    return all(jpeg_ok(p) for p in route.image_files(frame))


def build_route_cache(route: Route, key: CacheKey, cache_root: Path | None = None) -> dict:
    """Decode every frame of a route into its shard, atomically; returns the header.

    A frame whose image is missing, truncated or undecodable stays zero, is marked in
    ``frame_ok`` and listed by path in ``bad_images``; samples that need it are left out.
    """
    n = route.num_frames
    ok = np.ones(n, dtype=bool)
    bad: list[str] = []
    target = cache_dir(route.path, key, cache_root)
    with atomic_directory(target) as tmp:
        frames = np.lib.format.open_memmap(
            tmp / FRAMES, mode="w+", dtype=np.uint8, shape=key.shape(n)
        )
        reserve(tmp / FRAMES, SPACE_FIX, target / FRAMES)
        for t in range(n):
            try:
                if not frame_files_ok(route, t):
                    raise DataError("missing or incomplete JPEG", "restore the file")
                frames[t] = frame_views_at(route, t, key.views, key.image_size)
            except DataError:
                ok[t] = False
                bad += [str(p) for p in route.image_files(t) if not _decodes(p)]
        frames.flush()
        del frames
        np.save(tmp / FRAME_OK, ok)
        header = {
            "route": route.info.name,
            "num_frames": n,
            "fingerprint": route_fingerprint(route),
            "key": {**asdict(key), "image_size": list(key.image_size), "views": list(key.views)},
            "key_hash": key.hash,
            "bad_images": bad,
        }
        (tmp / HEADER).write_text(json.dumps(header, indent=1))
    return header


def _decodes(path: Path) -> bool:
    if not jpeg_ok(path):
        return False
    try:
        read_jpeg(path)
    except (DataError, OSError, ValueError):
        return False
    return True


class RouteFrames:
    """A route's shard, memory-mapped on first use in each process (a memmap would be
    copied, not shared, if it were pickled into loader workers)."""

    def __init__(self, folder: Path, array: str = FRAMES):
        self.folder = Path(folder)
        self.array = array
        self.frame_ok = np.load(self.folder / FRAME_OK)
        self._frames: np.ndarray | None = None

    @property
    def frames(self) -> np.ndarray:
        if self._frames is None:
            self._frames = np.load(self.folder / self.array, mmap_mode="r")
        return self._frames

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_frames": None}
