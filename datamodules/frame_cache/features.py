"""The frozen-feature cache of one route: the output of an encoder's frozen stages for every
frame's views, computed once from the frame cache.

Frozen stages (``encoder.frozen_stages``) are a fixed function of the pixels, so their
output is cached like the pixels are, and training reads it instead of recomputing it at
every sample (each frame is read by about two samples per epoch, over many epochs). One
``float32`` array ``[frames, views, C, h', w']`` per route and feature set, beside the
frames it came from (``<frame cache shard>/features/<name>/features.npy``), with the
frames' ``frame_ok.npy`` and a ``header.json`` naming the route, its fingerprint, the
frame cache key and the feature set. The name identifies the frozen stages (backbone,
stages, a hash of their tensors: ``ImageEncoder.feature_set_name``); which model computes
them is the builder's business (``lit_modules/frozen_features.py``), not this module's.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from datamodules.files import atomic_directory, reserve
from datamodules.frame_cache.store import FRAME_OK, HEADER, SPACE_FIX, CacheKey, RouteFrames
from datamodules.lmdrive.reader import Route
from datamodules.sidecar.generator import header_identity, read_header, route_fingerprint

FEATURES_DIR = "features"
FEATURES = "features.npy"


def features_dir(frames_dir: Path, name: str) -> Path:
    return Path(frames_dir) / FEATURES_DIR / name


def features_status(route: Route, frames_dir: Path, key: CacheKey, name: str) -> str:
    """``ok``, ``missing``, ``stale`` (from other frames) or ``foreign`` (other data)."""
    header = read_header(features_dir(frames_dir, name))
    if (identity := header_identity(header, route)) is not None:
        return identity
    if header.get("frames_key_hash") != key.hash or header.get("name") != name:
        return "stale"
    return "ok"


def build_route_features(
    route: Route,
    frames_dir: Path,
    key: CacheKey,
    name: str,
    compute: Callable[[np.ndarray], np.ndarray],
    chunk: int = 32,
) -> dict:
    """Write the route's features atomically; ``compute`` maps frames ``[n, views, h, w, 3]``
    uint8 to features ``[n, views, C, h', w']``. Returns the header."""
    frames = RouteFrames(frames_dir)
    pixels = frames.frames
    n = len(pixels)
    target = features_dir(frames_dir, name)
    with atomic_directory(target) as tmp:
        out = None
        for start in range(0, n, chunk):
            f = compute(np.array(pixels[start : start + chunk]))  # a writable copy
            if out is None:
                out = np.lib.format.open_memmap(
                    tmp / FEATURES, mode="w+", dtype=np.float32, shape=(n, *f.shape[1:])
                )
                reserve(tmp / FEATURES, SPACE_FIX, target / FEATURES)
            out[start : start + len(f)] = f
        out.flush()
        shape = list(out.shape)
        del out
        np.save(tmp / FRAME_OK, frames.frame_ok)
        header = {
            "route": route.info.name,
            "num_frames": n,
            "fingerprint": route_fingerprint(route),
            "frames_key_hash": key.hash,
            "name": name,
            "shape": shape,
        }
        (tmp / HEADER).write_text(json.dumps(header, indent=1))
    return header


def route_features(frames_dir: Path, name: str) -> RouteFrames:
    """The route's features, memory-mapped on first use (as its frames are)."""
    return RouteFrames(features_dir(frames_dir, name), FEATURES)
