"""``python -m datamodules cache ROOT --image-size WxH``: build the frame cache of every route,
in parallel (local processes or Ray tasks), resumable (up-to-date shards are skipped) and
atomic per route. Stale shards (another filter or format version) and foreign ones (built
for other data) are rebuilt. The run's summary, with every undecodable image by path, is
written to ``frame_cache_<WxH>_v<views>.json`` in the cache root."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from datamodules.errors import DataError
from datamodules.files import atomic_write_text, output_lock
from datamodules.frame_cache.store import CacheKey, build_route_cache, cache_status
from datamodules.lmdrive.reader import RouteInfo, list_routes
from datamodules.parallel import Engine
from datamodules.route_builds import build_route, build_summary, run_route_builds


def summary_path(root: Path, key: CacheKey, cache_root: Path | None = None) -> Path:
    return (cache_root or root) / f"frame_cache_{key.name}.json"


@dataclass(frozen=True)
class CacheJob:
    info: RouteInfo
    key: CacheKey
    cache_root: Path | None
    force: bool


def _run(job: CacheJob) -> dict:
    row, _ = build_route(
        job.info,
        job.force,
        lambda route: cache_status(route, job.key, job.cache_root),
        lambda route: build_route_cache(route, job.key, job.cache_root),
        (DataError, OSError),
    )
    return row


def build_frame_cache(
    root: Path,
    key: CacheKey,
    engine: Engine = Engine(),  # noqa: B008 - frozen dataclass default
    cache_root: Path | None = None,
    force: bool = False,
    progress: bool = True,
) -> dict:
    """Build (or bring up to date) the frame cache of every route under ``root``."""
    root = Path(root)
    if cache_root is not None:
        cache_root.mkdir(parents=True, exist_ok=True)
    jobs = [CacheJob(info, key, cache_root, force) for info in list_routes(root)]
    with output_lock(cache_root or root, "cache"):
        results, seconds = run_route_builds(_run, jobs, engine, f"cache {key.name}", progress)
    w, h = key.image_size
    common = build_summary(results, seconds, engine, "frames_cached")
    summary = {
        "root": str(root),
        "cache_root": str(cache_root) if cache_root else None,
        "key": key.name,
        "key_hash": key.hash,
        "image_size": [w, h],
        "views": list(key.views),
        "resize": key.resize,
        **common,
        "bytes_cached": common["frames_cached"] * len(key.views) * w * h * 3,
    }
    atomic_write_text(summary_path(root, key, cache_root), json.dumps(summary, indent=2) + "\n")
    return summary


def failed_routes(root: Path, key: CacheKey, cache_root: Path | None = None) -> set[str]:
    """Routes the last build could not cache (unreadable images folder, I/O errors)."""
    path = summary_path(root, key, cache_root)
    if not path.exists():
        return set()
    return {r["route"] for r in json.loads(path.read_text()).get("failed_routes", [])}
