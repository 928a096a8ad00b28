"""Reads LMDrive-layout datasets (real LMDrive data and the embedded simulator's routes alike)
and turns each frame into canonical ego-frame quantities (DESIGN §3).

Rules the reader follows, as LMDrive's own loaders do:

* routes come from ``dataset_index.txt`` (``<route_dir>/ <frames>``) or, without one, from a
  scan for folders holding ``measurements/``;
* images are the four ``rgb_<view>/`` folders or, if those are absent, ``rgb_full/`` (800x2400,
  front/left/right/rear from top to bottom), cropped;
* the compass ``theta`` is NaN-safe (NaN -> 0), commands map VOID -> LANEFOLLOW, the target
  point's NaN components take the mean of the vector;
* actors are in CARLA world coordinates; the ego's own row (within 1 m) is dropped; traffic
  lights are scene state, not actors; cyclists are ``tpe`` 0 with half-width < 0.6 m unless
  the route's ``sim_actors.json`` gives the class; heights come from ``sim_actors.json`` or
  per-class defaults (LMDrive records none).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datamodules.constants import CLASS_ID
from datamodules.errors import DataError
from datamodules.lmdrive.conventions import (
    CYCLIST_MAX_HALF_WIDTH_M,
    EGO_ROW_RADIUS_M,
    FRAME_RATE_HZ,
    MIN_ROUTE_FRAMES,
    VIEWS,
    ActorType,
    LightState,
    clean_compass,
    gps_to_ego,
    normalize_command,
    world_to_ego,
    world_vector_to_ego,
)

DEFAULT_HEIGHT_M = {"vehicle": 1.5, "pedestrian": 1.75, "cyclist": 1.7}
INDEX_FILE = "dataset_index.txt"
_TOWN_WEATHER = re.compile(r"town(\d\d).*_w(\d+)_", re.IGNORECASE)


@dataclass(frozen=True)
class RouteInfo:
    """One route folder of a dataset."""

    path: Path
    name: str
    town: str
    weather: int
    num_frames: int


def parse_town_weather(name: str, meta: dict | None = None) -> tuple[str, int]:
    """Town and weather from ``meta.json`` or LMDrive's folder-name pattern."""
    if meta and "town" in meta and "weather_id" in meta:
        return str(meta["town"]), int(meta["weather_id"])
    m = _TOWN_WEATHER.search(name)
    if m is None:
        return "unknown", -1
    return f"town{m.group(1)}", int(m.group(2))


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(
            "file is missing", "restore the file or remove the route from the dataset", path
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(
            f"malformed JSON ({exc})", "restore the file or remove the route", path
        ) from None


def list_routes(root: Path | str) -> list[RouteInfo]:
    """The routes of a dataset root, from ``dataset_index.txt`` or a directory scan."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(
            "dataset root does not exist", "pass the folder holding the route folders", root
        )
    index = root / INDEX_FILE
    entries: list[tuple[Path, int | None]] = []
    if index.exists():
        for n, line in enumerate(index.read_text().splitlines(), 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != 2 or not parts[1].isdigit():
                raise DataError(
                    f"line {n} is not '<route_dir>/ <num_frames>': {line!r}",
                    "fix the line or delete dataset_index.txt to scan the folder instead",
                    index,
                )
            entries.append((root / parts[0].rstrip("/"), int(parts[1])))
    else:
        # Hidden folders are routes still being written (the simulator's ``.tmp-*``).
        for path in sorted(
            p
            for p in root.iterdir()
            if not p.name.startswith(".") and (p / "measurements").is_dir()
        ):
            entries.append((path, None))
    routes = []
    for path, frames in entries:
        meta_path = path / "meta.json"
        meta = _read_json(meta_path) if meta_path.exists() else None
        if frames is None:
            frames = len(list((path / "measurements").glob("*.json")))
            if frames < MIN_ROUTE_FRAMES:
                continue
        town, weather = parse_town_weather(path.name, meta)
        routes.append(RouteInfo(path, path.name, town, weather, frames))
    if not routes:
        raise DataError(
            "no routes found",
            "generate routes (python -m datamodules.sim generate) or point at LMDrive data",
            root,
        )
    return routes


@dataclass
class EgoTrack:
    """Per-frame ego quantities of a route; positions in the GNSS and world frames."""

    gps: np.ndarray  # [n, 2]
    world: np.ndarray  # [n, 2] CARLA world x, y
    theta: np.ndarray  # [n] NaN-safe compass
    speed: np.ndarray  # [n] m/s
    accel: np.ndarray  # [n] m/s^2, backward difference of speed
    yaw_rate: np.ndarray  # [n] rad/s counter-clockwise, backward difference of the compass
    command: np.ndarray  # [n] RoadOption 1..6
    target_gps: np.ndarray  # [n, 2]
    route_gps: list[np.ndarray]  # per frame: future_waypoints [k, 2] (map route points)
    route_option: list[np.ndarray]  # per frame: their RoadOption [k] (VOID -> LANEFOLLOW)

    @property
    def yaw_world(self) -> np.ndarray:
        """CARLA world yaw (clockwise from +x): compass minus pi/2."""
        return self.theta - math.pi / 2.0

    def to_ego(self, t: int, points_gps: np.ndarray) -> np.ndarray:
        return gps_to_ego(points_gps, self.gps[t], self.theta[t])

    def waypoints(self, t: int, offsets: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Future ego positions at frames t + offset in the ego frame at t; frames past the
        route end are invalid (mask 0, value 0), never padded by repetition."""
        n = len(self.gps)
        idx = np.array([t + o for o in offsets])
        mask = idx < n
        out = np.zeros((len(offsets), 2))
        if mask.any():
            out[mask] = self.to_ego(t, self.gps[idx[mask]])
        return out, mask

    def target_point(self, t: int) -> np.ndarray:
        tp = self.target_gps[t].copy()
        if np.isnan(tp).any():
            tp[np.isnan(tp)] = np.nanmean(tp) if not np.isnan(tp).all() else 0.0
        return self.to_ego(t, tp)[0]


def ego_track(measurements: list[dict], path: Path) -> EgoTrack:
    n = len(measurements)
    try:
        gps = np.array([[m["gps_x"], m["gps_y"]] for m in measurements], dtype=np.float64)
        world = np.array([[m["x"], m["y"]] for m in measurements], dtype=np.float64)
        theta = np.array([clean_compass(m.get("theta")) for m in measurements])
        speed = np.array([float(m["speed"]) for m in measurements])
        command = np.array([int(normalize_command(m.get("command"))) for m in measurements])
        target = np.array(
            [
                [float(m.get("x_command", np.nan)), float(m.get("y_command", np.nan))]
                for m in measurements
            ]
        )
        future = [m.get("future_waypoints") or [] for m in measurements]
        route = [np.asarray([p[:2] for p in f], dtype=np.float64).reshape(-1, 2) for f in future]
        route_option = [
            np.array(
                [int(normalize_command(p[2] if len(p) > 2 else None)) for p in f], dtype=np.int64
            )
            for f in future
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(
            f"measurements lack a required field ({exc})",
            "measurements need x, y, gps_x, gps_y, theta, speed, command, x_command, y_command",
            path,
        ) from None
    accel = np.zeros(n)
    yaw_rate = np.zeros(n)
    if n > 1:
        accel[1:] = np.diff(speed) * FRAME_RATE_HZ
        dtheta = (np.diff(theta) + math.pi) % (2 * math.pi) - math.pi
        yaw_rate[1:] = -dtheta * FRAME_RATE_HZ
    return EgoTrack(gps, world, theta, speed, accel, yaw_rate, command, target, route, route_option)


@dataclass
class ActorFrame:
    """Road users of one frame (ego row and lights removed), CARLA world coordinates."""

    ids: list[str]
    cls: np.ndarray  # [m] int class id
    xy: np.ndarray  # [m, 2]
    z_bottom: np.ndarray  # [m]
    yaw: np.ndarray  # [m] CARLA world yaw
    size: np.ndarray  # [m, 3] length, width, height
    vel: np.ndarray  # [m, 2]

    def __len__(self) -> int:
        return len(self.ids)

    def index(self) -> dict[str, int]:
        return {a: i for i, a in enumerate(self.ids)}


MALFORMED = (KeyError, TypeError, ValueError, IndexError)


def _malformed(what: str, exc: Exception, path: Path) -> DataError:
    return DataError(
        f"malformed {what} entry ({exc!r})", "restore the file or remove the route", path
    )


@dataclass
class LightFrame:
    """Traffic lights of one frame: their stop lines (CARLA world) and states."""

    ids: list[str]
    stop_xy: np.ndarray  # [m, 2] where the light's trigger volume meets the lane
    yaw: np.ndarray  # [m] CARLA world yaw of the light
    state: np.ndarray  # [m] LightState


def parse_lights(raw: dict, path: Path) -> LightFrame:
    """The ``tpe`` 2 rows of one ``actors_data`` file. The trigger volume's centre is kept
    in the light's local frame (LMDrive spells it ``taigger_loc``); without it the light's
    own position stands in."""
    ids, xy, yaw, state = [], [], [], []
    try:
        for key in sorted(raw, key=_id_order):
            a = raw[key]
            if int(a["tpe"]) != ActorType.TRAFFIC_LIGHT:
                continue
            loc, ori = a["loc"], a["ori"]
            c, s_ = float(ori[0]), float(ori[1])
            trig = a.get("taigger_loc", a.get("trigger_loc", [0.0, 0.0, 0.0]))
            tx, ty = float(trig[0]), float(trig[1])
            ids.append(str(key))
            xy.append((float(loc[0]) + c * tx - s_ * ty, float(loc[1]) + s_ * tx + c * ty))
            yaw.append(math.atan2(s_, c))
            state.append(int(a.get("sta", LightState.UNKNOWN)))
    except MALFORMED as exc:
        raise _malformed("traffic-light", exc, path) from None
    return LightFrame(
        ids,
        np.asarray(xy, dtype=np.float64).reshape(-1, 2),
        np.asarray(yaw, dtype=np.float64),
        np.asarray(state, dtype=np.int64),
    )


def merge_actor_frames(a: ActorFrame, b: ActorFrame) -> ActorFrame:
    """The road users of both (``b``'s rows after ``a``'s)."""
    return ActorFrame(
        a.ids + b.ids,
        np.concatenate([a.cls, b.cls]),
        np.concatenate([a.xy, b.xy]),
        np.concatenate([a.z_bottom, b.z_bottom]),
        np.concatenate([a.yaw, b.yaw]),
        np.concatenate([a.size, b.size]),
        np.concatenate([a.vel, b.vel]),
    )


def parse_actors(raw: dict, ego_xy: np.ndarray, sim_actors: dict | None, path: Path) -> ActorFrame:
    """Vehicles, pedestrians and cyclists of one ``actors_data`` file."""
    ids, cls, xy, zb, yaw, size, vel = [], [], [], [], [], [], []
    try:
        for key in sorted(raw, key=_id_order):
            a = raw[key]
            tpe = int(a["tpe"])
            if tpe == ActorType.TRAFFIC_LIGHT:
                continue
            loc = a["loc"]
            if math.hypot(loc[0] - ego_xy[0], loc[1] - ego_xy[1]) < EGO_ROW_RADIUS_M:
                continue
            half_l, half_w = float(a["box"][0]), float(a["box"][1])
            info = sim_actors.get(key) if sim_actors else None
            if info is not None and info.get("class") in CLASS_ID:
                name = info["class"]
            elif tpe == ActorType.WALKER:
                name = "pedestrian"
            else:
                name = "cyclist" if half_w < CYCLIST_MAX_HALF_WIDTH_M else "vehicle"
            height = float(info["height"]) if info and "height" in info else DEFAULT_HEIGHT_M[name]
            ori = a["ori"]
            v = a.get("vel", [0.0, 0.0, 0.0])
            # CARLA puts a walker's origin at its centre and a vehicle's at its bottom.
            z = (
                float(loc[2]) - (height / 2.0 if tpe == ActorType.WALKER else 0.0)
                if len(loc) > 2
                else 0.0
            )
            ids.append(str(key))
            cls.append(CLASS_ID[name])
            xy.append((float(loc[0]), float(loc[1])))
            zb.append(z)
            yaw.append(math.atan2(float(ori[1]), float(ori[0])))
            size.append((2.0 * half_l, 2.0 * half_w, height))
            vel.append((float(v[0]), float(v[1])))
    except MALFORMED as exc:
        raise _malformed("actor", exc, path) from None
    return ActorFrame(
        ids,
        np.asarray(cls, dtype=np.int64),
        np.asarray(xy, dtype=np.float64).reshape(-1, 2),
        np.asarray(zb, dtype=np.float64),
        np.asarray(yaw, dtype=np.float64),
        np.asarray(size, dtype=np.float64).reshape(-1, 3),
        np.asarray(vel, dtype=np.float64).reshape(-1, 2),
    )


def _id_order(key: str):
    return (0, int(key), "") if key.lstrip("-").isdigit() else (1, 0, key)


@dataclass
class EgoFrameActors:
    """Actors of one frame in the canonical ego frame of some reference frame."""

    ids: list[str]
    cls: np.ndarray
    xy: np.ndarray  # [m, 2]
    z_bottom: np.ndarray
    yaw: np.ndarray  # counter-clockwise in the ego frame
    size: np.ndarray
    vel: np.ndarray  # [m, 2]

    @property
    def distance(self) -> np.ndarray:
        return np.linalg.norm(self.xy, axis=1)


def actors_in_ego_frame(
    frame: ActorFrame, ego_world: np.ndarray, ego_yaw: float, ego_z: float = 0.0
) -> EgoFrameActors:
    """Move world actors into the ego frame of a pose (world position, CARLA yaw)."""
    if len(frame) == 0:
        empty = np.zeros((0, 2))
        return EgoFrameActors([], frame.cls, empty, frame.z_bottom, frame.yaw, frame.size, empty)
    xy = world_to_ego(frame.xy, ego_world, ego_yaw)
    fwd = np.stack([np.cos(frame.yaw), np.sin(frame.yaw)], axis=1)
    fwd_ego = world_vector_to_ego(fwd, ego_yaw)
    yaw = np.arctan2(fwd_ego[:, 1], fwd_ego[:, 0])
    vel = world_vector_to_ego(frame.vel, ego_yaw)
    return EgoFrameActors(frame.ids, frame.cls, xy, frame.z_bottom - ego_z, yaw, frame.size, vel)


class Route:
    """One route folder: its files, its ego track and its actors."""

    def __init__(self, info: RouteInfo):
        self.info = info
        self.path = info.path
        meta_path = self.path / "meta.json"
        self.meta = _read_json(meta_path) if meta_path.exists() else None
        sim_path = self.path / "sim_actors.json"
        self.sim_actors = _read_json(sim_path) if sim_path.exists() else None
        self.views_mode = "views" if all((self.path / f"rgb_{v}").is_dir() for v in VIEWS) else None
        if self.views_mode is None and (self.path / "rgb_full").is_dir():
            self.views_mode = "full"
        if self.views_mode is None:
            raise DataError(
                "route has neither the four rgb_<view>/ folders nor rgb_full/",
                "restore the images or remove the route from the dataset",
                self.path,
            )
        self.has_masks = (self.path / "instance_full").is_dir()

    @property
    def num_frames(self) -> int:
        return self.info.num_frames

    def image_file(self, view: str, frame: int) -> Path:
        if self.views_mode == "views":
            return self.path / f"rgb_{view}" / f"{frame:04d}.jpg"
        return self.path / "rgb_full" / f"{frame:04d}.jpg"

    def image_files(self, frame: int) -> list[Path]:
        return (
            [self.image_file(v, frame) for v in VIEWS]
            if self.views_mode == "views"
            else [self.image_file("front", frame)]
        )

    def mask_file(self, frame: int) -> Path | None:
        return self.path / "instance_full" / f"{frame:04d}.png" if self.has_masks else None

    def measurements(self) -> list[dict]:
        return [
            _read_json(self.path / "measurements" / f"{i:04d}.json") for i in range(self.num_frames)
        ]

    def actors_raw(self) -> list[dict]:
        return [
            _read_json(self.path / "actors_data" / f"{i:04d}.json") for i in range(self.num_frames)
        ]

    def actor_frames(self, track: EgoTrack, raw: list[dict]) -> list[ActorFrame]:
        return [
            parse_actors(
                r, track.world[i], self.sim_actors, self.path / "actors_data" / f"{i:04d}.json"
            )
            for i, r in enumerate(raw)
        ]

    def far_actor_frames(self, track: EgoTrack) -> list[ActorFrame] | None:
        """The simulator's extra rows of road users beyond LMDrive's 50 m (``actors_far/``,
        everyone it tracks within 120 m), if the route has them."""
        folder = self.path / "actors_far"
        if not folder.is_dir():
            return None
        raw = [_read_json(folder / f"{i:04d}.json") for i in range(self.num_frames)]
        return [
            parse_actors(r, track.world[i], self.sim_actors, folder / f"{i:04d}.json")
            for i, r in enumerate(raw)
        ]

    def light_frames(self, raw: list[dict]) -> list[LightFrame]:
        return [
            parse_lights(r, self.path / "actors_data" / f"{i:04d}.json") for i, r in enumerate(raw)
        ]

    def sim_states(self) -> list[dict] | None:
        """The simulator's per-frame extras (``sim_state/*.json``), if the route has them."""
        folder = self.path / "sim_state"
        if not folder.is_dir():
            return None
        return [_read_json(folder / f"{i:04d}.json") for i in range(self.num_frames)]

    def ego_z(self, raw: list[dict], track: EgoTrack) -> np.ndarray:
        """The ego's ground height per frame from its own actors_data row (0 if absent)."""
        out = np.zeros(len(raw))
        for i, r in enumerate(raw):
            for a in r.values():
                loc = a.get("loc", [0, 0, 0])
                if (
                    a.get("tpe") == ActorType.VEHICLE
                    and math.hypot(loc[0] - track.world[i][0], loc[1] - track.world[i][1])
                    < EGO_ROW_RADIUS_M
                ):
                    out[i] = float(loc[2]) if len(loc) > 2 else 0.0
                    break
        return out
