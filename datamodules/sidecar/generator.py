"""The offline sidecar generator: per route, every frame's inputs, targets and S_t.

Labels live in ``<route>/sidecar_labels/`` (or ``<labels_dir>/<route>/``) as plain ``.npy``
arrays that the DataModule memory-maps: frame-level arrays have one row per frame,
actor-level arrays are ragged (``actor_offset`` gives each frame's rows, nearest first).
``header.json`` records the route, its frame count, a fingerprint of its measurements,
the generator hash (constants and code version) and statistics; it is written last and
the folder renamed into place, so a label folder is complete or absent.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from datamodules.constants import (
    ACTOR_FEATURES,
    ACTOR_RADIUS_M,
    EGO_PATH_FRAMES,
    FUTURE_FEATURES,
    GENERATOR_CONSTANTS,
    MAX_ACTORS,
    T_A,
    WAYPOINT_STRIDE,
    T,
    generator_hash,
)
from datamodules.errors import DataError
from datamodules.files import atomic_directory
from datamodules.lmdrive.reader import EgoFrameActors, Route, actors_in_ego_frame, ego_track
from datamodules.sidecar.image_labels import mask_boxes, project_boxes
from datamodules.sidecar.relevance import COMPONENTS, relevance

LABEL_DIR = "sidecar_labels"
HEADER = "header.json"
WAYPOINT_OFFSETS = tuple(WAYPOINT_STRIDE * (k + 1) for k in range(T))
FUTURE_OFFSETS = tuple(WAYPOINT_STRIDE * (k + 1) for k in range(T_A))
FRAME_ARRAYS = (
    "ego",
    "command",
    "target_point",
    "waypoints",
    "waypoint_mask",
    "frame_ok",
    "actor_offset",
)
ACTOR_ARRAYS = (
    "actor_id",
    "actors",
    "actor_class",
    "image_view",
    "image_box",
    "image_depth",
    "relevance",
    "relevance_components",
    "relevant",
    "selected_rank",
    "actor_future",
    "actor_future_mask",
)


def label_dir(route_path: Path, labels_root: Path | None = None) -> Path:
    return (labels_root / route_path.name) if labels_root else route_path / LABEL_DIR


def jpeg_ok(path: Path) -> bool:
    """Cheap integrity check: the file exists and has JPEG start and end markers."""
    try:
        with open(path, "rb") as f:
            head = f.read(2)
            f.seek(-2, 2)
            tail = f.read(2)
    except OSError:
        return False
    return head == b"\xff\xd8" and tail == b"\xff\xd9"


def route_fingerprint(route: Route) -> str:
    """Identifies a route's data: its name, frame count and first/last measurements."""
    h = hashlib.sha1(f"{route.info.name}/{route.num_frames}".encode())
    for i in (0, route.num_frames - 1):
        path = route.path / "measurements" / f"{i:04d}.json"
        h.update(path.read_bytes() if path.exists() else b"")
    return h.hexdigest()[:16]


def image_size(route: Route) -> tuple[int, int]:
    """Per-view (width, height) of the route's images."""
    if route.meta and "resolution" in route.meta:
        w, h = route.meta["resolution"]
        return int(w), int(h)
    with Image.open(route.image_file("front", 0)) as im:
        w, h = im.size
    return (w, h // 4) if route.views_mode == "full" else (w, h)


@dataclass
class FrameLabels:
    """All labels of one frame, actors nearest first (at most MAX_ACTORS)."""

    ego: np.ndarray
    command: int
    target_point: np.ndarray
    waypoints: np.ndarray
    waypoint_mask: np.ndarray
    actors: EgoFrameActors
    features: np.ndarray  # [m, ACTOR_FEATURES]
    image_view: np.ndarray
    image_box: np.ndarray
    image_depth: np.ndarray
    components: np.ndarray
    total: np.ndarray
    relevant: np.ndarray
    selected: np.ndarray  # [K] row indices, -1 padded
    selected_rank: np.ndarray  # [m] rank 0..K-1 or -1
    future: np.ndarray  # [m, T_A, FUTURE_FEATURES]
    future_mask: np.ndarray  # [m, T_A]
    route_ahead: np.ndarray
    ego_path: np.ndarray


class RouteLabeler:
    """Loads one route's records once and labels any of its frames."""

    def __init__(self, route: Route):
        self.route = route
        self.measurements = route.measurements()
        self.track = ego_track(self.measurements, route.path / "measurements")
        raw = route.actors_raw()
        self.frames = route.actor_frames(self.track, raw)
        self.ego_z = route.ego_z(raw, self.track)
        self.size = image_size(route)

    def frame(self, t: int) -> FrameLabels:
        tr = self.track
        n = self.route.num_frames
        world, yaw, z0 = tr.world[t], tr.yaw_world[t], self.ego_z[t]
        act = actors_in_ego_frame(self.frames[t], world, yaw, z0)
        order = np.argsort(act.distance, kind="stable")
        order = order[act.distance[order] <= ACTOR_RADIUS_M][:MAX_ACTORS]
        act = EgoFrameActors(
            [act.ids[i] for i in order],
            act.cls[order],
            act.xy[order],
            act.z_bottom[order],
            act.yaw[order],
            act.size[order],
            act.vel[order],
        )
        m = len(act.ids)
        future = np.zeros((m, T_A, FUTURE_FEATURES))
        fmask = np.zeros((m, T_A), dtype=bool)
        rows = {a: i for i, a in enumerate(act.ids)}
        for k, off in enumerate(FUTURE_OFFSETS):
            f = t + off
            if f >= n or m == 0:
                continue
            later = actors_in_ego_frame(self.frames[f], world, yaw, z0)
            for j, a in enumerate(later.ids):
                i = rows.get(a)
                if i is None:
                    continue
                future[i, k] = (
                    later.xy[j, 0],
                    later.xy[j, 1],
                    math.sin(later.yaw[j]),
                    math.cos(later.yaw[j]),
                    later.vel[j, 0],
                    later.vel[j, 1],
                )
                fmask[i, k] = True
        ego_path = tr.to_ego(t, tr.gps[t : min(n, t + EGO_PATH_FRAMES + 1)])
        route_ahead = tr.to_ego(t, tr.route_gps[t]) if len(tr.route_gps[t]) else np.zeros((0, 2))
        rel = relevance(
            act.xy,
            act.vel,
            act.cls,
            float(tr.speed[t]),
            route_ahead,
            ego_path,
            future[..., :2],
            fmask,
        )
        if self.route.has_masks:
            masks = _read_mask(self.route.mask_file(t))
            view, box, depth = mask_boxes(act.ids, masks, act.xy, act.z_bottom, act.size)
        else:
            view, box, depth = project_boxes(act.xy, act.yaw, act.size, act.z_bottom, *self.size)
        features = np.zeros((m, ACTOR_FEATURES))
        if m:
            features[:] = np.column_stack(
                [
                    act.xy[:, 0],
                    act.xy[:, 1],
                    np.sin(act.yaw),
                    np.cos(act.yaw),
                    act.size[:, 0],
                    act.size[:, 1],
                    act.size[:, 2],
                    act.vel[:, 0],
                    act.vel[:, 1],
                    act.distance,
                ]
            )
        rank = np.full(m, -1, dtype=np.int64)
        for r, i in enumerate(rel.selected):
            if i >= 0:
                rank[i] = r
        wp, wmask = tr.waypoints(t, WAYPOINT_OFFSETS)
        return FrameLabels(
            ego=np.array([tr.speed[t], tr.accel[t], tr.yaw_rate[t]]),
            command=int(tr.command[t]),
            target_point=tr.target_point(t),
            waypoints=wp,
            waypoint_mask=wmask,
            actors=act,
            features=features,
            image_view=view,
            image_box=box,
            image_depth=depth,
            components=rel.components,
            total=rel.total,
            relevant=rel.relevant,
            selected=rel.selected,
            selected_rank=rank,
            future=future,
            future_mask=fmask,
            route_ahead=route_ahead,
            ego_path=ego_path,
        )

    def frame_ok(self) -> tuple[np.ndarray, list[str]]:
        """Frames whose images all exist and look like complete JPEGs, and the bad files."""
        ok = np.ones(self.route.num_frames, dtype=bool)
        bad = []
        for t in range(self.route.num_frames):
            for path in self.route.image_files(t):
                if not jpeg_ok(path):
                    ok[t] = False
                    bad.append(str(path))
        return ok, bad


def _read_mask(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.array(im).astype(np.int64)
    except (OSError, ValueError) as exc:
        raise DataError(
            f"unreadable instance mask ({exc})",
            "regenerate the route or delete instance_full/",
            path,
        ) from None


def build_route_labels(route: Route, labels_root: Path | None = None) -> dict:
    """Label every frame of a route and write the label folder atomically; returns the header."""
    labeler = RouteLabeler(route)
    n = route.num_frames
    ok, bad = labeler.frame_ok()
    frames = [labeler.frame(t) for t in range(n)]
    counts = np.array([len(f.actors.ids) for f in frames], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(counts)])
    arrays = {
        "ego": np.stack([f.ego for f in frames]).astype(np.float32),
        "command": np.array([f.command for f in frames], dtype=np.int64),
        "target_point": np.stack([f.target_point for f in frames]).astype(np.float32),
        "waypoints": np.stack([f.waypoints for f in frames]).astype(np.float32),
        "waypoint_mask": np.stack([f.waypoint_mask for f in frames]),
        "frame_ok": ok,
        "actor_offset": offset,
        "actor_id": np.array([a for f in frames for a in f.actors.ids], dtype="U24"),
        "actors": _cat([f.features for f in frames], (ACTOR_FEATURES,), np.float32),
        "actor_class": _cat([f.actors.cls for f in frames], (), np.int64),
        "image_view": _cat([f.image_view for f in frames], (), np.int64),
        "image_box": _cat([f.image_box for f in frames], (4,), np.float32),
        "image_depth": _cat([f.image_depth for f in frames], (), np.float32),
        "relevance": _cat([f.total for f in frames], (), np.float32),
        "relevance_components": _cat(
            [f.components for f in frames], (len(COMPONENTS),), np.float32
        ),
        "relevant": _cat([f.relevant for f in frames], (), bool),
        "selected_rank": _cat([f.selected_rank for f in frames], (), np.int64),
        "actor_future": _cat([f.future for f in frames], (T_A, FUTURE_FEATURES), np.float32),
        "actor_future_mask": _cat([f.future_mask for f in frames], (T_A,), bool),
    }
    sel = arrays["selected_rank"] >= 0
    rel = arrays["relevant"]
    header = {
        "route": route.info.name,
        "num_frames": n,
        "fingerprint": route_fingerprint(route),
        "generator_hash": generator_hash(),
        "constants": GENERATOR_CONSTANTS,
        "image_size": list(labeler.size),
        "instance_masks": route.has_masks,
        "bad_images": bad,
        "stats": {
            "actors": len(rel),
            "relevant": int(rel.sum()),
            "selected": int(sel.sum()),
            "relevant_selected": int((rel & sel).sum()),
        },
    }
    write_labels(label_dir(route.path, labels_root), arrays, header)
    return header


def _cat(parts: list[np.ndarray], tail: tuple, dtype) -> np.ndarray:
    parts = [np.asarray(p).reshape(-1, *tail) for p in parts]
    return np.concatenate(parts).astype(dtype) if parts else np.zeros((0, *tail), dtype)


def write_labels(folder: Path, arrays: dict[str, np.ndarray], header: dict) -> None:
    with atomic_directory(folder) as tmp:
        for name, arr in arrays.items():
            np.save(tmp / f"{name}.npy", arr)
        (tmp / HEADER).write_text(json.dumps(header, indent=1))


def read_header(folder: Path) -> dict | None:
    path = folder / HEADER
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None


def label_status(route: Route, labels_root: Path | None = None) -> str:
    """``ok``, ``missing``, ``stale`` (other constants or code version) or ``foreign``
    (built for other data)."""
    header = read_header(label_dir(route.path, labels_root))
    if header is None:
        return "missing"
    if header.get("route") != route.info.name or header.get("num_frames") != route.num_frames:
        return "foreign"
    if header.get("fingerprint") != route_fingerprint(route):
        return "foreign"
    if header.get("generator_hash") != generator_hash():
        return "stale"
    return "ok"


class RouteLabelArrays:
    """The memory-mapped labels of one route."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.header = read_header(folder)
        self.arrays = {
            n: np.load(folder / f"{n}.npy", mmap_mode="r") for n in (*FRAME_ARRAYS, *ACTOR_ARRAYS)
        }

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def actor_rows(self, t: int) -> slice:
        off = self.arrays["actor_offset"]
        return slice(int(off[t]), int(off[t + 1]))
