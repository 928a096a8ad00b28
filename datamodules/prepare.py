"""Preparing a dataset for training: generating it (embedded presets), building its sidecar
labels and its frame cache, and checking that both are up to date.

The DataModule calls :func:`prepare` from ``prepare_data`` (once per node) and
:func:`check_ready` from ``setup`` (every process); each step is also a command of its own
(``python -m datamodules.sim generate``, ``build-labels``, ``cache``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from datamodules.errors import DataError
from datamodules.files import output_lock
from datamodules.frame_cache.build import build_frame_cache, failed_routes
from datamodules.frame_cache.store import CacheKey, cache_status
from datamodules.lmdrive.reader import INDEX_FILE, Route, RouteInfo, list_routes
from datamodules.parallel import Engine
from datamodules.sidecar.build import SUMMARY_FILE, build_labels
from datamodules.sidecar.generator import label_dir, label_status, unreadable_label_array


@dataclass(frozen=True)
class Preparation:
    """Where a dataset's derived data lives and what may be built for it."""

    root: Path
    labels_root: Path | None = None
    build_labels: bool = False
    workers: int = 1
    generate_preset: str | None = None
    cache_key: CacheKey | None = None
    cache_root: Path | None = None

    def labels_command(self) -> str:
        extra = f" --labels-dir {self.labels_root}" if self.labels_root else ""
        return f"python -m datamodules build-labels {self.root}{extra}"

    def cache_command(self) -> str:
        w, h = self.cache_key.image_size
        extra = f" --cache-dir {self.cache_root}" if self.cache_root else ""
        views = " ".join(self.cache_key.views)
        return (
            f"python -m datamodules cache {self.root} --image-size {w}x{h} --views {views}{extra}"
        )


def failed_label_routes(prep: Preparation) -> set[str]:
    """Routes the label build could not read (listed in its summary)."""
    path = (prep.labels_root or prep.root) / SUMMARY_FILE
    if not path.exists():
        return set()
    return {r["route"] for r in json.loads(path.read_text()).get("failed_routes", [])}


def unusable_routes(prep: Preparation) -> set[str]:
    """Routes left out: unreadable records, or (with the cache) unreadable images."""
    out = failed_label_routes(prep)
    if prep.cache_key is not None:
        out |= failed_routes(prep.root, prep.cache_key, prep.cache_root)
    return out


def _problems(
    infos: list[RouteInfo],
    status: Callable[[Route], str],
    skip: set[str],
    name: Callable[[Route, str], str] = lambda route, status: route.info.name,
) -> dict[str, list[str]]:
    """Routes whose derived data is not ``ok``, by status (missing, stale, foreign, corrupt)."""
    out: dict[str, list[str]] = {}
    for info in infos:
        if info.name not in skip:
            route = Route(info)
            s = status(route)
            if s != "ok":
                out.setdefault(s, []).append(name(route, s))
    return out


def label_problems(prep: Preparation, infos: list[RouteInfo]) -> dict[str, list[str]]:
    """Label problems by status; a corrupt route is named by its damaged file."""

    def name(route: Route, status: str) -> str:
        if status == "corrupt":
            return str(unreadable_label_array(label_dir(route.path, prep.labels_root)))
        return route.info.name

    return _problems(
        infos, lambda r: label_status(r, prep.labels_root), failed_label_routes(prep), name
    )


def cache_problems(prep: Preparation, infos: list[RouteInfo]) -> dict[str, list[str]]:
    return _problems(
        infos, lambda r: cache_status(r, prep.cache_key, prep.cache_root), unusable_routes(prep)
    )


def prepare(prep: Preparation) -> None:
    """Generate (an embedded preset, when the root holds no dataset), then build what is
    missing or out of date: labels (when allowed) and the frame cache (when used). One
    process at a time per dataset: the others wait, then find everything up to date."""
    with output_lock(prep.cache_root or prep.labels_root or prep.root, "prepare"):
        _prepare(prep)


def _prepare(prep: Preparation) -> None:
    if prep.generate_preset and not (prep.root / INDEX_FILE).exists():
        _generate(prep)
    if prep.build_labels and label_problems(prep, list_routes(prep.root)):
        build_labels(prep.root, prep.workers, prep.labels_root, progress=True)
    if prep.cache_key is not None and cache_problems(prep, list_routes(prep.root)):
        build_frame_cache(prep.root, prep.cache_key, Engine(prep.workers), prep.cache_root)


def check_ready(prep: Preparation, infos: list[RouteInfo]) -> None:
    """Refuse labels or cache shards that are missing, stale or foreign, naming the fix."""
    for what, problems, command, note in (
        (
            "sidecar labels are",
            label_problems(prep, infos),
            prep.labels_command(),
            " (or set data.config.labels.build=true); stale labels were built with other constants",
        ),
        (
            f"the {prep.cache_key.name} frame cache is" if prep.cache_key else "",
            cache_problems(prep, infos) if prep.cache_key else {},
            prep.cache_command() if prep.cache_key else "",
            " (fit builds it itself); stale shards were built with another resize filter",
        ),
    ):
        if problems:
            detail = "; ".join(f"{len(v)} {k} (e.g. {v[0]})" for k, v in sorted(problems.items()))
            raise DataError(f"{what} not usable: {detail}", f"run: {command}{note}", prep.root)


def _generate(prep: Preparation) -> None:
    from datamodules.sim.errors import SimError
    from datamodules.sim.generate import generate
    from datamodules.sim.presets import get_preset

    print(
        f"no dataset at {prep.root}: generating the embedded {prep.generate_preset!r} preset there"
    )
    try:
        generate(
            prep.root,
            get_preset(prep.generate_preset),
            seed=0,
            workers=max(1, os.cpu_count() or 1),
        )
    except SimError as exc:
        raise DataError(str(exc.problem), exc.fix, prep.root) from exc
