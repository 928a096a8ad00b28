"""Building the frozen-feature cache a fit trains on (``data.config.cache.frozen_features``).

The encoder's frozen stages (``encoder.frozen_stages``) compute the same output for a frame
whenever it is read, so a fit computes it once per frame of its training and validation
routes (from the frame cache, in eval mode, as the stages always run) into
``datamodules/frame_cache/features.py`` shards, and its batches carry that output instead
of the images: the same tokens and gradients, without the frozen stages' forward at every
step. Shards are named by the frozen tensors' hash, so every run of a ladder with the same
pretrained weights shares them; fits building at once take turns on a lock.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from datamodules.files import exclusive_lock
from datamodules.frame_cache.features import build_route_features, features_status
from datamodules.frame_cache.store import cache_dir
from lit_modules.encoder import ImageEncoder

LOCK_FILE = ".frozen_features.lock"


def _compute(encoder: ImageEncoder):
    def compute(frames: np.ndarray) -> np.ndarray:
        n, v = frames.shape[:2]
        images = torch.from_numpy(frames).permute(0, 1, 4, 2, 3)  # [n, V, 3, h, w], NHWC memory
        with torch.inference_mode():
            f = encoder.frozen_features(images)
        return f.reshape(n, v, *f.shape[1:]).contiguous().numpy()

    return compute


def build_frozen_features(datamodule, encoder: ImageEncoder, splits=("train", "val")) -> dict:
    """Every missing or stale shard of ``splits`` built; returns a summary. The DataModule
    must be set up with its frame cache."""
    name = encoder.feature_set_name()
    key, root = datamodule.cache_key, datamodule.cache_root
    routes = [r for s in splits if s in datamodule.datasets for r in datamodule.datasets[s].routes]
    lock = (root or datamodule.root) / LOCK_FILE
    built, t0 = 0, time.perf_counter()
    was_training = encoder.training
    encoder.eval()
    try:
        with exclusive_lock(lock):
            for route in routes:
                folder = cache_dir(route.path, key, root)
                if features_status(route, folder, key, name) != "ok":
                    build_route_features(route, folder, key, name, _compute(encoder))
                    built += 1
    finally:
        encoder.train(was_training)
    return {
        "name": name,
        "routes": len(routes),
        "built": built,
        "seconds": round(time.perf_counter() - t0, 1),
    }
