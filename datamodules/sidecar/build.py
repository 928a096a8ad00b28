"""``python -m datamodules build-labels ROOT``: the offline label build, parallel and resumable.

Rules for bad input (also in the README):

* a route whose ``measurements`` or ``actors_data`` file is missing or malformed is skipped
  as a whole (its timeline has a hole); it is listed by path in the summary and gets no
  labels, so the DataModule leaves it out and says so;
* a frame whose image is missing or not a complete JPEG is kept in the labels but marked
  ``frame_ok = False``; samples that need it are left out, counted, and the files listed;
* labels built with other constants or another code version are ``stale`` and rebuilt;
  labels whose header names another route or other data are ``foreign`` and rebuilt too.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from datamodules.constants import generator_hash
from datamodules.errors import DataError
from datamodules.files import atomic_write_text
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.parallel import Engine, map_jobs
from datamodules.sidecar.generator import build_route_labels, label_dir, label_status, read_header

SUMMARY_FILE = "labels_summary.json"


@dataclass(frozen=True)
class LabelJob:
    info: RouteInfo
    labels_root: Path | None
    force: bool


def _run(job: LabelJob) -> dict:
    t0 = time.perf_counter()
    try:
        route = Route(job.info)
        status = label_status(route, job.labels_root)
        if status == "ok" and not job.force:
            return {"route": job.info.name, "status": "skipped", "frames": route.num_frames}
        header = build_route_labels(route, job.labels_root)
    except DataError as exc:
        return {"route": job.info.name, "status": "failed", "error": str(exc), "frames": 0}
    return {
        "route": job.info.name,
        "status": "rebuilt" if status in ("stale", "foreign", "corrupt") else "built",
        "was": status,
        "frames": header["num_frames"],
        "bad_images": header["bad_images"],
        "stats": header["stats"],
        "seconds": time.perf_counter() - t0,
    }


def build_labels(
    root: Path,
    workers: int = 1,
    labels_root: Path | None = None,
    force: bool = False,
    progress: bool = True,
    ray: str | None = None,
) -> dict:
    """Build (or bring up to date) the labels of every route under ``root``, with ``workers``
    local processes or as Ray tasks (``ray``: an address, ``auto`` or ``local``)."""
    from tqdm import tqdm

    engine = Engine(workers, ray)
    routes = list_routes(root)
    if labels_root is not None:
        labels_root.mkdir(parents=True, exist_ok=True)
    jobs = [LabelJob(info, labels_root, force) for info in routes]
    results: list[dict] = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="build-labels", unit="route", disable=not progress)
    for res in map_jobs(_run, jobs, engine):
        if "job" in res:  # a Ray task that failed twice
            res = {"route": res.pop("job").info.name, **res, "frames": 0}
        results.append(res)
        bar.update(1)
    bar.close()
    seconds = time.perf_counter() - t0
    results.sort(key=lambda r: r["route"])
    status = Counter(r["status"] for r in results)
    built = [r for r in results if r["status"] in ("built", "rebuilt")]
    # Generator statistics over every labelled route, including those skipped as up to date.
    stats = Counter()
    for info in routes:
        header = read_header(label_dir(info.path, labels_root))
        if header and header.get("generator_hash") == generator_hash():
            stats.update(header["stats"])
    built_frames = sum(r["frames"] for r in built)
    summary = {
        "root": str(root),
        "labels_root": str(labels_root) if labels_root else None,
        "generator_hash": generator_hash(),
        "engine": engine.label,
        "routes": len(results),
        "status": dict(sorted(status.items())),
        "frames_labelled": built_frames,
        "seconds": round(seconds, 2),
        "frames_per_second": round(built_frames / seconds, 1)
        if seconds > 0 and built_frames
        else 0.0,
        "failed_routes": [
            {"route": r["route"], "error": r["error"]} for r in results if r["status"] == "failed"
        ],
        "bad_images": sorted(p for r in built for p in r.get("bad_images", [])),
        "coverage@5": round(stats["relevant_selected"] / stats["relevant"], 4)
        if stats["relevant"]
        else None,
        "precision@5": round(stats["relevant_selected"] / stats["selected"], 4)
        if stats["selected"]
        else None,
    }
    atomic_write_text((labels_root or root) / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary
