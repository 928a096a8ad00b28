"""What the label build and the frame cache share: a per-route build that skips routes
already up to date and reports a failure by route instead of raising, run over every route
on an :class:`~datamodules.parallel.Engine`, and the summary fields both write."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from datamodules.lmdrive.reader import Route, RouteInfo
from datamodules.parallel import Engine, map_jobs
from datamodules.progress import progress_bar

REBUILT_FROM = ("stale", "foreign", "corrupt")


def build_route(
    info: RouteInfo,
    force: bool,
    status_of: Callable[[Route], str],
    build: Callable[[Route], dict],
    errors: tuple[type[Exception], ...],
) -> tuple[dict, dict | None]:
    """(the route's result row, the header it wrote, or None when nothing was built)."""
    t0 = time.perf_counter()
    try:
        route = Route(info)
        status = status_of(route)
        if status == "ok" and not force:
            return {"route": info.name, "status": "skipped", "frames": route.num_frames}, None
        header = build(route)
    except errors as exc:
        return {"route": info.name, "status": "failed", "error": str(exc), "frames": 0}, None
    row = {
        "route": info.name,
        "status": "rebuilt" if status in REBUILT_FROM else "built",
        "was": status,
        "frames": header["num_frames"],
        "bad_images": header["bad_images"],
        "seconds": time.perf_counter() - t0,
    }
    return row, header


def run_route_builds(
    run: Callable[[Any], dict], jobs: list, engine: Engine, desc: str, progress: bool
) -> tuple[list[dict], float]:
    """Every job's row, sorted by route, and the wall time; a Ray task that failed twice
    becomes a failed row of its route."""
    results: list[dict] = []
    t0 = time.perf_counter()
    bar = progress_bar(len(jobs), desc, "routes", progress)
    for res in map_jobs(run, jobs, engine):
        if "job" in res:
            res = {"route": res.pop("job").info.name, **res, "frames": 0}
        results.append(res)
        bar.update(1)
    bar.close()
    results.sort(key=lambda r: r["route"])
    return results, time.perf_counter() - t0


def built(results: list[dict]) -> list[dict]:
    return [r for r in results if r["status"] in ("built", "rebuilt")]


def build_summary(results: list[dict], seconds: float, engine: Engine, frames_key: str) -> dict:
    """The fields every build summary has: counts by status, frames built (``frames_key``),
    speed, failures by route and every undecodable image by path."""
    frames = sum(r["frames"] for r in built(results))
    return {
        "engine": engine.label,
        "routes": len(results),
        "status": dict(sorted(Counter(r["status"] for r in results).items())),
        frames_key: frames,
        "seconds": round(seconds, 2),
        "frames_per_second": round(frames / seconds, 1) if seconds > 0 and frames else 0.0,
        "failed_routes": [
            {"route": r["route"], "error": r["error"]} for r in results if r["status"] == "failed"
        ],
        "bad_images": sorted(p for r in built(results) for p in r.get("bad_images", [])),
    }
