"""``python -m datamodules build-labels ROOT``: the offline label build, parallel and resumable.

Rules for bad input (also in docs/data.md):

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
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from datamodules.constants import generator_hash
from datamodules.errors import DataError
from datamodules.files import atomic_write_text, output_lock
from datamodules.lmdrive.reader import RouteInfo, list_routes
from datamodules.parallel import Engine
from datamodules.route_builds import build_route, build_summary, run_route_builds
from datamodules.sidecar.generator import build_route_labels, label_dir, label_status, read_header

SUMMARY_FILE = "labels_summary.json"


@dataclass(frozen=True)
class LabelJob:
    info: RouteInfo
    labels_root: Path | None
    force: bool


def _run(job: LabelJob) -> dict:
    row, header = build_route(
        job.info,
        job.force,
        lambda route: label_status(route, job.labels_root),
        lambda route: build_route_labels(route, job.labels_root),
        (DataError,),
    )
    return {**row, "stats": header["stats"]} if header else row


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
    engine = Engine(workers, ray)
    routes = list_routes(root)
    if labels_root is not None:
        labels_root.mkdir(parents=True, exist_ok=True)
    jobs = [LabelJob(info, labels_root, force) for info in routes]
    with output_lock(labels_root or root, "build-labels"):
        results, seconds = run_route_builds(_run, jobs, engine, "build-labels", progress)
    # Generator statistics over every labelled route, including those skipped as up to date.
    stats = Counter()
    for info in routes:
        header = read_header(label_dir(info.path, labels_root))
        if header and header.get("generator_hash") == generator_hash():
            stats.update(header["stats"])
    summary = {
        "root": str(root),
        "labels_root": str(labels_root) if labels_root else None,
        "generator_hash": generator_hash(),
        **build_summary(results, seconds, engine, "frames_labelled"),
        "coverage@5": round(stats["relevant_selected"] / stats["relevant"], 4)
        if stats["relevant"]
        else None,
        "precision@5": round(stats["relevant_selected"] / stats["selected"], 4)
        if stats["selected"]
        else None,
    }
    atomic_write_text((labels_root or root) / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary
