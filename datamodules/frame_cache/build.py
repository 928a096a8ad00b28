"""``python -m datamodules cache ROOT --image-size WxH``: build the frame cache of every route,
in parallel (local processes or Ray tasks), resumable (up-to-date shards are skipped) and
atomic per route. Stale shards (another filter or format version) and foreign ones (built
for other data) are rebuilt. The run's summary, with every undecodable image by path, is
written to ``frame_cache_<WxH>_v<views>.json`` in the cache root."""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from datamodules.errors import DataError
from datamodules.files import atomic_write_text
from datamodules.frame_cache.store import CacheKey, build_route_cache, cache_status
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.parallel import Engine, map_jobs


def summary_path(root: Path, key: CacheKey, cache_root: Path | None = None) -> Path:
    return (cache_root or root) / f"frame_cache_{key.name}.json"


@dataclass(frozen=True)
class CacheJob:
    info: RouteInfo
    key: CacheKey
    cache_root: Path | None
    force: bool


def _run(job: CacheJob) -> dict:
    t0 = time.perf_counter()
    try:
        route = Route(job.info)
        status = cache_status(route, job.key, job.cache_root)
        if status == "ok" and not job.force:
            return {"route": job.info.name, "status": "skipped", "frames": route.num_frames}
        header = build_route_cache(route, job.key, job.cache_root)
    except (DataError, OSError) as exc:
        return {"route": job.info.name, "status": "failed", "error": str(exc), "frames": 0}
    return {
        "route": job.info.name,
        "status": "rebuilt" if status in ("stale", "foreign") else "built",
        "frames": header["num_frames"],
        "bad_images": header["bad_images"],
        "seconds": time.perf_counter() - t0,
    }


def build_frame_cache(
    root: Path,
    key: CacheKey,
    engine: Engine = Engine(),  # noqa: B008 - frozen dataclass default
    cache_root: Path | None = None,
    force: bool = False,
    progress: bool = True,
) -> dict:
    """Build (or bring up to date) the frame cache of every route under ``root``."""
    from tqdm import tqdm

    root = Path(root)
    routes = list_routes(root)
    if cache_root is not None:
        cache_root.mkdir(parents=True, exist_ok=True)
    jobs = [CacheJob(info, key, cache_root, force) for info in routes]
    results: list[dict] = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs), desc=f"cache {key.name}", unit="route", disable=not progress)
    for res in map_jobs(_run, jobs, engine):
        if "job" in res:  # a Ray task that failed twice
            res = {"route": res.pop("job").info.name, **res, "frames": 0}
        results.append(res)
        bar.update(1)
    bar.close()
    seconds = time.perf_counter() - t0
    results.sort(key=lambda r: r["route"])
    built = [r for r in results if r["status"] in ("built", "rebuilt")]
    frames = sum(r["frames"] for r in built)
    w, h = key.image_size
    summary = {
        "root": str(root),
        "cache_root": str(cache_root) if cache_root else None,
        "key": key.name,
        "key_hash": key.hash,
        "image_size": [w, h],
        "views": list(key.views),
        "resize": key.resize,
        "engine": engine.label,
        "routes": len(results),
        "status": dict(sorted(Counter(r["status"] for r in results).items())),
        "frames_cached": frames,
        "bytes_cached": frames * len(key.views) * w * h * 3,
        "seconds": round(seconds, 2),
        "frames_per_second": round(frames / seconds, 1) if seconds > 0 and frames else 0.0,
        "failed_routes": [
            {"route": r["route"], "error": r["error"]} for r in results if r["status"] == "failed"
        ],
        "bad_images": sorted(p for r in built for p in r.get("bad_images", [])),
    }
    atomic_write_text(summary_path(root, key, cache_root), json.dumps(summary, indent=2) + "\n")
    return summary


def failed_routes(root: Path, key: CacheKey, cache_root: Path | None = None) -> set[str]:
    """Routes the last build could not cache (unreadable images folder, I/O errors)."""
    path = summary_path(root, key, cache_root)
    if not path.exists():
        return set()
    return {r["route"] for r in json.loads(path.read_text()).get("failed_routes", [])}
