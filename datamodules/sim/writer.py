"""Writes one simulated route in LMDrive's layout and conventions, atomically.

Everything LMDrive has is written as LMDrive writes it (CARLA-style left-handed world,
GNSS ``gps_x/gps_y``, compass ``theta``, ``actors_data`` with ``tpe`` codes). What LMDrive
lacks lives under new names: ``meta.json`` (town, weather, seed, rig, versions),
``sim_actors.json`` (each actor's class, type and height), ``sim_state/`` (per-frame
simulator facts used for the generation statistics) and ``instance_full/`` (16-bit
per-pixel actor ids, the four views stacked like ``rgb_full``); with dense targets also
``depth_full/``, ``layout_full/`` and ``dense_targets.json`` (``datamodules/sim/dense.py``).
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from datamodules.lmdrive.conventions import (
    ACTOR_RADIUS_M,
    LIGHT_RADIUS_M,
    VIEWS,
    ActorType,
    LightState,
    RoadOption,
    compass_from_world_yaw,
)
from datamodules.sim.dense import DENSE_FILE, DEPTH_DIR, LAYOUT_DIR, conventions
from datamodules.sim.episode import Actor, Episode, Frame, LightHead
from datamodules.sim.route_plan import ExpertPlanners
from datamodules.sim.weather import Weather

JPEG_QUALITY = 90
HAZARD_AHEAD_M = 15.0
HAZARD_CORRIDOR_M = 2.5
LEAD_HAZARD_M = 10.0
RED_LIGHT_HAZARD_M = 30.0
SLOW_SPEED = 3.0
MAX_STEER_RAD = math.radians(70.0)
WHEELBASE_M = 2.9


def _r(v: float, nd: int = 4) -> float:
    return round(float(v), nd)


def _gps(x: float, y: float) -> tuple[float, float]:
    """SUMO (x east, y north) to GNSS (gps_x north, gps_y east): world (x, -y), gps (-wy, wx)."""
    return y, x


def world_xy(x: float, y: float) -> tuple[float, float]:
    """SUMO (x east, y north) to CARLA world (x, -y)."""
    return x, -y


@dataclass
class FrameFlags:
    """Per-frame facts for the generation statistics and LMDrive's hazard lists."""

    lead_vehicle: bool
    red_light_wait: bool
    vru_yield: bool
    vehicle_hazards: list[int]
    bike_hazards: list[int]
    pedestrian_hazards: list[int]
    red_lights: list[int]


def frame_flags(frame: Frame, ahead: np.ndarray) -> FrameFlags:
    """What the ego is reacting to: a lead vehicle, a red light, road users in its path.

    ``ahead`` holds the dense-plan points of the next ``HAZARD_AHEAD_M`` metres.
    """
    vrus, peds, bikes = [], [], []
    if len(ahead):
        for a in frame.actors:
            if a.kind == "vehicle":
                continue
            d = np.min(np.hypot(ahead[:, 0] - a.x, ahead[:, 1] - a.y))
            if d < HAZARD_CORRIDOR_M:
                vrus.append(a)
                (peds if a.kind == "pedestrian" else bikes).append(a.uid)
    slow = frame.speed < SLOW_SPEED or frame.accel < -1.0
    red = (
        frame.next_light is not None
        and frame.next_light[1] < RED_LIGHT_HAZARD_M
        and frame.next_light[2] in (LightState.RED, LightState.YELLOW)
    )
    lead_uid = None
    if frame.leader_gap is not None and frame.leader_gap < LEAD_HAZARD_M + 2.0 * frame.speed:
        lead_uid = next((a.uid for a in frame.actors if a.sumo_id == frame.leader_id), None)
    vehicle_hazards = [lead_uid] if lead_uid is not None and frame.leader_kind == "vehicle" else []
    if lead_uid is not None and frame.leader_kind == "cyclist" and lead_uid not in bikes:
        bikes.append(lead_uid)
    return FrameFlags(
        lead_vehicle=frame.leader_gap is not None,
        red_light_wait=red and frame.speed < 0.5,
        # Waiting at a red light is not yielding, whoever crosses in front meanwhile.
        vru_yield=slow
        and not (red and frame.speed < 0.5)
        and (bool(vrus) or (frame.leader_kind == "cyclist" and lead_uid is not None)),
        vehicle_hazards=vehicle_hazards,
        bike_hazards=bikes,
        pedestrian_hazards=peds,
        red_lights=[frame.next_light[0]] if red and frame.next_light else [],
    )


def _actor_row(a: Actor) -> dict:
    wx, wy = world_xy(a.x, a.y)
    # CARLA's vehicle origin is at the bottom of the car, a walker's at its centre.
    z = a.height / 2.0 if a.kind == "pedestrian" else 0.0
    yaw_c = -a.yaw
    return {
        "loc": [_r(wx), _r(wy), _r(z)],
        "ori": [_r(math.cos(yaw_c), 6), _r(math.sin(yaw_c), 6), 0.0],
        "box": [_r(a.length / 2.0), _r(a.width / 2.0)],
        "vel": [_r(a.vx), _r(-a.vy), 0.0],
        "tpe": int(ActorType.WALKER if a.kind == "pedestrian" else ActorType.VEHICLE),
    }


def _light_row(h: LightHead, state: LightState) -> dict:
    wx, wy = world_xy(h.x, h.y)
    yaw_c = -h.yaw
    c, s = math.cos(yaw_c), math.sin(yaw_c)
    sx, sy = world_xy(h.stop_x, h.stop_y)
    dx, dy = sx - wx, sy - wy
    # LMDrive keeps the trigger volume in the light's local frame, under this spelling.
    return {
        "loc": [_r(wx), _r(wy), 0.0],
        "ori": [_r(c, 6), _r(s, 6), 0.0],
        "sta": int(state),
        "tpe": int(ActorType.TRAFFIC_LIGHT),
        "taigger_loc": [_r(c * dx + s * dy), _r(-s * dx + c * dy), 0.0],
        "trigger_ori": [_r(c, 6), _r(s, 6), 0.0],
        "trigger_box": [1.5, 3.5],
    }


def measurements_json(frame: Frame, step, flags: FrameFlags, weather: Weather) -> dict:
    """LMDrive's ``measurements`` record of one frame."""
    ego = frame.ego
    wx, wy = world_xy(ego.x, ego.y)
    gx, gy = _gps(ego.x, ego.y)
    yaw_c = -ego.yaw
    tx, ty = _gps(*step.target)
    nx, ny = _gps(*step.near_node)
    yaw_rate = frame.yaw_rate
    steer = -math.atan(WHEELBASE_M * yaw_rate / max(frame.speed, 0.5)) / MAX_STEER_RAD
    brake = frame.accel < -0.5 or (frame.speed < 0.1 and frame.accel <= 0.0)
    hazard = bool(
        flags.vehicle_hazards or flags.bike_hazards or flags.pedestrian_hazards or flags.red_lights
    )
    affected = -1
    if frame.next_light is not None and frame.next_light[1] <= 50.0:
        affected = frame.next_light[0]
    future = [
        [_r(p), _r(q), int(o)]
        for (p, q), o in zip((_gps(x, y) for x, y in step.future), step.future_options, strict=True)
    ]
    return {
        "x": _r(wx),
        "y": _r(wy),
        "theta": _r(compass_from_world_yaw(yaw_c), 6),
        "speed": _r(frame.speed),
        "target_speed": 0.0 if hazard else _r(frame.speed_limit),
        "steer": _r(max(-1.0, min(1.0, steer)), 3),
        "throttle": _r(0.0 if brake else max(0.0, min(0.75, frame.accel / 2.6)), 3),
        "brake": bool(brake),
        "gps_x": _r(gx),
        "gps_y": _r(gy),
        "command": int(step.command),
        "gt_command": int(step.gt_command),
        "x_command": _r(tx),
        "y_command": _r(ty),
        "near_node_x": _r(nx),
        "near_node_y": _r(ny),
        "far_node_x": _r(tx),
        "far_node_y": _r(ty),
        "future_waypoints": future,
        "weather": weather.as_carla_dict(),
        "weather_id": weather.weather_id,
        "is_junction": frame.on_junction,
        "should_slow": int(frame.on_junction or step.command in _TURNS),
        "should_brake": int(hazard),
        "is_vehicle_present": flags.vehicle_hazards,
        "is_bike_present": flags.bike_hazards,
        "is_lane_vehicle_present": [],
        "is_junction_vehicle_present": [],
        "is_pedestrian_present": flags.pedestrian_hazards,
        "is_red_light_present": flags.red_lights,
        "is_stop_sign_present": [],
        "affected_light_id": affected,
    }


def actor_rows(frame: Frame, lights: dict[int, LightHead]) -> tuple[dict, dict]:
    """``actors_data`` (the ego, road users within 50 m, lights within 70 m) and
    ``actors_far`` (road users beyond 50 m) of one frame."""
    ego = frame.ego
    actors = {str(ego.uid): _actor_row(ego)}
    far = {}
    r2 = ACTOR_RADIUS_M**2
    for a in frame.actors:
        near = (a.x - ego.x) ** 2 + (a.y - ego.y) ** 2 <= r2
        (actors if near else far)[str(a.uid)] = _actor_row(a)
    l2 = LIGHT_RADIUS_M**2
    for uid, state in sorted(frame.light_states.items()):
        head = lights[uid]
        if (head.x - ego.x) ** 2 + (head.y - ego.y) ** 2 <= l2:
            actors[str(uid)] = _light_row(head, state)
    return actors, far


def sim_state_json(frame: Frame, flags: FrameFlags) -> dict:
    """The simulator's own per-frame extras (``sim_state``)."""
    return {
        "time": _r(frame.time, 2),
        "accel": _r(frame.accel),
        "yaw_rate": _r(frame.yaw_rate, 5),
        "lane_id": frame.lane_id,
        "lane_pos": _r(frame.lane_pos),
        "leader_gap": None if frame.leader_gap is None else _r(frame.leader_gap),
        "leader_kind": frame.leader_kind,
        "lead_vehicle": flags.lead_vehicle,
        "red_light_wait": flags.red_light_wait,
        "vru_yield": flags.vru_yield,
    }


class RouteWriter:
    """Writes a route into ``<root>/.tmp-<name>`` and renames it into place when complete."""

    def __init__(self, root: Path, name: str, masks: bool, dense: bool = False):
        self.root = root
        self.name = name
        self.masks = masks
        self.dense = dense
        self.tmp = root / f".tmp-{name}"
        self.final = root / name
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        folders = [f"rgb_{v}" for v in VIEWS] + [
            "measurements",
            "actors_data",
            "actors_far",
            "sim_state",
        ]
        if masks:
            folders.append("instance_full")
        if dense:
            folders += [DEPTH_DIR, LAYOUT_DIR]
        for folder in folders:
            (self.tmp / folder).mkdir(parents=True)

    def write_frame(
        self,
        index: int,
        frame: Frame,
        step,
        flags: FrameFlags,
        weather: Weather,
        lights: dict[int, LightHead],
        rgb: np.ndarray,
        ids: np.ndarray | None,
        depth: np.ndarray | None = None,
        layout: np.ndarray | None = None,
    ) -> None:
        measurements = measurements_json(frame, step, flags, weather)
        actors, far = actor_rows(frame, lights)
        sim_state = sim_state_json(frame, flags)
        stem = f"{index:04d}"
        (self.tmp / "measurements" / f"{stem}.json").write_text(json.dumps(measurements))
        (self.tmp / "actors_data" / f"{stem}.json").write_text(json.dumps(actors))
        (self.tmp / "actors_far" / f"{stem}.json").write_text(json.dumps(far))
        (self.tmp / "sim_state" / f"{stem}.json").write_text(json.dumps(sim_state))
        h = rgb.shape[0] // len(VIEWS)
        for i, view in enumerate(VIEWS):
            Image.fromarray(rgb[i * h : (i + 1) * h]).save(
                self.tmp / f"rgb_{view}" / f"{stem}.jpg", quality=JPEG_QUALITY
            )
        if self.masks and ids is not None:
            Image.fromarray(ids).save(self.tmp / "instance_full" / f"{stem}.png", compress_level=1)
        if self.dense:
            if depth is None or layout is None:
                raise ValueError("a dense-target route needs every frame's depth and layout")
            Image.fromarray(depth).save(self.tmp / DEPTH_DIR / f"{stem}.png", compress_level=1)
            Image.fromarray(layout).save(self.tmp / LAYOUT_DIR / f"{stem}.png", compress_level=1)

    def finish(self, meta: dict, actors: dict) -> Path:
        (self.tmp / "sim_actors.json").write_text(json.dumps(actors, indent=1, sort_keys=True))
        if self.dense:
            (self.tmp / DENSE_FILE).write_text(json.dumps(conventions(), indent=2, sort_keys=True))
        # meta.json last: its presence marks a complete route, and the rename publishes it.
        (self.tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        if self.final.exists():
            shutil.rmtree(self.final)
        self.tmp.rename(self.final)
        return self.final

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


_TURNS = (RoadOption.LEFT, RoadOption.RIGHT, RoadOption.STRAIGHT)


def plan_steps(episode: Episode) -> list:
    """Run LMDrive's two route planners over the episode's frames, in order."""
    planners = ExpertPlanners(episode.plan)
    return [planners.step(np.array([f.ego.x, f.ego.y])) for f in episode.frames]


def ahead_points(step) -> np.ndarray:
    """Dense-plan points of the next ``HAZARD_AHEAD_M`` metres from a planner step."""
    return step.future[: int(HAZARD_AHEAD_M)]
