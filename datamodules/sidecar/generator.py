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
    LIGHT_FEATURES,
    MAX_ACTORS,
    MAX_LIGHTS,
    STOPPED_MPS,
    T_A,
    WAYPOINT_STRIDE,
    ActorColumn,
    T,
    generator_hash,
)
from datamodules.errors import DataError
from datamodules.files import atomic_directory
from datamodules.lmdrive.conventions import LightState, RoadOption, world_to_ego
from datamodules.lmdrive.reader import (
    EgoFrameActors,
    Route,
    actors_in_ego_frame,
    ego_track,
    merge_actor_frames,
)
from datamodules.sidecar.image_labels import mask_boxes, project_boxes
from datamodules.sidecar.relevance import COMPONENTS, relevance
from datamodules.sidecar.route_ahead import RouteAhead, route_ahead_labels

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
    "lights",
    "light_mask",
    "route",
    "route_mask",
    "route_scalars",
    "tags",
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
        # Actor futures by existence: every road user the simulator tracks (actors_far/),
        # not only those LMDrive logs within 50 m of the ego's own future position.
        far = route.far_actor_frames(self.track)
        self.future_frames = (
            [merge_actor_frames(n, f) for n, f in zip(self.frames, far, strict=True)]
            if far is not None
            else self.frames
        )
        self.ego_z = route.ego_z(raw, self.track)
        self.lights = route.light_frames(raw)
        self.sim_states = route.sim_states()
        self.size = image_size(route)

    def light_table(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """``[MAX_LIGHTS, LIGHT_FEATURES]`` lights of frame ``t`` in its ego frame, nearest
        stop line first, and their mask; ``governs`` marks ``affected_light_id``."""
        lf, tr = self.lights[t], self.track
        table = np.zeros((MAX_LIGHTS, LIGHT_FEATURES))
        mask = np.zeros(MAX_LIGHTS, dtype=bool)
        if not lf.ids:
            return table, mask
        xy = world_to_ego(lf.stop_xy, tr.world[t], tr.yaw_world[t])
        yaw = lf.yaw - tr.yaw_world[t]
        order = np.argsort(np.hypot(xy[:, 0], xy[:, 1]), kind="stable")[:MAX_LIGHTS]
        governs = str(self.measurements[t].get("affected_light_id", -1))
        for r, i in enumerate(order):
            st = lf.state[i]
            table[r] = (
                xy[i, 0],
                xy[i, 1],
                -math.sin(yaw[i]),  # CARLA yaw is clockwise; the ego frame's counter-clockwise
                math.cos(yaw[i]),
                st == LightState.RED,
                st == LightState.YELLOW,
                st == LightState.GREEN,
                lf.ids[i] == governs,
            )
            mask[r] = True
        return table, mask

    def route_table(self, t: int, lights: np.ndarray, light_mask: np.ndarray) -> RouteAhead:
        """Frame ``t``'s route ahead (``future_waypoints`` in its ego frame), with the
        governing light's stop line from its light table."""
        tr = self.track
        points = tr.to_ego(t, tr.route_gps[t]) if len(tr.route_gps[t]) else np.zeros((0, 2))
        return route_ahead_labels(points, tr.route_option[t], lights, light_mask)

    def tags(self, t: int) -> np.ndarray:
        """The frame's interaction tags (``TAGS``): the simulator's own flags where the route
        has them (``sim_state``), else LMDrive's ``is_*_present`` lists."""
        m = self.measurements[t]
        sim = self.sim_states[t] if self.sim_states else None
        if sim is not None:
            lead, red, vru = sim["lead_vehicle"], sim["red_light_wait"], sim["vru_yield"]
        else:
            lead = bool(m.get("is_vehicle_present"))
            red = bool(m.get("is_red_light_present"))
            vru = bool(m.get("is_pedestrian_present") or m.get("is_bike_present"))
        junction = bool(m.get("is_junction", False))
        turn = int(self.track.command[t]) in (RoadOption.LEFT, RoadOption.RIGHT)
        stopped = float(self.track.speed[t]) < STOPPED_MPS
        free = not (lead or red or vru or junction or stopped)
        return np.array([lead, red, vru, junction, turn, stopped, free], dtype=bool)

    def actors(self, t: int) -> EgoFrameActors:
        """Frame ``t``'s road users within the radius in its ego frame, nearest first."""
        tr = self.track
        act = actors_in_ego_frame(self.frames[t], tr.world[t], tr.yaw_world[t], self.ego_z[t])
        order = np.argsort(act.distance, kind="stable")
        order = order[act.distance[order] <= ACTOR_RADIUS_M][:MAX_ACTORS]
        return EgoFrameActors(
            [act.ids[i] for i in order],
            act.cls[order],
            act.xy[order],
            act.z_bottom[order],
            act.yaw[order],
            act.size[order],
            act.vel[order],
        )

    def futures(self, t: int, ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """F_t: ``[m, T_a, 6]`` futures of the actors ``ids`` in the ego frame at ``t``, and
        their mask (an actor's step is known when the route logs it at that frame)."""
        tr = self.track
        m = len(ids)
        future = np.zeros((m, T_A, FUTURE_FEATURES))
        fmask = np.zeros((m, T_A), dtype=bool)
        rows = {a: i for i, a in enumerate(ids)}
        for k, off in enumerate(FUTURE_OFFSETS):
            f = t + off
            if f >= self.route.num_frames or m == 0:
                continue
            later = actors_in_ego_frame(
                self.future_frames[f], tr.world[t], tr.yaw_world[t], self.ego_z[t]
            )
            for j, a in enumerate(later.ids):
                i = rows.get(a)
                if i is not None:
                    future[i, k] = (
                        later.xy[j, 0],
                        later.xy[j, 1],
                        math.sin(later.yaw[j]),
                        math.cos(later.yaw[j]),
                        later.vel[j, 0],
                        later.vel[j, 1],
                    )
                    fmask[i, k] = True
        return future, fmask

    def image_labels(self, t: int, act: EgoFrameActors):
        """G_t: best view, box and depth of each actor (instance masks when the route has them)."""
        if self.route.has_masks:
            masks = _read_mask(self.route.mask_file(t))
            return mask_boxes(act.ids, masks, act.xy, act.z_bottom, act.size)
        return project_boxes(act.xy, act.yaw, act.size, act.z_bottom, *self.size)

    def frame(self, t: int) -> FrameLabels:
        tr = self.track
        n = self.route.num_frames
        act = self.actors(t)
        future, fmask = self.futures(t, act.ids)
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
        view, box, depth = self.image_labels(t, act)
        rank = np.full(len(act.ids), -1, dtype=np.int64)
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
            features=actor_features(act),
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


def actor_features(act: EgoFrameActors) -> np.ndarray:
    """B_t: ``[m, ACTOR_FEATURES]`` x, y, sin yaw, cos yaw, length, width, height, vx, vy,
    distance of each actor."""
    features = np.zeros((len(act.ids), ACTOR_FEATURES))
    if not len(act.ids):
        return features
    features[:, ActorColumn.XY] = act.xy
    features[:, ActorColumn.HEADING] = np.column_stack([np.sin(act.yaw), np.cos(act.yaw)])
    features[:, ActorColumn.SIZE] = act.size
    features[:, ActorColumn.VELOCITY] = act.vel
    features[:, ActorColumn.DISTANCE] = act.distance
    return features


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
    lights = [labeler.light_table(t) for t in range(n)]
    routes = [labeler.route_table(t, *lights[t]) for t in range(n)]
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
        "lights": np.stack([lt[0] for lt in lights]).astype(np.float32),
        "light_mask": np.stack([lt[1] for lt in lights]),
        "route": np.stack([r.points for r in routes]).astype(np.float32),
        "route_mask": np.stack([r.mask for r in routes]),
        "route_scalars": np.stack([r.scalars for r in routes]).astype(np.float32),
        "tags": np.stack([labeler.tags(t) for t in range(n)]),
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


def header_identity(header: dict | None, route: Route) -> str | None:
    """``missing`` (no header), ``foreign`` (a header written for other data) or None when
    the header is this route's: the check every per-route output starts with."""
    if header is None:
        return "missing"
    if header.get("route") != route.info.name or header.get("num_frames") != route.num_frames:
        return "foreign"
    if header.get("fingerprint") != route_fingerprint(route):
        return "foreign"
    return None


def read_header(folder: Path) -> dict | None:
    path = folder / HEADER
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None


def unreadable_label_array(folder: Path) -> Path | None:
    """The first label array that does not open as the numpy file it was written as
    (truncated or overwritten), or None."""
    for name in (*FRAME_ARRAYS, *ACTOR_ARRAYS):
        path = folder / f"{name}.npy"
        try:
            np.load(path, mmap_mode="r")
        except (OSError, ValueError):
            return path
    return None


def label_status(route: Route, labels_root: Path | None = None) -> str:
    """``ok``, ``missing``, ``stale`` (other constants or code version), ``foreign``
    (built for other data) or ``corrupt`` (an array file damaged since)."""
    header = read_header(label_dir(route.path, labels_root))
    if (identity := header_identity(header, route)) is not None:
        return identity
    if header.get("generator_hash") != generator_hash():
        return "stale"
    if unreadable_label_array(label_dir(route.path, labels_root)) is not None:
        return "corrupt"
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
